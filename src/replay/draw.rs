//! Drawing a replay: the road users of a frame with their histories, and the predictions of
//! a frame (mixture mean, truth, the most probable modes with their anchors and 1- and
//! 2-sigma ellipses at 1..4 s, the baseline).

use super::case::Measured;
use crate::dataset::SampleSet;
use crate::metrics::Figures;
use crate::model::{Prediction, Predictor};
use crate::round::Recording;
use crate::viz::{self, AgentBox, VizError};

fn world(pose: [f64; 3], p: [f32; 3]) -> [f64; 2] {
    [pose[0] + f64::from(p[0]), pose[1] + f64::from(p[1])]
}

/// Steps (0-based) whose ellipses are drawn: 1, 2, 3 and 4 s at 0.16 s per step.
const ELLIPSE_STEPS: [usize; 4] = [5, 11, 18, 24];

/// The predictions of one frame, gathered to be logged as one batch per entity.
#[derive(Default)]
pub(crate) struct Drawing {
    means: Vec<Vec<[f64; 2]>>,
    truths: Vec<Vec<[f64; 2]>>,
    baselines: Vec<Vec<[f64; 2]>>,
    modes: Vec<Vec<[f64; 2]>>,
    mode_colors: Vec<rerun::Color>,
    mode_labels: Vec<String>,
    anchors: Vec<Vec<[f64; 2]>>,
    ellipses: Vec<Vec<[f64; 2]>>,
    ellipse_colors: Vec<rerun::Color>,
    /// The maneuver probabilities of the lowest track id predicted this frame.
    focus: Option<(u32, Vec<f32>)>,
}

impl Drawing {
    /// Adds the prediction of sample `i` (sample `b` of `prediction`), drawing its `modes`
    /// most probable modes. Returns the mixture mean and the truth in the site frame.
    #[allow(clippy::too_many_arguments)]
    pub fn add(
        &mut self,
        predictor: &Predictor,
        set: &SampleSet,
        i: usize,
        prediction: &Prediction,
        b: usize,
        measured: &Measured,
        modes: usize,
    ) -> [Vec<[f64; 2]>; 2] {
        let steps = set.future_steps;
        let locations = predictor.config.method.num_locations;
        let meta = &set.meta[i];
        let pose = meta.pose;
        let origin = [pose[0], pose[1]];
        let path = |points: &[[f32; 3]], valid: usize| -> Vec<[f64; 2]> {
            std::iter::once(origin)
                .chain(points.iter().take(valid).map(|p| world(pose, *p)))
                .collect()
        };
        let valid = measured.mask.iter().take_while(|&&m| m > 0.5).count();
        let mean = path(&measured.mixture, steps);
        let truth = path(&measured.truth, valid);
        self.means.push(mean.clone());
        self.truths.push(truth.clone());
        self.baselines.push(path(&measured.baseline, steps));
        let probabilities = prediction.probabilities(b);
        if prediction.modes > 1 && self.focus.as_ref().is_none_or(|(t, _)| meta.track_id < *t) {
            self.focus = Some((meta.track_id, probabilities.to_vec()));
        }
        let mut order: Vec<usize> = (0..prediction.modes).collect();
        order.sort_by(|x, y| probabilities[*y].total_cmp(&probabilities[*x]));
        for &m in order.iter().take(modes.max(1)) {
            let p = probabilities[m];
            let alpha = (60.0 + 195.0 * f64::from(p).sqrt()).min(255.0) as u8;
            let rgb = crate::style::location_color(Some((m % locations) as u8 + 1));
            self.modes.push(path(&measured.all_modes[m], steps));
            self.mode_colors.push(viz::color(rgb, alpha));
            self.mode_labels.push(format!("{} p={p:.2}", meta.track_id));
            if let Some(a) = &predictor.anchors {
                self.anchors.push(path(&a.trajectories[m], steps));
            }
            for &s in &ELLIPSE_STEPS {
                let s = s.min(steps - 1);
                let d = prediction.dims;
                let base = ((b * prediction.modes + m) * steps + s) * d;
                let (sx, sy) = (
                    f64::from(prediction.sigma[base]),
                    f64::from(prediction.sigma[base + 1]),
                );
                let r = f64::from(prediction.rho[(b * prediction.modes + m) * steps + s]);
                let centre = world(pose, measured.all_modes[m][s]);
                for sigmas in [1.0, 2.0] {
                    self.ellipses
                        .push(viz::ellipse(centre, sx * sx, r * sx * sy, sy * sy, sigmas));
                    self.ellipse_colors.push(viz::color(
                        rgb,
                        if sigmas == 1.0 { alpha } else { alpha / 2 },
                    ));
                }
            }
        }
        [mean, truth]
    }

