//! `roundview triage`: rank, group and draw the failure cases of a predictor on MCAP
//! recordings; `--compare A B` lists where one model is worse than the other.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use roundview::bag::Bag;
use roundview::metrics::table;
use roundview::model::{Baseline, Predictor};
use roundview::round::AgentClass;
use roundview::triage::{Filter, Input, ManeuverFilter, Metric, TriageOptions};

/// Arguments of `roundview triage`.
#[derive(Debug, Args)]
pub struct TriageArgs {
    /// MCAP files written by `roundview convert`, or folders of them.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// A model directory (default: the shipped 3D-A model).
    #[arg(long, conflicts_with = "compare")]
    pub model: Option<PathBuf>,
    /// Compare two model directories: where is A worse than B?
    #[arg(long, num_args = 2, value_names = ["MODEL_A", "MODEL_B"])]
    pub compare: Option<Vec<PathBuf>>,
    /// The folder to write the report, worst.rrd and the metrics table into.
    #[arg(long, short)]
    pub output: PathBuf,
    /// The metric cases are ranked by.
    #[arg(long, value_parser = super::choice(&Metric::ALL, Metric::cli_name), default_value = "fde-4s")]
    pub rank_by: Metric,
    /// Cases in the worst-case list and in worst.rrd.
    #[arg(long, default_value_t = 20)]
    pub top: usize,
    /// At most this many worst cases from one track.
    #[arg(long, default_value_t = 1)]
    pub per_track: usize,
    /// Only these vehicle classes (comma-separated RounD words: car,van,truck,bus,trailer).
    #[arg(long, value_delimiter = ',', value_parser = parse_class)]
    pub class: Option<Vec<AgentClass>>,
    /// Only cases in these zones at t (comma-separated zone ids).
    #[arg(long, value_delimiter = ',')]
    pub zone: Option<Vec<u16>>,
    /// Only these true maneuvers: LOCATION or LOCATION:ACCELERATION, e.g. 3 or
    /// 3:slowing_down (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub maneuver: Option<Vec<ManeuverFilter>>,
    /// Only cases with at least this FDE (m).
    #[arg(long)]
    pub min_fde: Option<f64>,
    /// First frame of each recording.
    #[arg(long)]
    pub from_frame: Option<u32>,
    /// Last frame of each recording.
    #[arg(long)]
    pub to_frame: Option<u32>,
    /// The baseline to compare with.
    #[arg(long, value_parser = super::choice(&Baseline::ALL, Baseline::cli_name), default_value = "cv")]
    pub baseline: Baseline,
    /// Context shown before and after each worst case, s.
    #[arg(long, default_value_t = 4.0)]
    pub context_s: f64,
    /// Write the metrics table as CSV instead of Parquet.
    #[arg(long)]
    pub csv: bool,
    /// Also write a clip of each worst case: `clips/case_NN.mp4` (the case's span, following
    /// the ego) and `clips/case_NN.gif`, which report.md shows.
    #[arg(long)]
    pub clips: bool,
    /// Live viewing of worst.rrd.
    #[command(flatten)]
    pub live: super::LiveArgs,
}

fn parse_class(word: &str) -> Result<AgentClass, String> {
    AgentClass::parse(word.trim()).ok_or_else(|| {
        format!("expected a RounD class (car, van, truck, bus, trailer, motorcycle, bicycle, pedestrian), found {word:?}")
    })
}

/// Opens the MCAP at `path` with the site of its location.
pub(crate) fn open_input(path: &Path) -> anyhow::Result<Input> {
    let bag = Bag::open(path).with_context(|| format!("failed to open {}", path.display()))?;
    let site = super::inputs::site_of_bag(&bag)?;
    Ok(Input { bag, site })
}

