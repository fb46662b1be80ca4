//! Measuring predictions: every prediction of a replay becomes a `CaseRecord` with its
//! errors, its maneuvers and its situation, and adds to the replay's figures.

use serde::Serialize;

use super::window::TrackLabels;
use crate::dataset::SampleSet;
use crate::metrics::{
    Accumulator, Diagnostics, Figures, ModelEvaluator, SampleErrors, maneuver_of, truth_of,
};
use crate::model::{Baseline, Prediction, Predictor, baseline_future};
use crate::round::{AgentClass, Recording};
use crate::site::Site;

/// One prediction of a replay, with its errors (triage ranks and groups these).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseRecord {
    /// Recording id.
    pub recording_id: u32,
    /// The recording's location id (RounD's `locationId`).
    pub location_id: u32,
    /// Track id of the ego.
    pub track_id: u32,
    /// Frame t.
    pub frame: u32,
    /// Time of frame t in the recording, s.
    pub time_s: f64,
    /// The ego's class.
    pub class: AgentClass,
    /// Zone at t.
    pub zone: u16,
    /// Location class (1..8) of the zone at t.
    pub zone_location_class: u8,
    /// The arm the ego entered from ("-" where it was not seen entering).
    pub entry_arm: String,
    /// The arm the ego left by ("-" where it was not seen leaving).
    pub exit_arm: String,
    /// True location class, 1..8 (the next location the ego enters).
    pub true_location: u8,
    /// True acceleration class index (0 constant speed, 1 slowing down, 2 speeding up).
    pub true_acceleration: u8,
    /// The location head's choice (argmax), 1..8; None for models without maneuvers.
    pub predicted_location: Option<u8>,
    /// The acceleration head's choice (argmax).
    pub predicted_acceleration: Option<u8>,
    /// Probability the location head gives the true location.
    pub true_location_probability: Option<f64>,
    /// Probability the acceleration head gives the true acceleration class.
    pub true_acceleration_probability: Option<f64>,
    /// Probability of the predicted location.
    pub predicted_location_probability: Option<f64>,
    /// Probability of the predicted acceleration class.
    pub predicted_acceleration_probability: Option<f64>,
    /// Number of neighbours pooled.
    pub neighbours: usize,
    /// Speed at t, m/s.
    pub speed_mps: f64,
    /// The predictor's errors (mixture mean, 3D-A-W for the anchor model).
    pub errors: SampleErrors,
    /// Mean negative log-likelihood of the truth under the mixture (NaN without steps).
    pub nll: f64,
    /// brier-minFDE of the mixture, m (NaN without steps).
    pub brier_min_fde_m: f64,
    /// Mahalanobis radius of the truth in the most probable mode at the steps nearest 1, 2,
    /// 3, 4 s (NaN where the truth ends earlier): inside the 1-sigma ellipse at most 1.
    pub radius_at: [f64; 4],
    /// The baseline's errors.
    pub baseline_errors: SampleErrors,
    /// The constant-velocity FDE within 4 s, whatever the baseline (the difficulty of the
    /// case, in the spirit of UniTraj's Kalman difficulty), m.
    pub cv_fde_m: f64,
}

impl CaseRecord {
    /// Whether the maneuver (location or acceleration class) was misclassified; None for
    /// models without maneuvers.
    pub fn misclassified(&self) -> Option<bool> {
        Some(
            self.predicted_location? != self.true_location
                || self.predicted_acceleration? != self.true_acceleration,
        )
    }
}

/// One measured prediction: what the drawing needs besides the case.
pub(crate) struct Measured {
    /// Every mode's mean, relative to the pose at t.
    pub all_modes: Vec<Vec<[f32; 3]>>,
    /// The mixture mean.
    pub mixture: Vec<[f32; 3]>,
    /// The true future and its mask.
    pub truth: Vec<[f32; 3]>,
    /// 1 where the truth exists.
    pub mask: Vec<f32>,
    /// The baseline's future.
    pub baseline: Vec<[f32; 3]>,
}

/// Where a window's samples come from.
pub(crate) struct Context<'a> {
    /// The window.
    pub recording: &'a Recording,
    /// Whole-track labels and routes.
    pub labels: &'a TrackLabels,
    /// The site.
    pub site: &'a Site,
}

/// The figures of a replay as they accumulate, and its cases.
pub(crate) struct Measure {
    pub model: ModelEvaluator,
    pub baseline: Accumulator,
    pub cases: Vec<CaseRecord>,
    baseline_kind: Baseline,
}

