//! Measuring predictions: every prediction of a replay becomes a `CaseRecord` with its
//! errors, its maneuvers and its situation, and adds to the replay's figures.

use serde::Serialize;

use super::window::TrackLabels;
use crate::dataset::SampleSet;
use crate::metrics::{Accumulator, Figures, SampleErrors, mixture_nll, truth_of};
use crate::model::{Baseline, Prediction, Predictor, baseline_future};
use crate::round::{AgentClass, Recording};
use crate::site::Site;

/// One prediction of a replay, with its errors (triage ranks and groups these).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseRecord {
    /// Recording id.
    pub recording_id: u32,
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
    /// The baseline's errors.
    pub baseline_errors: SampleErrors,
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

/// The name of a predictor's main figures row: its mixture mean (3D-A-W for the anchor
/// model, whose 3D-A-P row comes first), else the variant's name.
pub(crate) fn main_figures_name(predictor: &Predictor) -> String {
    let variant = predictor.config.variant;
    match variant.uses_anchors() {
        true => "3D-A-W".to_string(),
        false => variant.name().to_string(),
    }
}

/// The figures of a replay as they accumulate, and its cases.
pub(crate) struct Measure {
    pub main: Accumulator,
    pub map: Option<Accumulator>,
    pub baseline: Accumulator,
    pub cases: Vec<CaseRecord>,
    baseline_kind: Baseline,
    locations: usize,
}

impl Measure {
    /// Empty figures for `predictor` and `baseline`.
    pub fn new(predictor: &Predictor, baseline: Baseline) -> Measure {
        let method = &predictor.config.method;
        let step_s = method.step_s();
        let steps = method.future_steps;
        let variant = predictor.config.variant;
        let heading = variant.dims() == 3;
        let main_name = main_figures_name(predictor);
        let map = variant
            .uses_anchors()
            .then(|| Accumulator::new("3D-A-P", steps, step_s, heading));
        Measure {
            main: Accumulator::new(&main_name, steps, step_s, heading),
            map,
            baseline: Accumulator::new(baseline.name(), steps, step_s, true),
            cases: Vec::new(),
            baseline_kind: baseline,
            locations: method.num_locations,
        }
    }

    /// Forgets the cases and the per-sample errors kept so far (the figures keep counting
    /// them), so that a replay's memory stays bounded by its window.
    pub fn forget_samples(&mut self) {
        self.cases.clear();
        for accumulator in [
            Some(&mut self.main),
            self.map.as_mut(),
            Some(&mut self.baseline),
        ]
        .into_iter()
        .flatten()
        {
            accumulator.forget_sample_errors();
        }
    }

    /// The figures: the predictor's (3D-A: -P, then -W) and the baseline's, last.
    pub fn figures(&self) -> Vec<Figures> {
        let mut out = Vec::new();
        if let Some(map) = &self.map {
            out.push(map.figures());
        }
        out.push(self.main.figures());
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
        let steps = set.future_steps;
        let (truth, mask) = truth_of(set, i);
        let all_modes: Vec<Vec<[f32; 3]>> = (0..prediction.modes)
            .map(|m| (0..steps).map(|s| prediction.point(b, m, s)).collect())
            .collect();
        let mixture = prediction.mixture_mean(b);
        let multimodal = prediction.modes > 1;
        let errors = self.main.add(
            &mixture,
            if multimodal { &all_modes } else { &[] },
            &truth,
            &mask,
        );
        let base = baseline_future(set, i, self.baseline_kind);
        let baseline_errors = self.baseline.add(&base, &[], &truth, &mask);
        let nll = mixture_nll(prediction, b, &truth, &mask);
        self.main.add_nll(nll);
        if let Some(map) = &mut self.map {
            map.add(
                &all_modes[prediction.map_mode(b, self.locations)],
                &all_modes,
                &truth,
                &mask,
            );
            map.add_nll(nll);
        }
        let (true_location, true_acceleration) = (set.location[i], set.acceleration[i]);
        let mut heads = None;
        if let Some(chosen) = prediction.map_maneuver(b) {
            let location = prediction.location_probabilities(b);
            let acceleration = prediction.acceleration_probabilities(b);
            let (pl, pa) = (chosen.location, chosen.acceleration);
            let right = (
                pl == usize::from(true_location),
                pa == usize::from(true_acceleration),
            );
            self.main.add_maneuver(right.0, right.1);
            if let Some(map) = &mut self.map {
                map.add_maneuver(right.0, right.1);
            }
            let p = |v: &[f32], k: usize| v.get(k).map(|&p| f64::from(p));
            heads = Some((
                pl,
                pa,
                p(location, usize::from(true_location)),
                p(acceleration, usize::from(true_acceleration)),
                p(location, pl),
                p(acceleration, pa),
            ));
        }
        let meta = &set.meta[i];
        let recording = context.recording;
        let (entry_arm, exit_arm) = context.labels.route(meta.track_id);
        self.cases.push(CaseRecord {
            recording_id: meta.recording_id,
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
            errors,
            nll,
            baseline_errors,
        });
        Measured {
            all_modes,
            mixture,
            truth,
            mask,
            baseline: base,
        }
    }
}
