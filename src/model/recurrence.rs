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

/// Rows below which one thread runs the whole recurrence.
const ROWS_PER_THREAD: usize = 64;

/// How a matrix operand of [`gemm`] is read from its row-major storage.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Read {
    /// As stored.
    Plain,
    /// Transposed.
    Transposed,
}

/// `c (m x n) (+)= op(a) (m x k) * op(b) (k x n)` for dense row-major slices, where `op`
/// transposes an operand stored the other way round (a as k x m, b as n x k).
#[allow(clippy::too_many_arguments)]
fn gemm(
    (m, n, k): (usize, usize, usize),
    a: &[f32],
    a_read: Read,
    b: &[f32],
    b_read: Read,
    c: &mut [f32],
    accumulate: bool,
) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    if m == 0 || n == 0 || k == 0 {
        if !accumulate {
            c[..m * n].iter_mut().for_each(|v| *v = 0.0);
        }
        return;
    }
    // (column stride, row stride) of each operand as gemm reads it.
    let (a_cs, a_rs) = match a_read {
        Read::Plain => (1, k as isize),
        Read::Transposed => (m as isize, 1),
    };
    let (b_cs, b_rs) = match b_read {
        Read::Plain => (1, n as isize),
        Read::Transposed => (k as isize, 1),
    };
    // SAFETY: the assertion above bounds every element gemm reads or writes: a holds m x k
    // elements, b k x n and c m x n, and the strides address them inside those lengths.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// e^x for x in [-87, 88] (clamped outside), relative error below 3e-7 + 1.2e-7 |x|:
/// 2^(x log2 e) split into a rounded integer power and a degree-6 polynomial, branch-free so
/// that loops over it vectorise.
#[inline(always)]
fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let t = x * std::f32::consts::LOG2_E;
    // Round to nearest by adding 1.5 * 2^23: the sum's low mantissa bits then hold the
    // rounded integer (no floor call and no float-to-int cast, which would not vectorise).
    let magic = t + 12_582_912.0;
    let k = magic.to_bits().wrapping_sub(0x4B40_0000);
    let y = (t - (magic - 12_582_912.0)) * std::f32::consts::LN_2;
    let p = 1.0
        + y * (1.0
            + y * (0.5
                + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y * (1.0 / 120.0 + y * (1.0 / 720.0))))));
    p * f32::from_bits(k.wrapping_add(127) << 23)
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

#[inline(always)]
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// Gate activations of one row in place, adding the row's projected input first: sigmoid
/// on i, f, o and tanh on g.
#[inline(always)]
fn activate(gates: &mut [f32], input: &[f32], hidden: usize) {
    let (ifg, o) = gates.split_at_mut(3 * hidden);
    let (i_f, g) = ifg.split_at_mut(2 * hidden);
    let (in_if, rest) = input.split_at(2 * hidden);
    let (in_g, in_o) = rest.split_at(hidden);
    i_f.iter_mut()
        .zip(in_if)
        .for_each(|(v, x)| *v = sigmoid(*v + x));
    g.iter_mut().zip(in_g).for_each(|(v, x)| *v = tanh(*v + x));
    o.iter_mut()
        .zip(in_o)
        .for_each(|(v, x)| *v = sigmoid(*v + x));
}

/// Shapes of one recurrence.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dims {
    rows: usize,
    steps: usize,
    hidden: usize,
    /// The projected input is the same at every step (one (rows, 4 hidden) slab).
    constant: bool,
}

impl Dims {
    fn input_at(&self, step: usize) -> usize {
        if self.constant { 0 } else { step }
    }

    fn input_steps(&self) -> usize {
        if self.constant { 1 } else { self.steps }
    }

    /// Values of one row of the input: projected (input steps, 4 hidden) or, with an input
    /// weight, raw (steps, input width).
    fn input_row(&self, plan: Plan) -> usize {
        match (plan.embed, plan.input_weight) {
            (Some(e), Some(_)) => self.steps * e.raw_width(),
            (_, Some(w)) => self.steps * (w.len() / (4 * self.hidden) - 1),
            (_, None) => self.input_steps() * 4 * self.hidden,
        }
    }

    /// Values of one row of the result: every hidden state, the last one only, or the output
    /// layer at every step.
    fn out_row(&self, plan: Plan) -> usize {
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
struct Embed<'a> {
    /// The weight transposed with the bias as a last row (raw width + 1, embedded width).
    weight: &'a [f32],
    /// The embedded width.
    width: usize,
    /// The leaky ReLU's slope for negative values.
    slope: f32,
}

impl Embed<'_> {
    fn raw_width(&self) -> usize {
        self.weight.len() / self.width - 1
    }

