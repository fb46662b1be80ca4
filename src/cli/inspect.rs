//! `roundview inspect`: summarise recordings.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::config::MethodConfig;
use crate::round::resolve_recordings;
use crate::summary::{overlaps_table, summarize};

/// Arguments of `roundview inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A dataset folder, its data/ folder, or one file of a recording (XX_tracks.csv).
    pub input: PathBuf,
    /// Only these recordings of a folder (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub recordings: Option<Vec<u32>>,
    /// Site file for the zones (default: the embedded Neuweiler site).
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also list the pairs of road users whose boxes overlap (always in the JSON).
    #[arg(long)]
    pub overlaps: bool,
}

/// Runs `roundview inspect`.
pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let site = super::load_site(args.site.as_deref())?;
    let method = MethodConfig::default();
    let recordings = resolve_recordings(&args.input, args.recordings.as_deref())
        .with_context(|| format!("failed to find recordings in {}", args.input.display()))?;
    let mut summaries = Vec::new();
    for files in &recordings {
        let recording = super::read_at_site(files, &site)?;
        let summary = summarize(&recording, &site, method.acceleration_threshold_mps2);
        if !args.json {
            super::print(&summary.to_string())?;
            if args.overlaps {
                super::print(&overlaps_table(&summary.overlaps))?;
            }
        }
        summaries.push(summary);
    }
    if args.json {
        super::print(&(serde_json::to_string_pretty(&summaries)? + "\n"))?;
    }
    Ok(())
}