    /// Clears what a frame's predictions drew (the prediction entities, the truth and the
    /// maneuver probabilities) at the current time.
    pub fn clear(rec: &rerun::RecordingStream) -> Result<(), VizError> {
        for entity in [viz::PREDICTION, viz::TRUTH, viz::MANEUVERS] {
            rec.log(entity, &rerun::Clear::recursive())
                .map_err(|e| VizError::Rerun(e.to_string()))?;
        }
        Ok(())
    }

    /// Logs the frame's predictions at the current time.
    pub fn log(self, rec: &rerun::RecordingStream) -> Result<(), VizError> {
        let n = self.means.len();
        viz::log_paths(
            rec,
            viz::MIXTURE,
            &self.means,
            &vec![viz::color([255, 255, 255], 255); n],
            0.22,
            None,
        )?;
        viz::log_paths(
            rec,
            viz::TRUTH,
            &self.truths,
            &vec![viz::color([20, 20, 20], 110); n],
            0.15,
            None,
        )?;
        viz::log_paths(
            rec,
            viz::BASELINE,
            &self.baselines,
            &vec![viz::color([200, 200, 200], 90); n],
            0.08,
            None,
        )?;
        viz::log_paths(
            rec,
            viz::MODES,
            &self.modes,
            &self.mode_colors,
            0.14,
            Some(self.mode_labels),
        )?;
        let faint = vec![viz::color([120, 120, 120], 70); self.anchors.len()];
        viz::log_paths(rec, viz::ANCHORS, &self.anchors, &faint, 0.06, None)?;
        viz::log_paths(
            rec,
            viz::ELLIPSES,
            &self.ellipses,
            &self.ellipse_colors,
            0.05,
            None,
        )?;
        if let Some((_, probabilities)) = self.focus {
            viz::log_maneuvers(rec, &probabilities)?;
        }
        Ok(())
    }
}

/// Logs the RMSE per horizon of one predictor: running over the replay so far and over this
/// frame's predictions, in both conventions.
pub(crate) fn log_rmse(
    rec: &rerun::RecordingStream,
    running: &Figures,
    frame: &Figures,
) -> Result<(), VizError> {
    let name = &running.name;
    for h in 0..4 {
        if running.rmse_m[h].is_finite() {
            viz::log_scalar(
                rec,
                &format!("{}/rmse/{name}/running/{}s", viz::METRICS, h + 1),
                running.rmse_m[h],
            )?;
        }
        if frame.rmse_m[h].is_finite() {
            viz::log_scalar(
                rec,
                &format!("{}/rmse/{name}/frame/{}s", viz::METRICS, h + 1),
                frame.rmse_m[h],
            )?;
        }
        if running.rmse_paper_m[h].is_finite() {
            viz::log_scalar(
                rec,
                &format!("{}/rmse_paper/{name}/running/{}s", viz::METRICS, h + 1),
                running.rmse_paper_m[h],
            )?;
        }
    }
    Ok(())
}

/// Boxes of every road user at a frame and the 2 s histories of the vehicles.
pub(crate) fn log_road_users(
    rec: &rerun::RecordingStream,
    recording: &Recording,
    rows: &[usize],
) -> Result<(), VizError> {
    let t = &recording.tracks;
    let agents: Vec<AgentBox> = rows
        .iter()
        .map(|&r| AgentBox {
            track_id: t.track_id[r],
            class: recording.tracks_meta[t.track_id[r] as usize].class,
            center_m: [t.x_m[r], t.y_m[r]],
            heading_deg: t.heading_deg[r],
            size_m: [t.length_m[r], t.width_m[r]],
        })
        .collect();
    viz::log_agents(rec, &agents)?;
    let mut histories = Vec::new();
    let mut colors = Vec::new();
    for &r in rows {
        let track = t.track_id[r] as usize;
        let start = recording.track_rows[track].start;
        let class = recording.tracks_meta[track].class;
        let points: Vec<[f64; 2]> = (0..=12)
            .rev()
            .filter_map(|k| r.checked_sub(4 * k).filter(|&q| q >= start))
            .map(|q| [t.x_m[q], t.y_m[q]])
            .collect();
        if points.len() > 1 {
            histories.push(points);
            colors.push(viz::color(crate::style::class_color(class), 170));
        }
    }
    viz::log_paths(rec, viz::HISTORY, &histories, &colors, 0.12, None)
}
