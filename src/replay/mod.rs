//! Replay: an MCAP recording through the predictor into a Rerun recording, window by window
//! (memory bounded by the window the predictor needs, not by the recording's length), with
//! the per-horizon RMSE of the predictor and a physics baseline.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::bag::{Bag, BagError};
use crate::dataset::{SampleSet, samples};
use crate::metrics::{Accumulator, Figures, SampleErrors, table, truth_of};
use crate::model::{Baseline, ModelError, Prediction, Predictor, baseline_future};
use crate::round::{Recording, TrackMeta, Tracks};
use crate::site::Site;
use crate::viz::{self, AgentBox, VizError};

/// Frames read before a window so that every sample in it has its 2 s of history.
const HISTORY_MARGIN_FRAMES: u32 = 52;

/// What a reviewer can ask of a replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// Only frames first..=last.
    pub frames: Option<(u32, u32)>,
    /// Only these egos (all road users are still drawn).
    pub tracks: Option<Vec<u32>>,
    /// Modes drawn per prediction.
    pub modes: usize,
    /// Predict every this many frames (a multiple of the method's downsampling, 4).
    pub rate_frames: u32,
    /// The baseline to compare with.
    pub baseline: Baseline,
    /// Frames processed per window.
    pub window_frames: u32,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            frames: None,
            tracks: None,
            modes: 3,
            rate_frames: 4,
            baseline: Baseline::Cv,
            window_frames: 750,
        }
    }
}

/// Errors of a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Reading the MCAP failed.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The predictor failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Writing the Rerun recording failed.
    #[error(transparent)]
    Viz(#[from] VizError),
    /// The options ask for something the recording does not have.
    #[error("{0}")]
    Options(String),
    /// A file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
}

/// One prediction of a replay, with its errors (triage ranks these).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseRecord {
    /// Track id of the ego.
    pub track_id: u32,
    /// Frame t.
    pub frame: u32,
    /// Zone at t.
    pub zone: u16,
    /// True location class index (0..8) and acceleration class index (0..3).
    pub true_maneuver: (u8, u8),
    /// Predicted (argmax) location and acceleration indices.
    pub predicted_maneuver: (u8, u8),
    /// Number of neighbours.
    pub neighbours: usize,
    /// Speed at t, m/s.
    pub speed_mps: f64,
    /// The predictor's errors (mixture mean).
    pub errors: SampleErrors,
    /// The baseline's errors.
    pub baseline_errors: SampleErrors,
    /// The mixture mean and the true future in the site frame (from the pose at t).
    #[serde(skip)]
    pub paths: [Vec<[f64; 2]>; 2],
}

/// What a replay measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Recording id.
    pub recording_id: u32,
    /// First and last frame replayed.
    pub frames: (u32, u32),
    /// Predictions made.
    pub predictions: usize,
    /// The predictor's figures (3D-A: -P and -W) and the baseline's, last.
    pub figures: Vec<Figures>,
    /// Every prediction with its errors.
    pub cases: Vec<CaseRecord>,
}

/// A window of the recording as a `Recording` (tracks clipped to the window's frames).
fn window_recording(
    bag: &Bag,
    tracks_meta: &[TrackMeta],
    first: u32,
    last: u32,
) -> Result<Recording, BagError> {
    let mut per_track: Vec<Vec<(u32, u32, [f64; 13])>> = vec![Vec::new(); tracks_meta.len()];
    for frame in bag.frames(Some((first, last))) {
        let frame = frame?;
        let columns = frame.float_columns();
        for (i, &track_id) in frame.track_id.iter().enumerate() {
            let id = track_id as usize;
            if id < per_track.len() {
                let values: [f64; 13] = std::array::from_fn(|c| columns[c][i]);
                per_track[id].push((frame.frame, frame.track_lifetime[i], values));
            }
        }
    }
    let mut tracks = Tracks::default();
    let mut metas = Vec::with_capacity(tracks_meta.len());
    for (meta, rows) in tracks_meta.iter().zip(&per_track) {
        let mut clipped = meta.clone();
        clipped.num_frames = rows.len() as u32;
        if let (Some(a), Some(b)) = (rows.first(), rows.last()) {
            clipped.initial_frame = a.0;
            clipped.final_frame = b.0;
        }
        for (frame, lifetime, values) in rows {
            tracks.track_id.push(meta.track_id);
            tracks.frame.push(*frame);
            tracks.track_lifetime.push(*lifetime);
            for (column, value) in tracks.float_columns_mut().into_iter().zip(values) {
                column.push(*value);
            }
        }
        metas.push(clipped);
    }
    Ok(Recording::from_parts(
        bag.recording_meta().clone(),
        metas,
        tracks,
        Vec::new(),
    ))
}

