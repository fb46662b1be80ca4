//! Replay: an MCAP recording through the predictor into a Rerun recording, window by window
//! (memory bounded by the window the predictor needs, not by the recording's length), with
//! the per-horizon RMSE of the predictor and a physics baseline. `measure` runs the same
//! predictions without drawing (triage builds on it).

mod case;
mod draw;
mod foxglove;
mod models;
mod predictions;
mod report;
mod video;
mod window;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

pub use case::CaseRecord;
pub(crate) use case::{Context, Measure};
pub(crate) use draw::{Drawing, log_road_users, mean_pen, model_color};
pub use foxglove::{MODES_TOPIC, REPLAY_RECORD, RMSE_TOPIC};
use models::recording_id;
pub use models::{MAX_MODELS, ReplayModel, check_models};
pub(crate) use predictions::{WindowPredictions, predict_window};
use report::{WorstCase, WorstPaths, report_markdown};
pub(crate) use window::{HISTORY_MARGIN_FRAMES, TrackLabels};

use crate::bag::{Bag, BagError};
use crate::metrics::Figures;
use crate::model::{Baseline, ModelError, Predictor};
use crate::round::Recording;
use crate::site::Site;
use crate::viz::{self, VizError};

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
    /// A viewer to stream to while the file is written.
    pub live: Option<viz::Live>,
    /// The video follows this road user (centred on it, [`crate::video::FOLLOW_WIDTH_M`]
    /// wide) instead of showing the whole site.
    pub follow: Option<u32>,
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
            live: None,
            follow: None,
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
    /// Writing the video failed.
    #[error(transparent)]
    Video(#[from] crate::video::VideoError),
    /// The options ask for something the recording does not have.
    #[error("{0}")]
    Options(String),
    /// A file could not be written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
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
    /// Every prediction with its errors (from [`measure`]; [`replay`] keeps none, so that
    /// its memory is bounded by the window).
    pub cases: Vec<CaseRecord>,
}

/// The frames a replay covers, checked against the recording and the method.
fn frame_range(
    bag: &Bag,
    predictor: &Predictor,
    options: &ReplayOptions,
) -> Result<(u32, u32), ReplayError> {
    let method = &predictor.config.method;
    if options.rate_frames == 0 || !options.rate_frames.is_multiple_of(method.downsample as u32) {
        return Err(ReplayError::Options(format!(
            "the prediction rate must be a multiple of {} frames, found {}",
            method.downsample, options.rate_frames
        )));
    }
    let last_frame = bag.recording_meta().last_frame();
    let (first, last) = options.frames.unwrap_or((0, last_frame));
    if first > last || first > last_frame {
        return Err(ReplayError::Options(format!(
            "no frames in {first}..={last}: the recording has frames 0..={last_frame}"
        )));
    }
    Ok((first, last.min(last_frame)))
}

/// What [`for_each_window`] calls with each window: its recording, the whole-track labels,
/// its frames and its predictions.
type WindowVisitor<'a> = dyn FnMut(&Recording, &TrackLabels, (u32, u32), WindowPredictions<'_>) -> Result<(), ReplayError>
    + 'a;

