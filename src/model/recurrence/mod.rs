//! The LSTM recurrence of a whole sequence as one candle operation with its own backward
//! pass: one gemm per step for the recurrent term, the gate nonlinearities in loops the
//! compiler vectorises, rows split over candle's thread pool (the rows of an LSTM are
//! independent) and run in chunks that stay in cache, and no tensor per step. The input
//! projection is computed outside (one matmul for all steps, or once when the input is the
//! same at every step, as in the decoder) or, fused with the recurrence, once per chunk for
//! all its steps. The backward pass runs back through time with one small gemm per step,
//! then gets the weight and input gradients from every step's gate gradients in a few large
//! gemms. Large buffers come from [`scratch`], reused from step to step.
//!
//! Gates are laid out as PyTorch's: i, f, g, o, each `hidden` wide.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};

use super::scratch;

/// Defines `$name`, which runs `$generic` compiled for AVX-512F, for AVX2 with FMA, or for the
/// baseline, whichever the processor has (checked at run time; `$generic` is
/// `#[inline(always)]`, so each variant is vectorised for its instructions).
macro_rules! by_processor {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $generic:ident) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512($($arg: $ty),*) {
                    $generic($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) {
                    $generic($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the processor has AVX-512F, checked just above.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the processor has AVX2 and FMA, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $generic($($arg),*)
        }
    };
}

mod backward;
mod forward;
mod kernels;
mod layout;
#[cfg(test)]
mod tests;

use backward::*;
use forward::*;
use layout::*;

/// Where the result of [`run_forward`] goes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ResultFor {
    /// A tensor (its buffer leaves for good).
    Tensor,
    /// The kept trace (its buffer goes back to [`scratch`] with the trace).
    Trace,
}

/// Runs the forward pass of every row, blocks of rows on the thread pool, keeping the trace
/// in `kept` if there is one (sized here).
fn run_forward(
    d: Dims,
    input: &[f32],
    weight: &[f32],
    plan: Plan,
    kept: Option<&mut KeptTrace>,
    result: ResultFor,
) -> Vec<f32> {
    let (input_row, out_row) = (d.input_row(plan), d.out_row(plan));
    // Every element of the result and of the trace is written below.
    let mut out = match result {
        ResultFor::Trace => scratch::take(d.rows * out_row),
        ResultFor::Tensor => vec![0.0f32; d.rows * out_row],
    };
    let mut trace = kept.map(|k| {
        k.gates = scratch::take(d.rows * d.steps * 4 * d.hidden);
        k.cells = scratch::take(d.rows * d.steps * d.hidden);
        Trace {
            gates: &mut k.gates,
            cells: &mut k.cells,
        }
    });
    let parts = blocks(d.rows);
    if parts.len() <= 1 {
        // One block (small batches): run here, without handing work to the pool.
        forward_block(d, input, weight, plan, &mut out, trace);
    } else {
        rayon::scope(|scope| {
            let mut rest = out.as_mut_slice();
            for part in &parts {
                let (mine, tail) = rest.split_at_mut(part.len() * out_row);
                rest = tail;
                let block = Dims {
                    rows: part.len(),
                    ..d
                };
                let input = &input[part.start * input_row..part.end * input_row];
                // Each block's trace is its own rows' part (blocks are consecutive).
                let block_trace = trace.as_mut().map(|t| {
                    let (g4, h, s) = (4 * d.hidden, d.hidden, d.steps);
                    let gates = std::mem::take(&mut t.gates);
                    let cells = std::mem::take(&mut t.cells);
                    let (g_mine, g_rest) = gates.split_at_mut(part.len() * s * g4);
                    let (c_mine, c_rest) = cells.split_at_mut(part.len() * s * h);
                    t.gates = g_rest;
                    t.cells = c_rest;
                    Trace {
                        gates: g_mine,
                        cells: c_mine,
                    }
                });
                scope.spawn(move |_| forward_block(block, input, weight, plan, mine, block_trace));
            }
        });
    }
    out
}

/// The recurrence followed by a linear output layer at every step, for inference only (no
/// backward pass): (projected input (rows, T or 1, 4 hidden), the recurrent weight transposed
/// (hidden, 4 hidden), the output weight transposed with its bias as a last row (hidden + 1,
/// outputs)) -> (rows, steps, outputs). The hidden states never leave the cache.
#[derive(Debug, Clone, Copy)]
pub struct RecurrenceOutput {
    /// Steps to run.
    pub steps: usize,
}

