//! Failure-case triage: every prediction of a replay as a row of a metrics table, ranked,
//! filtered and grouped, with a markdown report (tables and SVG plots) and `worst.rrd`, a
//! Rerun recording of the worst cases with their context. `compare` lists where one model
//! is worse than another on the same predictions.

mod compare;
mod group;
mod names;
mod plot;
mod report;
mod select;
mod table;
mod worst;

use std::path::{Path, PathBuf};

pub use compare::{CompareReport, compare};
pub use group::{DIFFICULTY_BINS, DifficultyBins, GroupStats, Grouping, group, stats};
pub use plot::PlotError;
pub use select::{Filter, ManeuverFilter, Metric, rank};
pub use table::{COLUMNS, TableError, frame};

use crate::bag::Bag;
use crate::metrics::Figures;
use crate::model::{Baseline, Predictor};
use crate::replay::{CaseRecord, Measure, ReplayError, ReplayOptions, measure_into};
use crate::site::Site;
use crate::viz::VizError;

/// One recording to triage: its MCAP and the site it was recorded at.
pub struct Input {
    /// The recording.
    pub bag: Bag,
    /// Its site (the one attached to the MCAP, or the embedded default).
    pub site: Site,
}

/// What a reviewer asks of a triage.
#[derive(Debug, Clone, PartialEq)]
pub struct TriageOptions {
    /// The metric cases are ranked by.
    pub metric: Metric,
    /// Cases in the worst-case list and recording.
    pub top: usize,
    /// At most this many of the worst cases from one track.
    pub per_track: usize,
    /// Which cases are ranked, grouped and tabled.
    pub filter: Filter,
    /// Only frames first..=last of each recording.
    pub frames: Option<(u32, u32)>,
    /// The baseline to compare with.
    pub baseline: Baseline,
    /// Write the metrics table as CSV instead of Parquet.
    pub csv: bool,
    /// Context shown before and after each worst case, s.
    pub context_s: f64,
    /// A viewer to stream worst.rrd to while it is written.
    pub live: Option<crate::viz::Live>,
    /// Write a clip (MP4 and GIF) of each worst case into `clips/`.
    pub clips: bool,
}

impl Default for TriageOptions {
    fn default() -> Self {
        TriageOptions {
            metric: Metric::Fde4s,
            top: 20,
            per_track: 1,
            filter: Filter::default(),
            frames: None,
            baseline: Baseline::Cv,
            csv: false,
            context_s: 4.0,
            live: None,
            clips: false,
        }
    }
}

impl TriageOptions {
    /// The replay options the predictions are made with.
    fn replay(&self) -> ReplayOptions {
        ReplayOptions {
            frames: self.frames,
            baseline: self.baseline,
            ..ReplayOptions::default()
        }
    }
}

