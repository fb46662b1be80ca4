//! The five levelX drone datasets and what their files must hold.
//!
//! The public readers fix the column *names* they read and leave the order and any further
//! columns open: the highD dataset's own utilities (RobertKrajewski/highD-dataset,
//! `Python/src/data_management/read_csv.py`) and lxd-io (`lxd_io/recording.py`,
//! `lxd_io/track.py`) read every column by name with pandas or polars, and
//! ika-rwth-aachen/drone-dataset-tools (`src/tracks_import.py`) reads inD, rounD, exiD and
//! uniD the same way. So a schema here lists the columns a file must have (by name, in any
//! order), and every other column is kept as it is. What the sources establish:
//!
//! - highD: `id`, `frameRate`, `locationId`, `duration` in recordingMeta (read_csv.py reads
//!   also speedLimit, month, weekDay, startTime, totalDrivenDistance, totalDrivenTime,
//!   numVehicles, numCars, numTrucks, upperLaneMarkings, lowerLaneMarkings); `id`, `width`,
//!   `height`, `initialFrame`, `finalFrame`, `numFrames`, `class`, `drivingDirection` in
//!   tracksMeta (and traveledDistance, min/max/meanXVelocity, minDHW, minTHW, minTTC,
//!   numLaneChanges); `frame`, `id`, `x`, `y`, `width`, `height`, `xVelocity`, `yVelocity` in
//!   tracks (and the accelerations, sight distances, dhw, thw, ttc, precedingXVelocity, the
//!   eight neighbour ids and laneId). Frames count from 1 (lxd-io: `initial_frame = 1` for
//!   highD); x, y are the top-left corner of the box in image axes (y down), width the extent
//!   along x, height across. The background is `XX_highway.png` (or `.jpg`).
//! - inD, rounD, uniD: the rounD layout (ROUND_FORMAT.md); drone-dataset-tools reads
//!   `trackId`, `xCenter`, `yCenter`, `heading`, `width`, `length`, `xVelocity`, `yVelocity`,
//!   `initialFrame`, `finalFrame`, `class`, `orthoPxToMeter`; lxd-io `locationId`,
//!   `frameRate`, `duration`, `numFrames`.
//! - exiD: the same, plus lane-based columns; lxd-io (`Track.SEMICOLON_LIST_COLUMNS`) names
//!   leftAlongsideId, rightAlongsideId, laneletId, latLaneCenterOffset, lonLaneletPos,
//!   laneletLength and laneWidth as `;`-separated lists (empty where there is none). The full
//!   exiD column list is not in any public reader: roundview requires the common columns and
//!   keeps the rest as written.

use std::path::Path;

/// A dataset of the levelX family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dataset {
    /// highD: German highways.
    HighD,
    /// inD: intersections.
    InD,
    /// rounD: roundabouts (roundview's own; read by [`crate::round`]).
    RounD,
    /// exiD: highway entries and exits.
    ExiD,
    /// uniD: a university campus.
    UniD,
}

/// What a column holds, as far as roundview reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// An integer (ids, frames).
    Int,
    /// A number.
    Float,
    /// A word (class).
    Text,
}

/// The columns a file must have, by name (order and further columns are open).
#[derive(Debug, Clone, Copy)]
pub struct FileSchema {
    /// (name, kind) of each required column.
    pub required: &'static [(&'static str, Kind)],
}

use Kind::{Float, Int, Text};

const DRONE_RECORDING_META: FileSchema = FileSchema {
    required: &[
        ("recordingId", Int),
        ("locationId", Int),
        ("frameRate", Float),
        ("duration", Float),
        ("orthoPxToMeter", Float),
    ],
};
const DRONE_TRACKS_META: FileSchema = FileSchema {
    required: &[
        ("trackId", Int),
        ("initialFrame", Int),
        ("finalFrame", Int),
        ("numFrames", Int),
        ("width", Float),
        ("length", Float),
        ("class", Text),
    ],
};
const DRONE_TRACKS: FileSchema = FileSchema {
    required: &[
        ("trackId", Int),
        ("frame", Int),
        ("xCenter", Float),
        ("yCenter", Float),
        ("heading", Float),
        ("width", Float),
        ("length", Float),
        ("xVelocity", Float),
        ("yVelocity", Float),
    ],
};
const HIGHD_RECORDING_META: FileSchema = FileSchema {
    required: &[
        ("id", Int),
        ("frameRate", Float),
        ("locationId", Int),
        ("duration", Float),
    ],
};
const HIGHD_TRACKS_META: FileSchema = FileSchema {
    required: &[
        ("id", Int),
        ("width", Float),
        ("height", Float),
        ("initialFrame", Int),
        ("finalFrame", Int),
        ("numFrames", Int),
        ("class", Text),
        ("drivingDirection", Int),
    ],
};
const HIGHD_TRACKS: FileSchema = FileSchema {
    required: &[
        ("frame", Int),
        ("id", Int),
        ("x", Float),
        ("y", Float),
        ("width", Float),
        ("height", Float),
        ("xVelocity", Float),
        ("yVelocity", Float),
    ],
};