impl CustomOp3 for RecurrenceOutput {
    fn name(&self) -> &'static str {
        "lstm-recurrence-output"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = Recurrence::new(self.steps).dims(l1.shape(), l2.shape())?;
        let (rows_w, outputs) = l3.shape().dims2()?;
        if rows_w != d.hidden + 1 {
            candle_core::bail!(
                "lstm recurrence output: weight {:?} for hidden size {}",
                l3.shape(),
                d.hidden
            );
        }
        let input = super::contiguous_f32(s1, l1, "lstm recurrence", "the projected input")?;
        let weight = super::contiguous_f32(s2, l2, "lstm recurrence", "the recurrent weight")?;
        let output = super::contiguous_f32(s3, l3, "lstm recurrence", "the output weight")?;
        let plan = Plan {
            output: Some(output),
            ..Plan::default()
        };
        let out = run_forward(d, input, weight, plan, None, ResultFor::Tensor);
        Ok((
            CpuStorage::F32(out),
            Shape::from((d.rows, d.steps, outputs)),
        ))
    }
}

/// The input projection, the recurrence and the last hidden state in one operation, with its
/// own backward pass: (raw input (rows, steps, width), the recurrent weight transposed
/// (hidden, 4 hidden), the input weight transposed with the summed biases as a last row
/// (width + 1, 4 hidden)) -> the last hidden state (rows, hidden). With an embedding, the
/// third operand is that input weight flattened and followed by the embedding's weight
/// transposed with its bias as a last row (raw width + 1, width), flattened. Neither the
/// embedded or projected input nor the earlier hidden states are ever written out.
#[derive(Debug, Default)]
pub struct RecurrenceLast {
    /// An input embedding (linear + leaky ReLU) applied first: the raw input is
    /// then (rows, steps, raw width) and the input weight's width is the embedding's.
    pub embed: Option<EmbedShape>,
    /// For training: the forward pass keeps its trace and every hidden state for the
    /// backward pass, which then does not run the forward pass again (`None`: nothing kept).
    kept: Option<Mutex<KeptTrace>>,
}

/// The shape of an input embedding fused into [`RecurrenceLast`].
#[derive(Debug, Clone, Copy)]
pub struct EmbedShape {
    /// The embedded width.
    pub width: usize,
    /// The leaky ReLU's slope for negative values.
    pub slope: f32,
}

impl RecurrenceLast {
    /// The operation with the embedding `embed`, if any; with `train` the forward pass keeps
    /// its trace for the backward pass.
    pub fn new(embed: Option<EmbedShape>, train: bool) -> RecurrenceLast {
        RecurrenceLast {
            embed,
            kept: train.then(|| Mutex::new(KeptTrace::default())),
        }
    }

    /// The input-side weights in `packed` (the third operand) for a raw width `raw`.
    fn weights<'a>(
        &self,
        raw: usize,
        hidden: usize,
        packed: &'a [f32],
        shape: &Shape,
    ) -> Result<LastWeights<'a>> {
        let g4 = 4 * hidden;
        let width = self.embed.map_or(raw, |e| e.width);
        let projection = (width + 1) * g4;
        let expected = projection + self.embed.map_or(0, |_| (raw + 1) * width);
        let fits = match self.embed {
            Some(_) => width > 0 && packed.len() == expected,
            None => shape.dims2().ok() == Some((width + 1, g4)),
        };
        if !fits {
            candle_core::bail!(
                "lstm recurrence last: input-side weights {shape:?} for a raw width of {raw}, hidden size {hidden} and embedding {:?} (expected {expected} values)",
                self.embed
            );
        }
        let (input_weight, embed_weight) = packed.split_at(projection);
        Ok(LastWeights {
            input_weight,
            embed: self.embed.map(|e| Embed {
                weight: embed_weight,
                width: e.width,
                slope: e.slope,
            }),
        })
    }
}