    /// Embeds one step's raw values `x` into `out` (the embedded width): the products summed
    /// in order, then the bias, then the leaky ReLU, as candle's matmul, bias and
    /// `leaky_relu` compute it.
    #[inline(always)]
    fn apply(&self, x: &[f32], out: &mut [f32]) {
        self.pre_activation(x, out);
        for o in out.iter_mut() {
            *o = self.leaky(*o);
        }
    }

    /// The linear layer's output of one step, before the leaky ReLU.
    #[inline(always)]
    fn pre_activation(&self, x: &[f32], out: &mut [f32]) {
        let (weight, bias) = self.weight.split_at(x.len() * self.width);
        out.fill(0.0);
        for (k, &v) in x.iter().enumerate() {
            let row = &weight[k * self.width..(k + 1) * self.width];
            out.iter_mut().zip(row).for_each(|(o, w)| *o += v * w);
        }
        out.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
    }

    #[inline(always)]
    fn leaky(&self, y: f32) -> f32 {
        if y > 0.0 { y } else { y * self.slope }
    }

    /// The leaky ReLU's derivative at pre-activation `y`.
    #[inline(always)]
    fn leaky_slope_at(&self, y: f32) -> f32 {
        if y > 0.0 { 1.0 } else { self.slope }
    }
}

/// What a forward pass reads besides the recurrent weight, and what it writes.
#[derive(Debug, Clone, Copy, Default)]
struct Plan<'a> {
    /// With an input weight: the raw input (rows, steps, raw width) is first embedded, then
    /// projected (a chunk's every step at once, in the chunk's own buffer).
    embed: Option<Embed<'a>>,
    /// The input weight transposed with the summed biases as a last row (input width + 1,
    /// 4 hidden): the input is then raw (rows, steps, input width) and projected chunk by
    /// chunk, in one gemm for all its steps; without it the input is already projected.
    input_weight: Option<&'a [f32]>,
    /// The output layer's weight transposed with its bias as a last row (hidden + 1,
    /// outputs): the result is then the output layer at every step.
    output: Option<&'a [f32]>,
    /// The result is the last hidden state only (rows, hidden).
    last_only: bool,
}

/// Rows run through the whole sequence together: their gates, cells and hidden states stay
/// in the core's cache from step to step.
const CHUNK_ROWS: usize = 64;

/// Where the forward pass of a chunk keeps, per step, what its backward pass needs: activated
/// gates (i, f, g, o) and cell states, (steps, rows, 4 hidden) and (steps, rows, hidden).
struct Trace<'a> {
    gates: &'a mut [f32],
    cells: &'a mut [f32],
}

impl Trace<'_> {
    /// The part of a block's trace that belongs to its rows `rows` (chunks and blocks are
    /// laid out one after another).
    fn rows(&mut self, rows: std::ops::Range<usize>, d: Dims) -> Trace<'_> {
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
struct Saved<'a> {
    gates: &'a [f32],
    cells: &'a [f32],
    hidden: &'a [f32],
}