/// The MCAP files of `paths` recorded at the models' location (one line on stderr names
/// those used and skipped), each with its site.
fn open_at_location(
    paths: &[PathBuf],
    models: &[(&Path, &Predictor)],
    quiet: bool,
) -> anyhow::Result<Vec<Input>> {
    let (first, predictor) = models[0];
    let location = predictor.config.location_id;
    if let Some((dir, other)) = models
        .iter()
        .find(|(_, p)| p.config.location_id != location)
    {
        anyhow::bail!(
            "the model {} is for {}, but {} is for {}",
            dir.display(),
            roundview::round::location_label(other.config.location_id),
            first.display(),
            roundview::round::location_label(location)
        );
    }
    let bags = super::inputs::mcap_files(paths)?
        .iter()
        .map(|path| Bag::open(path).with_context(|| format!("failed to open {}", path.display())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let bags = super::inputs::keep_at_location(
        bags,
        |bag| {
            let meta = bag.recording_meta();
            Ok((meta.recording_id, meta.location_id))
        },
        location,
        "the model is for another location",
        quiet,
    )?;
    bags.into_iter()
        .map(|bag| {
            let site = super::inputs::site_of_bag(&bag)?;
            Ok(Input { bag, site })
        })
        .collect()
}

fn load(dir: &Path) -> anyhow::Result<Predictor> {
    Predictor::load(dir).with_context(|| format!("failed to load the model {}", dir.display()))
}

/// Runs `roundview triage`.
pub fn run(args: TriageArgs, progress: bool) -> anyhow::Result<()> {
    // Window by window: the pages each window frees go back to the kernel at once.
    roundview::process::return_freed_pages_soon();
    if args.top == 0 {
        anyhow::bail!("--top must be at least 1");
    }
    let options = TriageOptions {
        metric: args.rank_by,
        top: args.top,
        per_track: args.per_track,
        filter: Filter {
            classes: args.class.clone(),
            zones: args.zone.clone(),
            maneuvers: args.maneuver.clone(),
            min_fde_m: args.min_fde,
        },
        frames: match (args.from_frame, args.to_frame) {
            (None, None) => None,
            (a, b) => Some((a.unwrap_or(0), b.unwrap_or(u32::MAX))),
        },
        baseline: args.baseline,
        csv: args.csv,
        context_s: args.context_s,
        live: args.live.live(),
        clips: args.clips,
    };
    if let Some(models) = &args.compare {
        let started = Instant::now();
        let bar = super::progress_bar(progress, "comparing");
        let mut report_progress = super::report_to(&bar);
        let (a, b) = (load(&models[0])?, load(&models[1])?);
        let inputs = open_at_location(
            &args.inputs,
            &[(&models[0], &a), (&models[1], &b)],
            !progress,
        )?;
        let names = [
            format!("{} ({})", a.config.variant.name(), models[0].display()),
            format!("{} ({})", b.config.variant.name(), models[1].display()),
        ];
        let short = super::models::model_names(&models[..2]);
        let report = roundview::triage::compare(
            &inputs,
            [
                roundview::replay::ReplayModel {
                    name: &short[0],
                    predictor: &a,
                },
                roundview::replay::ReplayModel {
                    name: &short[1],
                    predictor: &b,
                },
            ],
            names,
            &options,
            &args.output,
            &mut report_progress,
        )
        .context("failed to compare the models")?;
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let mut text = format!(
            "compared {} and {} on {} cases in {:.1} s: A worse on {}, B worse on {}\n",
            report.names[0],
            report.names[1],
            report.pairs.len(),
            started.elapsed().as_secs_f64(),
            report.a_worse.len(),
            report.b_worse.len()
        );
        for file in &report.files {
            text.push_str(&format!("wrote {}\n", super::shown(file).display()));
        }
        return super::print(&text);
    }
    let model = super::models::model_or_default(&args.model)?;
    let predictor = load(&model)?;
    let inputs = open_at_location(&args.inputs, &[(&model, &predictor)], !progress)?;
    run_triage(&inputs, &predictor, &options, &args.output, progress, true)
}

/// Triages, prints the figures (when `figures`), the five worst cases and the files written.
pub(crate) fn run_triage(
    inputs: &[Input],
    predictor: &Predictor,
    options: &TriageOptions,
    output: &Path,
    progress: bool,
    figures: bool,
) -> anyhow::Result<()> {
    let started = Instant::now();
    let bar = super::progress_bar(progress, "triaging");
    let mut report_progress = super::report_to(&bar);
    let report =
        roundview::triage::triage(inputs, predictor, options, output, &mut report_progress)
            .context("triage failed")?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let mut text = format!(
        "triaged {} recording(s) with {} in {:.1} s: {} predictions, {} pass the filter ({})\n{}worst cases by {}:\n",
        inputs.len(),
        predictor.config.variant.name(),
        started.elapsed().as_secs_f64(),
        report.predictions,
        report.selected.len(),
        options.filter.describe(),
        if figures {
            table(&report.figures)
        } else {
            String::new()
        },
        options.metric.name()
    );
    text.push_str("  rank  rec  track  frame   value    FDE  baseline\n");
    for (rank, &i) in report.worst.iter().take(5).enumerate() {
        let c = &report.cases[i];
        text.push_str(&format!(
            "  {:>4}  {:>3}  {:>5}  {:>5}  {:>6.2} {:>6.2}  {:>8.2}\n",
            rank + 1,
            format!("{:02}", c.recording_id),
            c.track_id,
            c.frame,
            options.metric.of(c),
            c.errors.fde_m,
            c.baseline_errors.fde_m
        ));
    }
    for file in &report.files {
        text.push_str(&format!("wrote {}\n", super::shown(file).display()));
    }
    super::print(&text)
}