impl Dataset {
    /// Every dataset of the family.
    pub const ALL: [Dataset; 5] = [
        Dataset::HighD,
        Dataset::InD,
        Dataset::RounD,
        Dataset::ExiD,
        Dataset::UniD,
    ];

    /// The dataset's name as its authors write it.
    pub fn name(self) -> &'static str {
        match self {
            Dataset::HighD => "highD",
            Dataset::InD => "inD",
            Dataset::RounD => "rounD",
            Dataset::ExiD => "exiD",
            Dataset::UniD => "uniD",
        }
    }

    /// Parses a dataset name, in any case (`highd`, `inD`, ...).
    pub fn parse(name: &str) -> Option<Dataset> {
        Dataset::ALL
            .into_iter()
            .find(|d| d.name().eq_ignore_ascii_case(name))
    }

    /// The dataset a folder's name says, in the official naming that lxd-io also reads
    /// (`rounD-dataset-v1.0`, `exiD-v2.1`, `inD-dataset`, `highD`); the folder itself, its
    /// `data/` parent or a file's folder are looked at.
    pub fn from_path(path: &Path) -> Option<Dataset> {
        path.ancestors().take(3).find_map(|p| {
            let name = p.file_name()?.to_str()?;
            let stem = name.split('-').next()?;
            Dataset::parse(stem)
        })
    }

    /// The schema of (recordingMeta, tracksMeta, tracks).
    pub fn schema(self) -> [FileSchema; 3] {
        match self {
            Dataset::HighD => [HIGHD_RECORDING_META, HIGHD_TRACKS_META, HIGHD_TRACKS],
            _ => [DRONE_RECORDING_META, DRONE_TRACKS_META, DRONE_TRACKS],
        }
    }

    /// The column that holds a track's id.
    pub fn track_id_column(self) -> &'static str {
        match self {
            Dataset::HighD => "id",
            _ => "trackId",
        }
    }

    /// The column of recordingMeta that holds the recording's id.
    pub fn recording_id_column(self) -> &'static str {
        match self {
            Dataset::HighD => "id",
            _ => "recordingId",
        }
    }

    /// The names a recording's background image may have after `XX` (lxd-io's
    /// `BACKGROUND_IMAGE_FILE_SUFFIX`).
    pub fn background_suffixes(self) -> &'static [&'static str] {
        match self {
            Dataset::HighD => &["_highway.png", "_highway.jpg"],
            _ => &["_background.png"],
        }
    }

    /// The factor by which the background image is downscaled from the orthophoto (see
    /// [`crate::round::ROUND_BACKGROUND_DOWNSCALE`] for the sources); highD's image is 0.1 m
    /// per pixel at a scale of 4 (lxd-io plots highD tracks with 0.1 m per pixel and 4).
    pub fn background_downscale(self) -> f64 {
        match self {
            Dataset::HighD => 4.0,
            Dataset::InD => 12.0,
            Dataset::RounD => crate::round::ROUND_BACKGROUND_DOWNSCALE,
            Dataset::ExiD => 6.0,
            Dataset::UniD => 2.0,
        }
    }

    /// Guesses the dataset from a tracks header (the columns only one layout has), when the
    /// names are enough: highD (`x`, `id`, no `xCenter`) and exiD (`laneletId`). inD, rounD and
    /// uniD share one layout: `None`.
    pub fn from_tracks_header(columns: &[&str]) -> Option<Dataset> {
        let has = |name: &str| columns.contains(&name);
        if has("x") && has("id") && !has("xCenter") {
            Some(Dataset::HighD)
        } else if has("laneletId") || has("latLaneCenterOffset") {
            Some(Dataset::ExiD)
        } else {
            None
        }
    }
}

impl std::fmt::Display for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folder_names_and_headers_tell_the_dataset() {
        for (path, dataset) in [
            ("/data/rounD-dataset-v1.0", Dataset::RounD),
            ("/data/inD-dataset-v1.1/data", Dataset::InD),
            ("exiD-v2.1/data/01_tracks.csv", Dataset::ExiD),
            ("/x/highD/data", Dataset::HighD),
            ("uniD-dataset", Dataset::UniD),
        ] {
            assert_eq!(Dataset::from_path(Path::new(path)), Some(dataset), "{path}");
        }
        assert_eq!(Dataset::from_path(Path::new("/tmp/recordings/data")), None);
        assert_eq!(
            Dataset::from_tracks_header(&["frame", "id", "x", "y"]),
            Some(Dataset::HighD)
        );
        assert_eq!(
            Dataset::from_tracks_header(&["trackId", "xCenter", "laneletId"]),
            Some(Dataset::ExiD)
        );
        assert_eq!(Dataset::from_tracks_header(&["trackId", "xCenter"]), None);
    }
}
