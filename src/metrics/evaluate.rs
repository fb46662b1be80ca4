//! One evaluator of a trained model: `eval`, `train`'s test figures, `replay` and `triage`
//! all measure a prediction through [`ModelEvaluator::add`], so every command reports the
//! same figures for the same samples.

use super::accumulator::{Accumulator, Figures, PerSample, SampleErrors};
use super::calibration::{SampleCalibration, horizon_steps};
use super::mixture::{brier_min_fde, mixture_nll, sample_calibration};
use crate::config::Mode;
use crate::model::{Prediction, Predictor};

/// The diagnostic rows an evaluation adds for models with maneuvers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Diagnostics {
    /// -T: the mode of the true maneuver (what perfect maneuver heads would give).
    pub true_mode: bool,
    /// name + `a` and name + `l`: the mixture mean with the true acceleration class, or the
    /// true location, in place of that head's probabilities.
    pub heads: bool,
}

/// What the evaluation of one sample gives besides the figures it adds to.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSample {
    /// The errors of the main row (the mixture mean; 3D-A-W for the anchor model).
    pub errors: SampleErrors,
    /// Mean negative log-likelihood of the truth under the mixture (NaN without steps).
    pub nll: f64,
    /// brier-minFDE, m (NaN without steps).
    pub brier_min_fde_m: f64,
    /// Where the truth falls in the most probable mode.
    pub calibration: SampleCalibration,
    /// The heads' choice (None without maneuvers).
    pub chosen: Option<Mode>,
    /// Every mode's mean, relative to the pose at t.
    pub all_modes: Vec<Vec<[f32; 3]>>,
    /// The mixture mean.
    pub mixture: Vec<[f32; 3]>,
}

/// The name of a predictor's main figures row: its mixture mean (3D-A-W for the anchor
/// model, whose 3D-A-P row comes first), else the variant's name.
pub fn main_row_name(predictor: &Predictor) -> String {
    let variant = predictor.config.variant;
    match variant.uses_anchors() {
        true => "3D-A-W".to_string(),
        false => variant.name().to_string(),
    }
}

/// The figures of one trained model as samples are added: its mean's row (for 3D-A two:
/// the most probable mode, -P, and the mixture mean, -W), and the [`Diagnostics`] asked for.
#[derive(Debug, Clone)]
pub struct ModelEvaluator {
    main: Accumulator,
    map: Option<Accumulator>,
    true_mode: Option<Accumulator>,
    given: Option<(Accumulator, Accumulator)>,
    locations: usize,
    horizon_steps: [usize; 4],
}

impl ModelEvaluator {
    /// An empty evaluator of `predictor` with the `diagnostics` rows (models with maneuvers
    /// only).
    pub fn new(predictor: &Predictor, diagnostics: Diagnostics) -> ModelEvaluator {
        let variant = predictor.config.variant;
        let method = &predictor.config.method;
        let (steps, step_s) = (method.future_steps, method.step_s());
        let heading = variant.dims() == 3;
        let main = Accumulator::new(&main_row_name(predictor), steps, step_s, heading);
        let map = variant.uses_anchors().then(|| main.empty_like("3D-A-P"));
        let multimodal = variant.uses_maneuvers();
        let true_mode = (multimodal && diagnostics.true_mode).then(|| {
            main.empty_like(&match variant.uses_anchors() {
                true => "3D-A-T".to_string(),
                false => format!("{}-T", variant.name()),
            })
        });
        let given = (multimodal && diagnostics.heads).then(|| {
            (
                main.empty_like(&format!("{}a", main.name())),
                main.empty_like(&format!("{}l", main.name())),
            )
        });
        ModelEvaluator {
            main,
            map,
            true_mode,
            given,
            locations: method.num_locations,
            horizon_steps: horizon_steps(steps, step_s),
        }
    }

    /// Names every row `<prefix> <row>` (a model's rows beside another model's).
    pub fn prefix_rows(&mut self, prefix: &str) {
        let rows = std::iter::once(&mut self.main)
            .chain(self.map.as_mut())
            .chain(self.true_mode.as_mut())
            .chain(self.given.iter_mut().flat_map(|(a, l)| [a, l]));
        for row in rows {
            let name = format!("{prefix} {}", row.name());
            row.rename(name);
        }
    }

    /// Adds how legible the choice of the sample just added was: whether its location head
    /// (`chosen`, from [`ModelEvaluator::add`]) named the true location `choice_lead_s` before
    /// the vehicle leaves its exit sector (NaN: not in one).
    pub fn add_choice_lead(&mut self, chosen: Option<Mode>, truth: Mode, choice_lead_s: f64) {
        let Some(chosen) = chosen else { return };
        for row in std::iter::once(&mut self.main).chain(self.map.as_mut()) {
            row.add_legibility(chosen.location == truth.location, choice_lead_s);
        }
    }

    /// The main row's accumulator (the mixture mean).
    pub fn main(&self) -> &Accumulator {
        &self.main
    }