/// Walks the replay's frames window by window: `visit` gets each window's recording, its
/// frame range and the predictions of each of `predictors`.
fn for_each_window(
    bag: &Bag,
    site: &Site,
    predictors: &[&Predictor],
    options: &ReplayOptions,
    progress: &mut dyn FnMut(u64, u64),
    visit: &mut WindowVisitor,
) -> Result<(u32, u32), ReplayError> {
    let Some(predictor) = predictors.first() else {
        return Err(ReplayError::Options("no model to replay".to_string()));
    };
    let (first, last) = frame_range(bag, predictor, options)?;
    let method = &predictor.config.method;
    let tracks_meta = bag.tracks_meta()?;
    let (mut reader, mut labels) = window::LabelReader::new(bag, &tracks_meta, site);
    let window = options.window_frames.max(options.rate_frames);
    let total = u64::from(last - first + 1);
    let keep = |m: &crate::dataset::SampleMeta| {
        m.frame.is_multiple_of(options.rate_frames)
            && options
                .tracks
                .as_ref()
                .is_none_or(|t| t.contains(&m.track_id))
    };
    let mut w0 = first;
    while w0 <= last {
        let w1 = (w0 + window - 1).min(last);
        let end = w1 + method.downsample as u32 * method.future_steps as u32;
        let recording = bag.recording((w0.saturating_sub(HISTORY_MARGIN_FRAMES), end))?;
        reader.cover(end, &mut labels)?;
        let predictions = predict_window(predictors, &labels, site, &recording, (w0, w1), &keep)?;
        visit(&recording, &labels, (w0, w1), predictions)?;
        progress(u64::from(w1 - first + 1), total);
        bag.unmap_pages();
        w0 = w1 + 1;
    }
    Ok((first, last))
}

/// Runs every prediction a replay with `options` makes, without drawing, and measures it.
pub fn measure(
    bag: &Bag,
    site: &Site,
    predictor: &Predictor,
    options: &ReplayOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let mut measure = Measure::new(predictor, options.baseline);
    let frames = measure_into(bag, site, predictor, options, &mut measure, progress)?;
    Ok(ReplayReport {
        recording_id: bag.recording_meta().recording_id,
        frames,
        predictions: measure.cases.len(),
        figures: measure.figures(),
        cases: measure.cases,
    })
}

/// [`measure`] into figures and cases that span several recordings; returns the frames.
pub(crate) fn measure_into(
    bag: &Bag,
    site: &Site,
    predictor: &Predictor,
    options: &ReplayOptions,
    measure: &mut Measure,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(u32, u32), ReplayError> {
    for_each_window(
        bag,
        site,
        &[predictor],
        options,
        progress,
        &mut |recording, labels, _, mut p| {
            let context = Context {
                recording,
                labels,
                site,
            };
            for range in p.batch_ranges() {
                p.advance(range.clone())?;
                for k in range {
                    let (prediction, b) = p.of(0, k);
                    measure.add(&context, &p.set, p.kept[k], prediction, b);
                }
            }
            Ok(())
        },
    )
}

/// Where a replay writes: a Rerun recording, a review MCAP for Foxglove, or both.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayOutputs {
    /// The Rerun recording (.rrd).
    pub rrd: Option<PathBuf>,
    /// The review MCAP (.mcap): the scene and the predictions for Foxglove.
    pub mcap: Option<PathBuf>,
    /// A video of the top view (.mp4, H.264, 1280x720 at the recording's frame rate).
    pub video: Option<PathBuf>,
    /// An animated GIF of the same frames (a quarter of the size, every other frame).
    pub gif: Option<PathBuf>,
}

/// Replays `bag` through `models` (drawn side by side, see [`check_models`]) into `outputs`
/// (each written through a temporary file; none is left half-written when the replay
/// fails). A review MCAP holds one model's predictions.
pub fn replay(
    bag: &Bag,
    site: &Site,
    models: &[ReplayModel],
    options: &ReplayOptions,
    outputs: &ReplayOutputs,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let paths: Vec<&Path> = [
        outputs.rrd.as_deref(),
        outputs.mcap.as_deref(),
        outputs.video.as_deref(),
        outputs.gif.as_deref(),
    ]
    .into_iter()
    .flatten()
    .collect();
    if paths.is_empty() {
        return Err(ReplayError::Options(
            "a replay needs an output: a .rrd, a .mcap, a .mp4 or several".to_string(),
        ));
    }
    check_models(models)?;
    if models.len() > 1 && outputs.mcap.is_some() {
        return Err(ReplayError::Options(format!(
            "the review MCAP holds one model's predictions, but {} models are replayed: write a .rrd, or replay each model into its own .mcap",
            models.len()
        )));
    }
    crate::fsio::write_all_via_temporary(
        &paths,
        |tmps| {
            let mut tmps = tmps.iter();
            let rrd = outputs.rrd.as_ref().and_then(|_| tmps.next());
            let mcap = outputs.mcap.as_ref().and_then(|_| tmps.next());
            let video = outputs.video.as_ref().and_then(|_| tmps.next());
            let gif = outputs.gif.as_ref().and_then(|_| tmps.next());
            let temporary = ReplayOutputs {
                rrd: rrd.cloned(),
                mcap: mcap.cloned(),
                video: video.cloned(),
                gif: gif.cloned(),
            };
            replay_into(bag, site, models, options, &temporary, progress)
        },
        |path, source| ReplayError::Io {
            path: path.to_path_buf(),
            source,
        },
    )
}

