//! Is the predicted uncertainty calibrated? Where the truth falls in the most probable
//! mode's Gaussian, as a coverage level, and the shares inside its 1- and 2-sigma ellipses
//! against what a Gaussian gives.
//!
//! For a 2-D Gaussian the squared Mahalanobis radius r² of a point drawn from it is
//! chi-square with two degrees of freedom, so the point lies inside the ellipse of radius r
//! with probability 1 - exp(-r²/2): 39.3 % inside the 1-sigma ellipse, 86.5 % inside the
//! 2-sigma one. `coverage_level` is that probability for the truth's own radius; over
//! calibrated predictions it is uniform on [0, 1], so the share of truths at or below
//! level p is p at every p (the reliability curve is the diagonal). Below the diagonal the
//! ellipses are too small (overconfident), above it too large.
//!
//! The statistic is conditional on the most probable mode (the mode a reviewer sees drawn
//! boldest): a truth that follows another mode has a large radius in it, which is a
//! maneuver error showing up as overconfidence, as it should for a reviewer.

use serde::Serialize;

use crate::config::AccelerationClass;

/// Coverage levels of the reliability curve.
pub const LEVELS: [f64; 10] = [0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95];
/// How far, on average over the levels, the observed coverage may lie from the expected one
/// before the report calls the uncertainty over- or underconfident.
pub const CALIBRATED_WITHIN: f64 = 0.05;
/// The levels from which on the reliability curve describes the tails: fewer truths there
/// than expected means truths outside the large ellipses, overconfidence, whatever the core.
pub const TAIL_FROM: f64 = 0.6;

/// Probability that a point of a 2-D Gaussian lies inside its ellipse of Mahalanobis radius
/// `sigmas` (0.393 at 1, 0.865 at 2).
pub fn inside_share(sigmas: f64) -> f64 {
    1.0 - (-0.5 * sigmas * sigmas).exp()
}

/// Squared Mahalanobis radius of the position error `e` (truth minus mean) under a 2-D
/// Gaussian with deviations `sigma` and correlation `rho`.
pub fn mahalanobis_sq(e: [f64; 2], sigma: [f64; 2], rho: f64) -> f64 {
    let (zx, zy) = (e[0] / sigma[0], e[1] / sigma[1]);
    (zx * zx + zy * zy - 2.0 * rho * zx * zy) / (1.0 - rho * rho)
}

/// The coverage level at which the ellipse of a 2-D Gaussian first contains a point of
/// squared radius `r_sq`.
pub fn coverage_level(r_sq: f64) -> f64 {
    1.0 - (-0.5 * r_sq).exp()
}

/// Counts of one horizon (or one group at one horizon).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Counts {
    samples: usize,
    inside_1_sigma: usize,
    inside_2_sigma: usize,
    at_or_below: [usize; LEVELS.len()],
}

impl Counts {
    fn add(&mut self, level: f64) {
        self.samples += 1;
        self.inside_1_sigma += usize::from(level <= inside_share(1.0));
        self.inside_2_sigma += usize::from(level <= inside_share(2.0));
        for (count, p) in self.at_or_below.iter_mut().zip(LEVELS) {
            *count += usize::from(level <= p);
        }
    }

    fn share(&self, count: usize) -> f64 {
        if self.samples == 0 {
            f64::NAN
        } else {
            count as f64 / self.samples as f64
        }
    }

    fn reliability(&self) -> Vec<f64> {
        self.at_or_below.iter().map(|&c| self.share(c)).collect()
    }
}

/// Where the truth of one prediction falls in its most probable mode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampleCalibration {
    /// Mahalanobis radius of the truth at the step nearest 1, 2, 3, 4 s (NaN where the truth
    /// ends earlier).
    pub radius_at: [f64; 4],
    /// Coverage level of the truth at every step (NaN where the truth does not exist).
    pub level_per_step: Vec<f64>,
}

/// Accumulates where the truths fall, per horizon and per maneuver group.
#[derive(Debug, Clone)]
pub struct Calibration {
    horizon_steps: [usize; 4],
    by_horizon: [Counts; 4],
    all_steps: Counts,
    by_acceleration: Vec<[Counts; 4]>,
    by_location: Vec<[Counts; 4]>,
}

/// The step (1-based) nearest each of 1, 2, 3, 4 s, at `step_s` per step, within `steps`.
pub fn horizon_steps(steps: usize, step_s: f64) -> [usize; 4] {
    std::array::from_fn(|h| (((h + 1) as f64 / step_s).round() as usize).clamp(1, steps))
}

