//! `roundview inspect`: summarise recordings.

use std::path::PathBuf;

use clap::Args;

use super::inputs;
use roundview::config::MethodConfig;
use roundview::levelx::{Dataset, FamilySummary, detect_all};
use roundview::round::{ReadOptions, RecordingIds};
use roundview::site::Site;
use roundview::summary::{overlaps_table, summarize};

/// Arguments of `roundview inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Recordings: dataset folders, data/ folders or a recording's files (XX_tracks.csv; a
    /// shell glob works).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Only these recordings: ids and ranges, e.g. `2-23` or `0,1,5-9`.
    #[arg(long)]
    pub recordings: Option<RecordingIds>,
    /// Site file for the zones of the recordings at its location (default: the embedded site
    /// of each recording's location; without one, zones and routes are left out).
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Refuse a recording whose derived meta fields disagree with its tracks (without it,
    /// that is a warning in the summary).
    #[arg(long)]
    pub strict: bool,
    /// The summaries as JSON.
    #[command(flatten)]
    pub json: super::JsonArg,
    /// Also list the pairs of road users whose boxes overlap (always in the JSON).
    #[arg(long)]
    pub overlaps: bool,
    /// The levelX dataset of the recordings (highD, inD, rounD, exiD, uniD); by default told
    /// from the tracks header and the folder's name, else rounD.
    #[arg(long, value_parser = inputs::parse_dataset)]
    pub dataset: Option<Dataset>,
}

/// Runs `roundview inspect`.
pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let chosen = inputs::chosen_site(args.site.as_deref())?;
    let method = MethodConfig::default();
    let recordings = inputs::find(&args.inputs, args.recordings.as_ref())?;
    let options = ReadOptions {
        strict: args.strict,
        keep_spelling: false,
    };
    let datasets = detect_all(&recordings, args.dataset)?;
    let mut summaries = Vec::new();
    for (files, dataset) in recordings.iter().zip(datasets) {
        if dataset != Dataset::RounD {
            let (recording, warnings) = inputs::read_family(files, dataset, args.strict)?;
            let mut summary = FamilySummary::of(&recording);
            summary.warnings = warnings.iter().map(ToString::to_string).collect();
            let georeference = recording.georeference();
            let (map, warnings) = lanelet2_summary(files, recording.location_id, georeference);
            summary.lanelet2 = map;
            summary.warnings.extend(warnings);
            if args.json.text() {
                super::print(&summary.to_string())?;
            }
            summaries.push(serde_json::to_value(&summary)?);
            continue;
        }
        let reading = inputs::read(files, options)?;
        let recording = &reading.recording;
        let site = Site::for_location(recording.meta.location_id, chosen.as_ref());
        let mut summary = summarize(recording, site.as_ref(), method.acceleration_threshold_mps2);
        summary.warnings = reading.warnings.iter().map(ToString::to_string).collect();
        let georeference = Some(recording.meta.georeference());
        let (map, warnings) = lanelet2_summary(files, recording.meta.location_id, georeference);
        summary.lanelet2 = map;
        summary.warnings.extend(warnings);
        if args.json.text() {
            super::print(&summary.to_string())?;
            if args.overlaps {
                super::print(&overlaps_table(&summary.overlaps))?;
            }
        }
        summaries.push(serde_json::to_value(&summary)?);
    }
    args.json.emit(&summaries)
}

/// The one line naming the location's Lanelet2 map, where the dataset has one that can be
/// placed, and the warnings of finding it (without their `warning: ` prefix).
fn lanelet2_summary(
    files: &roundview::round::RecordingFiles,
    location_id: u32,
    georeference: Option<roundview::site::wgs84::Georeference>,
) -> (Option<String>, Vec<String>) {
    let mut notes = Vec::new();
    let map = inputs::lanelet2_map(files, location_id, georeference, &mut notes);
    let warnings = notes
        .iter()
        .filter_map(|n| n.strip_prefix("warning: ").map(str::to_string))
        .collect();
    (map.map(|m| m.summary()), warnings)
}