fn world(pose: [f64; 3], p: [f32; 3]) -> [f64; 2] {
    [pose[0] + f64::from(p[0]), pose[1] + f64::from(p[1])]
}

/// Replays `bag` through `predictor` into the Rerun recording `output` (written through a
/// temporary file), and writes the figures as JSON beside it.
pub fn replay(
    bag: &Bag,
    site: &Site,
    predictor: &Predictor,
    options: &ReplayOptions,
    output: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let meta = bag.recording_meta().clone();
    let method = &predictor.config.method;
    if options.rate_frames == 0 || !options.rate_frames.is_multiple_of(method.downsample as u32) {
        return Err(ReplayError::Options(format!(
            "the prediction rate must be a multiple of {} frames, found {}",
            method.downsample, options.rate_frames
        )));
    }
    let last_frame = meta.last_frame();
    let (first, last) = options.frames.unwrap_or((0, last_frame));
    if first > last || first > last_frame {
        return Err(ReplayError::Options(format!(
            "no frames in {first}..={last}: the recording has frames 0..={last_frame}"
        )));
    }
    let last = last.min(last_frame);
    let tracks_meta = bag.tracks_meta()?;
    let background = bag.background_png()?;
    let tmp = crate::round::temporary_path(output);
    let result = (|| {
        let rec = viz::create(&tmp, &format!("roundview-replay-{:02}", meta.recording_id))?;
        viz::send_blueprint(&rec)?;
        viz::log_site(&rec, site, &background)?;
        if let Some(anchors) = &predictor.anchors {
            viz::log_anchor_legend(&rec, site, anchors)?;
        }
        let parameters = format!(
            "model: {}\nframes: {first}..={last}\nprediction every {} frames\nmodes drawn: {}\nbaseline: {}\ntracks: {}",
            predictor.config.variant.name(),
            options.rate_frames,
            options.modes,
            options.baseline.name(),
            options
                .tracks
                .as_ref()
                .map_or("all".to_string(), |t| format!("{t:?}"))
        );
        rec.send_property("replay", &rerun::TextDocument::new(parameters.clone()))
            .map_err(|e| VizError::Rerun(e.to_string()))?;
        let mut state = State::new(predictor, options);
        let window = options.window_frames.max(options.rate_frames);
        let total = u64::from(last - first + 1);
        let mut w0 = first;
        while w0 <= last {
            let w1 = (w0 + window - 1).min(last);
            let recording = window_recording(
                bag,
                &tracks_meta,
                w0.saturating_sub(HISTORY_MARGIN_FRAMES),
                w1 + method.downsample as u32 * method.future_steps as u32,
            )?;
            state.window(&rec, site, predictor, &recording, w0, w1)?;
            progress(u64::from(w1 - first + 1), total);
            w0 = w1 + 1;
        }
        let figures = state.figures();
        let mut report_md = format!(
            "# Replay of recording {:02}\n\n```\n{}```\n\n## Parameters\n\n```\n{parameters}\n```\n\n## Worst cases (FDE)\n\n| track | frame | time (s) | FDE (m) | baseline FDE (m) |\n|---|---|---|---|---|\n",
            meta.recording_id,
            table(&figures)
        );
        let mut worst: Vec<&CaseRecord> = state
            .cases
            .iter()
            .filter(|c| c.errors.fde_m.is_finite())
            .collect();
        worst.sort_by(|a, b| b.errors.fde_m.total_cmp(&a.errors.fde_m));
        for (rank, case) in worst.iter().take(10).enumerate() {
            // Each worst case gets its own entity at its time: its prediction and its truth.
            let entity = format!("{}/{}", viz::WORST, rank + 1);
            viz::set_frame(&rec, case.frame, meta.frame_rate_hz);
            viz::log_paths(
                &rec,
                &entity,
                &case.paths,
                &[
                    viz::color([255, 64, 64], 255),
                    viz::color([20, 20, 20], 200),
                ],
                0.3,
                Some(vec![
                    format!("worst {}: track {} (prediction)", rank + 1, case.track_id),
                    "truth".to_string(),
                ]),
            )?;
            report_md.push_str(&format!(
                "| [{}](recording://{entity}) | {} | {:.2} | {:.2} | {:.2} |\n",
                case.track_id,
                case.frame,
                f64::from(case.frame) / meta.frame_rate_hz,
                case.errors.fde_m,
                case.baseline_errors.fde_m
            ));
        }
        viz::log_report(&rec, viz::REPORT, &report_md)?;
        rec.flush_blocking()
            .map_err(|e| VizError::Rerun(e.to_string()))?;
        drop(rec);
        Ok::<_, ReplayError>(ReplayReport {
            recording_id: meta.recording_id,
            frames: (first, last),
            predictions: state.cases.len(),
            figures,
            cases: state.cases,
        })
    })();
    match result {
        Ok(report) => {
            std::fs::rename(&tmp, output).map_err(|source| ReplayError::Io {
                path: output.to_path_buf(),
                source,
            })?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// What a replay accumulates across windows.
struct State {
    main: Accumulator,
    map: Option<Accumulator>,
    baseline: Accumulator,
    cases: Vec<CaseRecord>,
    options: ReplayOptions,
    step_s: f64,
}

impl State {
    fn new(predictor: &Predictor, options: &ReplayOptions) -> State {
        let method = &predictor.config.method;
        let step_s = method.downsample as f64 / 25.0;
        let steps = method.future_steps;
        let variant = predictor.config.variant;
        let heading = variant.dims() == 3;
        let (main_name, map) = if variant.uses_anchors() {
            (
                "3D-A-W".to_string(),
                Some(Accumulator::new("3D-A-P", steps, step_s, heading)),
            )
        } else {
            (variant.name().to_string(), None)
        };
        State {
            main: Accumulator::new(&main_name, steps, step_s, heading),
            map,
            baseline: Accumulator::new(options.baseline.name(), steps, step_s, true),
            cases: Vec::new(),
            options: options.clone(),
            step_s,
        }
    }

    fn figures(&self) -> Vec<Figures> {
        let mut out = Vec::new();
        if let Some(map) = &self.map {
            out.push(map.figures());
        }
        out.push(self.main.figures());
        out.push(self.baseline.figures());
        out
    }

    fn window(
        &mut self,
        rec: &rerun::RecordingStream,
        site: &Site,
        predictor: &Predictor,
        recording: &Recording,
        w0: u32,
        w1: u32,
    ) -> Result<(), ReplayError> {
        let method = &predictor.config.method;
        let all = samples(recording, site, method);
        let mut keep: Vec<usize> = (0..all.len())
            .filter(|&i| {
                let m = &all.meta[i];
                m.frame >= w0
                    && m.frame <= w1
                    && m.frame.is_multiple_of(self.options.rate_frames)
                    && self
                        .options
                        .tracks
                        .as_ref()
                        .is_none_or(|t| t.contains(&m.track_id))
            })
            .collect();
        // Samples come track by track; drawing goes frame by frame.
        keep.sort_by_key(|&i| (all.meta[i].frame, all.meta[i].track_id));
        // Predictions of every kept sample, in batches: (batch, index in it) per sample.
        let mut batches: Vec<Prediction> = Vec::new();
        let mut predictions: Vec<(usize, usize)> = Vec::with_capacity(keep.len());
        for chunk in keep.chunks(256) {
            let batch = crate::dataset::make_batch(&all, chunk, predictor.device())
                .map_err(ModelError::from)?;
            batches.push(predictor.predict(&batch)?);
            predictions.extend((0..chunk.len()).map(|b| (batches.len() - 1, b)));
        }
        let by_frame = recording.rows_by_frame();
        let rate = recording.meta.frame_rate_hz;
        let mut k = 0;
        for frame in w0..=w1 {
            viz::set_frame(rec, frame, rate);
            let rows: &[usize] = by_frame.get(frame as usize).map_or(&[], Vec::as_slice);
            log_road_users(rec, recording, rows)?;
            let start = k;
            while k < keep.len() && all.meta[keep[k]].frame == frame {
                k += 1;
            }
            if start < k {
                self.log_predictions(
                    rec,
                    predictor,
                    &all,
                    &keep[start..k],
                    &batches,
                    &predictions[start..k],
                )?;
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn log_predictions(
        &mut self,
        rec: &rerun::RecordingStream,
        predictor: &Predictor,
        set: &SampleSet,
        samples: &[usize],
        batches: &[Prediction],
        predictions: &[(usize, usize)],
    ) -> Result<(), ReplayError> {
        let steps = set.future_steps;
        let locations = predictor.config.method.num_locations;
        let mut frame_main = Accumulator::new(
            "frame",
            steps,
            self.step_s,
            predictor.config.variant.dims() == 3,
        );
        let mut frame_baseline = Accumulator::new("frame", steps, self.step_s, true);
        let (
            mut means,
            mut truths,
            mut modes,
            mut mode_colors,
            mut mode_labels,
            mut anchors,
            mut ellipses,
            mut ellipse_colors,
            mut baselines,
        ) = (
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        );
        let mut focus: Option<(u32, Vec<f32>)> = None;
        for (&i, &(batch, b)) in samples.iter().zip(predictions) {
            let prediction = &batches[batch];
            let pose = set.meta[i].pose;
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
            frame_main.add(&mixture, &[], &truth, &mask);
            let base = baseline_future(set, i, self.options.baseline);
            let baseline_errors = self.baseline.add(&base, &[], &truth, &mask);
            frame_baseline.add(&base, &[], &truth, &mask);
            let nll = crate::metrics::mixture_nll(prediction, b, &truth, &mask);
            self.main.add_nll(nll);
            if let Some(map) = &mut self.map {
                map.add(
                    &all_modes[prediction.map_mode(b, locations)],
                    &all_modes,
                    &truth,
                    &mask,
                );
                map.add_nll(nll);
            }
            let argmax = |v: &[f32]| {
                v.iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map_or(0, |(i, _)| i) as u8
            };
            let predicted = if prediction.location.is_empty() {
                (u8::MAX, u8::MAX)
            } else {
                let accelerations = prediction.acceleration.len() / prediction.batch;
                (
                    argmax(&prediction.location[b * locations..(b + 1) * locations]),
                    argmax(&prediction.acceleration[b * accelerations..(b + 1) * accelerations]),
                )
            };
            if predicted.0 != u8::MAX {
                let right = (
                    predicted.0 == set.location[i],
                    predicted.1 == set.acceleration[i],
                );
                self.main.add_maneuver(right.0, right.1);
                if let Some(map) = &mut self.map {
                    map.add_maneuver(right.0, right.1);
                }
            }
            self.cases.push(CaseRecord {
                track_id: set.meta[i].track_id,
                frame: set.meta[i].frame,
                zone: set.meta[i].zone,
                true_maneuver: (set.location[i], set.acceleration[i]),
                predicted_maneuver: predicted,
                neighbours: set.neighbours(i).len(),
                speed_mps: set.meta[i].speed_mps,
                errors,
                baseline_errors,
                paths: [Vec::new(), Vec::new()],
            });
            if focus
                .as_ref()
                .is_none_or(|(t, _)| set.meta[i].track_id < *t)
                && multimodal
            {
                focus = Some((set.meta[i].track_id, prediction.probabilities(b).to_vec()));
            }
            // Drawing: mixture mean, truth, the most probable modes with their anchors and
            // their 1- and 2-sigma ellipses at 1, 2, 3 and 4 s, the baseline.
            let origin = [pose[0], pose[1]];
            let path = |points: &[[f32; 3]], valid: usize| -> Vec<[f64; 2]> {
                std::iter::once(origin)
                    .chain(points.iter().take(valid).map(|p| world(pose, *p)))
                    .collect()
            };
            let valid = mask.iter().take_while(|&&m| m > 0.5).count();
            means.push(path(&mixture, steps));
            truths.push(path(&truth, valid));
            if let Some(case) = self.cases.last_mut() {
                case.paths = [path(&mixture, steps), path(&truth, valid)];
            }
            baselines.push(path(&base, steps));
            let probabilities = prediction.probabilities(b);
            let mut order: Vec<usize> = (0..prediction.modes).collect();
            order.sort_by(|x, y| probabilities[*y].total_cmp(&probabilities[*x]));
            for &m in order.iter().take(self.options.modes.max(1)) {
                let p = probabilities[m];
                let alpha = (60.0 + 195.0 * f64::from(p).sqrt()).min(255.0) as u8;
                let rgb = crate::style::location_color(Some((m % locations) as u8 + 1));
                modes.push(path(&all_modes[m], steps));
                mode_colors.push(viz::color(rgb, alpha));
                mode_labels.push(format!("{} p={p:.2}", set.meta[i].track_id));
                if let Some(a) = &predictor.anchors {
                    anchors.push(path(&a.trajectories[m], steps));
                }
                for &s in &[6usize, 12, 19, 25] {
                    let s = s.min(steps) - 1;
                    let d = prediction.dims;
                    let base_i = ((b * prediction.modes + m) * steps + s) * d;
                    let (sx, sy) = (
                        f64::from(prediction.sigma[base_i]),
                        f64::from(prediction.sigma[base_i + 1]),
                    );
                    let r = f64::from(prediction.rho[(b * prediction.modes + m) * steps + s]);
                    let centre = world(pose, all_modes[m][s]);
                    for sigmas in [1.0, 2.0] {
                        ellipses.push(viz::ellipse(centre, sx * sx, r * sx * sy, sy * sy, sigmas));
                        ellipse_colors.push(viz::color(
                            rgb,
                            if sigmas == 1.0 { alpha } else { alpha / 2 },
                        ));
                    }
                }
            }
        }
        let n = means.len();
        viz::log_paths(
            rec,
            viz::MIXTURE,
            &means,
            &vec![viz::color([255, 255, 255], 255); n],
            0.22,
            None,
        )?;
        viz::log_paths(
            rec,
            viz::TRUTH,
            &truths,
            &vec![viz::color([20, 20, 20], 110); n],
            0.15,
            None,
        )?;
        viz::log_paths(
            rec,
            viz::BASELINE,
            &baselines,
            &vec![viz::color([200, 200, 200], 90); n],
            0.08,
            None,
        )?;
        viz::log_paths(
            rec,
            viz::MODES,
            &modes,
            &mode_colors,
            0.14,
            Some(mode_labels),
        )?;
        let faint = vec![viz::color([120, 120, 120], 70); anchors.len()];
        viz::log_paths(rec, viz::ANCHORS, &anchors, &faint, 0.06, None)?;
        viz::log_paths(rec, viz::ELLIPSES, &ellipses, &ellipse_colors, 0.05, None)?;
        if let Some((_, probabilities)) = focus {
            viz::log_maneuvers(rec, &probabilities)?;
        }
        let main_name = self.main.figures().name;
        for (name, running, frame) in [
            (
                main_name.as_str(),
                self.main.figures(),
                frame_main.figures(),
            ),
            (
                self.options.baseline.name(),
                self.baseline.figures(),
                frame_baseline.figures(),
            ),
        ] {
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
        }
        Ok(())
    }
}

/// Boxes of every road user at a frame and the 2 s histories of the vehicles.
fn log_road_users(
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
