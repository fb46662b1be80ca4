//! What the commands share about their input recordings: finding them in several paths with
//! an id selection, reading them with the reader's warnings, the site of each location, and
//! choosing the recordings of one location for the method's commands.

use std::path::{Path, PathBuf};

use anyhow::Context;

use roundview::bag::Bag;
use roundview::levelx::Dataset;
use roundview::round::{
    ReadOptions, Reading, RecordingFiles, RecordingIds, location_label, read_recording_meta_file,
    read_recording_with, resolve_all,
};
use roundview::site::Site;
use roundview::site::lanelet2::Lanelet2Map;
use roundview::site::wgs84::Georeference;

/// The recordings that `paths` name, restricted to `ids`.
pub(crate) fn find(
    paths: &[PathBuf],
    ids: Option<&RecordingIds>,
) -> anyhow::Result<Vec<RecordingFiles>> {
    let shown: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    resolve_all(paths, ids.map(|ids| ids.0.as_slice()))
        .with_context(|| format!("failed to find recordings in {}", shown.join(", ")))
}

/// Reads one recording with `options`.
pub(crate) fn read(files: &RecordingFiles, options: ReadOptions) -> anyhow::Result<Reading> {
    let what = if options.strict { " (--strict)" } else { "" };
    read_recording_with(files, options)
        .with_context(|| format!("failed to read recording {:02}{what}", files.recording_id))
}

/// Parses `--dataset` (highD, inD, rounD, exiD, uniD, in any case).
pub(crate) fn parse_dataset(text: &str) -> Result<Dataset, String> {
    Dataset::parse(text).ok_or_else(|| {
        format!("`{text}` is not a levelX dataset (expected highD, inD, rounD, exiD or uniD)")
    })
}

/// Reads one recording of highD, inD, exiD or uniD; under `strict` a warning is an error.
pub(crate) fn read_family(
    files: &RecordingFiles,
    dataset: Dataset,
    strict: bool,
) -> anyhow::Result<(
    roundview::levelx::FamilyRecording,
    Vec<roundview::round::FormatError>,
)> {
    let what = format!(
        "failed to read {dataset} recording {:02}",
        files.recording_id
    );
    let (recording, warnings) =
        roundview::levelx::read_family(&roundview::levelx::family_files(files, dataset), dataset)
            .with_context(|| what.clone())?;
    if strict && let Some(first) = warnings.first() {
        return Err(anyhow::Error::new(first.clone()).context(format!("{what} (--strict)")));
    }
    Ok((recording, warnings))
}

