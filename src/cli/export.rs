//! `roundview export`: MCAP -> the four RounD files.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::bag::Bag;
use crate::round::write_recording;

/// Arguments of `roundview export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// An MCAP file written by `roundview convert`.
    pub input: PathBuf,
    /// Output folder: the files go to OUT/data/XX_* (names from the recording id only).
    #[arg(long, short)]
    pub output: PathBuf,
}

/// Runs `roundview export`.
pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let bag = Bag::open(&args.input).context("failed to open the MCAP file")?;
    let recording = bag
        .to_recording()
        .context("failed to read the recording back")?;
    let files = write_recording(&recording, &args.output.join("data"))
        .context("failed to write the RounD files")?;
    super::print(&format!(
        "wrote recording {:02}: {} tracks, {} rows\n  {}\n",
        recording.meta.recording_id,
        recording.num_tracks(),
        recording.tracks.len(),
        super::shown(&files.tracks).display()
    ))
}