impl Measure {
    /// Empty figures for `predictor` and `baseline`.
    pub fn new(predictor: &Predictor, baseline: Baseline) -> Measure {
        let method = &predictor.config.method;
        let model = ModelEvaluator::new(predictor, Diagnostics::default());
        Measure {
            baseline: Accumulator::new(baseline.name(), method.future_steps, method.step_s(), true),
            model,
            cases: Vec::new(),
            baseline_kind: baseline,
        }
    }

    /// Forgets the cases and the per-sample errors kept so far (the figures keep counting
    /// them), so that a replay's memory stays bounded by its window.
    pub fn forget_samples(&mut self) {
        self.cases.clear();
        self.model.forget_sample_errors();
        self.baseline.forget_sample_errors();
    }

    /// The figures: the predictor's (3D-A: -P, then -W) and the baseline's, last.
    pub fn figures(&self) -> Vec<Figures> {
        let mut out = self.model.figures();
        out.push(self.baseline.figures());
        out
    }

    /// Measures sample `i` of `set`, predicted as sample `b` of `prediction`, and keeps its
    /// case.
    pub fn add(
        &mut self,
        context: &Context,
        set: &SampleSet,
        i: usize,
        prediction: &Prediction,
        b: usize,
    ) -> Measured {
        let (truth, mask) = truth_of(set, i);
        let maneuver = maneuver_of(set, i);
        let sample = self.model.add(prediction, b, &truth, &mask, maneuver);
        let base = baseline_future(set, i, self.baseline_kind);
        let baseline_errors = self.baseline.add(&base, &[], &truth, &mask);
        let cv_fde_m = match self.baseline_kind {
            Baseline::Cv => baseline_errors.fde_m,
            _ => cv_fde(set, i, &truth, &mask),
        };
        let (true_location, true_acceleration) = (set.location[i], set.acceleration[i]);
        let heads = sample.chosen.map(|chosen| {
            let location = prediction.location_probabilities(b);
            let acceleration = prediction.acceleration_probabilities(b);
            let (pl, pa) = (chosen.location, chosen.acceleration);
            let p = |v: &[f32], k: usize| v.get(k).map(|&p| f64::from(p));
            (
                pl,
                pa,
                p(location, usize::from(true_location)),
                p(acceleration, usize::from(true_acceleration)),
                p(location, pl),
                p(acceleration, pa),
            )
        });
        let meta = &set.meta[i];
        let recording = context.recording;
        let (entry_arm, exit_arm) = context.labels.route(meta.track_id);
        self.cases.push(CaseRecord {
            recording_id: meta.recording_id,
            location_id: recording.meta.location_id,
            track_id: meta.track_id,
            frame: meta.frame,
            time_s: f64::from(meta.frame) / recording.meta.frame_rate_hz,
            class: recording.tracks_meta[meta.track_id as usize].class,
            zone: meta.zone,
            zone_location_class: context.site.location_class(meta.zone).unwrap_or(0),
            entry_arm,
            exit_arm,
            true_location: true_location + 1,
            true_acceleration,
            predicted_location: heads.map(|h| h.0 as u8 + 1),
            predicted_acceleration: heads.map(|h| h.1 as u8),
            true_location_probability: heads.and_then(|h| h.2),
            true_acceleration_probability: heads.and_then(|h| h.3),
            predicted_location_probability: heads.and_then(|h| h.4),
            predicted_acceleration_probability: heads.and_then(|h| h.5),
            neighbours: set.neighbours(i).len(),
            speed_mps: meta.speed_mps,
            errors: sample.errors,
            nll: sample.nll,
            brier_min_fde_m: sample.brier_min_fde_m,
            radius_at: sample.calibration.radius_at,
            baseline_errors,
            cv_fde_m,
        });
        Measured {
            all_modes: sample.all_modes,
            mixture: sample.mixture,
            truth,
            mask,
            baseline: base,
        }
    }
}

/// The constant-velocity FDE of sample `i`: its displacement at the last step the truth has
/// (NaN without one).
fn cv_fde(set: &SampleSet, i: usize, truth: &[[f32; 3]], mask: &[f32]) -> f64 {
    let valid = mask.iter().take_while(|&&m| m > 0.5).count();
    let Some(last) = valid.checked_sub(1) else {
        return f64::NAN;
    };
    let cv = baseline_future(set, i, Baseline::Cv);
    f64::from(cv[last][0] - truth[last][0]).hypot(f64::from(cv[last][1] - truth[last][1]))
}
