//! Drawing a replay: the road users of a frame with their histories, and the predictions of
//! a frame (mixture mean, truth, the most probable modes with their anchors and 1- and
//! 2-sigma ellipses at 1..4 s, the baseline), gathered per ego in the site frame so that the
//! Rerun recording and the review MCAP draw the same strokes.

use super::case::Measured;
use crate::dataset::SampleSet;
use crate::metrics::Figures;
use crate::model::{Prediction, Predictor};
use crate::round::Recording;
use crate::style::Rgb;
use crate::viz::{self, AgentBox, VizError};

fn world(pose: [f64; 3], p: [f32; 3]) -> [f64; 2] {
    [pose[0] + f64::from(p[0]), pose[1] + f64::from(p[1])]
}

/// How one kind of stroke looks: colour, opacity and half width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pen {
    /// Colour.
    pub rgb: Rgb,
    /// Opacity, 0..=255.
    pub alpha: u8,
    /// Half the line width, m.
    pub radius_m: f32,
}

/// The mixture mean.
pub(crate) const MEAN_PEN: Pen = Pen {
    rgb: [255, 255, 255],
    alpha: 255,
    radius_m: 0.22,
};
/// The true future.
pub(crate) const TRUTH_PEN: Pen = Pen {
    rgb: [20, 20, 20],
    alpha: 110,
    radius_m: 0.15,
};
/// The baseline's prediction.
pub(crate) const BASELINE_PEN: Pen = Pen {
    rgb: [200, 200, 200],
    alpha: 90,
    radius_m: 0.08,
};
/// The anchors of the drawn modes.
pub(crate) const ANCHOR_PEN: Pen = Pen {
    rgb: [120, 120, 120],
    alpha: 70,
    radius_m: 0.06,
};
/// Half width of a mode's mean, m (its colour is its location class's).
pub(crate) const MODE_RADIUS_M: f32 = 0.14;
/// Half width of an ellipse, m.
pub(crate) const ELLIPSE_RADIUS_M: f32 = 0.05;

/// One drawn mode of a prediction.
#[derive(Debug, Clone)]
pub(crate) struct DrawnMode {
    /// Mode index k (acceleration * locations + location - 1).
    pub k: usize,
    /// Its probability.
    pub probability: f32,
    /// Its location class's colour and its opacity (from the probability).
    pub pen: Pen,
    /// Its mean from the pose at t, site frame.
    pub path: Vec<[f64; 2]>,
    /// Its anchor from the pose at t, site frame (anchor models).
    pub anchor: Option<Vec<[f64; 2]>>,
    /// The 1- and 2-sigma ellipses at 1, 2, 3 and 4 s (closed polylines), with their pens.
    pub ellipses: Vec<(Vec<[f64; 2]>, Pen)>,
}

/// What one ego's prediction draws.
#[derive(Debug, Clone)]
pub(crate) struct EgoDrawing {
    /// The ego.
    pub track_id: u32,
    /// The mixture mean from the pose at t.
    pub mean: Vec<[f64; 2]>,
    /// The true future from the pose at t (as far as it is known).
    pub truth: Vec<[f64; 2]>,
    /// The baseline's prediction from the pose at t.
    pub baseline: Vec<[f64; 2]>,
    /// The most probable modes, most probable first.
    pub modes: Vec<DrawnMode>,
    /// Every mode's probability (k = acceleration * locations + location - 1).
    pub probabilities: Vec<f32>,
}

/// The predictions of one model at one frame, one [`EgoDrawing`] per ego.
pub(crate) struct Drawing {
    /// The model's name (its entity tree, `world/predictions/<model>`).
    pub model: String,
    /// How its mixture means look (white, or the model's colour beside other models).
    pub mean_pen: Pen,
    /// The egos predicted at the frame, in the order they were added.
    pub egos: Vec<EgoDrawing>,
}

/// The pen of model `index`'s mixture means among `models` models: white alone, else the
/// model's series colour.
pub(crate) fn mean_pen(index: usize, models: usize) -> Pen {
    match models {
        1 => MEAN_PEN,
        _ => Pen {
            rgb: model_color(index),
            ..MEAN_PEN
        },
    }
}

/// The colour of model `index` (its maneuver bars, its means beside other models).
pub(crate) fn model_color(index: usize) -> Rgb {
    crate::style::SERIES_COLORS[index % crate::style::SERIES_COLORS.len()]
}