impl<'a> Saved<'a> {
    /// The part for rows `rows`.
    fn rows(self, rows: std::ops::Range<usize>, d: Dims) -> Saved<'a> {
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
struct KeptTrace {
    gates: Vec<f32>,
    cells: Vec<f32>,
    /// Every hidden state (rows, steps, hidden), where the operation's result is not.
    hidden: Vec<f32>,
}

impl Drop for KeptTrace {
    fn drop(&mut self) {
        for buffer in [&mut self.gates, &mut self.cells, &mut self.hidden] {
            scratch::give(std::mem::take(buffer));
        }
    }
}

/// Takes what a training forward pass kept out of `kept` (nothing kept: empty).
fn take_kept(kept: &Option<Mutex<KeptTrace>>) -> Result<KeptTrace> {
    match kept {
        Some(kept) => Ok(std::mem::take(&mut *kept.lock().map_err(|_| {
            candle_core::Error::Msg("lstm recurrence: trace poisoned".into())
        })?)),
        None => Ok(KeptTrace::default()),
    }
}

/// Runs one chunk of rows through every step and writes what `plan` asks for into `out`:
/// every hidden state (rows, steps, hidden), the last (rows, hidden), or the output layer of
/// every hidden state (rows, steps, outputs). `input` is the chunk's input as the plan says.
#[inline(always)]
fn forward_chunk(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    plan: Plan,
    out: &mut [f32],
    mut trace: Option<Trace>,
) {
    let (m, h) = (d.rows, d.hidden);
    let g4 = 4 * h;
    let output = plan.output;
    let outputs = output.map_or(0, |w| w.len() / (h + 1));
    let width = plan.input_weight.map_or(0, |w| w.len() / g4 - 1);
    // With a trace, each step's gates are computed in their place in it.
    let mut own_gates = if trace.is_some() {
        Vec::new()
    } else {
        vec![0.0f32; m * g4]
    };
    let mut cell = vec![0.0f32; m * h];
    let mut hidden = vec![0.0f32; m * h];
    // With an output layer, every step's hidden states (steps, rows, hidden), for one gemm
    // over all steps after the recurrence.
    let mut every_hidden = scratch::take(if output.is_some() { d.steps * m * h } else { 0 });
    // With an input weight, every step's raw input embedded (if there is an embedding) and
    // projected before the recurrence, in one gemm: (steps, rows, 4 hidden), biases included.
    // (No closure here: it would not be compiled for the processor's instructions.)
    let mut projected_input = Vec::new();
    if let Some(w) = plan.input_weight {
        let n = d.steps * m;
        let mut step_input = scratch::take(n * width);
        for (j, dst) in step_input.chunks_exact_mut(width.max(1)).enumerate() {
            let (t, r) = (j / m, j % m);
            match plan.embed {
                Some(e) => {
                    let raw = e.raw_width();
                    e.apply(&input[(r * d.steps + t) * raw..][..raw], dst);
                }
                None => dst.copy_from_slice(&input[(r * d.steps + t) * width..][..width]),
            }
        }
        let (weight, bias) = w.split_at(width * g4);
        projected_input = scratch::take(n * g4);
        for row in projected_input.chunks_exact_mut(g4) {
            row.copy_from_slice(bias);
        }
        gemm(
            (n, g4, width),
            &step_input,
            Read::Plain,
            weight,
            Read::Plain,
            &mut projected_input,
            true,
        );
        scratch::give(step_input);
    }
    for t in 0..d.steps {
        let at = d.input_at(t);
        let gates: &mut [f32] = match trace.as_mut() {
            Some(trace) => &mut trace.gates[t * m * g4..(t + 1) * m * g4],
            None => &mut own_gates,
        };
        // The recurrent term (none from the zero state), then the input added in the
        // activation pass.
        if t > 0 {
            gemm(
                (m, g4, h),
                &hidden,
                Read::Plain,
                weight_t,
                Read::Plain,
                gates,
                false,
            );
        } else {
            gates.fill(0.0);
        }
        for r in 0..m {
            let src = if plan.input_weight.is_some() {
                &projected_input[(t * m + r) * g4..][..g4]
            } else {
                &input[(r * d.input_steps() + at) * g4..][..g4]
            };
            let g = &mut gates[r * g4..(r + 1) * g4];
            activate(g, src, h);
            let g = &gates[r * g4..(r + 1) * g4];
            let (i, f, gg, o) = (&g[..h], &g[h..2 * h], &g[2 * h..3 * h], &g[3 * h..]);
            let c = &mut cell[r * h..(r + 1) * h];
            let hr = &mut hidden[r * h..(r + 1) * h];
            for k in 0..h {
                c[k] = f[k] * c[k] + i[k] * gg[k];
                hr[k] = o[k] * tanh(c[k]);
            }
            if output.is_none() && !plan.last_only {
                out[(r * d.steps + t) * h..][..h].copy_from_slice(hr);
            } else if plan.last_only && t + 1 == d.steps {
                out[r * h..(r + 1) * h].copy_from_slice(hr);
            }
        }
        if output.is_some() {
            every_hidden[t * m * h..(t + 1) * m * h].copy_from_slice(&hidden);
        }
        if let Some(trace) = trace.as_mut() {
            trace.cells[t * m * h..(t + 1) * m * h].copy_from_slice(&cell);
        }
    }
    if let Some(w) = output {
        // The output layer of every step at once: (steps, rows, outputs), then the bias and
        // the result's (rows, steps, outputs) order.
        let (weight, bias) = w.split_at(h * outputs);
        let mut projected = scratch::take(d.steps * m * outputs);
        gemm(
            (d.steps * m, outputs, h),
            &every_hidden,
            Read::Plain,
            weight,
            Read::Plain,
            &mut projected,
            false,
        );
        for (j, p) in projected.chunks_exact(outputs.max(1)).enumerate() {
            let (t, r) = (j / m, j % m);
            let dst = &mut out[(r * d.steps + t) * outputs..][..outputs];
            for ((y, p), b) in dst.iter_mut().zip(p).zip(bias) {
                *y = p + b;
            }
        }
        scratch::give(projected);
    }
    scratch::give(every_hidden);
    scratch::give(projected_input);
}

/// The chunks of a block of `rows` rows.
fn chunks(rows: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..rows)
        .step_by(CHUNK_ROWS)
        .map(move |a| a..(a + CHUNK_ROWS).min(rows))
}

