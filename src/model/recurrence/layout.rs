//! How a recurrence lays out its work: its shapes, what a pass reads and keeps, and the
//! split of rows into blocks for the threads and chunks for the cache.

use std::sync::Mutex;

use candle_core::Result;

use super::scratch;

/// Shapes of one recurrence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Dims {
    pub(super) rows: usize,
    pub(super) steps: usize,
    pub(super) hidden: usize,
    /// The projected input is the same at every step (one (rows, 4 hidden) slab).
    pub(super) constant: bool,
}

impl Dims {
    #[inline]
    pub(super) fn input_at(&self, step: usize) -> usize {
        if self.constant { 0 } else { step }
    }

    #[inline]
    pub(super) fn input_steps(&self) -> usize {
        if self.constant { 1 } else { self.steps }
    }

    /// Values of one row of the input: projected (input steps, 4 hidden) or, with an input
    /// weight, raw (steps, input width).
    #[inline]
    pub(super) fn input_row(&self, plan: Plan) -> usize {
        match (plan.embed, plan.input_weight) {
            (Some(e), Some(_)) => self.steps * e.raw_width(),
            (_, Some(w)) => self.steps * (w.len() / (4 * self.hidden) - 1),
            (_, None) => self.input_steps() * 4 * self.hidden,
        }
    }

    /// Values of one row of the result: every hidden state, the last one only, or the output
    /// layer at every step.
    #[inline]
    pub(super) fn out_row(&self, plan: Plan) -> usize {
        match (plan.output, plan.last_only) {
            (Some(w), _) => self.steps * (w.len() / (self.hidden + 1)),
            (None, true) => self.hidden,
            (None, false) => self.steps * self.hidden,
        }
    }
}

/// A linear layer followed by leaky ReLU, applied to the raw input of every step before its
/// projection (the model's input embedding).
#[derive(Debug, Clone, Copy)]
pub(super) struct Embed<'a> {
    /// The weight transposed with the bias as a last row (raw width + 1, embedded width).
    pub(super) weight: &'a [f32],
    /// The embedded width.
    pub(super) width: usize,
    /// The leaky ReLU's slope for negative values.
    pub(super) slope: f32,
}

impl Embed<'_> {
    #[inline]
    pub(super) fn raw_width(&self) -> usize {
        self.weight.len() / self.width - 1
    }

    /// Embeds one step's raw values `x` into `out` (the embedded width): the products summed
    /// in order, then the bias, then the leaky ReLU, as candle's matmul, bias and
    /// `leaky_relu` compute it.
    #[inline(always)]
    pub(super) fn apply(&self, x: &[f32], out: &mut [f32]) {
        self.pre_activation(x, out);
        for o in out.iter_mut() {
            *o = self.leaky(*o);
        }
    }

    /// The linear layer's output of one step, before the leaky ReLU.
    #[inline(always)]
    pub(super) fn pre_activation(&self, x: &[f32], out: &mut [f32]) {
        let (weight, bias) = self.weight.split_at(x.len() * self.width);
        out.fill(0.0);
        for (k, &v) in x.iter().enumerate() {
            let row = &weight[k * self.width..(k + 1) * self.width];
            out.iter_mut().zip(row).for_each(|(o, w)| *o += v * w);
        }
        out.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
    }

    #[inline(always)]
    pub(super) fn leaky(&self, y: f32) -> f32 {
        if y > 0.0 { y } else { y * self.slope }
    }

    /// The leaky ReLU's derivative at pre-activation `y`.
    #[inline(always)]
    pub(super) fn leaky_slope_at(&self, y: f32) -> f32 {
        if y > 0.0 { 1.0 } else { self.slope }
    }
}

/// What a forward pass reads besides the recurrent weight, and what it writes.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Plan<'a> {
    /// With an input weight: the raw input (rows, steps, raw width) is first embedded, then
    /// projected (a chunk's every step at once, in the chunk's own buffer).
    pub(super) embed: Option<Embed<'a>>,
    /// The input weight transposed with the summed biases as a last row (input width + 1,
    /// 4 hidden): the input is then raw (rows, steps, input width) and projected chunk by
    /// chunk, in one gemm for all its steps; without it the input is already projected.
    pub(super) input_weight: Option<&'a [f32]>,
    /// The output layer's weight transposed with its bias as a last row (hidden + 1,
    /// outputs): the result is then the output layer at every step.
    pub(super) output: Option<&'a [f32]>,
    /// The result is the last hidden state only (rows, hidden).
    pub(super) last_only: bool,
}

