//! An LSTM layer for short sequences: the input projection of every step is one matmul
//! (or computed once when the input is the same at every step, as in the decoder), and the
//! recurrence of the whole sequence is one fused operation with its own backward pass
//! (`recurrence.rs`).
//! Weight names follow PyTorch's (`weight_ih`, `weight_hh`, `bias_ih`, `bias_hh`; gates i, f,
//! g, o).

use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};

use super::recurrence::{EmbedShape, Recurrence, RecurrenceLast, RecurrenceOutput};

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

    /// The input projection of inputs (M, input) -> (M, 4 hidden), bias included (`train`:
    /// see [`add_bias`]).
    pub fn project(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        // The biases are added here, not summed once at construction: the variables change
        // in place while training and when weights are loaded.
        add_bias(
            &x.matmul(&self.weight_ih_t)?,
            &(&self.bias_ih + &self.bias_hh)?,
            train,
        )
    }

    /// The input projection of every pairing of a shared input (B, S) with a per-mode input
    /// (K, input - S), the layer's input being their concatenation: (B * K, 4 hidden), row
    /// b * K + k for sample b and mode k. Each part is projected once (B + K rows instead of
    /// B * K) and the pairs are one broadcast sum.
    pub fn project_pairs(&self, shared: &Tensor, modes: &Tensor) -> Result<Tensor> {
        let (b, s) = shared.dims2()?;
        let (k, m) = modes.dims2()?;
        let per_sample = shared.matmul(&self.weight_ih_t.narrow(0, 0, s)?)?;
        let per_mode = add_bias(
            &modes.matmul(&self.weight_ih_t.narrow(0, s, m)?)?,
            &(&self.bias_ih + &self.bias_hh)?,
            false,
        )?;
        per_sample
            .unsqueeze(1)?
            .broadcast_add(&per_mode.unsqueeze(0)?)?
            .reshape((b * k, 4 * self.hidden))
    }

    /// The recurrent weight (hidden, 4 hidden) as the recurrence reads it.
    fn recurrent_weight(&self) -> Result<Tensor> {
        self.weight_hh_t.contiguous()
    }

    /// Runs a sequence (B, T, input) from a zero state and returns the final hidden state
    /// (B, hidden).
    pub fn last_hidden(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let (b, t, _) = x.dims3()?;
        if t == 0 {
            return Tensor::zeros((b, self.hidden), x.dtype(), x.device());
        }
        // Projection, recurrence and the last state in one operation, with its own backward
        // pass for training.
        self.last_hidden_fused(
            x,
            &self.input_weight()?,
            RecurrenceLast::new(None, train),
            train,
        )
    }

    /// The input weight transposed with the summed biases as a last row (input + 1,
    /// 4 hidden), as [`RecurrenceLast`] reads it.
    fn input_weight(&self) -> Result<Tensor> {
        let bias = (&self.bias_ih + &self.bias_hh)?.unsqueeze(0)?;
        Tensor::cat(&[&self.weight_ih_t, &bias], 0)
    }

    /// [`Lstm::last_hidden`] through the projection and recurrence apart (the projected
    /// sequences and every hidden state written out): the reference the fused operation is
    /// tested against.
    #[cfg(test)]
    pub(crate) fn last_hidden_apart(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, input) = x.dims3()?;
        let projected =
            self.project(&x.reshape((b * t, input))?, true)?
                .reshape((b, t, 4 * self.hidden))?;
        let hidden = projected.apply_op2(&self.recurrent_weight()?, Recurrence::new(t))?;
        hidden.narrow(1, t - 1, 1)?.squeeze(1)
    }

    /// [`Lstm::last_hidden`] of `embed` (a linear layer followed by leaky ReLU with
    /// `slope`) applied to every step of raw sequences (B, T, raw). The embedding runs
    /// inside the fused recurrence, step by step (and its backward pass inside the
    /// recurrence's): the embedded sequences are never written out.
    pub fn last_hidden_embedded(
        &self,
        x: &Tensor,
        embed: &candle_nn::Linear,
        slope: f64,
        train: bool,
    ) -> Result<Tensor> {
        let (_, t, _) = x.dims3()?;
        if t == 0 {
            return self.last_hidden(&linear_leaky(embed, x, slope, train)?, train);
        }
        let weight = embed.weight().t()?;
        let width = weight.dim(1)?;
        let bias = match embed.bias() {
            Some(bias) => bias.unsqueeze(0)?,
            None => Tensor::zeros((1, width), weight.dtype(), weight.device())?,
        };
        let packed = Tensor::cat(
            &[
                &self.input_weight()?.flatten_all()?,
                &Tensor::cat(&[&weight, &bias], 0)?.flatten_all()?,
            ],
            0,
        )?;
        let embed = EmbedShape {
            width,
            slope: slope as f32,
        };
        let op = RecurrenceLast::new(Some(embed), train);
        self.last_hidden_fused(x, &packed, op, train)
    }

    /// [`Lstm::last_hidden`] as one [`RecurrenceLast`] operation `op` with its input-side
    /// weights `weights`; with `train` false nothing tracks gradients.
    fn last_hidden_fused(
        &self,
        x: &Tensor,
        weights: &Tensor,
        op: RecurrenceLast,
        train: bool,
    ) -> Result<Tensor> {
        let weight = self.recurrent_weight()?;
        if train {
            return x
                .contiguous()?
                .apply_op3(&weight, &weights.contiguous()?, op);
        }
        x.detach()
            .contiguous()?
            .apply_op3(&weight.detach(), &weights.detach().contiguous()?, op)
    }

    /// Runs `steps` steps whose input projection is the same at every step (M, 4 hidden) and
    /// returns every hidden state (M, steps, hidden).
    pub fn unroll_constant(&self, projected: &Tensor, steps: usize) -> Result<Tensor> {
        let projected = projected.unsqueeze(1)?.contiguous()?;
        // For training (the only use): the forward pass keeps its trace for the backward.
        projected.apply_op2(&self.recurrent_weight()?, Recurrence::keeping_trace(steps))
    }

    /// [`Lstm::unroll_constant`] followed by `output` at every step, in one fused operation
    /// that keeps the hidden states in the cache; for inference (the result tracks no
    /// gradient). Returns (M, steps, outputs).
    pub fn unroll_constant_output(
        &self,
        projected: &Tensor,
        steps: usize,
        output: &candle_nn::Linear,
    ) -> Result<Tensor> {
        let projected = projected.detach().unsqueeze(1)?.contiguous()?;
        let weight = output.weight().detach().t()?;
        let bias = match output.bias() {
            Some(bias) => bias.detach().unsqueeze(0)?,
            None => Tensor::zeros((1, weight.dim(1)?), weight.dtype(), weight.device())?,
        };
        let augmented = Tensor::cat(&[&weight, &bias], 0)?.contiguous()?;
        projected.apply_op3(
            &self.recurrent_weight()?.detach(),
            &augmented,
            RecurrenceOutput { steps },
        )
    }

    /// The same recurrence step by step with candle's own operations (the reference the
    /// fused recurrence is tested against).
    #[cfg(test)]
    pub(crate) fn unroll_reference(&self, projected: &Tensor) -> Result<Tensor> {
        use candle_core::D;
        use candle_nn::ops::sigmoid;
        let (_, t, _) = projected.dims3()?;
        let h = self.hidden;
        let weight_hh = self.recurrent_weight()?;
        let mut state: Option<(Tensor, Tensor)> = None;
        let mut outputs = Vec::with_capacity(t);
        for step in 0..t {
            let p = projected.narrow(1, step, 1)?.squeeze(1)?;
            let gates = match &state {
                Some((hidden, _)) => (p + hidden.matmul(&weight_hh)?)?,
                None => p,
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
            outputs.push(hidden.clone());
            state = Some((hidden, c));
        }
        Tensor::stack(&outputs, 1)
    }
}