/// Defines `$name`, which runs `$generic` compiled for AVX-512F, for AVX2 with FMA, or for the
/// baseline, whichever the processor has (checked at run time; `$generic` is
/// `#[inline(always)]`, so each variant is vectorised for its instructions).
macro_rules! by_processor {
    ($(#[$doc:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $generic:ident) => {
        $(#[$doc])*
        fn $name($($arg: $ty),*) {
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

by_processor! {
    /// Runs a block of rows, chunk by chunk, compiled for the widest vector instructions the
    /// processor has (the gate loops are most of the work besides the matmuls).
    fn forward_block(
        d: Dims,
        input: &[f32],
        weight_t: &[f32],
        plan: Plan,
        out: &mut [f32],
        trace: Option<Trace<'_>>,
    ) => forward_block_generic
}

#[inline(always)]
fn forward_block_generic(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    plan: Plan,
    out: &mut [f32],
    mut trace: Option<Trace>,
) {
    let (input_row, out_row) = (d.input_row(plan), d.out_row(plan));
    for c in chunks(d.rows) {
        let chunk = Dims { rows: c.len(), ..d };
        forward_chunk(
            chunk,
            &input[c.start * input_row..c.end * input_row],
            weight_t,
            plan,
            &mut out[c.start * out_row..c.end * out_row],
            trace.as_mut().map(|t| t.rows(c.clone(), d)),
        );
    }
}

/// The gradients of row `r`'s pre-activation gates at step `t` (into its row of `dgates`)
/// from the gradient of its hidden state `grad_h` (besides the one from step t + 1,
/// `dh_next`), and of its cell state into `dc` for step t - 1; `(m, h)` = (rows, hidden).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gate_gradients(
    (gates, cells): (&[f32], &[f32]),
    (m, h): (usize, usize),
    t: usize,
    r: usize,
    grad_h: &[f32],
    dh_next: &[f32],
    dc: &mut [f32],
    dgates: &mut [f32],
) {
    let g4 = 4 * h;
    let g = &gates[t * m * g4 + r * g4..][..g4];
    let (i, rest) = g.split_at(h);
    let (f, rest) = rest.split_at(h);
    let (gg, o) = (&rest[..h], &rest[h..2 * h]);
    let cell = &cells[t * m * h + r * h..][..h];
    let c_prev = if t > 0 {
        Some(&cells[(t - 1) * m * h + r * h..][..h])
    } else {
        None
    };
    let (di, rest) = dgates[r * g4..(r + 1) * g4].split_at_mut(h);
    let (df, rest) = rest.split_at_mut(h);
    let (dgg, d_o) = rest.split_at_mut(h);
    gate_row_gradients(
        i,
        f,
        gg,
        o,
        cell,
        grad_h,
        &dh_next[r * h..][..h],
        &mut dc[r * h..][..h],
        di,
        dgg,
        d_o,
    );
    // The forget gate's gradient, zero at the first step (no earlier cell).
    match c_prev {
        Some(c_prev) => forget_gate_gradient(&dc[r * h..][..h], c_prev, f, df),
        None => df.fill(0.0),
    }
}

/// Lanes of the gate loops: sixteen f32, one AVX-512 register.
const LANES: usize = 16;

/// `LANES` values of `s` from `k0` on, copied into an array: a loop over such arrays
/// cannot overlap what it writes, so the compiler vectorises it without run-time overlap
/// checks (with them it fell back to scalar code, the checks being approximate).
#[inline(always)]
fn lanes(s: &[f32], k0: usize) -> [f32; LANES] {
    let mut a = [0.0f32; LANES];
    a.copy_from_slice(&s[k0..k0 + LANES]);
    a
}

/// The gradients of one row's input, cell and output gates (`di`, `dgg`, `d_o`) and of its
/// cell state (`dc`, the next step's on entry, times f on return) from its activated gates
/// and cell (`i`, `f`, `gg`, `o`, `cell`) and its hidden state's gradients (from outside,
/// `grad_h`, and from step t + 1, `dh_next`); [`LANES`] at a time.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gate_row_gradients(
    i: &[f32],
    f: &[f32],
    gg: &[f32],
    o: &[f32],
    cell: &[f32],
    grad_h: &[f32],
    dh_next: &[f32],
    dc: &mut [f32],
    di: &mut [f32],
    dgg: &mut [f32],
    d_o: &mut [f32],
) {
    let h = dc.len();
    let full = h / LANES * LANES;
    for k0 in (0..full).step_by(LANES) {
        let (gi, gf, gc, go, c) = (
            lanes(i, k0),
            lanes(f, k0),
            lanes(gg, k0),
            lanes(o, k0),
            lanes(cell, k0),
        );
        let (from_outside, from_next, dc_in) =
            (lanes(grad_h, k0), lanes(dh_next, k0), lanes(dc, k0));
        let mut out = [[0.0f32; LANES]; 4];
        for l in 0..LANES {
            let [a, b, c, e] = gate_element(
                [gi[l], gf[l], gc[l], go[l], c[l]],
                from_outside[l] + from_next[l],
                dc_in[l],
            );
            (out[0][l], out[1][l], out[2][l], out[3][l]) = (a, b, c, e);
        }
        di[k0..k0 + LANES].copy_from_slice(&out[0]);
        dgg[k0..k0 + LANES].copy_from_slice(&out[1]);
        d_o[k0..k0 + LANES].copy_from_slice(&out[2]);
        dc[k0..k0 + LANES].copy_from_slice(&out[3]);
    }
    for k in full..h {
        [di[k], dgg[k], d_o[k], dc[k]] = gate_element(
            [i[k], f[k], gg[k], o[k], cell[k]],
            grad_h[k] + dh_next[k],
            dc[k],
        );
    }
}

/// [`gate_row_gradients`] of one element: `[di, dg, do, dcell f]` from the activated gates and
/// the cell `[i, f, g, o, c]`, the hidden state's gradient `dh` and the next step's cell
/// gradient `dc`. (A function, not a closure: closures are not compiled for the processor's
/// instructions.)
#[inline(always)]
fn gate_element([i, f, g, o, c]: [f32; 5], dh: f32, dc: f32) -> [f32; 4] {
    let tc = tanh(c);
    let dcell = dh * o * (1.0 - tc * tc) + dc;
    [
        dcell * g * i * (1.0 - i),
        dcell * i * (1.0 - g * g),
        dh * tc * o * (1.0 - o),
        dcell * f,
    ]
}

/// The forget gate's gradient `df` = dcell c_prev f (1 - f), from `dc_f` = dcell f.
#[inline(always)]
fn forget_gate_gradient(dc_f: &[f32], c_prev: &[f32], f: &[f32], df: &mut [f32]) {
    let h = df.len();
    let (dc_f, c_prev, f) = (&dc_f[..h], &c_prev[..h], &f[..h]);
    for k in 0..h {
        df[k] = dc_f[k] * c_prev[k] * (1.0 - f[k]);
    }
}

/// The gradients of every step's pre-activation gates of a chunk, (steps, rows, 4 hidden),
/// back through time from the trace `(gates, cells)` and the gradient `grad_h(r, t)` of each
/// hidden state from outside the recurrence: the serial part of the backward pass, one small
/// gemm per step. The weight and input gradients then come from these in a few large gemms.
#[inline(always)]
fn gate_gradients_through_time<'g>(
    d: Dims,
    trace: (&[f32], &[f32]),
    weight_t: &[f32],
    grad_h: impl Fn(usize, usize) -> &'g [f32],
) -> Vec<f32> {
    let (m, h) = (d.rows, d.hidden);
    let g4 = 4 * h;
    let mut dh_next = vec![0.0f32; m * h];
    let mut dc = vec![0.0f32; m * h];
    // Every element written below (the forget gate's at the first step too).
    let mut dgates = scratch::take(d.steps * m * g4);
    for t in (0..d.steps).rev() {
        let step = &mut dgates[t * m * g4..(t + 1) * m * g4];
        for r in 0..m {
            gate_gradients(trace, (m, h), t, r, grad_h(r, t), &dh_next, &mut dc, step);
        }
        if t > 0 {
            // dh_{t-1} = dgates_t W^T.
            gemm(
                (m, h, g4),
                step,
                Read::Plain,
                weight_t,
                Read::Transposed,
                &mut dh_next,
                false,
            );
        }
    }
    dgates
}

/// Adds the recurrent weight's gradient, the sum over steps t >= 1 of h_{t-1}^T dgates_t,
/// into `grad_weight` (hidden, 4 hidden) as one gemm over every step and row; `hidden` is
/// the chunk's every hidden state (rows, steps, hidden), `dgates` as
/// [`gate_gradients_through_time`] gives them.
#[inline(always)]
fn add_recurrent_weight_gradient(d: Dims, hidden: &[f32], dgates: &[f32], grad_weight: &mut [f32]) {
    let (m, h) = (d.rows, d.hidden);
    let g4 = 4 * h;
    if d.steps < 2 {
        return;
    }
    // The hidden states in the gates' (step, row) order, each beside the next step's gates.
    let mut h_prev = scratch::take((d.steps - 1) * m * h);
    for (t, step) in h_prev.chunks_exact_mut(m * h).enumerate() {
        for (r, dst) in step.chunks_exact_mut(h).enumerate() {
            dst.copy_from_slice(&hidden[(r * d.steps + t) * h..][..h]);
        }
    }
    gemm(
        (h, g4, (d.steps - 1) * m),
        &h_prev,
        Read::Transposed,
        &dgates[m * g4..],
        Read::Plain,
        grad_weight,
        true,
    );
    scratch::give(h_prev);
}

/// Backward pass of one chunk of rows: from the gradient of every hidden state, the
/// gradients of the projected input (same layout as the input) and, added into
/// `grad_weight`, of the recurrent weight (hidden, 4 hidden). From the forward pass's trace
/// when it kept one (`saved`), else the forward pass is run again to trace the chunk.
#[inline(always)]
fn backward_chunk(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    grad_out: &[f32],
    grad_input: &mut [f32],
    grad_weight: &mut [f32],
    saved: Option<Saved>,
) {
    let (m, h) = (d.rows, d.hidden);
    let g4 = 4 * h;
    let (mut own_out, mut own_gates, mut own_cells);
    let (out, trace_gates, trace_cells) = match saved {
        Some(s) => (s.hidden, s.gates, s.cells),
        None => {
            own_out = vec![0.0f32; m * d.steps * h];
            own_gates = vec![0.0f32; d.steps * m * g4];
            own_cells = vec![0.0f32; d.steps * m * h];
            let trace = Trace {
                gates: &mut own_gates,
                cells: &mut own_cells,
            };
            forward_chunk(
                d,
                input,
                weight_t,
                Plan::default(),
                &mut own_out,
                Some(trace),
            );
            (&own_out[..], &own_gates[..], &own_cells[..])
        }
    };
    let dgates = gate_gradients_through_time(d, (trace_gates, trace_cells), weight_t, |r, t| {
        &grad_out[(r * d.steps + t) * h..][..h]
    });
    // The projected input's gradient: each step's gates', summed over the steps when the
    // input is the same at every step.
    for (t, step) in dgates.chunks_exact(m * g4).enumerate() {
        let at = d.input_at(t);
        for (r, dg) in step.chunks_exact(g4).enumerate() {
            let dst = &mut grad_input[(r * d.input_steps() + at) * g4..][..g4];
            if d.constant {
                dst.iter_mut().zip(dg).for_each(|(a, b)| *a += b);
            } else {
                dst.copy_from_slice(dg);
            }
        }
    }
    add_recurrent_weight_gradient(d, out, &dgates, grad_weight);
    scratch::give(dgates);
}

/// The input-side weights of [`RecurrenceLast`]: the input weight with its bias row (width +
/// 1, 4 hidden) and, if there is one, the embedding before it.
#[derive(Debug, Clone, Copy)]
struct LastWeights<'a> {
    input_weight: &'a [f32],
    embed: Option<Embed<'a>>,
}

/// Backward pass of one chunk of [`RecurrenceLast`]: from the gradient of the last hidden
/// state `grad_last` (rows, hidden), the gradients of the raw input (rows, steps, raw width)
/// and, added into `grads`, of the recurrent weight (hidden, 4 hidden), of the input weight
/// with its bias row (width + 1, 4 hidden) and of the embedding's weight with its bias row
/// (raw width + 1, width), packed after it. From the forward pass's trace when it kept one
/// (`saved`), else the forward pass is run again to trace the chunk; the embedded and
/// projected input and the gradients of the earlier hidden states never leave it.
#[inline(always)]
fn backward_last_chunk(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    weights: LastWeights,
    grad_last: &[f32],
    grads: LastGrads,
    saved: Option<Saved>,
) {
    let LastGrads {
        input: grad_input,
        weight: grad_weight,
        input_weight: grad_packed,
    } = grads;
    let LastWeights {
        input_weight,
        embed,
    } = weights;
    let (m, h) = (d.rows, d.hidden);
    let g4 = 4 * h;
    let width = input_weight.len() / g4 - 1;
    let raw = embed.map_or(width, |e| e.raw_width());
    let (mut own_out, mut own_gates, mut own_cells);
    let (out, trace_gates, trace_cells) = match saved {
        Some(s) => (s.hidden, s.gates, s.cells),
        None => {
            own_out = vec![0.0f32; m * d.steps * h];
            own_gates = vec![0.0f32; d.steps * m * g4];
            own_cells = vec![0.0f32; d.steps * m * h];
            let plan = Plan {
                embed,
                input_weight: Some(input_weight),
                ..Plan::default()
            };
            let trace = Trace {
                gates: &mut own_gates,
                cells: &mut own_cells,
            };
            forward_chunk(d, input, weight_t, plan, &mut own_out, Some(trace));
            (&own_out[..], &own_gates[..], &own_cells[..])
        }
    };
    let zero = vec![0.0f32; h];
    let dgates = gate_gradients_through_time(d, (trace_gates, trace_cells), weight_t, |r, t| {
        if t + 1 == d.steps {
            &grad_last[r * h..(r + 1) * h]
        } else {
            &zero
        }
    });
    // Every step's input as the projection saw it (embedded, if there is an embedding) and
    // the embedding's pre-activations, in the gates' (step, row) order.
    let n = d.steps * m;
    let mut step_input = scratch::take(n * width);
    let mut pre = scratch::take(if embed.is_some() { n * width } else { 0 });
    for (j, dst) in step_input.chunks_exact_mut(width.max(1)).enumerate() {
        let (t, r) = (j / m, j % m);
        let x = &input[(r * d.steps + t) * raw..][..raw];
        match embed {
            Some(e) => {
                let p = &mut pre[j * width..(j + 1) * width];
                e.pre_activation(x, p);
                dst.iter_mut()
                    .zip(p.iter())
                    .for_each(|(o, y)| *o = e.leaky(*y));
            }
            None => dst.copy_from_slice(x),
        }
    }
    let (grad_projection, grad_embed) = grad_packed.split_at_mut((width + 1) * g4);
    let (grad_iw, grad_bias) = grad_projection.split_at_mut(width * g4);
    for dg in dgates.chunks_exact(g4) {
        grad_bias.iter_mut().zip(dg).for_each(|(a, b)| *a += b);
    }
    // dW_ih += x^T dgates and dx = dgates W_ih^T, over every step at once.
    gemm(
        (width, g4, n),
        &step_input,
        Read::Transposed,
        &dgates,
        Read::Plain,
        grad_iw,
        true,
    );
    let mut grad_step = scratch::take(n * width);
    gemm(
        (n, width, g4),
        &dgates,
        Read::Plain,
        &input_weight[..width * g4],
        Read::Transposed,
        &mut grad_step,
        false,
    );
    // The raw input's gradient only where it is asked for (`grad_input` not empty).
    let wants_input = !grad_input.is_empty();
    let mut dp = vec![0.0f32; width];
    let mut unused = [0.0f32; 0];
    for (j, g) in grad_step.chunks_exact(width.max(1)).enumerate() {
        let (t, r) = (j / m, j % m);
        let dst = if wants_input {
            &mut grad_input[(r * d.steps + t) * raw..][..raw]
        } else {
            &mut unused[..]
        };
        let Some(e) = embed else {
            dst.copy_from_slice(&g[..dst.len()]);
            continue;
        };
        // Through the leaky ReLU and the embedding's linear layer.
        let x = &input[(r * d.steps + t) * raw..][..raw];
        for ((v, g), y) in dp.iter_mut().zip(g).zip(&pre[j * width..(j + 1) * width]) {
            *v = g * e.leaky_slope_at(*y);
        }
        let (grad_ew, grad_eb) = grad_embed.split_at_mut(raw * width);
        grad_eb.iter_mut().zip(dp.iter()).for_each(|(a, v)| *a += v);
        for (k, &xk) in x.iter().enumerate() {
            let row = &mut grad_ew[k * width..(k + 1) * width];
            row.iter_mut()
                .zip(dp.iter())
                .for_each(|(a, v)| *a += xk * v);
        }
        for (k, out) in dst.iter_mut().enumerate() {
            let w = &e.weight[k * width..(k + 1) * width];
            *out = w.iter().zip(dp.iter()).map(|(w, v)| w * v).sum();
        }
    }
    for buffer in [step_input, pre, grad_step] {
        scratch::give(buffer);
    }
    add_recurrent_weight_gradient(d, out, &dgates, grad_weight);
    scratch::give(dgates);
}

/// Where the backward pass of [`RecurrenceLast`] writes the gradients of a block: the raw
/// input's (written), the recurrent weight's and the packed input-side weights' (added to).
struct LastGrads<'a> {
    input: &'a mut [f32],
    weight: &'a mut [f32],
    input_weight: &'a mut [f32],
}