impl CustomOp3 for RecurrenceLast {
    fn name(&self) -> &'static str {
        "lstm-recurrence-last"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (rows, steps, raw) = l1.shape().dims3()?;
        let (hidden, g4) = l2.shape().dims2()?;
        if g4 != 4 * hidden {
            candle_core::bail!(
                "lstm recurrence last: recurrent weight {:?} is not (hidden, 4 hidden)",
                l2.shape()
            );
        }
        let d = Dims {
            rows,
            steps,
            hidden,
            constant: false,
        };
        let input = super::contiguous_f32(s1, l1, "lstm recurrence", "the input")?;
        let weight = super::contiguous_f32(s2, l2, "lstm recurrence", "the recurrent weight")?;
        let weights = self.weights(
            raw,
            hidden,
            super::contiguous_f32(s3, l3, "lstm recurrence", "the input weight")?,
            l3.shape(),
        )?;
        let plan = Plan {
            embed: weights.embed,
            input_weight: Some(weights.input_weight),
            last_only: true,
            ..Plan::default()
        };
        let out = match &self.kept {
            _ if steps == 0 => vec![0.0; rows * hidden],
            None => run_forward(d, input, weight, plan, None, ResultFor::Tensor),
            Some(kept) => {
                // Every hidden state, kept for the backward pass; the result is the last.
                let mut kept = kept.lock().map_err(|_| {
                    candle_core::Error::Msg("lstm recurrence: trace poisoned".into())
                })?;
                let every = Plan {
                    last_only: false,
                    ..plan
                };
                let all = run_forward(d, input, weight, every, Some(&mut kept), ResultFor::Trace);
                let last = all
                    .chunks_exact(steps * hidden)
                    .flat_map(|row| &row[(steps - 1) * hidden..])
                    .copied()
                    .collect();
                kept.hidden = all;
                last
            }
        };
        Ok((CpuStorage::F32(out), Shape::from((rows, hidden))))
    }

    /// Gradients of the raw input, the recurrent weight and the input-side weights (bias
    /// rows and embedding included, packed as the operand) from the last hidden state's;
    /// blocks of rows on the thread pool.
    fn bwd(
        &self,
        input: &Tensor,
        weight: &Tensor,
        input_weight: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (rows, steps, raw) = input.dims3()?;
        let (hidden, g4) = weight.dims2()?;
        let d = Dims {
            rows,
            steps,
            hidden,
            constant: false,
        };
        let x = input.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let w = weight.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let iw = input_weight.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let dy = grad_res.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let weights = self.weights(raw, hidden, &iw, input_weight.shape())?;
        let kept = take_kept(&self.kept)?;
        let saved = (rows > 0 && kept.hidden.len() == rows * steps * hidden).then_some(Saved {
            gates: &kept.gates,
            cells: &kept.cells,
            hidden: &kept.hidden,
        });
        // The input's gradient only if the graph tracks it (the encoder's input is data).
        let wants_input = input.track_op();
        let mut dx = vec![0.0f32; if wants_input { x.len() } else { 0 }];
        let parts = blocks(rows);
        let mut dws: Vec<(Vec<f32>, Vec<f32>)> =
            vec![(vec![0.0f32; hidden * g4], vec![0.0f32; iw.len()]); parts.len()];
        if steps > 0 {
            let row = steps * raw;
            let row_dx = if wants_input { row } else { 0 };
            rayon::scope(|scope| {
                let mut rest = dx.as_mut_slice();
                for (part, (dw, diw)) in parts.iter().zip(dws.iter_mut()) {
                    let (mine, tail) = rest.split_at_mut(part.len() * row_dx);
                    rest = tail;
                    let block = Dims {
                        rows: part.len(),
                        ..d
                    };
                    let x = &x[part.start * row..part.end * row];
                    let dy = &dy[part.start * hidden..part.end * hidden];
                    let w = &w;
                    let grads = LastGrads {
                        input: mine,
                        weight: dw,
                        input_weight: diw,
                    };
                    let saved = saved.map(|s| s.rows(part.clone(), d));
                    scope.spawn(move |_| {
                        backward_last_block(block, x, w, weights, dy, grads, saved)
                    });
                }
            });
        }
        let (mut dw, mut diw) = (vec![0.0f32; hidden * g4], vec![0.0f32; iw.len()]);
        for (a, b) in &dws {
            dw.iter_mut().zip(a).for_each(|(s, v)| *s += v);
            diw.iter_mut().zip(b).for_each(|(s, v)| *s += v);
        }
        let dx = if wants_input {
            Some(Tensor::from_vec(dx, input.shape(), input.device())?)
        } else {
            None
        };
        Ok((
            dx,
            Some(Tensor::from_vec(dw, weight.shape(), weight.device())?),
            Some(Tensor::from_vec(
                diw,
                input_weight.shape(),
                input_weight.device(),
            )?),
        ))
    }
}

/// The recurrence as a candle operation: (projected input (rows, T or 1, 4 hidden), the
/// recurrent weight transposed (hidden, 4 hidden)) -> every hidden state (rows, steps,
/// hidden), from a zero state.
#[derive(Debug)]
pub struct Recurrence {
    /// Steps to run.
    pub steps: usize,
    /// For training: the forward pass keeps its trace for the backward pass, which then
    /// does not run the forward pass again (`None`: nothing kept).
    kept: Option<Mutex<KeptTrace>>,
}

