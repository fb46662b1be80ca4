//! Evaluation figures (METHOD.md): RMSE per step and per horizon in the paper's convention
//! (mean of the per-step RMSEs of step groups 1-6, 7-12, 13-18, 19-25; heading term included
//! for 3-D models) and the plain one (position-only RMSE at exactly 1, 2, 3, 4 s,
//! interpolated between steps), ADE, FDE, minADE, minFDE, miss rate at 2 m, mixture NLL and
//! maneuver accuracy.

use serde::Serialize;

use crate::config::Mode;
use crate::model::Prediction;

mod bootstrap;

pub use bootstrap::{RmseDifference, comparison_table, paired_bootstrap};

/// Step groups of the paper's 1/2/3/4 s figures (1-based, inclusive).
pub const PAPER_GROUPS: [(usize, usize); 4] = [(1, 6), (7, 12), (13, 18), (19, 25)];
/// Distance of a miss, m.
pub const MISS_DISTANCE_M: f64 = 2.0;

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
    /// Mean negative log-likelihood of the true future under the mixture (per valid step).
    pub nll: Option<f64>,
    /// Accuracy of the location head.
    pub location_accuracy: Option<f64>,
    /// Accuracy of the acceleration head.
    pub acceleration_accuracy: Option<f64>,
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
    acceleration_hits: usize,
    maneuver_samples: usize,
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
            acceleration_hits: 0,
            maneuver_samples: 0,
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

    /// Adds whether the maneuver heads were right.
    pub fn add_maneuver(&mut self, location_right: bool, acceleration_right: bool) {
        self.location_hits += usize::from(location_right);
        self.acceleration_hits += usize::from(acceleration_right);
        self.maneuver_samples += 1;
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
            nll: (self.nll_samples > 0).then(|| self.nll / self.nll_samples as f64),
            location_accuracy: (self.maneuver_samples > 0).then(|| self.location_hits as f64 / m),
            acceleration_accuracy: (self.maneuver_samples > 0)
                .then(|| self.acceleration_hits as f64 / m),
        }
    }
}

/// Log-density of the point (x, y[, heading]) error e under a Gaussian with deviations s and
/// shared correlation r (2 or 3 dimensions).
fn log_density(e: &[f64], s: &[f64], r: f64) -> f64 {
    let z: Vec<f64> = e.iter().zip(s).map(|(e, s)| e / s).collect();
    let log_s: f64 = s.iter().map(|s| s.ln()).sum();
    let ln_2pi = (2.0 * std::f64::consts::PI).ln();
    if z.len() == 2 {
        let quad = (z[0] * z[0] + z[1] * z[1] - 2.0 * r * z[0] * z[1]) / (1.0 - r * r);
        -(0.5 * quad + log_s + 0.5 * (1.0 - r * r).ln() + ln_2pi)
    } else {
        let sq: f64 = z.iter().map(|v| v * v).sum();
        let sum: f64 = z.iter().sum();
        let quad = (sq - r / (1.0 + 2.0 * r) * sum * sum) / (1.0 - r);
        let log_det = 2.0 * (1.0 - r).ln() + (1.0 + 2.0 * r).ln();
        -(0.5 * quad + log_s + 0.5 * log_det + 1.5 * ln_2pi)
    }
}

/// Mean over valid steps of -log sum_k P(k) N(truth; mode k) for sample b of a prediction.
pub fn mixture_nll(prediction: &Prediction, b: usize, truth: &[[f32; 3]], mask: &[f32]) -> f64 {
    let (k_modes, steps, d) = (prediction.modes, prediction.steps, prediction.dims);
    let probabilities = prediction.probabilities(b);
    let (mut total, mut count) = (0.0, 0usize);
    for s in 0..steps {
        if mask[s] < 0.5 {
            continue;
        }
        let mut terms = Vec::with_capacity(k_modes);
        for (k, &p) in probabilities.iter().enumerate() {
            if p <= 0.0 {
                continue;
            }
            let mean = prediction.point(b, k, s);
            let base = ((b * k_modes + k) * steps + s) * d;
            let sigma: Vec<f64> = prediction.sigma[base..base + d]
                .iter()
                .map(|&v| f64::from(v))
                .collect();
            let rho = f64::from(prediction.rho[(b * k_modes + k) * steps + s]);
            let mut e: Vec<f64> = (0..d).map(|i| f64::from(truth[s][i] - mean[i])).collect();
            if d == 3 {
                e[2] = crate::dataset::wrap_angle(e[2]);
            }
            terms.push(f64::from(p).ln() + log_density(&e, &sigma, rho));
        }
        let max = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if max.is_finite() {
            let lse = max + terms.iter().map(|t| (t - max).exp()).sum::<f64>().ln();
            total -= lse;
            count += 1;
        }
    }
    if count == 0 {
        f64::NAN
    } else {
        total / count as f64
    }
}