/// A linear layer followed by leaky ReLU.
pub fn linear_leaky(
    layer: &candle_nn::Linear,
    x: &Tensor,
    slope: f64,
    train: bool,
) -> Result<Tensor> {
    candle_nn::ops::leaky_relu(&dense(layer, x, train)?, slope)
}

/// A linear layer over the last dimension of `x`, its bias added by [`add_bias`].
pub fn dense(layer: &candle_nn::Linear, x: &Tensor, train: bool) -> Result<Tensor> {
    let Some(bias) = layer.bias() else {
        return layer.forward(x);
    };
    let dims = x.dims().to_vec();
    let features = dims[dims.len() - 1];
    let rows = x.elem_count() / features.max(1);
    let out = add_bias(
        &x.reshape((rows, features))?.matmul(&layer.weight().t()?)?,
        bias,
        train,
    )?;
    let mut shape = dims;
    let last = shape.len() - 1;
    shape[last] = out.dim(1)?;
    out.reshape(shape)
}

/// `x` (N, C) plus `bias` (C) on every row. For training, as a rank-one matmul: its backward
/// is a gemm, where `broadcast_add`'s is a strided sum over the rows that candle runs element
/// by element; otherwise (inference, and whenever nothing tracks gradients) the plain
/// broadcast, one pass. The weights are variables and so always "track": the caller
/// says whether a backward pass will follow.
pub fn add_bias(x: &Tensor, bias: &Tensor, train: bool) -> Result<Tensor> {
    if !(train && (x.track_op() || bias.track_op())) {
        return x.broadcast_add(bias);
    }
    let ones = Tensor::ones((x.dim(0)?, 1), x.dtype(), x.device())?;
    x + ones.matmul(&bias.unsqueeze(0)?)?
}
