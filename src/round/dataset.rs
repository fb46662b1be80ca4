//! Finding recordings on disk: a RounD dataset folder (`rounD-dataset-v1.0/` with `data/`),
//! its `data/` folder, or the files of one recording.

use std::path::{Path, PathBuf};

use super::error::RoundError;

/// The four files of one recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingFiles {
    /// The recording id (`XX`).
    pub recording_id: u32,
    /// `XX_recordingMeta.csv`.
    pub recording_meta: PathBuf,
    /// `XX_tracksMeta.csv`.
    pub tracks_meta: PathBuf,
    /// `XX_tracks.csv`.
    pub tracks: PathBuf,
    /// `XX_background.png`.
    pub background: PathBuf,
}

impl RecordingFiles {
    /// The files of recording `recording_id` in `data_dir` (whether or not they exist).
    pub fn in_dir(data_dir: &Path, recording_id: u32) -> RecordingFiles {
        let file = |suffix: &str| data_dir.join(format!("{recording_id:02}_{suffix}"));
        RecordingFiles {
            recording_id,
            recording_meta: file("recordingMeta.csv"),
            tracks_meta: file("tracksMeta.csv"),
            tracks: file("tracks.csv"),
            background: file("background.png"),
        }
    }

    /// The recording that `path` names: one of its four files, or a `data/XX` prefix.
    pub fn from_file(path: &Path) -> Option<RecordingFiles> {
        let name = path.file_name()?.to_str()?;
        let digits: String = name.chars().take_while(char::is_ascii_digit).collect();
        let rest = &name[digits.len()..];
        let known = [
            "",
            "_recordingMeta.csv",
            "_tracksMeta.csv",
            "_tracks.csv",
            "_background.png",
        ];
        if digits.is_empty() || !known.contains(&rest) {
            return None;
        }
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        Some(RecordingFiles::in_dir(dir, digits.parse().ok()?))
    }
}

/// A folder of RounD recordings.
#[derive(Debug, Clone)]
pub struct DatasetFolder {
    /// The folder that holds the `XX_*` files (the dataset's `data/`).
    pub data_dir: PathBuf,
    /// The recording ids found, ascending.
    pub recording_ids: Vec<u32>,
}

