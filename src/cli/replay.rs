//! `roundview replay`: an MCAP recording through a trained predictor into a Rerun recording.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use roundview::bag::Bag;
use roundview::metrics::table;
use roundview::model::Baseline;
use roundview::replay::{ReplayModel, ReplayOptions, ReplayOutputs, ReplayReport, replay};

/// Arguments of `roundview replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// MCAP files written by `roundview convert`, or folders of them (a shell glob works).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// A model directory (default: the shipped 3D-A model); repeat it (up to 4) to draw
    /// several models side by side in one .rrd, each in its own view and entity tree
    /// (`world/predictions/<directory name>`), on one time cursor.
    #[arg(long, value_name = "DIR")]
    pub model: Vec<PathBuf>,
    /// What to write: a Rerun recording (`x.rrd`), a review MCAP for Foxglove (`x.mcap`),
    /// or, for several recordings, a folder (written as XX.rrd). The figures go beside it
    /// as .json.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Also write the review MCAP (the scene and the predictions for Foxglove): to FILE
    /// (`--mcap=FILE`), or without one beside the .rrd (XX.mcap in a folder).
    #[arg(long, num_args = 0..=1, require_equals = true, value_name = "FILE")]
    pub mcap: Option<Option<PathBuf>>,
    /// Also write a video of the top view (H.264 MP4, 1280x720, every frame of the range,
    /// several models side by side): to FILE (`--video=FILE`), or beside the .rrd. `-o
    /// x.mp4` writes the video alone.
    #[arg(long, num_args = 0..=1, require_equals = true, value_name = "FILE")]
    pub video: Option<Option<PathBuf>>,
    /// The video follows this road user (centred on it, 70 m wide) instead of showing the
    /// whole site.
    #[arg(long, value_name = "TRACK")]
    pub follow: Option<u32>,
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
    #[arg(long, value_parser = super::choice(&Baseline::ALL, Baseline::cli_name), default_value = "cv")]
    pub baseline: Baseline,
    /// Live viewing.
    #[command(flatten)]
    pub live: super::LiveArgs,
}

/// Runs `roundview replay`.
pub fn run(args: ReplayArgs, progress: bool) -> anyhow::Result<()> {
    // Window by window: the pages each window frees go back to the kernel at once.
    roundview::process::return_freed_pages_soon();
    let (dirs, predictors) = super::models::load_models(&args.model)?;
    let names = super::models::model_names(&dirs);
    let models: Vec<ReplayModel> = names
        .iter()
        .zip(&predictors)
        .map(|(name, predictor)| ReplayModel { name, predictor })
        .collect();
    let predictor = &predictors[0];
    let paths = super::inputs::mcap_files(&args.inputs)?;
    let target = output_target(&args.output)?;
    let several = paths.len() > 1 || target == Target::Folder;
    if several && matches!(args.video, Some(Some(_))) {
        anyhow::bail!(
            "--video=FILE names one file, but {} recordings are replayed into a folder: pass --video without a file to write XX.mp4 beside each XX.rrd",
            paths.len()
        );
    }
    if several && matches!(args.mcap, Some(Some(_))) {
        anyhow::bail!(
            "--mcap=FILE names one file, but {} recordings are replayed into a folder: pass --mcap without a file to write XX.mcap beside each XX.rrd",
            paths.len()
        );
    }
    if several && target != Target::Folder {
        anyhow::bail!(
            "{} recordings are replayed, but -o {} names one file: pass a folder",
            paths.len(),
            args.output.display()
        );
    }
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
        let outputs = match target {
            Target::Folder => {
                let rrd = args
                    .output
                    .join(format!("{:02}.rrd", bag.recording_meta().recording_id));
                ReplayOutputs {
                    mcap: args.mcap.as_ref().map(|_| rrd.with_extension("mcap")),
                    video: args.video.as_ref().map(|_| rrd.with_extension("mp4")),
                    rrd: Some(rrd),
                    gif: None,
                }
            }
            Target::Rrd => ReplayOutputs {
                mcap: args.mcap.as_ref().map(|file| {
                    file.clone()
                        .unwrap_or_else(|| args.output.with_extension("mcap"))
                }),
                video: args.video.as_ref().map(|file| {
                    file.clone()
                        .unwrap_or_else(|| args.output.with_extension("mp4"))
                }),
                rrd: Some(args.output.clone()),
                gif: None,
            },
            Target::Mcap => ReplayOutputs {
                mcap: Some(args.output.clone()),
                ..ReplayOutputs::default()
            },
            Target::Mp4 => ReplayOutputs {
                video: Some(args.output.clone()),
                ..ReplayOutputs::default()
            },
        };
        replay_one(&args, bag, &models, &outputs, progress)?;
    }
    Ok(())
}

