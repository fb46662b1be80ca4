//! Losses: masked MSE, the masked NLL of the trivariate (and bivariate) Gaussian with one
//! shared correlation, and the maneuver cross-entropy.
//!
//! For standard deviations s and correlation r, Sigma = D R D with D = diag(s) and R the
//! equicorrelation matrix (1 on the diagonal, r elsewhere). With z = (e - mu) / s:
//! z' R^-1 z = (|z|^2 - r / (1 + 2r) (sum z)^2) / (1 - r), ln|R| = 2 ln(1 - r) + ln(1 + 2r);
//! NLL = 1/2 z' R^-1 z + sum ln s + 1/2 ln|R| + 3/2 ln(2 pi). In 2-D: z' R^-1 z =
//! (zx^2 + zy^2 - 2 r zx zy) / (1 - r^2), ln|R| = ln(1 - r^2), + ln(2 pi).

use candle_core::{D, Result, Tensor};

/// Masked mean over valid steps of per-step values (B, F).
fn masked_mean(values: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let total = (values * mask)?.sum_all()?;
    let count = mask.sum_all()?.maximum(1.0)?;
    total / count
}

/// Masked MSE: the squared error summed over the point's dimensions, averaged over steps.
pub fn masked_mse(prediction: &Tensor, target: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let squared = (prediction - target)?.sqr()?.sum(D::Minus1)?;
    masked_mean(&squared, mask)
}

/// Per-step NLL (B, F) of `target` (B, F, d) under means, deviations (B, F, d) and the
/// shared correlation (B, F); d = 2 or 3.
pub fn gaussian_nll(
    target: &Tensor,
    mean: &Tensor,
    sigma: &Tensor,
    rho: &Tensor,
) -> Result<Tensor> {
    let d = target.dim(D::Minus1)?;
    let z = ((target - mean)? / sigma)?;
    let log_sigma = sigma.log()?.sum(D::Minus1)?;
    if d == 2 {
        let zx = z.narrow(D::Minus1, 0, 1)?.squeeze(D::Minus1)?;
        let zy = z.narrow(D::Minus1, 1, 1)?.squeeze(D::Minus1)?;
        let one_minus = (1.0 - rho.sqr()?)?;
        let quad =
            ((zx.sqr()? + zy.sqr()?)? - ((zx * zy)? * rho)?.affine(2.0, 0.0)?)?.div(&one_minus)?;
        let log_det = one_minus.log()?;
        return (((quad * 0.5)? + log_sigma)? + (log_det * 0.5)?)?
            + (2.0 * std::f64::consts::PI).ln();
    }
    let squared = z.sqr()?.sum(D::Minus1)?;
    let sum = z.sum(D::Minus1)?;
    let one_minus = (1.0 - rho)?;
    let one_plus_2 = ((rho * 2.0)? + 1.0)?;
    let quad = ((squared - ((sum.sqr()? * rho)? / &one_plus_2)?)? / &one_minus)?;
    let log_det = ((one_minus.log()? * 2.0)? + one_plus_2.log()?)?;
    (((quad * 0.5)? + log_sigma)? + (log_det * 0.5)?)? + 1.5 * (2.0 * std::f64::consts::PI).ln()
}

/// Masked mean NLL.
pub fn masked_nll(
    target: &Tensor,
    mean: &Tensor,
    sigma: &Tensor,
    rho: &Tensor,
    mask: &Tensor,
) -> Result<Tensor> {
    masked_mean(&gaussian_nll(target, mean, sigma, rho)?, mask)
}

/// Cross-entropy of logits (B, C) against class indices (B,).
pub fn cross_entropy(logits: &Tensor, classes: &Tensor) -> Result<Tensor> {
    candle_nn::loss::cross_entropy(logits, classes)
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};

    use super::*;

    /// NLL of a 3-D Gaussian from the explicit covariance (cofactor inverse, determinant).
    #[allow(clippy::needless_range_loop)]
    fn closed_form(e: [f64; 3], s: [f64; 3], r: f64) -> f64 {
        let c = |i: usize, j: usize| if i == j { s[i] * s[i] } else { r * s[i] * s[j] };
        let m = [
            [c(0, 0), c(0, 1), c(0, 2)],
            [c(1, 0), c(1, 1), c(1, 2)],
            [c(2, 0), c(2, 1), c(2, 2)],
        ];
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        let mut inv = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let (a, b) = ((j + 1) % 3, (j + 2) % 3);
                let (p, q) = ((i + 1) % 3, (i + 2) % 3);
                inv[i][j] = (m[a][p] * m[b][q] - m[a][q] * m[b][p]) / det;
            }
        }
        let mut quad = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                quad += e[i] * inv[i][j] * e[j];
            }
        }
        0.5 * quad + 0.5 * det.ln() + 1.5 * (2.0 * std::f64::consts::PI).ln()
    }

    #[test]
    fn the_trivariate_nll_equals_the_closed_form() {
        let device = Device::Cpu;
        for (e, s, r) in [
            ([0.3, -1.2, 0.05], [0.5, 1.5, 0.2], 0.3),
            ([2.0, 0.1, -0.4], [1.0, 0.3, 0.7], -0.35),
            ([0.0; 3], [1.0; 3], 0.0),
        ] {
            let target =
                Tensor::new(&[[[e[0] as f32, e[1] as f32, e[2] as f32]]], &device).unwrap();
            let mean = target.zeros_like().unwrap();
            let sigma = Tensor::new(&[[[s[0] as f32, s[1] as f32, s[2] as f32]]], &device).unwrap();
            let rho = Tensor::new(&[[r as f32]], &device).unwrap();
            let nll: f32 = gaussian_nll(&target, &mean, &sigma, &rho)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap()[0];
            let expected = closed_form(e, s, r);
            assert!(
                (f64::from(nll) - expected).abs() < 1e-4,
                "{nll} vs {expected}"
            );
        }
    }

    #[test]
    fn the_bivariate_nll_equals_the_closed_form() {
        let device = Device::Cpu;
        let (ex, ey, sx, sy, r) = (0.4f64, -0.9f64, 0.8f64, 1.3f64, 0.25f64);
        let target = Tensor::new(&[[[ex as f32, ey as f32]]], &device).unwrap();
        let sigma = Tensor::new(&[[[sx as f32, sy as f32]]], &device).unwrap();
        let rho = Tensor::new(&[[r as f32]], &device).unwrap();
        let nll: f32 = gaussian_nll(&target, &target.zeros_like().unwrap(), &sigma, &rho)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()[0];
        let (zx, zy) = (ex / sx, ey / sy);
        let expected = 0.5 * (zx * zx + zy * zy - 2.0 * r * zx * zy) / (1.0 - r * r)
            + (sx * sy).ln()
            + 0.5 * (1.0 - r * r).ln()
            + (2.0 * std::f64::consts::PI).ln();
        assert!(
            (f64::from(nll) - expected).abs() < 1e-4,
            "{nll} vs {expected}"
        );
    }

    #[test]
    fn masked_steps_do_not_count() {
        let device = Device::Cpu;
        let prediction = Tensor::new(&[[[1.0f32, 0.0, 0.0], [5.0, 0.0, 0.0]]], &device).unwrap();
        let target = prediction.zeros_like().unwrap();
        let mask = Tensor::new(&[[1.0f32, 0.0]], &device).unwrap();
        let mse: f32 = masked_mse(&prediction, &target, &mask)
            .unwrap()
            .to_scalar()
            .unwrap();
        assert_eq!(mse, 1.0);
    }
}