impl DatasetFolder {
    /// Opens a dataset folder (with `data/` inside) or a `data/` folder itself.
    pub fn open(path: &Path) -> Result<DatasetFolder, RoundError> {
        let nested = path.join("data");
        let data_dir = if nested.is_dir() {
            nested
        } else {
            path.to_path_buf()
        };
        let entries = std::fs::read_dir(&data_dir).map_err(|e| RoundError::io(&data_dir, e))?;
        let mut recording_ids = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|e| RoundError::io(&data_dir, e))?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if let Some(Ok(id)) = name
                .strip_suffix("_recordingMeta.csv")
                .map(str::parse::<u32>)
            {
                recording_ids.push(id);
            }
        }
        recording_ids.sort_unstable();
        if recording_ids.is_empty() {
            return Err(RoundError::Dataset {
                path: data_dir,
                message:
                    "no RounD recording here (expected files named like 02_recordingMeta.csv, \
                          in this folder or in its data/ folder)"
                        .into(),
            });
        }
        Ok(DatasetFolder {
            data_dir,
            recording_ids,
        })
    }

    /// The files of one recording of this folder.
    pub fn recording(&self, recording_id: u32) -> Result<RecordingFiles, RoundError> {
        if !self.recording_ids.contains(&recording_id) {
            return Err(RoundError::Dataset {
                path: self.data_dir.clone(),
                message: format!(
                    "no recording {recording_id:02} here (found {})",
                    self.recording_ids
                        .iter()
                        .map(|id| format!("{id:02}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        Ok(RecordingFiles::in_dir(&self.data_dir, recording_id))
    }

    /// The recordings with the given ids (all when `None`), in ascending order.
    pub fn select(&self, recording_ids: Option<&[u32]>) -> Result<Vec<RecordingFiles>, RoundError> {
        match recording_ids {
            None => Ok(self
                .recording_ids
                .iter()
                .map(|&id| RecordingFiles::in_dir(&self.data_dir, id))
                .collect()),
            Some(ids) => {
                let mut ids = ids.to_vec();
                ids.sort_unstable();
                ids.dedup();
                ids.into_iter().map(|id| self.recording(id)).collect()
            }
        }
    }
}

/// A selection of recording ids as a user writes it: ids and inclusive ranges separated by
/// commas (`2-23`, `0,1,5-9`), in ascending order without repeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingIds(pub Vec<u32>);

impl std::str::FromStr for RecordingIds {
    type Err = String;

    fn from_str(text: &str) -> Result<RecordingIds, String> {
        let number = |part: &str| -> Result<u32, String> {
            part.trim().parse().map_err(|_| {
                format!("`{part}` is not a recording id (expected ids and ranges like 0,1,5-9)")
            })
        };
        let mut ids = Vec::new();
        for part in text.split(',').filter(|p| !p.trim().is_empty()) {
            match part.split_once('-') {
                Some((first, last)) => {
                    let (first, last) = (number(first)?, number(last)?);
                    if first > last {
                        return Err(format!("the range `{part}` runs backwards"));
                    }
                    ids.extend(first..=last);
                }
                None => ids.push(number(part)?),
            }
        }
        if ids.is_empty() {
            return Err("no recording ids (expected ids and ranges like 0,1,5-9)".into());
        }
        ids.sort_unstable();
        ids.dedup();
        Ok(RecordingIds(ids))
    }
}

/// The recordings that several paths name (files, folders, or what a shell glob expanded
/// to), restricted to `recording_ids` when given, in the order of the paths and each
/// folder's ids. A recording named twice is taken once; two different recordings with the
/// same id are an error, since their outputs would have one name.
pub fn resolve_all(
    paths: &[PathBuf],
    recording_ids: Option<&[u32]>,
) -> Result<Vec<RecordingFiles>, RoundError> {
    let mut all: Vec<RecordingFiles> = Vec::new();
    for path in paths {
        let found = if path.is_dir() {
            resolve_recordings(path, recording_ids)?
        } else {
            resolve_recordings(path, None)?
                .into_iter()
                .filter(|f| recording_ids.is_none_or(|ids| ids.contains(&f.recording_id)))
                .collect()
        };
        for files in found {
            match all.iter().find(|f| f.recording_id == files.recording_id) {
                Some(same) if same == &files => {}
                Some(other) => {
                    return Err(RoundError::Dataset {
                        path: files.recording_meta.clone(),
                        message: format!(
                            "recording {:02} is also in {}: give one of them (outputs are named by recording id)",
                            files.recording_id,
                            other.recording_meta.display()
                        ),
                    });
                }
                None => all.push(files),
            }
        }
    }
    if all.is_empty() {
        return Err(RoundError::Dataset {
            path: paths.first().cloned().unwrap_or_default(),
            message: "none of the recordings asked for is here".into(),
        });
    }
    Ok(all)
}

/// The recordings a path names: one recording's file, or every recording of a folder
/// (restricted to `recording_ids` when given).
pub fn resolve_recordings(
    path: &Path,
    recording_ids: Option<&[u32]>,
) -> Result<Vec<RecordingFiles>, RoundError> {
    if path.is_dir() {
        return DatasetFolder::open(path)?.select(recording_ids);
    }
    match RecordingFiles::from_file(path) {
        Some(files) => Ok(vec![files]),
        None => Err(RoundError::Dataset {
            path: path.to_path_buf(),
            message: "not a RounD recording: expected a dataset folder, a data/ folder or one of \
                      a recording's files (XX_tracks.csv, ...)"
                .into(),
        }),
    }
}
