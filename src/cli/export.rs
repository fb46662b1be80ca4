//! `roundview export`: MCAP -> the four RounD files.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use roundview::bag::Bag;
use roundview::round::write_recording;

/// Arguments of `roundview export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// An MCAP file written by `roundview convert` (of any levelX dataset).
    pub input: PathBuf,
    /// Output folder: the files go to OUT/data/XX_* (names from the recording id only).
    #[arg(long, short)]
    pub output: PathBuf,
}

/// Runs `roundview export`.
pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    if roundview::bag::is_family(&args.input).context("failed to open the MCAP file")? {
        let (dataset, id, rows, tracks) =
            roundview::bag::export_family(&args.input, &args.output.join("data"))
                .context("failed to write the files back")?;
        return super::print(&format!(
            "wrote {dataset} recording {id:02}: {rows} rows\n  {}\n{}",
            super::shown(&tracks).display(),
            export_map(&args)?
        ));
    }
    let bag = Bag::open(&args.input).context("failed to open the MCAP file")?;
    let recording = bag
        .to_recording()
        .context("failed to read the recording back")?;
    let files = write_recording(&recording, &args.output.join("data"))
        .context("failed to write the RounD files")?;
    super::print(&format!(
        "wrote recording {:02}: {} tracks, {} rows\n  {}\n{}",
        recording.meta.recording_id,
        recording.num_tracks(),
        recording.tracks.len(),
        super::shown(&files.tracks).display(),
        export_map(&args)?
    ))
}

/// Puts the Lanelet2 map the recording was converted with back where it was in the dataset
/// folder (`maps/...` under the output folder), byte for byte; returns the line that says so
/// (empty without a map).
fn export_map(args: &ExportArgs) -> anyhow::Result<String> {
    let Some((relative, osm)) =
        roundview::bag::dataset_map_file(&args.input).context("failed to read the MCAP file")?
    else {
        return Ok(String::new());
    };
    let path = args.output.join(relative);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("failed to create {}", parent.display()))?;
    }
    roundview::fsio::write_atomically(&path, &osm)
        .with_context(|| format!("failed to write {}", path.display()))?;
    Ok(format!("  {}\n", super::shown(&path).display()))
}