/// What `-o` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    /// A Rerun recording.
    Rrd,
    /// A review MCAP.
    Mcap,
    /// A video.
    Mp4,
    /// A folder of them (one per recording).
    Folder,
}

/// What `-o PATH` names, from its extension: `.rrd`, `.mcap`, or a folder (an existing one,
/// or a name without an extension); anything else is an error.
fn output_target(path: &Path) -> anyhow::Result<Target> {
    if path.is_dir() {
        return Ok(Target::Folder);
    }
    match path.extension().map(|e| e.to_string_lossy().to_lowercase()) {
        None => Ok(Target::Folder),
        Some(e) if e == "rrd" => Ok(Target::Rrd),
        Some(e) if e == "mcap" => Ok(Target::Mcap),
        Some(e) if e == "mp4" => Ok(Target::Mp4),
        Some(e) => anyhow::bail!(
            "-o {}: unknown output extension .{e}: expected .rrd (a Rerun recording), .mcap (a review MCAP for Foxglove), .mp4 (a video) or a folder",
            path.display()
        ),
    }
}

fn replay_one(
    args: &ReplayArgs,
    bag: &Bag,
    models: &[ReplayModel],
    outputs: &ReplayOutputs,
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
        follow: args.follow,
        ..ReplayOptions::default()
    };
    run_replay(bag, models, &options, outputs, progress)?;
    Ok(())
}

/// Replays, writes the JSON figures beside the .rrd (or the review MCAP) and prints the
/// table.
pub fn run_replay(
    bag: &Bag,
    models: &[ReplayModel],
    options: &ReplayOptions,
    outputs: &ReplayOutputs,
    progress: bool,
) -> anyhow::Result<ReplayReport> {
    let Some(predictor) = models.first().map(|m| m.predictor) else {
        anyhow::bail!("a replay needs a model");
    };
    let meta = bag.recording_meta();
    if meta.location_id != predictor.config.location_id {
        anyhow::bail!(
            "{}: recording {:02} is at {}, but the model ({}) is for {}",
            bag.path().display(),
            meta.recording_id,
            roundview::round::location_label(meta.location_id),
            predictor.config.variant.name(),
            roundview::round::location_label(predictor.config.location_id)
        );
    }
    let site = super::inputs::site_of_bag(bag)?;
    let started = Instant::now();
    let bar = super::progress_bar(progress, "replaying");
    let mut report_progress = super::report_to(&bar);
    let report = replay(bag, &site, models, options, outputs, &mut report_progress)
        .with_context(|| format!("failed to replay {}", bag.path().display()))?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let Some(output) = outputs
        .rrd
        .as_ref()
        .or(outputs.mcap.as_ref())
        .or(outputs.video.as_ref())
    else {
        anyhow::bail!("a replay needs an output");
    };
    let json_path = output.with_extension("json");
    let json = serde_json::json!({
        "recording_id": report.recording_id,
        "frames": report.frames,
        "predictions": report.predictions,
        "model": predictor.config.variant.name(),
        "models": models
            .iter()
            .map(|m| serde_json::json!({"name": m.name, "variant": m.predictor.config.variant.name()}))
            .collect::<Vec<_>>(),
        "figures": report.figures,
    });
    roundview::fsio::write_atomically(
        &json_path,
        (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
    )
    .context("failed to write the figures")?;
    let seconds =
        f64::from(report.frames.1 - report.frames.0 + 1) / bag.recording_meta().frame_rate_hz;
    let elapsed = started.elapsed().as_secs_f64();
    let mut wrote: Vec<String> = [
        outputs.rrd.as_ref(),
        outputs.mcap.as_ref(),
        outputs.video.as_ref(),
        outputs.gif.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(|p| super::shown(p).display().to_string())
    .collect();
    wrote.push(super::shown(&json_path).display().to_string());
    let mut open = String::new();
    if let Some(rrd) = &outputs.rrd {
        open.push_str(&format!(
            "open it with: rerun {}\n",
            super::shown(rrd).display()
        ));
    }
    if let Some(mcap) = &outputs.mcap {
        open.push_str(&format!(
            "open {} in Foxglove with the layout assets/foxglove/roundview-layout.json\n",
            super::shown(mcap).display()
        ));
    }
    super::print(&format!(
        "replayed recording {:02}, frames {}..={} ({:.0} s of traffic) in {:.1} s ({:.1}x real time): {} predictions\n{}wrote {}\n{open}",
        report.recording_id,
        report.frames.0,
        report.frames.1,
        seconds,
        elapsed,
        seconds / elapsed.max(1e-9),
        report.predictions,
        table(&report.figures),
        wrote.join(", "),
    ))?;
    Ok(report)
}
