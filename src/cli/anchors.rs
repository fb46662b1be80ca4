//! `roundview anchors`: compute the 24 anchors from a dataset's training split.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::inputs;
use roundview::config::MethodConfig;
use roundview::dataset::{Split, compute_anchors, render_anchors_png};
use roundview::model::TrainingConfig;
use roundview::round::RecordingIds;

/// Arguments of `roundview anchors`.
#[derive(Debug, Args)]
pub struct AnchorsArgs {
    /// The dataset.
    #[command(flatten)]
    pub data: super::DataArg,
    /// Only these recordings: ids and ranges, e.g. `2-23` or `0,1,5-9`.
    #[arg(long)]
    pub recordings: Option<RecordingIds>,
    /// Use the recordings at this location (default: the site's location).
    #[arg(long)]
    pub location: Option<u32>,
    /// Where to write the anchors (JSON).
    #[arg(long = "output", short, alias = "out")]
    pub out: PathBuf,
    /// Also draw them into this PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Site file for the location (default: the embedded site of the location).
    #[arg(long)]
    pub site: Option<PathBuf>,
}

/// Runs `roundview anchors`.
pub fn run(args: AnchorsArgs) -> anyhow::Result<()> {
    let (location, site) = inputs::location_and_site(args.location, args.site.as_deref())?;
    let method = MethodConfig::default();
    let training = TrainingConfig::default();
    let set = args.data.samples_at(
        args.recordings.as_ref(),
        location,
        "anchors are the maneuvers of one site (--location chooses it)",
        &site,
        &method,
    )?;
    let train = set.indices(Split::Train);
    let anchors = compute_anchors(
        &set,
        &train,
        method.num_locations,
        method.num_acceleration_classes,
        training.anchor_min_samples,
        training.anchor_keep_fraction,
    )
    .with_context(|| format!("{}: no anchors", args.data.path().display()))?;
    let json = serde_json::to_string_pretty(&anchors)? + "\n";
    roundview::fsio::write_atomically(&args.out, json.as_bytes())
        .context("failed to write the anchors")?;
    if let Some(png) = &args.png {
        let bytes = render_anchors_png(&anchors)
            .map_err(anyhow::Error::msg)
            .context("failed to draw the anchors")?;
        roundview::fsio::write_atomically(png, &bytes)
            .context("failed to write the anchors' image")?;
    }
    let fallbacks = anchors.source.iter().filter(|s| *s != "pair").count();
    super::print(&format!(
        "{} anchors from {} training samples ({} with a complete future); {} fall back to a coarser set\n  {}\n",
        anchors.len(),
        train.len(),
        train.iter().filter(|&&i| set.complete_future(i)).count(),
        fallbacks,
        super::shown(&args.out).display()
    ))
}