by_processor! {
    /// [`backward_last_chunk`] over a block of rows, chunk by chunk, compiled like
    /// [`forward_block`].
    fn backward_last_block(
        d: Dims,
        input: &[f32],
        weight_t: &[f32],
        weights: LastWeights<'_>,
        grad_last: &[f32],
        grads: LastGrads<'_>,
        saved: Option<Saved<'_>>,
    ) => backward_last_block_generic
}

#[inline(always)]
fn backward_last_block_generic(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    weights: LastWeights,
    grad_last: &[f32],
    grads: LastGrads,
    saved: Option<Saved>,
) {
    let LastGrads {
        input: grad_input,
        weight: grad_weight,
        input_weight: grad_input_weight,
    } = grads;
    let width = weights.input_weight.len() / (4 * d.hidden) - 1;
    let h = d.hidden;
    let row = d.steps * weights.embed.map_or(width, |e| e.raw_width());
    // No raw input gradient asked for: every chunk gets an empty one.
    let row_dx = if grad_input.is_empty() { 0 } else { row };
    for c in chunks(d.rows) {
        let chunk = Dims { rows: c.len(), ..d };
        backward_last_chunk(
            chunk,
            &input[c.start * row..c.end * row],
            weight_t,
            weights,
            &grad_last[c.start * h..c.end * h],
            LastGrads {
                input: &mut grad_input[c.start * row_dx..c.end * row_dx],
                weight: grad_weight,
                input_weight: grad_input_weight,
            },
            saved.map(|s| s.rows(c.clone(), d)),
        );
    }
}