/// Errors of a triage.
#[derive(Debug, thiserror::Error)]
pub enum TriageError {
    /// Predicting or reading a recording failed.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// Writing the metrics table failed.
    #[error(transparent)]
    Table(#[from] TableError),
    /// A plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Writing the worst-case recording failed.
    #[error(transparent)]
    Viz(#[from] VizError),
    /// Writing a text file failed.
    #[error(transparent)]
    Write(#[from] crate::fsio::FsError),
    /// The inputs or options do not fit together.
    #[error("{0}")]
    Invalid(String),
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

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> TriageError + '_ {
    move |source| TriageError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Every prediction of every input, measured: the figures (as `roundview eval` computes
/// them) and the cases.
pub struct Measured {
    /// The predictor's figures (3D-A: -P and -W) and the baseline's, last.
    pub figures: Vec<Figures>,
    /// Every prediction.
    pub cases: Vec<CaseRecord>,
}

/// Measures every prediction of `inputs` (progress: frames done, frames in all).
pub fn measure(
    inputs: &[Input],
    predictor: &Predictor,
    options: &TriageOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Measured, TriageError> {
    check_inputs(inputs)?;
    let mut measure = Measure::new(predictor, options.baseline);
    let total: u64 = inputs
        .iter()
        .map(|i| u64::from(i.bag.recording_meta().last_frame() + 1))
        .sum();
    let mut before = 0u64;
    for input in inputs {
        let mut local = |done: u64, _: u64| progress(before + done, total);
        measure_into(
            &input.bag,
            &input.site,
            predictor,
            &options.replay(),
            &mut measure,
            &mut local,
        )?;
        before += u64::from(input.bag.recording_meta().last_frame() + 1);
    }
    Ok(Measured {
        figures: measure.figures(),
        cases: measure.cases,
    })
}

fn check_inputs(inputs: &[Input]) -> Result<(), TriageError> {
    if inputs.is_empty() {
        return Err(TriageError::Invalid("no recordings to triage".into()));
    }
    let mut seen = std::collections::HashMap::new();
    for input in inputs {
        let id = input.bag.recording_meta().recording_id;
        if let Some(other) = seen.insert(id, input.bag.path().to_path_buf()) {
            return Err(TriageError::Invalid(format!(
                "{} and {} both hold recording {id:02}: triage them separately",
                other.display(),
                input.bag.path().display()
            )));
        }
    }
    Ok(())
}

/// What a triage found and wrote.
#[derive(Debug, Clone)]
pub struct TriageReport {
    /// Predictions made.
    pub predictions: usize,
    /// Cases that passed the filter.
    pub selected: Vec<usize>,
    /// The figures over every prediction (as `roundview eval`).
    pub figures: Vec<Figures>,
    /// The worst cases, worst first (indices into `cases`).
    pub worst: Vec<usize>,
    /// The groups of the selected cases.
    pub groups: Vec<(Grouping, Vec<GroupStats>)>,
    /// Every prediction.
    pub cases: Vec<CaseRecord>,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// The file of the clip of worst case `rank` (0-based), relative to the output folder.
pub fn clip_name(rank: usize, extension: &str) -> String {
    format!("clips/case_{:02}.{extension}", rank + 1)
}

/// Writes a clip of each worst case: the case's span (`context_s` before and after t),
/// following the ego, its prediction by `model`, as `clips/case_NN.mp4` and `.gif`.
fn clips(
    inputs: &[Input],
    model: crate::replay::ReplayModel,
    cases: &[CaseRecord],
    worst: &[usize],
    options: &TriageOptions,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, TriageError> {
    let dir = out_dir.join("clips");
    std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let mut files = Vec::new();
    for (rank, &i) in worst.iter().enumerate() {
        let case = &cases[i];
        let Some(input) = inputs
            .iter()
            .find(|x| x.bag.recording_meta().recording_id == case.recording_id)
        else {
            continue;
        };
        let rate = input.bag.recording_meta().frame_rate_hz;
        let context = (options.context_s * rate).round() as u32;
        let replay_options = ReplayOptions {
            frames: Some((case.frame.saturating_sub(context), case.frame + context)),
            tracks: Some(vec![case.track_id]),
            follow: Some(case.track_id),
            baseline: options.baseline,
            ..ReplayOptions::default()
        };
        let outputs = crate::replay::ReplayOutputs {
            video: Some(out_dir.join(clip_name(rank, "mp4"))),
            gif: Some(out_dir.join(clip_name(rank, "gif"))),
            ..crate::replay::ReplayOutputs::default()
        };
        crate::replay::replay(
            &input.bag,
            &input.site,
            &[model],
            &replay_options,
            &outputs,
            &mut |_, _| {},
        )?;
        files.extend(outputs.video);
        files.extend(outputs.gif);
    }
    Ok(files)
}

/// Triages `inputs` with `predictor` into `out_dir`: `report.md` with `plots/*.svg`,
/// `worst.rrd` and `metrics.parquet` (or `metrics.csv`).
pub fn triage(
    inputs: &[Input],
    predictor: &Predictor,
    options: &TriageOptions,
    out_dir: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<TriageReport, TriageError> {
    let measured = measure(inputs, predictor, options, progress)?;
    let model = crate::metrics::main_row_name(predictor);
    let cases = measured.cases;
    let selected: Vec<usize> = (0..cases.len())
        .filter(|&i| options.filter.accepts(&cases[i]))
        .collect();
    let worst = rank(
        &cases,
        &selected,
        options.metric,
        options.per_track,
        options.top,
    );
    let groups: Vec<(Grouping, Vec<GroupStats>)> = Grouping::ALL
        .iter()
        .map(|&g| (g, group(&cases, &selected, g)))
        .collect();
    std::fs::create_dir_all(out_dir.join("plots")).map_err(io_error(out_dir))?;
    let mut files = Vec::new();
    let table_path = out_dir.join(if options.csv {
        "metrics.csv"
    } else {
        "metrics.parquet"
    });
    let mut df = frame(&model, &cases, &selected).map_err(|e| TableError::Polars {
        path: table_path.clone(),
        message: e.to_string(),
    })?;
    table::write(&mut df, &table_path, options.csv)?;
    files.push(table_path);
    let rrd = out_dir.join("worst.rrd");
    let name = predictor.config.variant.name().to_lowercase();
    let models = [crate::replay::ReplayModel {
        name: &name,
        predictor,
    }];
    let title = format!(
        "The {} worst cases ({})",
        worst.len(),
        options.metric.name()
    );
    worst::write(inputs, &models, &cases, &worst, options, &title, &rrd)?;
    files.push(rrd);
    if options.clips {
        files.extend(clips(inputs, models[0], &cases, &worst, options, out_dir)?);
    }
    let mut report = TriageReport {
        predictions: cases.len(),
        selected,
        figures: measured.figures,
        worst,
        groups,
        cases,
        files,
    };
    let written = report::write(&report, inputs, &model, options, out_dir)?;
    report.files.extend(written);
    Ok(report)
}
