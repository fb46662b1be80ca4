//! The command line: clap definitions, one file per subcommand that parses, calls the
//! library and prints. Results go to stdout, diagnostics to stderr; an error prints its
//! chain once and exits with code 1 (usage errors: 2).

mod anchors;
mod calibrate;
mod convert;
mod demo;
mod eval;
mod export;
mod info;
mod inputs;
mod inspect;
mod models;
mod replay;
mod synth;
mod train;
mod triage;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use roundview::site::Site;

/// roundview: RounD recordings, maneuver-anchor trajectory prediction, replay and triage.
#[derive(Debug, Parser)]
#[command(name = "roundview", version, about, long_about = None)]
pub struct Cli {
    /// Print no progress bars.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The main job on the embedded default: convert the embedded recording, replay it through
    /// the shipped model into a Rerun recording, print the RMSE table, triage its failures.
    Demo(demo::DemoArgs),
    /// Replay an MCAP recording through a trained predictor into a Rerun recording (.rrd).
    Replay(replay::ReplayArgs),
    /// Rank, group and draw the failure cases of a predictor (report, worst.rrd, metrics
    /// table), or compare two models.
    Triage(triage::TriageArgs),
    /// Simulate traffic at a roundabout and write a recording in the RounD format.
    Synth(synth::SynthArgs),
    /// Summarise recordings: classes, speeds, acceleration classes, zones, routes.
    Inspect(inspect::InspectArgs),
    /// Convert RounD recordings to MCAP (lossless, Foxglove-ready, self-contained).
    Convert(convert::ConvertArgs),
    /// Write the RounD files of an MCAP recording back.
    Export(export::ExportArgs),
    /// Show what an MCAP recording holds.
    Info(info::InfoArgs),
    /// Compute the 24 maneuver anchors from a dataset's training split.
    Anchors(anchors::AnchorsArgs),
    /// Train a predictor variant and write a model directory.
    Train(train::TrainArgs),
    /// Evaluate trained models and the physics baselines (the paper's table).
    Eval(eval::EvalArgs),
    /// Fit a model's deviation scale per future step on the validation split (its
    /// calibration.json) and report the NLL and coverage with and without it.
    Calibrate(calibrate::CalibrateArgs),
}

/// Runs the command line and returns the process's exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) if is_broken_pipe(&error) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Dispatches a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let progress = !cli.quiet;
    match cli.command {
        Command::Demo(args) => demo::run(args, progress),
        Command::Replay(args) => replay::run(args, progress),
        Command::Triage(args) => triage::run(args, progress),
        Command::Synth(args) => synth::run(args, progress),
        Command::Inspect(args) => inspect::run(args),
        Command::Convert(args) => convert::run(args, progress),
        Command::Export(args) => export::run(args),
        Command::Info(args) => info::run(args),
        Command::Anchors(args) => anchors::run(args),
        Command::Train(args) => train::run(args, progress),
        Command::Eval(args) => eval::run(args),
        Command::Calibrate(args) => calibrate::run(args),
    }
}

/// A clap value parser for one of the library's enums: the values `all` spelled by `name`,
/// listed by `--help` and in the error for any other (the library knows no clap).
pub(crate) fn choice<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(all.iter().map(|&v| name(v))).map(move |s| {
        // The parser above accepts only the names of `all`.
        *all.iter()
            .find(|&&v| name(v) == s)
            .expect("a possible value")
    })
}

/// Loads a site file, or the embedded Neuweiler site when none is given.
pub(crate) fn load_site(path: Option<&Path>) -> anyhow::Result<Site> {
    match path {
        Some(path) => Site::load(path).context("failed to load the site file"),
        None => Ok(Site::neuweiler()),
    }
}

/// Streaming to a viewer while the .rrd is written (replay, triage, demo).
#[derive(Debug, Clone, clap::Args)]
pub struct LiveArgs {
    /// Also start a Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long)]
    pub spawn: bool,
    /// Also stream to a running Rerun viewer at URL (default: the viewer's
    /// rerun+http://127.0.0.1:9876/proxy); nothing listening there is an error.
    #[arg(
        long,
        value_name = "URL",
        num_args = 0..=1,
        default_missing_value = roundview::viz::DEFAULT_VIEWER_URL,
        conflicts_with = "spawn"
    )]
    pub connect: Option<String>,
}

