//! The pooling's last three layers for training as one candle operation with its own
//! backward pass: batch normalisation with the batch's statistics, ReLU, and the max over
//! each ego's neighbours (METHOD.md, "Pooling"). Apart, they are seventeen tensor operations
//! forward and more backward, each writing a (neighbours, features) tensor.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

/// (features of the packed neighbours (N, C), the normalisation's weight (C) and bias (C))
/// -> the pooled features (B, C): for ego b, the max over its `counts[b]` neighbours (the
/// next rows after those of egos 0..b) of ReLU(weight (x - mean) / sqrt(var + eps) + bias),
/// mean and (biased) var over the N rows; zeros for an ego without neighbours.
#[derive(Debug, Clone)]
pub struct NormReluMax {
    /// Each ego's neighbour count; they sum to N.
    pub counts: Vec<usize>,
    /// Added to the variance.
    pub eps: f32,
}

/// The batch's per-feature mean and sqrt(var + eps) of `x` (n, c), var biased (over n), in
/// f32 (the same values as the unfused operations up to rounding).
fn statistics(x: &[f32], (n, c): (usize, usize), eps: f32) -> (Vec<f32>, Vec<f32>) {
    let mut mean = vec![0.0f32; c];
    for row in x.chunks_exact(c) {
        mean.iter_mut().zip(row).for_each(|(m, v)| *m += v);
    }
    mean.iter_mut().for_each(|m| *m /= n as f32);
    let mut var = vec![0.0f32; c];
    for row in x.chunks_exact(c) {
        for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (v - m) * (v - m);
        }
    }
    let scale = var.iter().map(|s| (s / n as f32 + eps).sqrt()).collect();
    (mean, scale)
}

impl NormReluMax {
    fn check(&self, x: &Layout, weight: &Layout, bias: &Layout) -> Result<(usize, usize)> {
        let (n, c) = x.shape().dims2()?;
        let total: usize = self.counts.iter().sum();
        if total != n
            || n < 2
            || n >= NO_ROW as usize
            || weight.shape().dims1()? != c
            || bias.shape().dims1()? != c
        {
            candle_core::bail!(
                "pooling: features {:?} with normalisation {:?} / {:?} for neighbour counts summing to {total} (at least 2 rows)",
                x.shape(),
                weight.shape(),
                bias.shape()
            );
        }
        Ok((n, c))
    }

    /// The normalised, affine features of row `i` feature `j`.
    #[inline(always)]
    fn affine(x: f32, mean: f32, scale: f32, weight: f32, bias: f32) -> f32 {
        (x - mean) / scale * weight + bias
    }

    /// For every ego and feature, the row holding the max when it is positive (the ReLU
    /// passes it), with the batch's statistics.
    fn winners(&self, x: &[f32], (n, c): (usize, usize), weight: &[f32], bias: &[f32]) -> Winners {
        let (mean, scale) = statistics(x, (n, c), self.eps);
        let egos = self.counts.len();
        let (mut value, mut row_of) = (vec![0.0f32; egos * c], vec![NO_ROW; egos * c]);
        let mut row = 0;
        for (b, &count) in self.counts.iter().enumerate() {
            let value = &mut value[b * c..(b + 1) * c];
            let row_of = &mut row_of[b * c..(b + 1) * c];
            for i in row..row + count {
                let features = &x[i * c..(i + 1) * c];
                // Branch-free, so that the loop vectorises.
                for (j, (v, r)) in value.iter_mut().zip(row_of.iter_mut()).enumerate() {
                    let y = Self::affine(features[j], mean[j], scale[j], weight[j], bias[j]);
                    let wins = y > *v;
                    *v = if wins { y } else { *v };
                    *r = if wins { i as u32 } else { *r };
                }
            }
            row += count;
        }
        Winners {
            value,
            row_of,
            mean,
            scale,
        }
    }
}

/// The row of [`Winners`] where no neighbour's feature is positive.
const NO_ROW: u32 = u32::MAX;

/// What the forward pass finds, for the backward pass to reuse.
struct Winners {
    /// (B, C): the max where it is positive, else 0 (the ReLU's output).
    value: Vec<f32>,
    /// (B, C): the row of that max; [`NO_ROW`] where the ReLU gives 0.
    row_of: Vec<u32>,
    /// (C) the batch's means.
    mean: Vec<f32>,
    /// (C) the batch's sqrt(var + eps).
    scale: Vec<f32>,
}

impl CustomOp3 for NormReluMax {
    fn name(&self) -> &'static str {
        "pooling-norm-relu-max"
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
        let (n, c) = self.check(l1, l2, l3)?;
        let x = super::contiguous_f32(s1, l1, "pooling", "the features")?;
        let weight = super::contiguous_f32(s2, l2, "pooling", "the weight")?;
        let bias = super::contiguous_f32(s3, l3, "pooling", "the bias")?;
        let pooled = self.winners(x, (n, c), weight, bias).value;
        Ok((CpuStorage::F32(pooled), Shape::from((self.counts.len(), c))))
    }

    /// The gradient reaches each ego's winning row per feature (ReLU and max pass it
    /// there only), then goes back through the normalisation with the batch's statistics:
    /// dx = weight / s (dy - mean(dy) - x^ mean(dy x^)), dweight = sum dy x^, dbias = sum dy.
    fn bwd(
        &self,
        x: &Tensor,
        weight: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, c) = x.dims2()?;
        let values = |t: &Tensor| t.contiguous()?.flatten_all()?.to_vec1::<f32>();
        let (xs, w, b, g) = (
            values(x)?,
            values(weight)?,
            values(bias)?,
            values(grad_res)?,
        );
        let Winners {
            row_of,
            mean,
            scale,
            ..
        } = self.winners(&xs, (n, c), &w, &b);
        let mut dy = vec![0.0f32; n * c];
        for (k, &i) in row_of.iter().enumerate() {
            if i != NO_ROW {
                dy[i as usize * c + k % c] += g[k];
            }
        }
        let (mut dweight, mut dbias) = (vec![0.0f32; c], vec![0.0f32; c]);
        for i in 0..n {
            for j in 0..c {
                let normalised = (xs[i * c + j] - mean[j]) / scale[j];
                dweight[j] += dy[i * c + j] * normalised;
                dbias[j] += dy[i * c + j];
            }
        }
        let mut dx = vec![0.0f32; n * c];
        for i in 0..n {
            for j in 0..c {
                let normalised = (xs[i * c + j] - mean[j]) / scale[j];
                let centred =
                    dy[i * c + j] - dbias[j] / n as f32 - normalised * dweight[j] / n as f32;
                dx[i * c + j] = w[j] / scale[j] * centred;
            }
        }
        Ok((
            Some(Tensor::from_vec(dx, (n, c), x.device())?),
            Some(Tensor::from_vec(dweight, c, weight.device())?),
            Some(Tensor::from_vec(dbias, c, bias.device())?),
        ))
    }
}
