//! `roundview convert`: RounD recordings -> MCAP, one file per recording.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use crate::bag::write_mcap;
use crate::round::resolve_recordings;

/// Arguments of `roundview convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// A recording (one of its files) or a dataset folder.
    pub input: PathBuf,
    /// Output: a .mcap file for one recording, a folder for several (written as XX.mcap).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Only these recordings of a folder (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub recordings: Option<Vec<u32>>,
    /// Site file drawn as zones and attached (default: the embedded Neuweiler site).
    #[arg(long)]
    pub site: Option<PathBuf>,
}

fn output_path(args: &ConvertArgs, recording_id: u32, several: bool) -> PathBuf {
    if several || args.output.is_dir() {
        args.output.join(format!("{recording_id:02}.mcap"))
    } else {
        args.output.clone()
    }
}

/// Runs `roundview convert`.
pub fn run(args: ConvertArgs, progress: bool) -> anyhow::Result<()> {
    let site = super::load_site(args.site.as_deref())?;
    let recordings = resolve_recordings(&args.input, args.recordings.as_deref())
        .with_context(|| format!("failed to find recordings in {}", args.input.display()))?;
    let several = recordings.len() > 1 || args.input.is_dir() && args.output.extension().is_none();
    if several {
        std::fs::create_dir_all(&args.output).with_context(|| {
            format!(
                "failed to create the output folder {}",
                args.output.display()
            )
        })?;
    } else if let Some(parent) = args
        .output
        .parent()
        .filter(|p| !p.as_os_str().is_empty() && !p.is_dir())
    {
        anyhow::bail!("the output folder {} does not exist", parent.display());
    }
    for files in &recordings {
        let started = Instant::now();
        let recording = super::read_at_site(files, &site)?;
        let output = output_path(&args, files.recording_id, several);
        let bar = super::progress_bar(progress, &format!("converting {:02}", files.recording_id));
        let mut report = |done: u64, total: u64| {
            if let Some(bar) = &bar {
                bar.set_length(total);
                bar.set_position(done);
            }
        };
        let stats = write_mcap(&recording, &site, &output, &mut report)
            .with_context(|| format!("failed to write {}", output.display()))?;
        if let Some(bar) = bar {
            bar.finish_and_clear();
        }
        let minutes = recording.meta.duration_s / 60.0;
        super::print(&format!(
            "wrote {}: {} frames, {} messages, {:.1} MB ({:.2} MB per recording-minute) in {:.2} s\n",
            super::shown(&output).display(),
            stats.frames,
            stats.messages,
            stats.bytes as f64 / 1e6,
            stats.bytes as f64 / 1e6 / minutes.max(1e-9),
            started.elapsed().as_secs_f64()
        ))?;
    }
    Ok(())
}
