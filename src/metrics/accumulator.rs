//! The figures of one predictor accumulated over samples: RMSE per step and per horizon in
//! both conventions, ADE, FDE, minADE, minFDE, miss rate, brier-minFDE, NLL, maneuver
//! accuracy and the calibration of the uncertainty.

use serde::Serialize;

use super::calibration::{Calibration, Coverage, SampleCalibration};
use super::legibility::{Legibility, LegibilityBin};
use super::{MISS_DISTANCE_M, PAPER_GROUPS};

/// One row of the evaluation table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figures {
    /// The predictor's name (2D, 3D, 3D-M, 3D-A-P, 3D-A-W, CV, CTRV).
    pub name: String,
    /// Samples evaluated.
    pub samples: usize,
    /// RMSE at 1..4 s, paper convention, m.
    pub rmse_paper_m: [f64; 4],
    /// Position-only RMSE at exactly 1..4 s, m.
    pub rmse_m: [f64; 4],
    /// RMSE of every step (position only), m.
    pub rmse_per_step_m: Vec<f64>,
    /// Average displacement error, m.
    pub ade_m: f64,
    /// Final displacement error (last valid step), m.
    pub fde_m: f64,
    /// minADE over the modes, m.
    pub min_ade_m: f64,
    /// minFDE over the modes, m.
    pub min_fde_m: f64,
    /// Share of samples whose minFDE exceeds 2 m.
    pub miss_rate: f64,
    /// brier-minFDE (Argoverse 2): the minFDE mode's FDE plus (1 - its probability)², m;
    /// None for rows without mode probabilities.
    pub brier_min_fde_m: Option<f64>,
    /// Mean negative log-likelihood of the true future under the mixture (per valid step).
    pub nll: Option<f64>,
    /// Accuracy of the location head.
    pub location_accuracy: Option<f64>,
    /// Accuracy of the acceleration head.
    pub acceleration_accuracy: Option<f64>,
    /// Where the truths fall in the most probable mode's Gaussian; None for rows without
    /// predicted uncertainty.
    pub coverage: Option<Coverage>,
    /// The location head's accuracy in the ring sectors at exits, per bin of time before
    /// the vehicle leaves the sector (see [`super::legibility`]); None for rows without a
    /// location head or without such samples.
    pub legibility: Option<Vec<LegibilityBin>>,
}

/// A row of the table with its position errors at 1..4 s per sample, in the order of the
/// samples evaluated.
pub type PerSample = (Figures, Vec<[f64; 4]>);

/// Accumulates the errors of one predictor over samples.
#[derive(Debug, Clone)]
pub struct Accumulator {
    name: String,
    steps: usize,
    step_s: f64,
    heading_term: bool,
    paper_sq: Vec<f64>,
    plain_sq: Vec<f64>,
    step_count: Vec<f64>,
    horizon_sq: [f64; 4],
    horizon_count: [f64; 4],
    ade: f64,
    fde: f64,
    min_ade: f64,
    min_fde: f64,
    misses: f64,
    samples: usize,
    nll: f64,
    nll_samples: usize,
    location_hits: usize,
    legibility: Legibility,
    acceleration_hits: usize,
    maneuver_samples: usize,
    brier_min_fde: f64,
    brier_samples: usize,
    calibration: Option<Calibration>,
    errors_at_m: Vec<[f64; 4]>,
}

/// The errors of one sample, also kept per sample by triage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SampleErrors {
    /// ADE of the point estimate, m.
    pub ade_m: f64,
    /// FDE at the last valid step, m.
    pub fde_m: f64,
    /// Position error at 1..4 s (NaN where the future ends earlier), m.
    pub error_at_m: [f64; 4],
    /// minADE over the modes, m.
    pub min_ade_m: f64,
    /// minFDE over the modes, m.
    pub min_fde_m: f64,
}

fn position_error(a: [f32; 3], b: [f32; 3]) -> f64 {
    f64::from(a[0] - b[0]).hypot(f64::from(a[1] - b[1]))
}

fn interpolate(points: &[[f32; 3]], at_step: f64) -> [f32; 3] {
    // Step s (1-based) is points[s - 1]; step 0 is the origin.
    let lower = at_step.floor() as usize;
    let t = (at_step - lower as f64) as f32;
    let get = |s: usize| if s == 0 { [0.0; 3] } else { points[s - 1] };
    let (a, b) = (get(lower), get((lower + 1).min(points.len())));
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}