/// The future of sample `i` of a set as points.
pub fn truth_of(set: &crate::dataset::SampleSet, i: usize) -> (Vec<[f32; 3]>, Vec<f32>) {
    let f = set.future_steps;
    let points = (0..f)
        .map(|s| {
            let p = &set.future[(i * f + s) * 3..(i * f + s + 1) * 3];
            [p[0], p[1], p[2]]
        })
        .collect();
    (points, set.future_mask[i * f..(i + 1) * f].to_vec())
}

/// Figures of a trained model on the samples `indices`: its mean's (for 3D-A two rows: the
/// most probable mode, -P, and the mixture mean, -W), and for the variants with maneuvers
/// one more, -T: the mode of the true maneuver, what the mixture would give with perfect
/// maneuver heads (a diagnostic that separates classification from regression error).
/// With `heads`, two more for those variants: the mixture mean with the true acceleration
/// class and the location head's probabilities (name + `a`), and with the true location and
/// the acceleration head's (name + `l`): which head costs what.
pub fn evaluate_model(
    predictor: &crate::model::Predictor,
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    step_s: f64,
    heads: bool,
) -> Result<Vec<Figures>, crate::model::ModelError> {
    Ok(
        evaluate_model_per_sample(predictor, set, indices, step_s, heads)?
            .into_iter()
            .map(|(figures, _)| figures)
            .collect(),
    )
}

/// [`evaluate_model`] with every row's position errors at 1..4 s per sample (in the order
/// of `indices`), for paired comparisons ([`paired_bootstrap`]).
pub fn evaluate_model_per_sample(
    predictor: &crate::model::Predictor,
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    step_s: f64,
    heads: bool,
) -> Result<Vec<PerSample>, crate::model::ModelError> {
    let variant = predictor.config.variant;
    let steps = set.future_steps;
    let heading = variant.dims() == 3;
    let locations = predictor.config.method.num_locations;
    let multimodal = variant.uses_maneuvers();
    let (mut main, mut map) = if variant.uses_anchors() {
        (
            Accumulator::new("3D-A-W", steps, step_s, heading),
            Some(Accumulator::new("3D-A-P", steps, step_s, heading)),
        )
    } else {
        (
            Accumulator::new(variant.name(), steps, step_s, heading),
            None,
        )
    };
    let true_mode_name = match variant {
        v if v.uses_anchors() => "3D-A-T".to_string(),
        v => format!("{}-T", v.name()),
    };
    let mut true_mode =
        multimodal.then(|| Accumulator::new(&true_mode_name, steps, step_s, heading));
    // (true acceleration, true location) substituted into the mixture mean.
    let mut given = (multimodal && heads).then(|| {
        (
            main.empty_like(&format!("{}a", main.name)),
            main.empty_like(&format!("{}l", main.name)),
        )
    });
    for chunk in indices.chunks(256) {
        let batch = crate::dataset::make_batch(set, chunk, predictor.device())?;
        let prediction = predictor.predict(&batch)?;
        for (b, &i) in chunk.iter().enumerate() {
            let (truth, mask) = truth_of(set, i);
            let modes: Vec<Vec<[f32; 3]>> = (0..prediction.modes)
                .map(|k| (0..steps).map(|s| prediction.point(b, k, s)).collect())
                .collect();
            let mixture = prediction.mixture_mean(b);
            main.add(
                &mixture,
                if multimodal { &modes } else { &[] },
                &truth,
                &mask,
            );
            let nll = mixture_nll(&prediction, b, &truth, &mask);
            main.add_nll(nll);
            if multimodal {
                let chosen = prediction.map_maneuver(b).unwrap_or(Mode {
                    location: 0,
                    acceleration: 0,
                });
                let right = (
                    chosen.location == usize::from(set.location[i]),
                    chosen.acceleration == usize::from(set.acceleration[i]),
                );
                main.add_maneuver(right.0, right.1);
                if let Some((with_acceleration, with_location)) = &mut given {
                    let (l, a) = (
                        usize::from(set.location[i]),
                        usize::from(set.acceleration[i]),
                    );
                    with_acceleration.add(
                        &prediction.mixture_mean_given(b, None, Some(a)),
                        &modes,
                        &truth,
                        &mask,
                    );
                    with_location.add(
                        &prediction.mixture_mean_given(b, Some(l), None),
                        &modes,
                        &truth,
                        &mask,
                    );
                }
                if let Some(true_mode) = &mut true_mode {
                    let k = Mode {
                        location: usize::from(set.location[i]),
                        acceleration: usize::from(set.acceleration[i]),
                    }
                    .index(locations);
                    true_mode.add(&modes[k], &modes, &truth, &mask);
                }
                if let Some(map) = &mut map {
                    map.add(
                        &modes[prediction.map_mode(b, locations)],
                        &modes,
                        &truth,
                        &mask,
                    );
                    map.add_nll(nll);
                    map.add_maneuver(right.0, right.1);
                }
            }
        }
    }
    let mut rows: Vec<Accumulator> = map.into_iter().chain(std::iter::once(main)).collect();
    rows.extend(true_mode);
    if let Some((with_acceleration, with_location)) = given {
        rows.push(with_acceleration);
        rows.push(with_location);
    }
    Ok(rows
        .into_iter()
        .map(|row| (row.figures(), row.errors_at_m))
        .collect())
}