impl Drawing {
    /// No predictions yet, of `model` drawn with `mean_pen`.
    pub fn new(model: &str, mean_pen: Pen) -> Drawing {
        Drawing {
            model: model.to_string(),
            mean_pen,
            egos: Vec::new(),
        }
    }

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
        // The ellipses at the steps whose coverage the figures report (nearest 1..4 s).
        let ellipse_steps =
            crate::metrics::calibration::horizon_steps(steps, predictor.config.method.step_s());
        let probabilities = prediction.probabilities(b);
        let mut order: Vec<usize> = (0..prediction.modes).collect();
        order.sort_by(|x, y| probabilities[*y].total_cmp(&probabilities[*x]));
        let drawn = order
            .iter()
            .take(modes.max(1))
            .map(|&m| {
                let p = probabilities[m];
                let alpha = (60.0 + 195.0 * f64::from(p).sqrt()).min(255.0) as u8;
                let mode = crate::config::Mode::of(m, locations);
                let rgb = crate::style::location_color(Some(mode.location_class()));
                let pen = Pen {
                    rgb,
                    alpha,
                    radius_m: MODE_RADIUS_M,
                };
                let mut ellipses = Vec::with_capacity(2 * ellipse_steps.len());
                for s in ellipse_steps.map(|s| s - 1) {
                    let d = prediction.dims;
                    let base = ((b * prediction.modes + m) * steps + s) * d;
                    let (sx, sy) = (
                        f64::from(prediction.sigma[base]),
                        f64::from(prediction.sigma[base + 1]),
                    );
                    let r = f64::from(prediction.rho[(b * prediction.modes + m) * steps + s]);
                    let centre = world(pose, measured.all_modes[m][s]);
                    for sigmas in [1.0, 2.0] {
                        let alpha = if sigmas == 1.0 { alpha } else { alpha / 2 };
                        ellipses.push((
                            viz::ellipse(centre, sx * sx, r * sx * sy, sy * sy, sigmas),
                            Pen {
                                rgb,
                                alpha,
                                radius_m: ELLIPSE_RADIUS_M,
                            },
                        ));
                    }
                }
                DrawnMode {
                    k: m,
                    probability: p,
                    pen,
                    path: path(&measured.all_modes[m], steps),
                    anchor: predictor
                        .anchors
                        .as_ref()
                        .map(|a| path(&a.trajectories[m], steps)),
                    ellipses,
                }
            })
            .collect();
        let mean = path(&measured.mixture, steps);
        let truth = path(&measured.truth, valid);
        self.egos.push(EgoDrawing {
            track_id: meta.track_id,
            mean: mean.clone(),
            truth: truth.clone(),
            baseline: path(&measured.baseline, steps),
            modes: drawn,
            probabilities: probabilities.to_vec(),
        });
        [mean, truth]
    }

    /// The ego whose maneuver probabilities are shown: the lowest track id predicted (only
    /// models with maneuvers have them).
    pub fn focus(&self) -> Option<&EgoDrawing> {
        self.egos
            .iter()
            .filter(|e| e.probabilities.len() > 1)
            .min_by_key(|e| e.track_id)
    }

    /// Logs the frame's predictions at the current time, each as its own entity in the
    /// model's tree, and the focused ego's maneuver probabilities in the model's colour
    /// (`colour`).
    pub fn log(&self, rec: &rerun::RecordingStream, colour: Rgb) -> Result<(), VizError> {
        for ego in &self.egos {
            log_ego(rec, &self.model, self.mean_pen, ego)?;
        }
        if let Some(focus) = self.focus() {
            viz::log_maneuvers(rec, &self.model, colour, &focus.probabilities)?;
        }
        Ok(())
    }
}

fn pen_color(pen: Pen) -> rerun::Color {
    viz::color(pen.rgb, pen.alpha)
}

/// Logs what one ego's prediction by `model` draws as one entity,
/// `world/predictions/<model>/<id>` (one log call per ego keeps an entity per road user
/// affordable): the truth, the baseline, the anchors, the ellipses, the modes (labelled with
/// their probabilities) and the mixture mean on top, with `mean_pen`.
fn log_ego(
    rec: &rerun::RecordingStream,
    model: &str,
    mean_pen: Pen,
    ego: &EgoDrawing,
) -> Result<(), VizError> {
    let strokes = ego.strokes(mean_pen);
    viz::log_strokes(
        rec,
        &viz::prediction_entity(model, ego.track_id),
        &strokes.iter().map(|(path, _, _)| *path).collect::<Vec<_>>(),
        &strokes
            .iter()
            .map(|(_, p, _)| (pen_color(*p), p.radius_m))
            .collect::<Vec<_>>(),
        strokes.iter().map(|(_, _, label)| label.clone()).collect(),
    )
}

/// A stroke of a drawing: its points (site frame), its pen and its label.
pub(crate) type Stroke<'a> = (&'a [[f64; 2]], Pen, String);

impl EgoDrawing {
    /// What the ego's prediction draws, in drawing order, with its pens and labels: the
    /// truth, the baseline, the anchors, the ellipses, the modes (labelled with their
    /// probabilities) and the mixture mean on top, with `mean_pen` (Rerun and the video draw
    /// the same).
    pub fn strokes(&self, mean_pen: Pen) -> Vec<Stroke<'_>> {
        let id = self.track_id;
        let mut out: Vec<Stroke> = vec![
            (&self.truth, TRUTH_PEN, String::new()),
            (&self.baseline, BASELINE_PEN, String::new()),
        ];
        for mode in &self.modes {
            if let Some(anchor) = &mode.anchor {
                out.push((anchor, ANCHOR_PEN, String::new()));
            }
            for (ellipse, pen) in &mode.ellipses {
                out.push((ellipse, *pen, String::new()));
            }
        }
        for mode in &self.modes {
            out.push((
                &mode.path,
                mode.pen,
                format!("{id} p={:.2}", mode.probability),
            ));
        }
        out.push((&self.mean, mean_pen, String::new()));
        out
    }
}