/// What one model of a replay keeps as the replay goes.
struct ModelTrack<'a> {
    model: ReplayModel<'a>,
    measure: Measure,
    worst: WorstPaths,
    /// The egos whose prediction is on screen.
    drawn: Vec<u32>,
    /// Whether its maneuver chart is on screen.
    chart: bool,
    colour: crate::style::Rgb,
    mean_pen: draw::Pen,
    /// The predictions on screen (the last prediction frame's, less the egos that left),
    /// for the video.
    shown: Vec<draw::EgoDrawing>,
}

/// The replay proper, into the temporary files.
fn replay_into(
    bag: &Bag,
    site: &Site,
    models: &[ReplayModel],
    options: &ReplayOptions,
    outputs: &ReplayOutputs,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let (rrd, mcap) = (outputs.rrd.as_deref(), outputs.mcap.as_deref());
    let meta = bag.recording_meta().clone();
    let predictor = models[0].predictor;
    let (first, last) = frame_range(bag, predictor, options)?;
    let background = bag.display_background_png()?.unwrap_or_default();
    let id = recording_id(&meta, models, options, (first, last))?;
    // Without a .rrd the Rerun calls go to a disabled stream (no-ops).
    let rec = match rrd {
        Some(path) => viz::create(path, viz::REPLAY_APPLICATION, &id, options.live.as_ref())?,
        None => rerun::RecordingStream::disabled(),
    };
    let names: Vec<String> = models.iter().map(|m| m.name.to_string()).collect();
    viz::send_blueprint(&rec, options.live.is_some(), &names)?;
    viz::log_site(&rec, site, &background)?;
    let lanelet2 = bag.lanelet2()?;
    if let Some(map) = &lanelet2 {
        viz::log_lanelet2(&rec, map)?;
    }
    if let Some(anchors) = models.iter().find_map(|m| m.predictor.anchors.as_ref()) {
        viz::log_anchor_legend(&rec, site, anchors)?;
    }
    let tracks = options
        .tracks
        .as_ref()
        .map_or("all".to_string(), |t| format!("{t:?}"));
    let described: Vec<String> = models
        .iter()
        .map(|m| match models.len() {
            1 => m.predictor.config.variant.name().to_string(),
            _ => format!("{} ({})", m.name, m.predictor.config.variant.name()),
        })
        .collect();
    let parameters = format!(
        "model: {}\nframes: {first}..={last}\nprediction every {} frames\nmodes drawn: {}\nbaseline: {}\ntracks: {tracks}",
        described.join(", "),
        options.rate_frames,
        options.modes,
        options.baseline.name(),
    );
    rec.send_property("replay", &rerun::TextDocument::new(parameters.clone()))
        .map_err(viz::rerun_error)?;
    let mut review = match mcap {
        Some(path) => Some(foxglove::ReviewMcap::create(
            path,
            &meta,
            (site, lanelet2.as_ref()),
            &background,
            BTreeMap::from([
                (
                    "writer".to_string(),
                    format!("roundview {}", env!("CARGO_PKG_VERSION")),
                ),
                (
                    "recording_id".to_string(),
                    format!("{:02}", meta.recording_id),
                ),
                ("replay_id".to_string(), id.clone()),
                (
                    "model".to_string(),
                    predictor.config.variant.name().to_string(),
                ),
                (
                    "model_fingerprint".to_string(),
                    format!("{:016x}", predictor.fingerprint()?),
                ),
                ("frames".to_string(), format!("{first}..={last}")),
                ("rate_frames".to_string(), options.rate_frames.to_string()),
                ("modes".to_string(), options.modes.to_string()),
                ("baseline".to_string(), options.baseline.name().to_string()),
                ("tracks".to_string(), tracks.clone()),
            ]),
            (options.rate_frames, predictor.config.method.num_locations),
        )?),
        None => None,
    };
    let several = models.len() > 1;
    let mut states: Vec<ModelTrack> = models
        .iter()
        .enumerate()
        .map(|(k, &model)| {
            let mut measure = Measure::new(model.predictor, options.baseline);
            if several {
                measure.model.prefix_rows(model.name);
            }
            ModelTrack {
                model,
                measure,
                worst: WorstPaths::default(),
                drawn: Vec::new(),
                chart: false,
                colour: draw::model_color(k),
                mean_pen: draw::mean_pen(k, models.len()),
                shown: Vec::new(),
            }
        })
        .collect();
    let mut predictions = 0;
    let mut video = match (&outputs.video, &outputs.gif) {
        (None, None) => None,
        _ => Some(video::ReplayVideo::create(
            outputs,
            &background,
            site.image.meters_per_px(),
            models.len(),
            meta.frame_rate_hz,
        )?),
    };
    let predictors: Vec<&Predictor> = models.iter().map(|m| m.predictor).collect();
    let frames = for_each_window(
        bag,
        site,
        &predictors,
        options,
        progress,
        &mut |recording, labels, (w0, w1), mut p| {
            let context = Context {
                recording,
                labels,
                site,
            };
            let by_frame = recording.rows_by_frame();
            let rows_at = |frame: u32| by_frame.get(frame as usize).map_or(&[][..], Vec::as_slice);
            let metadata = match review {
                Some(_) => crate::bag::encode_road_user_metadata(recording),
                None => Vec::new(),
            };
            let mut k = 0;
            for frame in w0..=w1 {
                viz::set_frame(&rec, frame, meta.frame_rate_hz);
                let rows = rows_at(frame);
                let previous = if frame > first {
                    rows_at(frame - 1)
                } else {
                    &[]
                };
                let gone = log_road_users(&rec, recording, rows, previous)?;
                // A road user that left takes its predictions with it, in every model.
                for state in &mut states {
                    let left: Vec<u32> = state
                        .drawn
                        .iter()
                        .copied()
                        .filter(|id| gone.contains(id))
                        .collect();
                    draw::clear_predictions(&rec, state.model.name, left)?;
                    state.drawn.retain(|id| !gone.contains(id));
                    state.shown.retain(|e| !gone.contains(&e.track_id));
                }
                if let Some(review) = review.as_mut() {
                    review.road_users(recording, &metadata, frame, rows)?;
                }
                let start = k;
                while k < p.kept.len() && p.set.meta[p.kept[k]].frame == frame {
                    k += 1;
                }
                p.advance(start..k)?;
                let predicted_now = frame.is_multiple_of(options.rate_frames);
                for (m, state) in states.iter_mut().enumerate() {
                    if !predicted_now {
                        break;
                    }
                    let measure = &mut state.measure;
                    let model = state.model;
                    let mut drawing = Drawing::new(model.name, state.mean_pen);
                    let mut frame_main = measure.model.main().empty_like("frame");
                    let mut frame_baseline = measure.baseline.empty_like("frame");
                    for q in start..k {
                        let (i, (prediction, b)) = (p.kept[q], p.of(m, q));
                        let measured = measure.add(&context, &p.set, i, prediction, b);
                        frame_main.add(&measured.mixture, &[], &measured.truth, &measured.mask);
                        frame_baseline.add(
                            &measured.baseline,
                            &[],
                            &measured.truth,
                            &measured.mask,
                        );
                        let paths = drawing.add(
                            model.predictor,
                            &p.set,
                            i,
                            prediction,
                            b,
                            &measured,
                            options.modes,
                        );
                        if let Some(case) = measure.cases.last() {
                            state.worst.add(case, paths);
                        }
                    }
                    // An ego predicted before but not now (it has left, or its future is
                    // not known) has its prediction cleared, not left on screen until the
                    // end.
                    let now: Vec<u32> = drawing.egos.iter().map(|e| e.track_id).collect();
                    draw::clear_predictions(
                        &rec,
                        model.name,
                        state.drawn.iter().copied().filter(|id| !now.contains(id)),
                    )?;
                    state.drawn = now;
                    if drawing.egos.is_empty() {
                        if state.chart {
                            viz::clear(&rec, &viz::maneuvers_entity(model.name))?;
                            state.chart = false;
                        }
                        state.shown.clear();
                        continue;
                    }
                    drawing.log(&rec, state.colour)?;
                    state.chart = drawing.focus().is_some();
                    let (running_main, running_baseline) =
                        (measure.model.main().figures(), measure.baseline.figures());
                    let (now_main, now_baseline) = (frame_main.figures(), frame_baseline.figures());
                    draw::log_rmse(&rec, &running_main, &now_main)?;
                    // The baseline's figures are the same for every model: drawn once.
                    if m == 0 {
                        draw::log_rmse(&rec, &running_baseline, &now_baseline)?;
                    }
                    draw::log_coverage(&rec, &running_main)?;
                    if let Some(review) = review.as_mut() {
                        let cases = &measure.cases[measure.cases.len() - drawing.egos.len()..];
                        review.predictions(frame, &drawing, cases)?;
                        review.rmse(
                            frame,
                            (&running_main, &now_main),
                            (&running_baseline, &now_baseline),
                        )?;
                    }
                    // The figures have counted them; what was drawn is kept by `worst`.
                    if m == 0 {
                        predictions += measure.cases.len();
                    }
                    measure.forget_samples();
                    state.shown = drawing.egos;
                }
                if let Some(video) = video.as_mut() {
                    let panels: Vec<video::PanelState> = states
                        .iter()
                        .map(|state| video::PanelState {
                            name: state.model.name,
                            variant: state.model.predictor.config.variant.name(),
                            several: models.len() > 1,
                            running: state.measure.model.main().figures(),
                            baseline: state.measure.baseline.figures(),
                            shown: &state.shown,
                            mean_pen: state.mean_pen,
                        })
                        .collect();
                    video.frame(
                        recording,
                        rows,
                        frame,
                        meta.frame_rate_hz,
                        options.follow,
                        &panels,
                    )?;
                }
            }
            // The rows of the road users that left stay in the batcher until flushed: a
            // flush per window bounds the memory by the window (and is deterministic).
            rec.flush_async().map_err(viz::rerun_error)?;
            Ok(())
        },
    )?;
    // Every model's rows, then the baseline's (the same for all) once.
    let mut figures: Vec<Figures> = states
        .iter()
        .flat_map(|state| state.measure.model.figures())
        .collect();
    figures.push(states[0].measure.baseline.figures());
    let mains: Vec<Figures> = states
        .iter()
        .map(|state| state.measure.model.main().figures())
        .collect();
    draw::log_reliability(&rec, &mains)?;
    let worst: Vec<(&str, Vec<WorstCase>)> = states
        .into_iter()
        .map(|state| (state.model.name, state.worst.into_sorted()))
        .collect();
    let report_md = report_markdown(&rec, &meta, &figures, &parameters, &worst)?;
    viz::log_report(&rec, viz::REPORT, &report_md)?;
    match rrd {
        Some(path) => viz::finish(rec, path)?,
        None => drop(rec),
    }
    if let Some(review) = review {
        review.finish()?;
    }
    if let Some(video) = video {
        video.finish()?;
    }
    Ok(ReplayReport {
        recording_id: meta.recording_id,
        frames,
        predictions,
        figures,
        cases: Vec::new(),
    })
}
