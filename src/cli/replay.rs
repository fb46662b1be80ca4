//! `roundview replay`: an MCAP recording through a trained predictor into a Rerun recording.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use crate::bag::Bag;
use crate::metrics::table;
use crate::model::{Baseline, Predictor};
use crate::replay::{ReplayOptions, ReplayReport, replay};

/// Arguments of `roundview replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// MCAP files written by `roundview convert`, or folders of them (a shell glob works).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// A model directory (default: the shipped 3D-A model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The Rerun recording to write (the figures go beside it as .json); for several
    /// recordings a folder, written as XX.rrd.
    #[arg(long, short)]
    pub output: PathBuf,
    /// First frame.
    #[arg(long)]
    pub from_frame: Option<u32>,
    /// Last frame.
    #[arg(long)]
    pub to_frame: Option<u32>,
    /// First time in s (instead of --from-frame).
    #[arg(long, conflicts_with = "from_frame")]
    pub from_s: Option<f64>,
    /// Last time in s (instead of --to-frame).
    #[arg(long, conflicts_with = "to_frame")]
    pub to_s: Option<f64>,
    /// Only these egos (comma-separated track ids).
    #[arg(long, value_delimiter = ',')]
    pub tracks: Option<Vec<u32>>,
    /// Modes drawn per prediction.
    #[arg(long, default_value_t = 3)]
    pub modes: usize,
    /// Predict every this many frames (a multiple of 4).
    #[arg(long, default_value_t = 4)]
    pub rate: u32,
    /// The baseline to compare with.
    #[arg(long, value_enum, default_value = "cv")]
    pub baseline: Baseline,
    /// Live viewing.
    #[command(flatten)]
    pub live: super::LiveArgs,
}

/// The shipped default model.
pub fn default_model() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/3d-a")
}

/// Runs `roundview replay`.
pub fn run(args: ReplayArgs, progress: bool) -> anyhow::Result<()> {
    let model = args.model.clone().unwrap_or_else(default_model);
    let predictor = Predictor::load(&model)
        .with_context(|| format!("failed to load the model {}", model.display()))?;
    let paths = super::triage::mcap_files(&args.inputs)?;
    let several = paths.len() > 1 || args.output.extension().is_none_or(|e| e != "rrd");
    let bags = paths
        .iter()
        .map(|p| Bag::open(p).with_context(|| format!("failed to open {}", p.display())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let bags = if several {
        std::fs::create_dir_all(&args.output).with_context(|| {
            format!(
                "failed to create the output folder {}",
                args.output.display()
            )
        })?;
        super::inputs::keep_at_location(
            bags,
            |bag| {
                let meta = bag.recording_meta();
                Ok((meta.recording_id, meta.location_id))
            },
            predictor.config.location_id,
            "the model is for another location",
            !progress,
        )?
    } else {
        bags
    };
    for bag in &bags {
        let output = match several {
            true => args
                .output
                .join(format!("{:02}.rrd", bag.recording_meta().recording_id)),
            false => args.output.clone(),
        };
        replay_one(&args, bag, &predictor, &output, progress)?;
    }
    Ok(())
}

fn replay_one(
    args: &ReplayArgs,
    bag: &Bag,
    predictor: &Predictor,
    output: &Path,
    progress: bool,
) -> anyhow::Result<()> {
    let rate = bag.recording_meta().frame_rate_hz;
    let to_frame = |s: f64| (s * rate).round().max(0.0) as u32;
    let first = args.from_frame.or(args.from_s.map(to_frame)).unwrap_or(0);
    let last = args
        .to_frame
        .or(args.to_s.map(to_frame))
        .unwrap_or(u32::MAX);
    let options = ReplayOptions {
        frames: Some((first, last)),
        tracks: args.tracks.clone(),
        modes: args.modes,
        rate_frames: args.rate,
        baseline: args.baseline,
        live: args.live.live(),
        ..ReplayOptions::default()
    };
    run_replay(bag, predictor, &options, output, progress)?;
    Ok(())
}

/// Replays, writes the JSON figures beside the .rrd and prints the table.
pub fn run_replay(
    bag: &Bag,
    predictor: &Predictor,
    options: &ReplayOptions,
    output: &Path,
    progress: bool,
) -> anyhow::Result<ReplayReport> {
    let meta = bag.recording_meta();
    if meta.location_id != predictor.config.location_id {
        anyhow::bail!(
            "{}: recording {:02} is at {}, but the model ({}) is for {}",
            bag.path().display(),
            meta.recording_id,
            crate::round::location_label(meta.location_id),
            predictor.config.variant.name(),
            crate::round::location_label(predictor.config.location_id)
        );
    }
    let site = super::inputs::site_of_bag(bag)?;
    let started = Instant::now();
    let bar = super::progress_bar(progress, "replaying");
    let mut report_progress = super::report_to(&bar);
    let report = replay(bag, &site, predictor, options, output, &mut report_progress)
        .with_context(|| format!("failed to replay {}", bag.path().display()))?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let json_path = output.with_extension("json");
    let json = serde_json::json!({
        "recording_id": report.recording_id,
        "frames": report.frames,
        "predictions": report.predictions,
        "model": predictor.config.variant.name(),
        "figures": report.figures,
    });
    crate::round::write_atomically(
        &json_path,
        (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
    )
    .context("failed to write the figures")?;
    let seconds =
        f64::from(report.frames.1 - report.frames.0 + 1) / bag.recording_meta().frame_rate_hz;
    let elapsed = started.elapsed().as_secs_f64();
    super::print(&format!(
        "replayed recording {:02}, frames {}..={} ({:.0} s of traffic) in {:.1} s ({:.1}x real time): {} predictions\n{}wrote {} and {}\nopen it with: rerun {}\n",
        report.recording_id,
        report.frames.0,
        report.frames.1,
        seconds,
        elapsed,
        seconds / elapsed.max(1e-9),
        report.predictions,
        table(&report.figures),
        super::shown(output).display(),
        super::shown(&json_path).display(),
        super::shown(output).display()
    ))?;
    Ok(report)
}
