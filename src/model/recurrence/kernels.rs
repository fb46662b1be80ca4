//! The recurrence's kernels: the gemm calls and the gate nonlinearities, in loops the
//! compiler vectorises.

/// How a matrix operand of [`gemm`] is read from its row-major storage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Read {
    /// As stored.
    Plain,
    /// Transposed.
    Transposed,
}

/// `c (m x n) (+)= op(a) (m x k) * op(b) (k x n)` for dense row-major slices, where `op`
/// transposes an operand stored the other way round (a as k x m, b as n x k).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(super) fn gemm(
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
pub(super) fn exp(x: f32) -> f32 {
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
pub(super) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

#[inline(always)]
pub(super) fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// Gate activations of one row in place, adding the row's projected input first: sigmoid
/// on i, f, o and tanh on g.
#[inline(always)]
pub(super) fn activate(gates: &mut [f32], input: &[f32], hidden: usize) {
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