/// Clears `model`'s drawn prediction of each of `egos` at the current time.
pub(crate) fn clear_predictions(
    rec: &rerun::RecordingStream,
    model: &str,
    egos: impl IntoIterator<Item = u32>,
) -> Result<(), VizError> {
    for id in egos {
        viz::clear(rec, &viz::prediction_entity(model, id))?;
    }
    Ok(())
}

/// Logs the RMSE per horizon of one predictor: running over the replay so far and over this
/// frame's predictions, in both conventions.
pub(crate) fn log_rmse(
    rec: &rerun::RecordingStream,
    running: &Figures,
    frame: &Figures,
) -> Result<(), VizError> {
    let name = viz::entity_part(&running.name);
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

/// Logs the running shares of truths inside the most probable mode's 1- and 2-sigma
/// ellipses per horizon (`coverage/<model>/inside_1_sigma/<h>s`), where the figures have
/// them.
pub(crate) fn log_coverage(
    rec: &rerun::RecordingStream,
    running: &Figures,
) -> Result<(), VizError> {
    let Some(coverage) = &running.coverage else {
        return Ok(());
    };
    let name = viz::entity_part(&running.name);
    for (h, at) in coverage.horizons.iter().enumerate() {
        for (sigmas, share) in [(1, at.inside_1_sigma), (2, at.inside_2_sigma)] {
            if share.is_finite() {
                viz::log_scalar(
                    rec,
                    &format!("{}/{name}/inside_{sigmas}_sigma/{}s", viz::COVERAGE, h + 1),
                    share,
                )?;
            }
        }
    }
    Ok(())
}

/// Logs the reliability diagram of the models' main rows (over every step), those that have
/// one.
pub(crate) fn log_reliability(
    rec: &rerun::RecordingStream,
    rows: &[Figures],
) -> Result<(), VizError> {
    let with: Vec<(&Figures, &crate::metrics::Coverage)> = rows
        .iter()
        .filter_map(|f| Some((f, f.coverage.as_ref()?)))
        .collect();
    let Some((_, first)) = with.first() else {
        return Ok(());
    };
    let series: Vec<(String, Vec<f64>)> = with
        .iter()
        .map(|(f, c)| (f.name.clone(), c.reliability_all_steps.clone()))
        .collect();
    viz::log_reliability(rec, &first.levels, &series)
}

/// Frames between two points of a drawn history.
const HISTORY_STRIDE_FRAMES: usize = 4;
/// Points of a drawn history before the current one (2 s at 25 Hz).
const HISTORY_STEPS: usize = 12;

/// The 2 s history of the road user at `row`: every 4th frame back to 12 steps, oldest first.
pub(crate) fn history(recording: &Recording, row: usize) -> Vec<[f64; 2]> {
    let t = &recording.tracks;
    let start = recording.track_rows[t.track_id[row] as usize].start;
    (0..=HISTORY_STEPS)
        .rev()
        .filter_map(|k| {
            row.checked_sub(HISTORY_STRIDE_FRAMES * k)
                .filter(|&q| q >= start)
        })
        .map(|q| [t.x_m[q], t.y_m[q]])
        .collect()
}

/// Logs every road user of a frame as its own entity (`world/agents/<id>`: its box and its
/// 2 s history), and clears the road users of the previous frame's `previous` rows
/// that are gone (with everything drawn below them). Returns the track ids cleared.
pub(crate) fn log_road_users(
    rec: &rerun::RecordingStream,
    recording: &Recording,
    rows: &[usize],
    previous: &[usize],
) -> Result<Vec<u32>, VizError> {
    let t = &recording.tracks;
    let mut gone = Vec::new();
    for &r in previous {
        let id = t.track_id[r];
        if !rows.iter().any(|&q| t.track_id[q] == id) {
            viz::clear(rec, &viz::agent_entity(id))?;
            gone.push(id);
        }
    }
    for &r in rows {
        let id = t.track_id[r];
        let class = recording.tracks_meta[id as usize].class;
        // Drawn at the previous frame with its history (two points or more): its style is
        // logged already.
        let start = recording.track_rows[id as usize].start;
        let styled =
            r > start + HISTORY_STRIDE_FRAMES && previous.iter().any(|&q| t.track_id[q] == id);
        viz::log_agent(
            rec,
            &AgentBox {
                track_id: id,
                class,
                center_m: [t.x_m[r], t.y_m[r]],
                heading_deg: t.heading_deg[r],
                size_m: [t.length_m[r], t.width_m[r]],
            },
            &history(recording, r),
            styled,
        )?;
    }
    Ok(gone)
}
