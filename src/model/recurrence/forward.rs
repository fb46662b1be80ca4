//! The forward pass of a block of rows, chunk by chunk.

use super::kernels::*;
use super::layout::*;
use super::scratch;

/// Runs one chunk of rows through every step and writes what `plan` asks for into `out`:
/// every hidden state (rows, steps, hidden), the last (rows, hidden), or the output layer of
/// every hidden state (rows, steps, outputs). `input` is the chunk's input as the plan says.
#[inline(always)]
pub(super) fn forward_chunk(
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

by_processor! {
    /// Runs a block of rows, chunk by chunk, compiled for the widest vector instructions the
    /// processor has (the gate loops are most of the work besides the matmuls).
    pub(super) fn forward_block(
        d: Dims,
        input: &[f32],
        weight_t: &[f32],
        plan: Plan,
        out: &mut [f32],
        trace: Option<Trace<'_>>,
    ) => forward_block_generic
}

#[inline(always)]
pub(super) fn forward_block_generic(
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