/// Coverage at one horizon.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HorizonCoverage {
    /// The horizon's step (1-based): the step nearest the whole second.
    pub step: usize,
    /// Its time, s.
    pub time_s: f64,
    /// Predictions whose truth reaches it.
    pub samples: usize,
    /// Share of truths inside the 1-sigma ellipse (a Gaussian: 0.393).
    pub inside_1_sigma: f64,
    /// Share inside the 2-sigma ellipse (a Gaussian: 0.865).
    pub inside_2_sigma: f64,
    /// Observed share at or below each of [`LEVELS`].
    pub reliability: Vec<f64>,
}

/// Coverage of one maneuver group at the four horizons.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupCoverage {
    /// The group (an acceleration class or a location class).
    pub group: String,
    /// Predictions whose truth reaches each horizon.
    pub samples: [usize; 4],
    /// Share inside the 1-sigma ellipse at each horizon.
    pub inside_1_sigma: [f64; 4],
    /// Share inside the 2-sigma ellipse at each horizon.
    pub inside_2_sigma: [f64; 4],
}

/// What the calibration figures say, in a word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The observed coverage is within [`CALIBRATED_WITHIN`] of the expected, on average.
    Calibrated,
    /// The ellipses are too small: fewer truths inside them than a Gaussian gives.
    Overconfident,
    /// The ellipses are too large.
    Underconfident,
    /// No prediction had a truth to measure.
    Unknown,
}

impl Verdict {
    /// The verdict in words.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Calibrated => "calibrated",
            Verdict::Overconfident => "overconfident",
            Verdict::Underconfident => "underconfident",
            Verdict::Unknown => "unknown",
        }
    }
}

/// The calibration report of one predictor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coverage {
    /// A Gaussian's share inside its 1-sigma ellipse (2-D): 1 - exp(-1/2).
    pub expected_inside_1_sigma: f64,
    /// ... inside its 2-sigma ellipse: 1 - exp(-2).
    pub expected_inside_2_sigma: f64,
    /// The expected coverage levels of the reliability curves.
    pub levels: Vec<f64>,
    /// Per horizon (the step nearest 1, 2, 3, 4 s).
    pub horizons: Vec<HorizonCoverage>,
    /// Observed share at or below each level, over every step of every prediction.
    pub reliability_all_steps: Vec<f64>,
    /// Mean over the levels of observed minus expected (negative: overconfident), every step.
    pub mean_deviation: f64,
    /// Mean over the levels of |observed - expected|, every step.
    pub calibration_error: f64,
    /// Mean of observed minus expected over the levels from [`TAIL_FROM`] on, every step.
    pub tail_deviation: f64,
    /// The verdict: overconfident where the tail or the whole curve lies more than
    /// [`CALIBRATED_WITHIN`] below the diagonal, underconfident where the curve lies that far
    /// above it, else calibrated.
    pub verdict: Verdict,
    /// Per true acceleration class.
    pub by_acceleration: Vec<GroupCoverage>,
    /// Per true location class (1..8).
    pub by_location: Vec<GroupCoverage>,
}

impl Calibration {
    /// An empty accumulator for futures of `steps` steps of `step_s` each, with `locations`
    /// location classes.
    pub fn new(steps: usize, step_s: f64, locations: usize) -> Calibration {
        Calibration {
            horizon_steps: horizon_steps(steps, step_s),
            by_horizon: [Counts::default(); 4],
            all_steps: Counts::default(),
            by_acceleration: vec![[Counts::default(); 4]; AccelerationClass::ALL.len()],
            by_location: vec![[Counts::default(); 4]; locations],
        }
    }

    /// The steps (1-based) of the four horizons.
    pub fn horizon_steps(&self) -> [usize; 4] {
        self.horizon_steps
    }

    /// Adds one prediction, whose true maneuver is (`location`, `acceleration`) (0-based).
    pub fn add(&mut self, sample: &SampleCalibration, location: usize, acceleration: usize) {
        for &level in sample.level_per_step.iter().filter(|l| l.is_finite()) {
            self.all_steps.add(level);
        }
        for (h, &step) in self.horizon_steps.iter().enumerate() {
            let Some(&level) = sample.level_per_step.get(step - 1) else {
                continue;
            };
            if !level.is_finite() {
                continue;
            }
            self.by_horizon[h].add(level);
            if let Some(group) = self.by_acceleration.get_mut(acceleration) {
                group[h].add(level);
            }
            if let Some(group) = self.by_location.get_mut(location) {
                group[h].add(level);
            }
        }
    }