/// Ids as a user reads them: `00, 01, 02-23`.
pub(crate) fn id_ranges(ids: &[u32]) -> String {
    let mut ids = ids.to_vec();
    ids.sort_unstable();
    ids.dedup();
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        parts.push(match j - i {
            0 => format!("{:02}", ids[i]),
            1 => format!("{:02}, {:02}", ids[i], ids[j]),
            _ => format!("{:02}-{:02}", ids[i], ids[j]),
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// The site of `location_id`: the site file the user passed when it is at that location,
/// else the embedded one, else an error saying what to do.
pub(crate) fn site_of_location(location_id: u32, chosen: Option<&Site>) -> anyhow::Result<Site> {
    Site::for_location(location_id, chosen).ok_or_else(|| {
        anyhow::anyhow!(
            "roundview has no site for {} (its zones define the maneuvers): pass --site with a site file for it",
            location_label(location_id)
        )
    })
}

/// The site of an MCAP recording: the site file attached at conversion, else the embedded
/// site of its location, else an error (zones, labels and predictions need a site).
pub(crate) fn site_of_bag(bag: &Bag) -> anyhow::Result<Site> {
    let path = bag.path().display();
    match bag
        .site_toml()
        .with_context(|| format!("{path}: failed to read the attached site file"))?
    {
        Some(text) => Site::from_toml(&text, Path::new("site.toml (attached to the MCAP)"))
            .with_context(|| format!("{path}: the attached site file is invalid")),
        None => site_of_location(bag.recording_meta().location_id, None)
            .with_context(|| format!("{path}: the MCAP holds no zones")),
    }
}

/// The location a method's command works at (`--location`, else the location of the site
/// file passed, else Neuweiler's) and its site.
pub(crate) fn location_and_site(
    location: Option<u32>,
    site_file: Option<&Path>,
) -> anyhow::Result<(u32, Site)> {
    let chosen = chosen_site(site_file)?;
    let location = location
        .or(chosen.as_ref().map(|s| s.location_id))
        .unwrap_or(Site::neuweiler().location_id);
    Ok((location, site_of_location(location, chosen.as_ref())?))
}

/// Loads the site file the user passed, if any.
pub(crate) fn chosen_site(path: Option<&Path>) -> anyhow::Result<Option<Site>> {
    path.map(|p| Site::load(p).context("failed to load the site file"))
        .transpose()
}

/// The recordings of `files` at `location_id` (their recordingMeta is read to tell), and one
/// line on stderr naming the recordings used and those skipped, with `why`.
pub(crate) fn at_location(
    files: Vec<RecordingFiles>,
    location_id: u32,
    why: &str,
    quiet: bool,
) -> anyhow::Result<Vec<RecordingFiles>> {
    if let Some(other) = files.iter().find_map(|f| {
        let dataset = roundview::levelx::detect(f, None);
        (dataset != Dataset::RounD).then(|| (f.tracks.clone(), dataset))
    }) {
        anyhow::bail!(
            "{} is a {} recording: the method's zones, maneuvers and models are rounD's",
            other.0.display(),
            other.1
        );
    }
    keep_at_location(
        files,
        |f| {
            let meta = read_recording_meta_file(&f.recording_meta)
                .with_context(|| format!("failed to read recording {:02}", f.recording_id))?;
            Ok((f.recording_id, meta.location_id))
        },
        location_id,
        why,
        quiet,
    )
}

/// The items at `location_id`, `of` telling an item's (recording id, location id), and one
/// line on stderr (unless `quiet`) naming the recordings used and those skipped, with `why`.
pub(crate) fn keep_at_location<T>(
    items: Vec<T>,
    of: impl Fn(&T) -> anyhow::Result<(u32, u32)>,
    location_id: u32,
    why: &str,
    quiet: bool,
) -> anyhow::Result<Vec<T>> {
    let mut used = Vec::new();
    let mut used_ids = Vec::new();
    let mut skipped: Vec<(u32, u32)> = Vec::new();
    for item in items {
        let (id, location) = of(&item)?;
        if location == location_id {
            used.push(item);
            used_ids.push(id);
        } else {
            skipped.push((id, location));
        }
    }
    if used.is_empty() {
        let found: Vec<String> = skipped
            .iter()
            .map(|(id, location)| format!("{id:02} at {}", location_label(*location)))
            .collect();
        anyhow::bail!(
            "no recording at {} ({why}); found {}",
            location_label(location_id),
            found.join(", ")
        );
    }
    if !quiet {
        let mut line = format!(
            "using recordings {} at {}",
            id_ranges(&used_ids),
            location_label(location_id)
        );
        if !skipped.is_empty() {
            let mut locations: Vec<u32> = skipped.iter().map(|(_, l)| *l).collect();
            locations.sort_unstable();
            locations.dedup();
            let parts: Vec<String> = locations
                .iter()
                .map(|&l| {
                    let ids: Vec<u32> = skipped
                        .iter()
                        .filter(|(_, at)| *at == l)
                        .map(|(id, _)| *id)
                        .collect();
                    format!("{} (at {})", id_ranges(&ids), location_label(l))
                })
                .collect();
            line.push_str(&format!("; skipped {}: {why}", parts.join(", ")));
        }
        eprintln!("{line}");
    }
    Ok(used)
}

/// The Lanelet2 map of the recording's location from its dataset folder's `maps/`, where
/// there is one that can be read and placed; otherwise a note says why it was left out (a map
/// is never a reason to refuse a recording).
pub(crate) fn lanelet2_map(
    files: &RecordingFiles,
    location_id: u32,
    georeference: Option<Georeference>,
    notes: &mut Vec<String>,
) -> Option<Lanelet2Map> {
    let data_dir = files.tracks.parent()?;
    let (path, search_notes) = roundview::site::lanelet2::find(data_dir, location_id);
    notes.extend(search_notes.into_iter().map(|n| format!("warning: {n}")));
    let path = path?;
    let Some(georeference) = georeference else {
        notes.push(format!(
            "warning: left out the Lanelet2 map {}: the recordingMeta has no latLocation, \
             lonLocation, xUtmOrigin and yUtmOrigin to place it by",
            super::shown(&path).display()
        ));
        return None;
    };
    match Lanelet2Map::load(&path, &georeference) {
        Ok(mut map) => {
            map.file_name = roundview::site::lanelet2::dataset_relative(&path);
            notes.push(map.summary());
            Some(map)
        }
        Err(e) => {
            notes.push(format!(
                "warning: left out the Lanelet2 map {}: {e}",
                super::shown(&path).display()
            ));
            None
        }
    }
}

/// The MCAP files named by the arguments: files as given, folders by their `*.mcap` files.
pub(crate) fn mcap_files(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("failed to list {}", input.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect();
            if found.is_empty() {
                anyhow::bail!("{}: the folder holds no .mcap files", input.display());
            }
            found.sort();
            out.extend(found);
        } else {
            out.push(input.clone());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_read_as_ranges() {
        assert_eq!(
            id_ranges(&[0, 1, 2, 3, 5, 7, 8, 23]),
            "00-03, 05, 07, 08, 23"
        );
        assert_eq!(id_ranges(&[2]), "02");
    }
}
