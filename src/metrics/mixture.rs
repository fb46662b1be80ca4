//! The mixture's own figures for one sample: the negative log-likelihood of the truth, where
//! the truth falls in the most probable mode's Gaussian, and brier-minFDE.

use super::calibration::{SampleCalibration, coverage_level, mahalanobis_sq};
use crate::model::Prediction;

/// The log-normaliser and the quadratic form of the point (x, y[, heading]) error `e` under
/// a Gaussian with deviations `s` and shared correlation `r` (2 or 3 dimensions): its
/// log-density is `log_norm - quad / 2`, and with every deviation scaled by c it is
/// `log_norm - d ln c - quad / (2 c²)`.
pub fn gaussian_terms(e: &[f64], s: &[f64], r: f64) -> (f64, f64) {
    let z: Vec<f64> = e.iter().zip(s).map(|(e, s)| e / s).collect();
    let log_s: f64 = s.iter().map(|s| s.ln()).sum();
    let ln_2pi = (2.0 * std::f64::consts::PI).ln();
    if z.len() == 2 {
        let quad = (z[0] * z[0] + z[1] * z[1] - 2.0 * r * z[0] * z[1]) / (1.0 - r * r);
        (-(log_s + 0.5 * (1.0 - r * r).ln() + ln_2pi), quad)
    } else {
        let sq: f64 = z.iter().map(|v| v * v).sum();
        let sum: f64 = z.iter().sum();
        let quad = (sq - r / (1.0 + 2.0 * r) * sum * sum) / (1.0 - r);
        let log_det = 2.0 * (1.0 - r).ln() + (1.0 + 2.0 * r).ln();
        (-(log_s + 0.5 * log_det + 1.5 * ln_2pi), quad)
    }
}

/// For every step of sample `b` with a truth, each mode's (log P(k) + log-normaliser,
/// quadratic form) of the truth (see [`gaussian_terms`]); None where the truth does not
/// exist. Modes of probability 0 are left out.
pub fn mode_terms(
    prediction: &Prediction,
    b: usize,
    truth: &[[f32; 3]],
    mask: &[f32],
) -> Vec<Option<Vec<(f64, f64)>>> {
    let (k_modes, steps, d) = (prediction.modes, prediction.steps, prediction.dims);
    let probabilities = prediction.probabilities(b);
    (0..steps)
        .map(|s| {
            if mask[s] < 0.5 {
                return None;
            }
            let terms = probabilities
                .iter()
                .enumerate()
                .filter(|(_, p)| **p > 0.0)
                .map(|(k, &p)| {
                    let mean = prediction.point(b, k, s);
                    let base = ((b * k_modes + k) * steps + s) * d;
                    let sigma: Vec<f64> = prediction.sigma[base..base + d]
                        .iter()
                        .map(|&v| f64::from(v))
                        .collect();
                    let rho = f64::from(prediction.rho[(b * k_modes + k) * steps + s]);
                    let mut e: Vec<f64> =
                        (0..d).map(|i| f64::from(truth[s][i] - mean[i])).collect();
                    if d == 3 {
                        e[2] = crate::dataset::wrap_angle(e[2]);
                    }
                    let (log_norm, quad) = gaussian_terms(&e, &sigma, rho);
                    (f64::from(p).ln() + log_norm, quad)
                })
                .collect();
            Some(terms)
        })
        .collect()
}

/// -log sum_k exp(w_k - d ln c - q_k / (2 c²)) of one step's mode terms (w, q), with every
/// deviation scaled by `scale`: the step's NLL under the scaled mixture.
pub fn scaled_step_nll(terms: &[(f64, f64)], dims: usize, scale: f64) -> f64 {
    let shift = dims as f64 * scale.ln();
    let c2 = 2.0 * scale * scale;
    let max = terms
        .iter()
        .map(|(w, q)| w - q / c2)
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return f64::INFINITY;
    }
    let sum: f64 = terms.iter().map(|(w, q)| (w - q / c2 - max).exp()).sum();
    shift - max - sum.ln()
}

/// Mean over valid steps of -log sum_k P(k) N(truth; mode k) for sample b of a prediction.
pub fn mixture_nll(prediction: &Prediction, b: usize, truth: &[[f32; 3]], mask: &[f32]) -> f64 {
    let steps: Vec<f64> = mode_terms(prediction, b, truth, mask)
        .into_iter()
        .flatten()
        .map(|terms| scaled_step_nll(&terms, prediction.dims, 1.0))
        .filter(|v| v.is_finite())
        .collect();
    if steps.is_empty() {
        f64::NAN
    } else {
        steps.iter().sum::<f64>() / steps.len() as f64
    }
}