by_processor! {
    /// Backward pass of a block of rows, chunk by chunk, compiled like [`forward_block`].
    fn backward_block(
        d: Dims,
        input: &[f32],
        weight_t: &[f32],
        grad_out: &[f32],
        grad_input: &mut [f32],
        grad_weight: &mut [f32],
        saved: Option<Saved<'_>>,
    ) => backward_block_generic
}

#[inline(always)]
fn backward_block_generic(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    grad_out: &[f32],
    grad_input: &mut [f32],
    grad_weight: &mut [f32],
    saved: Option<Saved>,
) {
    let (h, g4, ti) = (d.hidden, 4 * d.hidden, d.input_steps());
    for c in chunks(d.rows) {
        let chunk = Dims { rows: c.len(), ..d };
        backward_chunk(
            chunk,
            &input[c.start * ti * g4..c.end * ti * g4],
            weight_t,
            &grad_out[c.start * d.steps * h..c.end * d.steps * h],
            &mut grad_input[c.start * ti * g4..c.end * ti * g4],
            grad_weight,
            saved.map(|s| s.rows(c.clone(), d)),
        );
    }
}

/// Splits `rows` into blocks for the available threads.
fn blocks(rows: usize) -> Vec<std::ops::Range<usize>> {
    let threads = rayon::current_num_threads();
    let n = (rows / ROWS_PER_THREAD).clamp(1, threads);
    let per = rows.div_ceil(n);
    (0..n)
        .map(|k| k * per..((k + 1) * per).min(rows))
        .filter(|r| !r.is_empty())
        .collect()
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_exp_is_accurate_over_the_range_the_gates_use() {
        for k in -2000..=2000 {
            let x = k as f32 * 0.02;
            let (a, b) = (exp(x), x.exp());
            // f32 range reduction costs up to about 1e-7 |x| of relative error.
            let bound = 3e-7 + 1.2e-7 * x.abs();
            assert!(((a - b) / b).abs() < bound, "exp({x}) = {a}, expected {b}");
            assert!((sigmoid(x) - 1.0 / (1.0 + (-x).exp())).abs() < 1e-6);
            assert!((tanh(x) - x.tanh()).abs() < 1e-6, "tanh({x})");
        }
        assert_eq!(tanh(100.0), 1.0);
        assert_eq!(tanh(-100.0), -1.0);
    }

    #[test]
    fn the_processor_specific_recurrence_equals_the_baseline_build() {
        // `forward_block` runs the variant for this processor (AVX-512 or AVX2 where there
        // is one); `forward_block_generic` called from here is compiled for the baseline.
        let (rows, steps, hidden, width) = (70, 6, 16, 5);
        let d = Dims {
            rows,
            steps,
            hidden,
            constant: false,
        };
        let wave = |n: usize, scale: f32| -> Vec<f32> {
            (0..n).map(|i| scale * ((i as f32) * 0.37).sin()).collect()
        };
        let input = wave(rows * steps * 4 * hidden, 1.3);
        let raw = wave(rows * steps * width, 1.0);
        let weight = wave(hidden * 4 * hidden, 0.3);
        let input_weight = wave((width + 1) * 4 * hidden, 0.4);
        let embed_weight = wave(4 * width, 0.6);
        let output = wave((hidden + 1) * 7, 0.5);
        let plans = [
            Plan::default(),
            Plan {
                output: Some(&output),
                ..Plan::default()
            },
            Plan {
                input_weight: Some(&input_weight),
                last_only: true,
                ..Plan::default()
            },
            Plan {
                embed: Some(Embed {
                    weight: &embed_weight,
                    width,
                    slope: 0.1,
                }),
                input_weight: Some(&input_weight),
                last_only: true,
                ..Plan::default()
            },
        ];
        for plan in plans {
            let x = match (plan.embed, plan.input_weight) {
                (Some(_), _) => &raw[..rows * steps * 3],
                (None, Some(_)) => &raw,
                (None, None) => &input,
            };
            let mut here = vec![0.0; rows * d.out_row(plan)];
            let mut baseline = vec![0.0; rows * d.out_row(plan)];
            forward_block(d, x, &weight, plan, &mut here, None);
            forward_block_generic(d, x, &weight, plan, &mut baseline, None);
            let diff = here
                .iter()
                .zip(&baseline)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(diff < 1e-5, "{plan:?}: the builds differ by {diff}");
        }
    }

    #[test]
    fn blocks_cover_every_row_once() {
        for rows in [0, 1, 95, 96, 97, 500, 3072] {
            let b = blocks(rows);
            assert_eq!(b.iter().map(|r| r.len()).sum::<usize>(), rows);
            assert!(b.windows(2).all(|w| w[0].end == w[1].start));
        }
    }
}
