//! An LSTM layer for short sequences: the input projection of every step is one matmul
//! (or computed once when the input is the same at every step, as in the decoder), the four
//! gates of a step come from one fused matmul, and one sigmoid covers three of them.
//! Weight names follow PyTorch's (`weight_ih`, `weight_hh`, `bias_ih`, `bias_hh`; gates i, f,
//! g, o).

use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Init, VarBuilder, ops::sigmoid};

/// One LSTM layer.
#[derive(Debug, Clone)]
pub struct Lstm {
    weight_ih_t: Tensor,
    weight_hh_t: Tensor,
    bias_ih: Tensor,
    bias_hh: Tensor,
    hidden: usize,
}

impl Lstm {
    /// Builds the layer under `vb` (weights uniform in +-1/sqrt(hidden), as PyTorch).
    pub fn new(input: usize, hidden: usize, vb: VarBuilder) -> Result<Lstm> {
        let bound = 1.0 / (hidden as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let weight_ih = vb.get_with_hints((4 * hidden, input), "weight_ih", init)?;
        let weight_hh = vb.get_with_hints((4 * hidden, hidden), "weight_hh", init)?;
        let bias_ih = vb.get_with_hints(4 * hidden, "bias_ih", init)?;
        let bias_hh = vb.get_with_hints(4 * hidden, "bias_hh", init)?;
        Ok(Lstm {
            weight_ih_t: weight_ih.t()?,
            weight_hh_t: weight_hh.t()?,
            bias_ih,
            bias_hh,
            hidden,
        })
    }

    /// The input projection of inputs (M, input) -> (M, 4 hidden), bias included.
    pub fn project(&self, x: &Tensor) -> Result<Tensor> {
        // The biases are added here, not summed once at construction: the variables change
        // in place while training and when weights are loaded.
        x.matmul(&self.weight_ih_t)?
            .broadcast_add(&(&self.bias_ih + &self.bias_hh)?)
    }

    fn step(
        &self,
        projected: &Tensor,
        weight_hh: &Tensor,
        state: Option<(Tensor, Tensor)>,
    ) -> Result<(Tensor, Tensor)> {
        let h = self.hidden;
        let gates = match &state {
            Some((hidden, _)) => (projected + hidden.matmul(weight_hh)?)?,
            None => projected.clone(),
        };
        let act = sigmoid(&gates)?;
        let i = act.narrow(D::Minus1, 0, h)?;
        let f = act.narrow(D::Minus1, h, h)?;
        let o = act.narrow(D::Minus1, 3 * h, h)?;
        let g = gates.narrow(D::Minus1, 2 * h, h)?.tanh()?;
        let c = match &state {
            Some((_, cell)) => ((f * cell)? + (i * g)?)?,
            None => (i * g)?,
        };
        let hidden = (o * c.tanh()?)?;
        Ok((hidden, c))
    }

    /// Runs a sequence (B, T, input) from a zero state and returns the final hidden state
    /// (B, hidden).
    pub fn last_hidden(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, input) = x.dims3()?;
        let projected =
            self.project(&x.reshape((b * t, input))?)?
                .reshape((b, t, 4 * self.hidden))?;
        let weight_hh = self.weight_hh_t.contiguous()?;
        let mut state = None;
        for step in 0..t {
            let p = projected.narrow(1, step, 1)?.squeeze(1)?;
            state = Some(self.step(&p, &weight_hh, state)?);
        }
        match state {
            Some((hidden, _)) => Ok(hidden),
            None => Tensor::zeros((b, self.hidden), x.dtype(), x.device()),
        }
    }

    /// Runs `steps` steps whose input projection is the same at every step (M, 4 hidden) and
    /// returns every hidden state (M, steps, hidden).
    pub fn unroll_constant(&self, projected: &Tensor, steps: usize) -> Result<Tensor> {
        let weight_hh = self.weight_hh_t.contiguous()?;
        let mut state = None;
        let mut outputs = Vec::with_capacity(steps);
        for _ in 0..steps {
            let next = self.step(projected, &weight_hh, state)?;
            outputs.push(next.0.clone());
            state = Some(next);
        }
        Tensor::stack(&outputs, 1)
    }
}

/// A linear layer followed by leaky ReLU.
pub fn linear_leaky(layer: &candle_nn::Linear, x: &Tensor, slope: f64) -> Result<Tensor> {
    candle_nn::ops::leaky_relu(&layer.forward(x)?, slope)
}