impl Recurrence {
    /// The recurrence of `steps` steps, keeping nothing.
    pub fn new(steps: usize) -> Recurrence {
        Recurrence { steps, kept: None }
    }

    /// The recurrence of `steps` steps for training: the forward pass keeps its trace
    /// (gates and cells) for the backward pass.
    pub fn keeping_trace(steps: usize) -> Recurrence {
        Recurrence {
            steps,
            kept: Some(Mutex::new(KeptTrace::default())),
        }
    }
}

impl Recurrence {
    fn dims(&self, input: &Shape, weight: &Shape) -> Result<Dims> {
        let (rows, input_steps, g4) = input.dims3()?;
        let (hidden, g4w) = weight.dims2()?;
        if g4 != 4 * hidden || g4w != g4 {
            candle_core::bail!(
                "lstm recurrence: input {input:?} and recurrent weight {weight:?} do not fit"
            );
        }
        if input_steps != 1 && input_steps != self.steps {
            candle_core::bail!(
                "lstm recurrence: {input_steps} input steps for a sequence of {}",
                self.steps
            );
        }
        Ok(Dims {
            rows,
            steps: self.steps,
            hidden,
            constant: input_steps == 1,
        })
    }
}

impl CustomOp2 for Recurrence {
    fn name(&self) -> &'static str {
        "lstm-recurrence"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = self.dims(l1.shape(), l2.shape())?;
        let input = super::contiguous_f32(s1, l1, "lstm recurrence", "the projected input")?;
        let weight = super::contiguous_f32(s2, l2, "lstm recurrence", "the recurrent weight")?;
        let out = match &self.kept {
            Some(kept) => {
                let mut kept = kept.lock().map_err(|_| {
                    candle_core::Error::Msg("lstm recurrence: trace poisoned".into())
                })?;
                run_forward(
                    d,
                    input,
                    weight,
                    Plan::default(),
                    Some(&mut kept),
                    ResultFor::Tensor,
                )
            }
            None => run_forward(d, input, weight, Plan::default(), None, ResultFor::Tensor),
        };
        Ok((
            CpuStorage::F32(out),
            Shape::from((d.rows, d.steps, d.hidden)),
        ))
    }

    /// From the trace the forward pass kept, if it kept one (taken: a second backward pass
    /// runs the forward pass again), and its result, every hidden state.
    fn bwd(
        &self,
        input: &Tensor,
        weight: &Tensor,
        res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let d = self.dims(input.shape(), weight.shape())?;
        let (h, g4, ti) = (d.hidden, 4 * d.hidden, d.input_steps());
        let x = input.flatten_all()?.to_vec1::<f32>()?;
        let w = weight.flatten_all()?.to_vec1::<f32>()?;
        let dy = grad_res.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let kept = take_kept(&self.kept)?;
        let hidden = if kept.gates.len() == d.rows * d.steps * g4 && d.rows > 0 {
            res.contiguous()?.flatten_all()?.to_vec1::<f32>()?
        } else {
            Vec::new()
        };
        let saved = (!hidden.is_empty()).then_some(Saved {
            gates: &kept.gates,
            cells: &kept.cells,
            hidden: &hidden,
        });
        let mut dx = vec![0.0f32; x.len()];
        let parts = blocks(d.rows);
        let mut dws: Vec<Vec<f32>> = vec![vec![0.0f32; h * g4]; parts.len()];
        rayon::scope(|scope| {
            let mut rest = dx.as_mut_slice();
            for (part, dw) in parts.iter().zip(dws.iter_mut()) {
                let (mine, tail) = rest.split_at_mut(part.len() * ti * g4);
                rest = tail;
                let block = Dims {
                    rows: part.len(),
                    ..d
                };
                let x = &x[part.start * ti * g4..part.end * ti * g4];
                let dy = &dy[part.start * d.steps * h..part.end * d.steps * h];
                let w = &w;
                let saved = saved.map(|s| s.rows(part.clone(), d));
                scope.spawn(move |_| backward_block(block, x, w, dy, mine, dw, saved));
            }
        });
        let mut dw = vec![0.0f32; h * g4];
        for part in &dws {
            dw.iter_mut().zip(part).for_each(|(a, b)| *a += b);
        }
        Ok((
            Some(Tensor::from_vec(dx, input.shape(), input.device())?),
            Some(Tensor::from_vec(dw, weight.shape(), weight.device())?),
        ))
    }
}