/// Rows run through the whole sequence together: their gates, cells and hidden states stay
/// in the core's cache from step to step.
pub(super) const CHUNK_ROWS: usize = 64;

/// Where the forward pass of a chunk keeps, per step, what its backward pass needs: activated
/// gates (i, f, g, o) and cell states, (steps, rows, 4 hidden) and (steps, rows, hidden).
pub(super) struct Trace<'a> {
    pub(super) gates: &'a mut [f32],
    pub(super) cells: &'a mut [f32],
}

impl Trace<'_> {
    /// The part of a block's trace that belongs to its rows `rows` (chunks and blocks are
    /// laid out one after another).
    #[inline]
    pub(super) fn rows(&mut self, rows: std::ops::Range<usize>, d: Dims) -> Trace<'_> {
        let (g4, h, t) = (4 * d.hidden, d.hidden, d.steps);
        Trace {
            gates: &mut self.gates[rows.start * t * g4..rows.end * t * g4],
            cells: &mut self.cells[rows.start * t * h..rows.end * t * h],
        }
    }
}

/// A chunk's (or block's) trace as the forward pass left it, with every hidden state
/// (rows, steps, hidden), for the backward pass.
#[derive(Debug, Clone, Copy)]
pub(super) struct Saved<'a> {
    pub(super) gates: &'a [f32],
    pub(super) cells: &'a [f32],
    pub(super) hidden: &'a [f32],
}

impl<'a> Saved<'a> {
    /// The part for rows `rows`.
    #[inline]
    pub(super) fn rows(self, rows: std::ops::Range<usize>, d: Dims) -> Saved<'a> {
        let (g4, h, t) = (4 * d.hidden, d.hidden, d.steps);
        Saved {
            gates: &self.gates[rows.start * t * g4..rows.end * t * g4],
            cells: &self.cells[rows.start * t * h..rows.end * t * h],
            hidden: &self.hidden[rows.start * t * h..rows.end * t * h],
        }
    }
}

/// The trace a training forward pass keeps for the backward pass of the same operation
/// (gates and cells as [`Trace`] lays them out, block after block).
#[derive(Debug, Default)]
pub(super) struct KeptTrace {
    pub(super) gates: Vec<f32>,
    pub(super) cells: Vec<f32>,
    /// Every hidden state (rows, steps, hidden), where the operation's result is not.
    pub(super) hidden: Vec<f32>,
}

impl Drop for KeptTrace {
    fn drop(&mut self) {
        for buffer in [&mut self.gates, &mut self.cells, &mut self.hidden] {
            scratch::give(std::mem::take(buffer));
        }
    }
}

/// Takes what a training forward pass kept out of `kept` (nothing kept: empty).
pub(super) fn take_kept(kept: &Option<Mutex<KeptTrace>>) -> Result<KeptTrace> {
    match kept {
        Some(kept) => Ok(std::mem::take(&mut *kept.lock().map_err(|_| {
            candle_core::Error::Msg("lstm recurrence: trace poisoned".into())
        })?)),
        None => Ok(KeptTrace::default()),
    }
}

/// The chunks of a block of `rows` rows.
#[inline]
pub(super) fn chunks(rows: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..rows)
        .step_by(CHUNK_ROWS)
        .map(move |a| a..(a + CHUNK_ROWS).min(rows))
}

/// Splits `rows` into blocks for the available threads.
pub(super) fn blocks(rows: usize) -> Vec<std::ops::Range<usize>> {
    let threads = rayon::current_num_threads();
    let n = (rows / ROWS_PER_THREAD).clamp(1, threads);
    let per = rows.div_ceil(n);
    (0..n)
        .map(|k| k * per..((k + 1) * per).min(rows))
        .filter(|r| !r.is_empty())
        .collect()
}

/// Rows below which one thread runs the whole recurrence.
pub(super) const ROWS_PER_THREAD: usize = 64;