impl LiveArgs {
    /// The viewer to stream to, if any.
    pub fn live(&self) -> Option<roundview::viz::Live> {
        match (&self.connect, self.spawn) {
            (Some(url), _) => Some(roundview::viz::Live::Connect(url.clone())),
            (None, true) => Some(roundview::viz::Live::Spawn),
            (None, false) => None,
        }
    }
}

/// A progress bar on stderr, or none when progress is off.
pub(crate) fn progress_bar(enabled: bool, message: &str) -> Option<indicatif::ProgressBar> {
    enabled.then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames ({eta})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(message.to_string());
        bar
    })
}

/// The dataset a command reads: a positional input, as everywhere else (`--data DATA`, the
/// older spelling, still works).
#[derive(Debug, Clone, clap::Args)]
#[group(required = true, multiple = false)]
pub struct DataArg {
    /// A dataset folder (or one recording).
    #[arg(value_name = "DATA")]
    input: Option<PathBuf>,
    /// The same as an option (hidden: the older spelling).
    #[arg(long = "data", hide = true)]
    flag: Option<PathBuf>,
}

impl DataArg {
    /// The dataset's path.
    pub fn path(&self) -> &PathBuf {
        // clap's group makes exactly one of them present.
        self.input
            .as_ref()
            .or(self.flag.as_ref())
            .expect("a dataset path")
    }

    /// The samples of the dataset's recordings (`recordings`, or all) at `location`, saying
    /// which were skipped and `why` (the line `inputs::at_location` prints).
    pub(crate) fn samples_at(
        &self,
        recordings: Option<&roundview::round::RecordingIds>,
        location: u32,
        why: &str,
        site: &Site,
        method: &roundview::config::MethodConfig,
    ) -> anyhow::Result<roundview::dataset::SampleSet> {
        let found = inputs::find(std::slice::from_ref(self.path()), recordings)?;
        let recordings = inputs::at_location(found, location, why, false)?;
        roundview::dataset::samples_of(&recordings, site, method)
            .with_context(|| format!("failed to read samples from {}", self.path().display()))
    }
}

/// `--json[=FILE]`, as every command that prints figures takes it: JSON on stdout instead
/// of the text when no file is given, or the text and the JSON written to FILE (with `=`, so
/// that `--json INPUT` stays the flag and an input).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct JsonArg {
    /// Print JSON instead of the text, or with FILE also write it there.
    #[arg(long = "json", num_args = 0..=1, require_equals = true, value_name = "FILE")]
    pub json: Option<Option<PathBuf>>,
}

impl JsonArg {
    /// Whether the text is printed (not when JSON goes to stdout).
    pub fn text(&self) -> bool {
        !matches!(self.json, Some(None))
    }

    /// Sends `value` where `--json` says, if it was given.
    pub fn emit(&self, value: &impl serde::Serialize) -> anyhow::Result<()> {
        let Some(target) = &self.json else {
            return Ok(());
        };
        let text = serde_json::to_string_pretty(value)? + "\n";
        match target {
            None => print(&text),
            Some(path) => roundview::fsio::write_atomically(path, text.as_bytes())
                .context("failed to write the JSON"),
        }
    }
}

/// Prints `line` to stderr above `bar`: through the bar while it is drawn, directly when
/// there is none or it is hidden (stderr is not a terminal: indicatif's own `println` would
/// print nothing there, and `2>log` or nohup runs would lose the line).
pub(crate) fn say(bar: &Option<indicatif::ProgressBar>, line: &str) {
    match bar {
        Some(bar) if !bar.is_hidden() => bar.println(line),
        _ => eprintln!("{line}"),
    }
}

/// A progress callback (done, in all) that moves `bar`, when there is one.
pub(crate) fn report_to(bar: &Option<indicatif::ProgressBar>) -> impl FnMut(u64, u64) + '_ {
    move |done, total| {
        if let Some(bar) = bar {
            bar.set_length(total);
            bar.set_position(done);
        }
    }
}

/// Writes text to stdout, reporting a closed pipe as an error the caller can recognise.
pub(crate) fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// A path shown to the user relative to the current folder when it lies inside it.
pub(crate) fn shown(path: &Path) -> PathBuf {
    std::env::current_dir()
        .ok()
        .and_then(|cwd| path.strip_prefix(cwd).ok().map(Path::to_path_buf))
        .unwrap_or_else(|| path.to_path_buf())
}
