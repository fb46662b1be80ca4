//! The levelX family of drone datasets (highD, inD, rounD, exiD, uniD), which share one file
//! layout per recording (`XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv` and a
//! background image) with a schema per dataset (`schema.rs`). rounD, the method's dataset, is
//! read into typed columns by [`crate::round`]; the other four by `read.rs`, which checks the
//! columns their public readers rely on and keeps every row as it was written, so that
//! `convert` and `export` give the files back byte for byte and every column survives.

mod read;
mod schema;
mod summary;

pub use read::{FamilyFiles, FamilyRecording, FamilyRows, FamilyTrack, read_family};
pub use schema::{Dataset, FileSchema, Kind};
pub use summary::FamilySummary;

use std::path::Path;

use crate::round::{RecordingFiles, RoundError};

/// The first line of a file, without its line break.
fn header_of(path: &Path) -> Result<String, RoundError> {
    use std::io::BufRead;
    let file = std::fs::File::open(path).map_err(|source| RoundError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut line = String::new();
    std::io::BufReader::new(file)
        .read_line(&mut line)
        .map_err(|source| RoundError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(line.trim_end_matches(['\n', '\r']).to_string())
}

/// Which dataset a recording belongs to: `chosen` (the user's `--dataset`) when given, else
/// what the tracks header says (highD's and exiD's columns are their own), else, among the
/// datasets that share rounD's layout (inD, rounD, uniD), the folder's name
/// (`inD-dataset-v1.0`, as lxd-io reads it), else rounD. A header that fits no dataset is
/// left to the reader, whose error names the column.
pub fn detect(files: &RecordingFiles, chosen: Option<Dataset>) -> Dataset {
    let by_header = header_of(&files.tracks).ok().and_then(|header| {
        let columns: Vec<&str> = header.split(',').collect();
        Dataset::from_tracks_header(&columns)
    });
    chosen
        .or(by_header)
        .unwrap_or_else(|| match Dataset::from_path(&files.tracks) {
            Some(d @ (Dataset::InD | Dataset::UniD)) => d,
            _ => Dataset::RounD,
        })
}

/// The dataset of every recording in `files`, which must be one: a folder that mixes two
/// datasets is an error naming a file of each.
pub fn detect_all(
    files: &[RecordingFiles],
    chosen: Option<Dataset>,
) -> Result<Vec<Dataset>, RoundError> {
    let datasets: Vec<Dataset> = files.iter().map(|f| detect(f, chosen)).collect();
    for (i, (f, d)) in files.iter().zip(&datasets).enumerate() {
        let same_folder = |g: &RecordingFiles| g.tracks.parent() == f.tracks.parent();
        if let Some((g, e)) = files[..i]
            .iter()
            .zip(&datasets)
            .find(|(g, e)| same_folder(g) && *e != d)
        {
            return Err(RoundError::Dataset {
                path: f.tracks.clone(),
                message: format!(
                    "is a {d} recording, but {} in the same folder is {e}: a folder holds one dataset",
                    g.tracks.display()
                ),
            });
        }
    }
    Ok(datasets)
}

/// The files of a levelX recording that [`RecordingFiles`] names.
pub fn family_files(files: &RecordingFiles, dataset: Dataset) -> FamilyFiles {
    let dir = files.tracks.parent().unwrap_or(Path::new("."));
    FamilyFiles::in_dir(dir, files.recording_id, dataset)
}