/// The squared Mahalanobis radius of the truth in mode `k` of sample `b` at every step (NaN
/// where the truth does not exist): the position marginal of the mode's Gaussian (x, y; a
/// 3-D mode's heading left out).
pub fn radii_sq(
    prediction: &Prediction,
    b: usize,
    k: usize,
    truth: &[[f32; 3]],
    mask: &[f32],
) -> Vec<f64> {
    let (k_modes, steps, d) = (prediction.modes, prediction.steps, prediction.dims);
    (0..steps)
        .map(|s| {
            if mask[s] < 0.5 {
                return f64::NAN;
            }
            let mean = prediction.point(b, k, s);
            let base = ((b * k_modes + k) * steps + s) * d;
            let sigma = [
                f64::from(prediction.sigma[base]),
                f64::from(prediction.sigma[base + 1]),
            ];
            let rho = f64::from(prediction.rho[(b * k_modes + k) * steps + s]);
            let e = [
                f64::from(truth[s][0] - mean[0]),
                f64::from(truth[s][1] - mean[1]),
            ];
            mahalanobis_sq(e, sigma, rho)
        })
        .collect()
}

/// The squared Mahalanobis radius ([`radii_sq`]) and the coverage level of the truth in mode
/// `k` of sample `b`, at every step (NaN where the truth does not exist), and its radius at
/// the 1-based `horizon_steps`.
pub fn sample_calibration(
    prediction: &Prediction,
    b: usize,
    k: usize,
    truth: &[[f32; 3]],
    mask: &[f32],
    horizon_steps: [usize; 4],
) -> SampleCalibration {
    let r_sq = radii_sq(prediction, b, k, truth, mask);
    SampleCalibration {
        radius_at: horizon_steps.map(|step| r_sq.get(step - 1).map_or(f64::NAN, |r| r.sqrt())),
        level_per_step: r_sq.iter().map(|&r| coverage_level(r)).collect(),
    }
}

/// brier-minFDE of sample `b` (Argoverse 2, Wilson et al. 2021; `compute_brier_fde` in
/// av2-api's `av2/datasets/motion_forecasting/eval/metrics.py`): the FDE of the mode with
/// the lowest FDE plus (1 - that mode's probability)², at the truth's last valid step. NaN
/// without a valid step.
pub fn brier_min_fde(prediction: &Prediction, b: usize, truth: &[[f32; 3]], mask: &[f32]) -> f64 {
    let valid = mask.iter().take_while(|&&m| m > 0.5).count();
    if valid == 0 {
        return f64::NAN;
    }
    let last = truth[valid - 1];
    let (fde, p) = prediction
        .probabilities(b)
        .iter()
        .enumerate()
        .map(|(k, &p)| {
            let q = prediction.point(b, k, valid - 1);
            (
                f64::from(q[0] - last[0]).hypot(f64::from(q[1] - last[1])),
                f64::from(p),
            )
        })
        .fold((f64::INFINITY, 0.0), |best, this| {
            if this.0 < best.0 { this } else { best }
        });
    fde + (1.0 - p).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nll_of_a_standard_normal_at_its_mean() {
        let e = [0.0, 0.0, 0.0];
        let (log_norm, quad) = gaussian_terms(&e, &[1.0, 1.0, 1.0], 0.0);
        let nll = -(log_norm - 0.5 * quad);
        assert!((nll - 1.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
    }

    #[test]
    fn brier_min_fde_is_the_best_modes_fde_plus_its_missing_probability_squared() {
        // Two modes along x at 1 m and 3 m per step; the truth ends 0.5 m past mode 1.
        let steps = 4;
        let mut mean = Vec::new();
        for speed in [1.0f32, 3.0] {
            for s in 1..=steps {
                mean.extend([speed * s as f32, 0.0, 0.0]);
            }
        }
        let prediction = Prediction {
            batch: 1,
            modes: 2,
            steps,
            dims: 2,
            mean,
            sigma: vec![1.0; 2 * steps * 2],
            rho: vec![0.0; 2 * steps],
            probability: vec![0.7, 0.3],
            location: Vec::new(),
            acceleration: Vec::new(),
        };
        let truth: Vec<[f32; 3]> = (1..=steps)
            .map(|s| [3.0 * s as f32 + 0.5, 0.0, 0.0])
            .collect();
        let value = brier_min_fde(&prediction, 0, &truth, &[1.0; 4]);
        assert!((value - (0.5 + 0.7 * 0.7)).abs() < 1e-6, "{value}");
        // With the truth ending after two steps: the same mode, at its second point.
        let value = brier_min_fde(&prediction, 0, &truth, &[1.0, 1.0, 0.0, 0.0]);
        assert!((value - (0.5 + 0.7 * 0.7)).abs() < 1e-6, "{value}");
        assert!(brier_min_fde(&prediction, 0, &truth, &[0.0; 4]).is_nan());
    }
}
