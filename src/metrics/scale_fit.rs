//! The fit of a calibration of the predicted uncertainty ([`crate::model::SigmaScale`]): one
//! scale per future step for every mode's deviations, fitted on the validation split for one
//! of two objectives ([`Objective`]): the likelihood of the mixture, or the coverage of the
//! most probable mode's 2-sigma ellipse.

use super::calibration::inside_share;
use super::mixture::scaled_step_nll;
use crate::model::Objective;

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
    /// Per step, the squared Mahalanobis radius of each truth in its sample's most probable
    /// mode (position marginal).
    radii_sq: Vec<Vec<f64>>,
}

impl ScaleFit {
    /// An empty fit for futures of `steps` steps of `dims`-dimensional points.
    pub fn new(steps: usize, dims: usize) -> ScaleFit {
        ScaleFit {
            dims,
            steps: vec![Vec::new(); steps],
            radii_sq: vec![Vec::new(); steps],
        }
    }

    /// Adds one sample: its mode terms (from [`super::mode_terms`]) and the squared radii of
    /// its truth in its most probable mode (from [`super::radii_sq`]; NaN where there is no
    /// truth).
    pub fn add(&mut self, terms: Vec<Option<Vec<(f64, f64)>>>, radii_sq: &[f64]) {
        for (step, t) in self.steps.iter_mut().zip(terms) {
            if let Some(t) = t.filter(|t| !t.is_empty()) {
                step.push(t);
            }
        }
        for (step, &r) in self.radii_sq.iter_mut().zip(radii_sq) {
            if r.is_finite() {
                step.push(r);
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

    /// Fits every step's scale for `objective`; a step without samples keeps 1. Returns the
    /// scales and the mean NLL per valid step before and after.
    pub fn fit(&self, objective: Objective) -> (Vec<f64>, f64, f64) {
        let scales: Vec<f64> = (0..self.steps.len())
            .map(|s| match objective {
                Objective::Likelihood => self.likeliest_scale(s),
                Objective::Coverage => self.covering_scale(s),
            })
            .collect();
        let (mut before, mut after, mut count) = (0.0, 0.0, 0usize);
        for (s, &scale) in scales.iter().enumerate() {
            let n = self.steps[s].len();
            before += self.nll(s, 1.0) * n as f64;
            after += self.nll(s, scale) * n as f64;
            count += n;
        }
        let count = count.max(1) as f64;
        (scales, before / count, after / count)
    }

    /// The scale under which the most probable mode's 2-sigma ellipse holds a Gaussian's
    /// share of the truths at step `s` (86.5 %): the radii scale as 1 / scale, so it is that
    /// quantile of the radii over 2. 1 without samples.
    fn covering_scale(&self, s: usize) -> f64 {
        let mut radii = self.radii_sq[s].clone();
        if radii.is_empty() {
            return 1.0;
        }
        radii.sort_by(f64::total_cmp);
        let share = inside_share(2.0);
        let rank = ((share * radii.len() as f64).ceil() as usize).clamp(1, radii.len());
        let scale = radii[rank - 1].sqrt() / 2.0;
        if scale.is_finite() && scale > 0.0 {
            scale
        } else {
            1.0
        }
    }

    /// The scale of lowest mean NLL at step `s` (golden-section search over
    /// [`LOG_SCALE_RANGE`]), never worse than 1 (as predicted); 1 without samples.
    fn likeliest_scale(&self, s: usize) -> f64 {
        if self.steps[s].is_empty() {
            return 1.0;
        }
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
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
        if self.nll(s, best) <= self.nll(s, 1.0) {
            best
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Truths drawn from 2-D Gaussians whose deviations the "prediction" halves: both
    /// objectives find a scale of about 2 at every step, and lower the NLL.
    #[test]
    fn halved_deviations_are_scaled_back_by_two() {
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = ChaCha8Rng::seed_from_u64(20);
        let (steps, modes) = (3, 2);
        let mut fit = ScaleFit::new(steps, 2);
        let mut radii = Vec::new();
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
                radii.push(crate::metrics::calibration::mahalanobis_sq(
                    e, predicted, 0.0,
                ));
            }
            fit.add(terms, &radii);
            radii.clear();
        }
        for objective in [Objective::Likelihood, Objective::Coverage] {
            let (scales, before, after) = fit.fit(objective);
            for s in &scales {
                assert!((s - 2.0).abs() < 0.1, "{objective:?}: {scales:?}");
            }
            assert!(after < before - 0.3, "{objective:?}: {before} -> {after}");
        }
    }

    /// Truths with heavy tails (a 2-D Student t of 3 degrees of freedom) under predictions of
    /// its scale: the coverage fit scales the ellipses until 86.5 % of the truths lie inside
    /// the 2-sigma one (a scale of about 1.45); the likelihood fit, which a Gaussian's second
    /// moment decides, scales them by about sqrt(3) and leaves about 91 % inside.
    #[test]
    fn the_coverage_fit_holds_the_gaussian_share_of_heavy_tailed_truths() {
        use rand::SeedableRng;
        use rand::rngs::ChaCha8Rng;
        use rand_distr::{ChiSquared, Distribution, StandardNormal};
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let chi = ChiSquared::new(3.0).unwrap();
        let mut fit = ScaleFit::new(1, 2);
        let mut radii = Vec::new();
        for _ in 0..20000 {
            let w: f64 = (chi.sample(&mut rng) / 3.0_f64).sqrt();
            let z: [f64; 2] = [
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            ];
            let e = [z[0] / w, z[1] / w];
            let sigma = [1.0, 1.0];
            let terms = crate::metrics::gaussian_terms(&e, &sigma, 0.0);
            radii.push(crate::metrics::calibration::mahalanobis_sq(e, sigma, 0.0));
            fit.add(vec![Some(vec![terms])], &radii[radii.len() - 1..]);
        }
        let share_inside = |scale: f64| {
            radii.iter().filter(|&&r| r <= 4.0 * scale * scale).count() as f64 / radii.len() as f64
        };
        let (covering, _, _) = fit.fit(Objective::Coverage);
        let (likeliest, _, _) = fit.fit(Objective::Likelihood);
        assert!((share_inside(covering[0]) - inside_share(2.0)).abs() < 0.002);
        // About 1.45 against sqrt(3) (the t's second moment, noisy: its fourth is infinite).
        assert!(
            likeliest[0] > covering[0] + 0.15,
            "{likeliest:?} {covering:?}"
        );
        assert!(share_inside(likeliest[0]) > inside_share(2.0) + 0.03);
    }
}