impl Accumulator {
    /// An empty accumulator; `step_s` is the duration of one future step (0.16 s).
    pub fn new(name: &str, steps: usize, step_s: f64, heading_term: bool) -> Accumulator {
        Accumulator {
            name: name.to_string(),
            steps,
            step_s,
            heading_term,
            paper_sq: vec![0.0; steps],
            plain_sq: vec![0.0; steps],
            step_count: vec![0.0; steps],
            horizon_sq: [0.0; 4],
            horizon_count: [0.0; 4],
            ade: 0.0,
            fde: 0.0,
            min_ade: 0.0,
            min_fde: 0.0,
            misses: 0.0,
            samples: 0,
            nll: 0.0,
            nll_samples: 0,
            location_hits: 0,
            legibility: Legibility::default(),
            acceleration_hits: 0,
            maneuver_samples: 0,
            brier_min_fde: 0.0,
            brier_samples: 0,
            calibration: None,
            errors_at_m: Vec::new(),
        }
    }

    /// The position error at 1..4 s of every sample added, in order (NaN where its future
    /// ends earlier).
    pub fn errors_at_m(&self) -> &[[f64; 4]] {
        &self.errors_at_m
    }

    /// Forgets the per-sample errors kept so far (the figures keep counting them): a long
    /// run that needs only the figures keeps its memory bounded.
    pub fn forget_sample_errors(&mut self) {
        self.errors_at_m.clear();
    }

    /// The row's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Renames the row.
    pub fn rename(&mut self, name: String) {
        self.name = name;
    }

    /// An empty accumulator with the same horizons and conventions, named `name`.
    pub fn empty_like(&self, name: &str) -> Accumulator {
        Accumulator::new(name, self.steps, self.step_s, self.heading_term)
    }

    /// Adds one sample: the point estimate, every mode's mean (for min-over-modes), the truth
    /// and its mask. Returns the sample's errors.
    pub fn add(
        &mut self,
        estimate: &[[f32; 3]],
        modes: &[Vec<[f32; 3]>],
        truth: &[[f32; 3]],
        mask: &[f32],
    ) -> SampleErrors {
        let valid = mask.iter().take_while(|&&m| m > 0.5).count();
        let mut ade = 0.0;
        for s in 0..valid {
            let e = position_error(estimate[s], truth[s]);
            let dh = f64::from(
                crate::dataset::wrap_angle(f64::from(estimate[s][2] - truth[s][2])) as f32,
            );
            self.plain_sq[s] += e * e;
            self.paper_sq[s] += e * e + if self.heading_term { dh * dh } else { 0.0 };
            self.step_count[s] += 1.0;
            ade += e;
        }
        let mut error_at_m = [f64::NAN; 4];
        for (h, slot) in error_at_m.iter_mut().enumerate() {
            let at = (h + 1) as f64 / self.step_s;
            if at <= valid as f64 + 1e-9 {
                let e = position_error(interpolate(estimate, at), interpolate(truth, at));
                *slot = e;
                self.horizon_sq[h] += e * e;
                self.horizon_count[h] += 1.0;
            }
        }
        self.errors_at_m.push(error_at_m);
        if valid == 0 {
            SampleErrors {
                ade_m: f64::NAN,
                fde_m: f64::NAN,
                error_at_m,
                min_ade_m: f64::NAN,
                min_fde_m: f64::NAN,
            }
        } else {
            let ade = ade / valid as f64;
            let fde = position_error(estimate[valid - 1], truth[valid - 1]);
            let (mut min_ade, mut min_fde) = (f64::INFINITY, f64::INFINITY);
            for mode in modes.iter().chain(std::iter::once(&estimate.to_vec())) {
                let a = (0..valid)
                    .map(|s| position_error(mode[s], truth[s]))
                    .sum::<f64>()
                    / valid as f64;
                min_ade = min_ade.min(a);
                min_fde = min_fde.min(position_error(mode[valid - 1], truth[valid - 1]));
            }
            self.ade += ade;
            self.fde += fde;
            self.min_ade += min_ade;
            self.min_fde += min_fde;
            self.misses += f64::from(u8::from(min_fde > MISS_DISTANCE_M));
            self.samples += 1;
            SampleErrors {
                ade_m: ade,
                fde_m: fde,
                error_at_m,
                min_ade_m: min_ade,
                min_fde_m: min_fde,
            }
        }
    }

    /// Adds the mixture NLL of one sample (see [`mixture_nll`]).
    pub fn add_nll(&mut self, nll: f64) {
        if nll.is_finite() {
            self.nll += nll;
            self.nll_samples += 1;
        }
    }

    /// Adds the brier-minFDE of one sample (see [`super::brier_min_fde`]).
    pub fn add_brier_min_fde(&mut self, value: f64) {
        if value.is_finite() {
            self.brier_min_fde += value;
            self.brier_samples += 1;
        }
    }