    /// Whether any prediction was added.
    pub fn is_empty(&self) -> bool {
        self.all_steps.samples == 0
    }

    /// The report.
    pub fn coverage(&self, step_s: f64) -> Coverage {
        let reliability_all_steps = self.all_steps.reliability();
        let deviations: Vec<f64> = reliability_all_steps
            .iter()
            .zip(LEVELS)
            .map(|(observed, expected)| observed - expected)
            .collect();
        let n = deviations.len() as f64;
        let mean_deviation = deviations.iter().sum::<f64>() / n;
        let calibration_error = deviations.iter().map(|d| d.abs()).sum::<f64>() / n;
        let tail: Vec<f64> = deviations
            .iter()
            .zip(LEVELS)
            .filter(|(_, level)| *level >= TAIL_FROM)
            .map(|(d, _)| *d)
            .collect();
        let tail_deviation = tail.iter().sum::<f64>() / tail.len() as f64;
        let verdict = match (mean_deviation, tail_deviation) {
            (d, _) if !d.is_finite() => Verdict::Unknown,
            (_, t) if t < -CALIBRATED_WITHIN => Verdict::Overconfident,
            (d, _) if d < -CALIBRATED_WITHIN => Verdict::Overconfident,
            (d, _) if d > CALIBRATED_WITHIN => Verdict::Underconfident,
            _ => Verdict::Calibrated,
        };
        let group = |name: String, counts: &[Counts; 4]| GroupCoverage {
            group: name,
            samples: counts.map(|c| c.samples),
            inside_1_sigma: counts.map(|c| c.share(c.inside_1_sigma)),
            inside_2_sigma: counts.map(|c| c.share(c.inside_2_sigma)),
        };
        Coverage {
            expected_inside_1_sigma: inside_share(1.0),
            expected_inside_2_sigma: inside_share(2.0),
            levels: LEVELS.to_vec(),
            horizons: self
                .horizon_steps
                .iter()
                .zip(&self.by_horizon)
                .map(|(&step, c)| HorizonCoverage {
                    step,
                    time_s: step as f64 * step_s,
                    samples: c.samples,
                    inside_1_sigma: c.share(c.inside_1_sigma),
                    inside_2_sigma: c.share(c.inside_2_sigma),
                    reliability: c.reliability(),
                })
                .collect(),
            reliability_all_steps,
            mean_deviation,
            tail_deviation,
            calibration_error,
            verdict,
            by_acceleration: self
                .by_acceleration
                .iter()
                .zip(AccelerationClass::ALL)
                .map(|(counts, class)| group(class.as_str().to_string(), counts))
                .collect(),
            by_location: self
                .by_location
                .iter()
                .enumerate()
                .map(|(l, counts)| group(format!("location {}", l + 1), counts))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gaussian_puts_39_and_86_percent_inside_its_1_and_2_sigma_ellipses() {
        assert!((inside_share(1.0) - 0.3935).abs() < 1e-4);
        assert!((inside_share(2.0) - 0.8647).abs() < 1e-4);
        // On the 1-sigma ellipse of a correlated Gaussian the radius is 1.
        let (sigma, rho) = ([2.0, 0.5], 0.6f64);
        let t = 0.7f64;
        // A point of the unit circle mapped through the Cholesky factor.
        let (u, v) = (t.cos(), t.sin());
        let e = [
            sigma[0] * u,
            sigma[1] * (rho * u + (1.0 - rho * rho).sqrt() * v),
        ];
        assert!((mahalanobis_sq(e, sigma, rho) - 1.0).abs() < 1e-12);
        assert_eq!(horizon_steps(25, 0.16), [6, 13, 19, 25]);
    }

    /// Mixtures of 24 modes with random means, deviations, correlations and maneuver
    /// probabilities over 25 steps; each truth drawn from its sample's most probable mode
    /// (the Gaussian the statistic measures in), with the deviations scaled by `scale` in
    /// the prediction.
    fn coverage_of_draws(scale: f32, samples: usize) -> Coverage {
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        use rand_distr::{Distribution, StandardNormal};
        let (modes, steps, locations) = (24, 25, 8);
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let mut calibration = Calibration::new(steps, 0.16, locations);
        for _ in 0..samples {
            let mut u = |lo: f64, hi: f64| (lo + (hi - lo) * rng.random::<f64>()) as f32;
            let normalise = |v: Vec<f32>| {
                let total: f32 = v.iter().sum();
                v.into_iter().map(|p| p / total).collect::<Vec<f32>>()
            };
            let location = normalise((0..locations).map(|_| u(0.01, 1.0)).collect());
            let acceleration = normalise((0..3).map(|_| u(0.01, 1.0)).collect());
            let probability = (0..modes)
                .map(|k| location[k % locations] * acceleration[k / locations])
                .collect();
            let mean: Vec<f32> = (0..modes * steps * 3).map(|_| u(-20.0, 20.0)).collect();
            let sigma: Vec<f32> = (0..modes * steps * 2).map(|_| u(0.2, 3.0)).collect();
            let rho: Vec<f32> = (0..modes * steps).map(|_| u(-0.8, 0.8)).collect();
            let mut prediction = crate::model::Prediction {
                batch: 1,
                modes,
                steps,
                dims: 2,
                mean,
                sigma,
                rho,
                probability,
                location,
                acceleration,
            };
            let k = prediction.map_mode(0, locations);
            let truth: Vec<[f32; 3]> = (0..steps)
                .map(|s| {
                    let m = prediction.point(0, k, s);
                    let base = (k * steps + s) * 2;
                    let (sx, sy) = (prediction.sigma[base], prediction.sigma[base + 1]);
                    let r = prediction.rho[k * steps + s];
                    let z0: f32 = StandardNormal.sample(&mut rng);
                    let z1: f32 = StandardNormal.sample(&mut rng);
                    [
                        m[0] + sx * z0,
                        m[1] + sy * (r * z0 + (1.0 - r * r).sqrt() * z1),
                        0.0,
                    ]
                })
                .collect();
            prediction.sigma.iter_mut().for_each(|s| *s *= scale);
            let mut mask = vec![1.0f32; steps];
            // Some futures end early, as at the end of a track.
            let valid = (rng.random::<f64>() * 40.0) as usize;
            mask.iter_mut().skip(valid.max(1)).for_each(|m| *m = 0.0);
            let sample = crate::metrics::sample_calibration(
                &prediction,
                0,
                k,
                &truth,
                &mask,
                horizon_steps(steps, 0.16),
            );
            calibration.add(&sample, k % locations, k / locations);
        }
        calibration.coverage(0.16)
    }

    #[test]
    fn truths_drawn_from_the_mixture_give_a_gaussians_coverage() {
        let samples = 4000;
        let coverage = coverage_of_draws(1.0, samples);
        assert_eq!(coverage.verdict, Verdict::Calibrated, "{coverage:?}");
        for h in &coverage.horizons {
            // Three standard errors of a share from this many samples.
            let within = |p: f64| 3.0 * (p * (1.0 - p) / h.samples as f64).sqrt();
            let (p1, p2) = (inside_share(1.0), inside_share(2.0));
            assert!(h.samples > samples / 4, "{h:?}");
            assert!((h.inside_1_sigma - p1).abs() < within(p1), "{h:?}");
            assert!((h.inside_2_sigma - p2).abs() < within(p2), "{h:?}");
        }
        for (observed, level) in coverage.reliability_all_steps.iter().zip(LEVELS) {
            assert!((observed - level).abs() < 0.02, "{observed} at {level}");
        }
        let groups = coverage.by_acceleration.iter().chain(&coverage.by_location);
        assert!(groups.clone().all(|g| g.samples[0] > 0));
        assert_eq!(
            groups.take(3).map(|g| g.samples[0]).sum::<usize>(),
            coverage.horizons[0].samples
        );
    }

    #[test]
    fn halved_deviations_are_reported_as_overconfident() {
        let coverage = coverage_of_draws(0.5, 2000);
        assert_eq!(coverage.verdict, Verdict::Overconfident);
        for h in &coverage.horizons {
            // Inside the halved 2-sigma ellipse: inside the true 1-sigma one, 39 %.
            assert!((h.inside_2_sigma - inside_share(1.0)).abs() < 0.05, "{h:?}");
        }
        assert!(coverage.mean_deviation < -0.2 && coverage.calibration_error > 0.2);
        assert_eq!(coverage_of_draws(2.0, 500).verdict, Verdict::Underconfident);
    }
}
