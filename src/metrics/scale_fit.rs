//! The fit of a calibration of the predicted uncertainty ([`crate::model::SigmaScale`]): one
//! scale per future step for every mode's deviations, chosen by maximum likelihood of the
//! mixture on the validation split.

use super::mixture::scaled_step_nll;

/// The scales searched, as natural logarithms: 0.2 to 5.
const LOG_SCALE_RANGE: (f64, f64) = (-1.609_437_9, 1.609_437_9);
/// Golden-section steps of the search (the interval shrinks 0.618 times per step).
const SEARCH_STEPS: usize = 60;

/// Gathers the mode terms of every step of every sample, then fits each step's scale.
#[derive(Debug, Clone)]
pub struct ScaleFit {
    dims: usize,
    /// Per step, the mode terms (log weight + log-normaliser, quadratic form) of each
    /// sample that has a truth there.
    steps: Vec<Vec<Vec<(f64, f64)>>>,
}

impl ScaleFit {
    /// An empty fit for futures of `steps` steps of `dims`-dimensional points.
    pub fn new(steps: usize, dims: usize) -> ScaleFit {
        ScaleFit {
            dims,
            steps: vec![Vec::new(); steps],
        }
    }

    /// Adds one sample's terms (from [`super::mode_terms`]).
    pub fn add(&mut self, terms: Vec<Option<Vec<(f64, f64)>>>) {
        for (step, t) in self.steps.iter_mut().zip(terms) {
            if let Some(t) = t.filter(|t| !t.is_empty()) {
                step.push(t);
            }
        }
    }

    /// The mean NLL of step `s` with its deviations scaled by `scale`.
    fn nll(&self, s: usize, scale: f64) -> f64 {
        let step = &self.steps[s];
        step.iter()
            .map(|t| scaled_step_nll(t, self.dims, scale))
            .sum::<f64>()
            / step.len().max(1) as f64
    }

    /// Fits every step's scale (golden-section search of the mean NLL over
    /// [`LOG_SCALE_RANGE`]); a step without samples keeps 1. Returns the scales and the
    /// mean NLL per valid step before and after.
    pub fn fit(&self) -> (Vec<f64>, f64, f64) {
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        let mut scales = Vec::with_capacity(self.steps.len());
        let (mut before, mut after, mut count) = (0.0, 0.0, 0usize);
        for s in 0..self.steps.len() {
            let n = self.steps[s].len();
            if n == 0 {
                scales.push(1.0);
                continue;
            }
            let f = |log_scale: f64| self.nll(s, log_scale.exp());
            let (mut a, mut b) = LOG_SCALE_RANGE;
            let (mut x1, mut x2) = (b - ratio * (b - a), a + ratio * (b - a));
            let (mut f1, mut f2) = (f(x1), f(x2));
            for _ in 0..SEARCH_STEPS {
                if f1 < f2 {
                    b = x2;
                    (x2, f2) = (x1, f1);
                    x1 = b - ratio * (b - a);
                    f1 = f(x1);
                } else {
                    a = x1;
                    (x1, f1) = (x2, f2);
                    x2 = a + ratio * (b - a);
                    f2 = f(x2);
                }
            }
            let best = ((a + b) / 2.0).exp();
            let (nll_1, nll_best) = (self.nll(s, 1.0), self.nll(s, best));
            // Never worse than as predicted.
            let (scale, nll) = if nll_best <= nll_1 {
                (best, nll_best)
            } else {
                (1.0, nll_1)
            };
            scales.push(scale);
            before += nll_1 * n as f64;
            after += nll * n as f64;
            count += n;
        }
        let count = count.max(1) as f64;
        (scales, before / count, after / count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Truths drawn from 2-D Gaussians whose deviations the "prediction" halves: the fit
    /// finds a scale of about 2 at every step, and lowers the NLL.
    #[test]
    fn halved_deviations_are_scaled_back_by_two() {
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = ChaCha8Rng::seed_from_u64(20);
        let (steps, modes) = (3, 2);
        let mut fit = ScaleFit::new(steps, 2);
        for _ in 0..3000 {
            let mut terms = Vec::new();
            for _ in 0..steps {
                let sigma = [0.5 + rng.random::<f64>(), 0.5 + rng.random::<f64>()];
                let z: [f64; 2] = [
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                ];
                let e = [sigma[0] * z[0], sigma[1] * z[1]];
                let predicted = [sigma[0] / 2.0, sigma[1] / 2.0];
                // The truth's mode and a far one.
                let near = crate::metrics::gaussian_terms(&e, &predicted, 0.0);
                let far = crate::metrics::gaussian_terms(&[e[0] + 50.0, e[1]], &predicted, 0.0);
                let w = (1.0 / modes as f64).ln();
                terms.push(Some(vec![(w + near.0, near.1), (w + far.0, far.1)]));
            }
            fit.add(terms);
        }
        let (scales, before, after) = fit.fit();
        for s in &scales {
            assert!((s - 2.0).abs() < 0.1, "{scales:?}");
        }
        assert!(after < before - 0.3, "{before} -> {after}");
    }
}