    /// Adds where the truth of one sample falls in its most probable mode, whose true
    /// maneuver is (`location`, `acceleration`), 0-based; the first call starts the
    /// calibration figures of a row with `locations` location classes.
    pub fn add_calibration(
        &mut self,
        sample: &SampleCalibration,
        (location, acceleration): (usize, usize),
        locations: usize,
    ) {
        let (steps, step_s) = (self.steps, self.step_s);
        self.calibration
            .get_or_insert_with(|| Calibration::new(steps, step_s, locations))
            .add(sample, location, acceleration);
    }

    /// Adds whether the maneuver heads were right.
    pub fn add_maneuver(&mut self, location_right: bool, acceleration_right: bool) {
        self.location_hits += usize::from(location_right);
        self.acceleration_hits += usize::from(acceleration_right);
        self.maneuver_samples += 1;
    }

    /// Adds whether the location head was right for a sample `choice_lead_s` before it
    /// leaves its exit sector (NaN: not in one).
    pub fn add_legibility(&mut self, location_right: bool, choice_lead_s: f64) {
        self.legibility.add(choice_lead_s, location_right);
    }

    /// The figures.
    pub fn figures(&self) -> Figures {
        let step_rmse = |sq: &[f64]| -> Vec<f64> {
            sq.iter()
                .zip(&self.step_count)
                .map(|(s, c)| if *c > 0.0 { (s / c).sqrt() } else { f64::NAN })
                .collect()
        };
        let paper_steps = step_rmse(&self.paper_sq);
        let mut rmse_paper_m = [f64::NAN; 4];
        for (h, (lo, hi)) in PAPER_GROUPS.iter().enumerate() {
            let group: Vec<f64> = paper_steps[lo - 1..(*hi).min(self.steps)]
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .collect();
            if !group.is_empty() {
                rmse_paper_m[h] = group.iter().sum::<f64>() / group.len() as f64;
            }
        }
        let mut rmse_m = [f64::NAN; 4];
        for (h, slot) in rmse_m.iter_mut().enumerate() {
            if self.horizon_count[h] > 0.0 {
                *slot = (self.horizon_sq[h] / self.horizon_count[h]).sqrt();
            }
        }
        let n = self.samples.max(1) as f64;
        let m = self.maneuver_samples.max(1) as f64;
        Figures {
            name: self.name.clone(),
            samples: self.samples,
            rmse_paper_m,
            rmse_m,
            rmse_per_step_m: step_rmse(&self.plain_sq),
            ade_m: self.ade / n,
            fde_m: self.fde / n,
            min_ade_m: self.min_ade / n,
            min_fde_m: self.min_fde / n,
            miss_rate: self.misses / n,
            brier_min_fde_m: (self.brier_samples > 0)
                .then(|| self.brier_min_fde / self.brier_samples as f64),
            nll: (self.nll_samples > 0).then(|| self.nll / self.nll_samples as f64),
            location_accuracy: (self.maneuver_samples > 0).then(|| self.location_hits as f64 / m),
            acceleration_accuracy: (self.maneuver_samples > 0)
                .then(|| self.acceleration_hits as f64 / m),
            coverage: self
                .calibration
                .as_ref()
                .filter(|c| !c.is_empty())
                .map(|c| c.coverage(self.step_s)),
            legibility: (!self.legibility.is_empty()).then(|| self.legibility.bins()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_offset_gives_that_rmse_at_every_horizon() {
        let steps = 25;
        let truth: Vec<[f32; 3]> = (1..=steps).map(|s| [s as f32, 0.0, 0.0]).collect();
        let estimate: Vec<[f32; 3]> = truth.iter().map(|p| [p[0], p[1] + 1.0, 0.0]).collect();
        let mut acc = Accumulator::new("test", steps, 0.16, true);
        let errors = acc.add(&estimate, &[], &truth, &[1.0; 25]);
        let f = acc.figures();
        for h in 0..4 {
            assert!((f.rmse_m[h] - 1.0).abs() < 1e-6, "{:?}", f.rmse_m);
            assert!((f.rmse_paper_m[h] - 1.0).abs() < 1e-6);
        }
        assert!((errors.fde_m - 1.0).abs() < 1e-6 && (f.ade_m - 1.0).abs() < 1e-6);
        assert_eq!(f.miss_rate, 0.0);
    }

    #[test]
    fn horizons_beyond_the_masked_end_are_left_out() {
        let truth: Vec<[f32; 3]> = (1..=25).map(|s| [s as f32, 0.0, 0.0]).collect();
        let mut mask = [1.0f32; 25];
        mask[10..].iter_mut().for_each(|m| *m = 0.0);
        let mut acc = Accumulator::new("test", 25, 0.16, false);
        let errors = acc.add(&truth, &[], &truth, &mask);
        assert!(errors.error_at_m[0] == 0.0 && errors.error_at_m[1].is_nan());
    }
}