/// Figures of a physics baseline on the samples `indices`.
pub fn evaluate_baseline(
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    baseline: crate::model::Baseline,
    step_s: f64,
) -> Figures {
    evaluate_baseline_per_sample(set, indices, baseline, step_s).0
}

/// [`evaluate_baseline`] with the position errors at 1..4 s per sample.
pub fn evaluate_baseline_per_sample(
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    baseline: crate::model::Baseline,
    step_s: f64,
) -> PerSample {
    let mut acc = Accumulator::new(baseline.name(), set.future_steps, step_s, true);
    for &i in indices {
        let (truth, mask) = truth_of(set, i);
        acc.add(
            &crate::model::baseline_future(set, i, baseline),
            &[],
            &truth,
            &mask,
        );
    }
    (acc.figures(), acc.errors_at_m)
}

/// The evaluation table as text: both conventions and the other figures.
pub fn table(rows: &[Figures]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let cell = |v: f64| {
        if v.is_finite() {
            format!("{v:.2}")
        } else {
            "-".into()
        }
    };
    let block = |out: &mut String, title: &str, values: &dyn Fn(&Figures) -> [f64; 4]| {
        let _ = writeln!(out, "{title}");
        let _ = writeln!(
            out,
            "{:<8} {:>6} {:>6} {:>6} {:>6}",
            "", "1 s", "2 s", "3 s", "4 s"
        );
        for r in rows {
            let v = values(r);
            let _ = writeln!(
                out,
                "{:<8} {:>6} {:>6} {:>6} {:>6}",
                r.name,
                cell(v[0]),
                cell(v[1]),
                cell(v[2]),
                cell(v[3])
            );
        }
    };
    block(
        &mut out,
        "RMSE (m), paper convention (mean of per-step RMSEs over steps 1-6, 7-12, 13-18, 19-25; heading term for 3-D):",
        &|r| r.rmse_paper_m,
    );
    block(
        &mut out,
        "RMSE (m), position only at exactly 1, 2, 3, 4 s:",
        &|r| r.rmse_m,
    );
    let _ = writeln!(
        out,
        "{:<8} {:>7} {:>6} {:>6} {:>7} {:>7} {:>6} {:>7} {:>6} {:>6}",
        "", "samples", "ADE", "FDE", "minADE", "minFDE", "miss", "NLL", "loc", "acc"
    );
    for r in rows {
        let opt = |v: Option<f64>, pct: bool| {
            v.map_or("-".to_string(), |v| {
                if pct {
                    format!("{:.0}%", 100.0 * v)
                } else {
                    format!("{v:.2}")
                }
            })
        };
        let _ = writeln!(
            out,
            "{:<8} {:>7} {:>6} {:>6} {:>7} {:>7} {:>6} {:>7} {:>6} {:>6}",
            r.name,
            r.samples,
            cell(r.ade_m),
            cell(r.fde_m),
            cell(r.min_ade_m),
            cell(r.min_fde_m),
            format!("{:.0}%", 100.0 * r.miss_rate),
            opt(r.nll, false),
            opt(r.location_accuracy, true),
            opt(r.acceleration_accuracy, true)
        );
    }
    out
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

    #[test]
    fn the_nll_of_a_standard_normal_at_its_mean() {
        let e = [0.0, 0.0, 0.0];
        let nll = -log_density(&e, &[1.0, 1.0, 1.0], 0.0);
        assert!((nll - 1.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
    }
}
