//! The backward pass: gate gradients back through time, then the weight and input gradients
//! in a few large gemms.

use super::forward::*;
use super::kernels::*;
use super::layout::*;
use super::scratch;

/// The gradients of row `r`'s pre-activation gates at step `t` (into its row of `dgates`)
/// from the gradient of its hidden state `grad_h` (besides the one from step t + 1,
/// `dh_next`), and of its cell state into `dc` for step t - 1; `(m, h)` = (rows, hidden).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn gate_gradients(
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
pub(super) const LANES: usize = 16;

/// `LANES` values of `s` from `k0` on, copied into an array: a loop over such arrays
/// cannot overlap what it writes, so the compiler vectorises it without run-time overlap
/// checks (with them it fell back to scalar code, the checks being approximate).
#[inline(always)]
pub(super) fn lanes(s: &[f32], k0: usize) -> [f32; LANES] {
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
pub(super) fn gate_row_gradients(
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
pub(super) fn gate_element([i, f, g, o, c]: [f32; 5], dh: f32, dc: f32) -> [f32; 4] {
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
pub(super) fn forget_gate_gradient(dc_f: &[f32], c_prev: &[f32], f: &[f32], df: &mut [f32]) {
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
pub(super) fn gate_gradients_through_time<'g>(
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
pub(super) fn add_recurrent_weight_gradient(
    d: Dims,
    hidden: &[f32],
    dgates: &[f32],
    grad_weight: &mut [f32],
) {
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
pub(super) fn backward_chunk(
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
pub(super) struct LastWeights<'a> {
    pub(super) input_weight: &'a [f32],
    pub(super) embed: Option<Embed<'a>>,
}

/// Backward pass of one chunk of [`RecurrenceLast`]: from the gradient of the last hidden
/// state `grad_last` (rows, hidden), the gradients of the raw input (rows, steps, raw width)
/// and, added into `grads`, of the recurrent weight (hidden, 4 hidden), of the input weight
/// with its bias row (width + 1, 4 hidden) and of the embedding's weight with its bias row
/// (raw width + 1, width), packed after it. From the forward pass's trace when it kept one
/// (`saved`), else the forward pass is run again to trace the chunk; the embedded and
/// projected input and the gradients of the earlier hidden states never leave it.
#[inline(always)]
pub(super) fn backward_last_chunk(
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
pub(super) struct LastGrads<'a> {
    pub(super) input: &'a mut [f32],
    pub(super) weight: &'a mut [f32],
    pub(super) input_weight: &'a mut [f32],
}

by_processor! {
    /// [`backward_last_chunk`] over a block of rows, chunk by chunk, compiled like
    /// [`forward_block`].
    pub(super) fn backward_last_block(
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
pub(super) fn backward_last_block_generic(
    d: Dims,
    input: &[f32],
    weight_t: &[f32],
    weights: LastWeights,
    grad_last: &[f32],
    grads: LastGrads,
    saved: Option<Saved>,
) {
    let width = weights.input_weight.len() / (4 * d.hidden) - 1;
    let h = d.hidden;
    let row = d.steps * weights.embed.map_or(width, |e| e.raw_width());
    // No raw input gradient asked for: every chunk gets an empty one.
    let row_dx = if grads.input.is_empty() { 0 } else { row };
    for c in chunks(d.rows) {
        let chunk = Dims { rows: c.len(), ..d };
        backward_last_chunk(
            chunk,
            &input[c.start * row..c.end * row],
            weight_t,
            weights,
            &grad_last[c.start * h..c.end * h],
            LastGrads {
                input: &mut grads.input[c.start * row_dx..c.end * row_dx],
                weight: &mut *grads.weight,
                input_weight: &mut *grads.input_weight,
            },
            saved.map(|s| s.rows(c.clone(), d)),
        );
    }
}

by_processor! {
    /// Backward pass of a block of rows, chunk by chunk, compiled like [`forward_block`].
    pub(super) fn backward_block(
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
pub(super) fn backward_block_generic(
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