    /// Adds sample `b` of `prediction`, whose true future is `truth` (valid where `mask`) and
    /// whose true maneuver is `maneuver`.
    pub fn add(
        &mut self,
        prediction: &Prediction,
        b: usize,
        truth: &[[f32; 3]],
        mask: &[f32],
        maneuver: Mode,
    ) -> ModelSample {
        let steps = prediction.steps;
        let all_modes: Vec<Vec<[f32; 3]>> = (0..prediction.modes)
            .map(|k| (0..steps).map(|s| prediction.point(b, k, s)).collect())
            .collect();
        let mixture = prediction.mixture_mean(b);
        let multimodal = prediction.modes > 1;
        let errors = self.main.add(
            &mixture,
            if multimodal { &all_modes } else { &[] },
            truth,
            mask,
        );
        let nll = mixture_nll(prediction, b, truth, mask);
        let brier = brier_min_fde(prediction, b, truth, mask);
        let map_mode = prediction.map_mode(b, self.locations);
        let calibration =
            sample_calibration(prediction, b, map_mode, truth, mask, self.horizon_steps);
        let truth_classes = (maneuver.location, maneuver.acceleration);
        let chosen = prediction.map_maneuver(b);
        let right = chosen.map(|c| {
            (
                c.location == maneuver.location,
                c.acceleration == maneuver.acceleration,
            )
        });
        for row in std::iter::once(&mut self.main).chain(self.map.as_mut()) {
            row.add_nll(nll);
            row.add_brier_min_fde(brier);
            row.add_calibration(&calibration, truth_classes, self.locations);
            if let Some((location, acceleration)) = right {
                row.add_maneuver(location, acceleration);
            }
        }
        if let Some(map) = &mut self.map {
            map.add(&all_modes[map_mode], &all_modes, truth, mask);
        }
        if let Some(true_mode) = &mut self.true_mode {
            let k = maneuver.index(self.locations);
            true_mode.add(&all_modes[k], &all_modes, truth, mask);
        }
        if let Some((with_acceleration, with_location)) = &mut self.given {
            with_acceleration.add(
                &prediction.mixture_mean_given(b, None, Some(maneuver.acceleration)),
                &all_modes,
                truth,
                mask,
            );
            with_location.add(
                &prediction.mixture_mean_given(b, Some(maneuver.location), None),
                &all_modes,
                truth,
                mask,
            );
        }
        ModelSample {
            errors,
            nll,
            brier_min_fde_m: brier,
            calibration,
            chosen,
            all_modes,
            mixture,
        }
    }

    fn rows(&self) -> impl Iterator<Item = &Accumulator> {
        self.map
            .iter()
            .chain(std::iter::once(&self.main))
            .chain(&self.true_mode)
            .chain(self.given.iter().flat_map(|(a, l)| [a, l]))
    }

    /// The figures: (3D-A-P,) the main row, then the diagnostics (-T, a, l).
    pub fn figures(&self) -> Vec<Figures> {
        self.rows().map(Accumulator::figures).collect()
    }

    /// The figures with every row's position errors at 1..4 s per sample.
    pub fn per_sample(&self) -> Vec<PerSample> {
        self.rows()
            .map(|row| (row.figures(), row.errors_at_m().to_vec()))
            .collect()
    }

    /// Forgets the per-sample errors kept so far (the figures keep counting them).
    pub fn forget_sample_errors(&mut self) {
        self.main.forget_sample_errors();
        for row in self.map.iter_mut().chain(&mut self.true_mode) {
            row.forget_sample_errors();
        }
        if let Some((a, l)) = &mut self.given {
            a.forget_sample_errors();
            l.forget_sample_errors();
        }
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

/// The true maneuver of sample `i` of a set.
pub fn maneuver_of(set: &crate::dataset::SampleSet, i: usize) -> Mode {
    Mode {
        location: usize::from(set.location[i]),
        acceleration: usize::from(set.acceleration[i]),
    }
}

/// Figures of a trained model on the samples `indices`: its mean's (for 3D-A two rows: the
/// most probable mode, -P, and the mixture mean, -W), and for the variants with maneuvers
/// one more, -T: the mode of the true maneuver, what the mixture would give with perfect
/// maneuver heads (a diagnostic that separates classification from regression error).
/// With `heads`, two more for those variants: the mixture mean with the true acceleration
/// class and the location head's probabilities (name + `a`), and with the true location and
/// the acceleration head's (name + `l`): which head costs what.
pub fn evaluate_model(
    predictor: &Predictor,
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    heads: bool,
) -> Result<Vec<Figures>, crate::model::ModelError> {
    Ok(evaluator_over(predictor, set, indices, heads)?.figures())
}

/// [`evaluate_model`] with every row's position errors at 1..4 s per sample (in the order
/// of `indices`), for paired comparisons ([`super::paired_bootstrap`]).
pub fn evaluate_model_per_sample(
    predictor: &Predictor,
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    heads: bool,
) -> Result<Vec<PerSample>, crate::model::ModelError> {
    Ok(evaluator_over(predictor, set, indices, heads)?.per_sample())
}

fn evaluator_over(
    predictor: &Predictor,
    set: &crate::dataset::SampleSet,
    indices: &[usize],
    heads: bool,
) -> Result<ModelEvaluator, crate::model::ModelError> {
    let diagnostics = Diagnostics {
        true_mode: true,
        heads,
    };
    let mut evaluator = ModelEvaluator::new(predictor, diagnostics);
    for chunk in indices.chunks(256) {
        let batch = crate::dataset::make_batch(set, chunk, predictor.device())?;
        let prediction = predictor.predict(&batch)?;
        for (b, &i) in chunk.iter().enumerate() {
            let (truth, mask) = truth_of(set, i);
            let maneuver = maneuver_of(set, i);
            let sample = evaluator.add(&prediction, b, &truth, &mask, maneuver);
            let lead = set.choice_lead_s.get(i).map_or(f64::NAN, |&s| f64::from(s));
            evaluator.add_choice_lead(sample.chosen, maneuver, lead);
        }
    }
    Ok(evaluator)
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
    (acc.figures(), acc.errors_at_m().to_vec())
}
