//! Reading one recording's four files into a validated [`Recording`].

use rayon::prelude::*;
use std::path::Path;

use super::dataset::RecordingFiles;
use super::error::{FormatError, Problem, RoundError, format_error};
use super::schema::{AgentClass, RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS};
use super::spelling::{Spelling, TracksSpelling, capture_tracks_spelling};
use super::table::Table;
use super::write::{
    canonical_recording_meta_csv, canonical_tracks_meta_csv, tracks_csv_is, tracks_csv_spelled,
};
use super::{Recording, RecordingMeta, TrackMeta, Tracks};

/// Sizes in a track's rows may differ from its tracksMeta entry by rounding only.
const SIZE_TOLERANCE_M: f64 = 1e-3;

/// How a recording is read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Refuse a recording whose derived meta fields (numTracks, numVehicles, numVRUs,
    /// duration, numFrames) disagree with its tracks in a way no known convention explains;
    /// without it that is a warning.
    pub strict: bool,
    /// Keep what the values alone do not say (number spellings, line endings: a
    /// [`Spelling`]), so that writing the recording gives back the input byte for byte. The
    /// reader checks that by writing the three files back in memory.
    pub keep_spelling: bool,
}

/// A recording as read, and what the reader accepted but noticed.
#[derive(Debug, Clone)]
pub struct Reading {
    /// The recording.
    pub recording: Recording,
    /// Disagreements between derived meta fields and the tracks, and a missing background
    /// image, each at its place in the files.
    pub warnings: Vec<FormatError>,
}

/// Reads and validates one recording (not strict, in roundview's own spelling; warnings are
/// dropped: see [`read_recording_with`]).
pub fn read_recording(files: &RecordingFiles) -> Result<Recording, RoundError> {
    read_recording_with(files, ReadOptions::default()).map(|r| r.recording)
}

/// Reads and validates one recording with `options`.
pub fn read_recording_with(
    files: &RecordingFiles,
    options: ReadOptions,
) -> Result<Reading, RoundError> {
    let mut warnings = Vec::new();
    let meta = read_recording_meta(&files.recording_meta)?;
    let tracks_meta = read_tracks_meta(&files.tracks_meta, &meta, &mut warnings)?;
    let tracks = read_tracks(&files.tracks, &meta, &tracks_meta)?;
    check_counts(&files.recording_meta, &meta, &tracks_meta, &mut warnings);
    if options.strict
        && let Some(first) = warnings.first()
    {
        return Err(RoundError::Format(Box::new(first.clone())));
    }
    let background_png = match read_background(&files.background)? {
        Some(bytes) => bytes,
        None => {
            warnings.push(FormatError {
                path: files.background.clone(),
                line: 0,
                column: None,
                problem: Problem::MissingFile,
                expected: "the recording's background image".into(),
                found: "no such file (read without it)".into(),
            });
            Vec::new()
        }
    };
    let mut recording = Recording::from_parts(meta, tracks_meta, tracks, background_png);
    if options.keep_spelling {
        recording.spelling = capture_spelling(files, &recording)?;
    }
    Ok(Reading {
        recording,
        warnings: one_per_column(warnings),
    })
}

/// The first warning of each kind in each column, saying how many rows share it.
fn one_per_column(warnings: Vec<FormatError>) -> Vec<FormatError> {
    let mut kept: Vec<(FormatError, usize)> = Vec::new();
    for warning in warnings {
        let same = |k: &(FormatError, usize)| {
            k.0.path == warning.path
                && k.0.column == warning.column
                && k.0.problem == warning.problem
        };
        match kept.iter_mut().find(|k| same(k)) {
            Some(k) => k.1 += 1,
            None => kept.push((warning, 1)),
        }
    }
    kept.into_iter()
        .map(|(mut warning, n)| {
            if n > 1 {
                warning.found = format!("{} (and {} more rows like it)", warning.found, n - 1);
            }
            warning
        })
        .collect()
}

/// Writes the three files back in memory and keeps whatever differs from the input: the meta
/// files as their text, the tracks file as number styles, cells and line endings (or as its
/// text when those cannot reproduce it).
fn capture_spelling(files: &RecordingFiles, recording: &Recording) -> Result<Spelling, RoundError> {
    let read = |path: &Path| std::fs::read(path).map_err(|e| RoundError::io(path, e));
    let differs = |input: Vec<u8>, written: Vec<u8>| (input != written).then_some(input);
    let mut spelling = Spelling {
        recording_meta: differs(
            read(&files.recording_meta)?,
            canonical_recording_meta_csv(recording),
        ),
        tracks_meta: differs(
            read(&files.tracks_meta)?,
            canonical_tracks_meta_csv(recording),
        ),
        tracks: TracksSpelling::default(),
    };
    let file = std::fs::File::open(&files.tracks).map_err(|e| RoundError::io(&files.tracks, e))?;
    // SAFETY: as in `Table::read`: the map is only read, and roundview never writes a file
    // it is reading.
    let input =
        unsafe { memmap2::Mmap::map(&file) }.map_err(|e| RoundError::io(&files.tracks, e))?;
    if !tracks_csv_is(recording, &input) {
        let t = &recording.tracks;
        let recording_ids = vec![recording.meta.recording_id; t.len()];
        let ints: [&[u32]; 4] = [&recording_ids, &t.track_id, &t.frame, &t.track_lifetime];
        spelling.tracks = capture_tracks_spelling(&input, &ints, &t.float_columns(), |s| {
            tracks_csv_spelled(recording, s)
        });
    }
    Ok(spelling)
}

fn non_negative(table: &Table, name: &str, values: &[i64]) -> Result<Vec<u32>, RoundError> {
    values
        .iter()
        .enumerate()
        .map(|(row, &v)| {
            u32::try_from(v).map_err(|_| {
                table.error_at(
                    row,
                    name,
                    Problem::OutOfRange,
                    "a non-negative integer",
                    v.to_string(),
                )
            })
        })
        .collect()
}

fn non_negative_size(table: &Table, name: &str, values: &[f64]) -> Result<(), RoundError> {
    match values.iter().position(|&v| v < 0.0) {
        Some(row) => Err(table.error_at(
            row,
            name,
            Problem::OutOfRange,
            "a size of 0 m or more",
            values[row].to_string(),
        )),
        None => Ok(()),
    }
}

fn positive(table: &Table, name: &str, values: &[f64]) -> Result<(), RoundError> {
    match values.iter().position(|&v| v <= 0.0) {
        Some(row) => Err(table.error_at(
            row,
            name,
            Problem::OutOfRange,
            "a positive number",
            values[row].to_string(),
        )),
        None => Ok(()),
    }
}

/// Reads and validates only a recording's `XX_recordingMeta.csv`.
pub fn read_recording_meta_file(path: &Path) -> Result<RecordingMeta, RoundError> {
    read_recording_meta(path)
}

fn read_recording_meta(path: &Path) -> Result<RecordingMeta, RoundError> {
    let table = Table::read(path, &RECORDING_META_COLUMNS)?;
    if table.len() != 1 {
        return Err(format_error(
            path,
            3,
            None,
            Problem::ExtraField,
            "exactly one data row",
            format!("{} rows", table.len()),
        ));
    }
    let int = |name: &str| -> Result<u32, RoundError> {
        Ok(non_negative(&table, name, &table.ints(name))?[0])
    };
    let float = |name: &str| table.floats(name)[0];
    for name in ["frameRate", "duration", "orthoPxToMeter"] {
        positive(&table, name, &table.floats(name))?;
    }
    Ok(RecordingMeta {
        recording_id: int("recordingId")?,
        location_id: int("locationId")?,
        frame_rate_hz: float("frameRate"),
        speed_limit_mps: float("speedLimit"),
        weekday: table.texts("weekday")[0].clone(),
        start_time_h: table.ints("startTime")[0],
        duration_s: float("duration"),
        num_tracks: int("numTracks")?,
        num_vehicles: int("numVehicles")?,
        num_vrus: int("numVRUs")?,
        lat_location_deg: float("latLocation"),
        lon_location_deg: float("lonLocation"),
        x_utm_origin_m: float("xUtmOrigin"),
        y_utm_origin_m: float("yUtmOrigin"),
        ortho_px_to_meter: float("orthoPxToMeter"),
    })
}

fn check_recording_id(table: &Table, ids: &[i64], meta: &RecordingMeta) -> Result<(), RoundError> {
    match ids
        .iter()
        .position(|&id| id != i64::from(meta.recording_id))
    {
        Some(row) => Err(table.error_at(
            row,
            "recordingId",
            Problem::Inconsistent,
            format!(
                "recording {} (from the recordingMeta file)",
                meta.recording_id
            ),
            ids[row].to_string(),
        )),
        None => Ok(()),
    }
}

fn read_tracks_meta(
    path: &Path,
    meta: &RecordingMeta,
    warnings: &mut Vec<FormatError>,
) -> Result<Vec<TrackMeta>, RoundError> {
    let table = Table::read(path, &TRACKS_META_COLUMNS)?;
    check_recording_id(&table, &table.ints("recordingId"), meta)?;
    let track_id = non_negative(&table, "trackId", &table.ints("trackId"))?;
    let initial = non_negative(&table, "initialFrame", &table.ints("initialFrame"))?;
    let last = non_negative(&table, "finalFrame", &table.ints("finalFrame"))?;
    let num_frames = non_negative(&table, "numFrames", &table.ints("numFrames"))?;
    let width = table.floats("width");
    let length = table.floats("length");
    // RounD's road users all have a size; inD's, uniD's and exiD's VRUs may be 0 by 0.
    non_negative_size(&table, "width", &width)?;
    non_negative_size(&table, "length", &length)?;
    let classes = table.texts("class");
    let last_frame = meta.last_frame();
    let mut tracks = Vec::with_capacity(table.len());
    for row in 0..table.len() {
        if track_id[row] as usize != row {
            return Err(table.error_at(
                row,
                "trackId",
                Problem::Inconsistent,
                format!("track id {row} (ids run 0..N-1 in order)"),
                track_id[row].to_string(),
            ));
        }
        if last[row] < initial[row] {
            return Err(table.error_at(
                row,
                "finalFrame",
                Problem::OutOfRange,
                format!("a frame from initialFrame {} on", initial[row]),
                last[row].to_string(),
            ));
        }
        // The recording's duration and a track's numFrames are derived from the frames: a
        // disagreement is a warning (an error only when reading strictly).
        if last[row] > last_frame {
            warnings.push(table.problem_at(
                row,
                "finalFrame",
                Problem::OutOfRange,
                format!("a frame within the recording's duration (0 ..= {last_frame})"),
                last[row].to_string(),
            ));
        }
        let expected_frames = last[row] - initial[row] + 1;
        if num_frames[row] != expected_frames {
            warnings.push(table.problem_at(
                row,
                "numFrames",
                Problem::Inconsistent,
                format!("{expected_frames} (finalFrame - initialFrame + 1)"),
                num_frames[row].to_string(),
            ));
        }
        let Some(class) = AgentClass::parse(&classes[row]) else {
            return Err(table.error_at(
                row,
                "class",
                Problem::UnknownClass,
                "one of car, van, truck, bus, trailer, motorcycle, bicycle, pedestrian",
                format!("`{}`", classes[row]),
            ));
        };
        tracks.push(TrackMeta {
            track_id: track_id[row],
            initial_frame: initial[row],
            final_frame: last[row],
            num_frames: expected_frames,
            width_m: width[row],
            length_m: length[row],
            class,
        });
    }
    Ok(tracks)
}

fn read_tracks(
    path: &Path,
    meta: &RecordingMeta,
    tracks_meta: &[TrackMeta],
) -> Result<Tracks, RoundError> {
    let table = Table::read(path, &TRACKS_COLUMNS)?;
    // The columns are copied out of polars' chunks on every core: each copy is the first
    // touch of a fresh vector, which on a virtual machine costs about as much as the parse.
    let mut ints = ["recordingId", "trackId", "frame", "trackLifetime"]
        .par_iter()
        .map(|name| table.ints(name))
        .collect::<Vec<_>>()
        .into_iter();
    let mut int = || ints.next().unwrap_or_default();
    let (recording_id, track_id, frame, track_lifetime) = (int(), int(), int(), int());
    check_recording_id(&table, &recording_id, meta)?;
    // In the order of the fields below.
    let mut floats = [
        "xCenter",
        "yCenter",
        "heading",
        "width",
        "length",
        "xVelocity",
        "yVelocity",
        "xAcceleration",
        "yAcceleration",
        "lonVelocity",
        "latVelocity",
        "lonAcceleration",
        "latAcceleration",
    ]
    .par_iter()
    .map(|name| table.floats(name))
    .collect::<Vec<_>>()
    .into_iter();
    let mut float = || floats.next().unwrap_or_default();
    let tracks = Tracks {
        track_id: non_negative(&table, "trackId", &track_id)?,
        frame: non_negative(&table, "frame", &frame)?,
        track_lifetime: non_negative(&table, "trackLifetime", &track_lifetime)?,
        x_m: float(),
        y_m: float(),
        heading_deg: float(),
        width_m: float(),
        length_m: float(),
        vx_mps: float(),
        vy_mps: float(),
        ax_mps2: float(),
        ay_mps2: float(),
        lon_velocity_mps: float(),
        lat_velocity_mps: float(),
        lon_acceleration_mps2: float(),
        lat_acceleration_mps2: float(),
    };
    check_track_rows(&table, &tracks, tracks_meta)?;
    Ok(tracks)
}

/// Every track's rows are one block, in id order, one row per frame from initialFrame to
/// finalFrame, with lifetimes and sizes matching tracksMeta.
fn check_track_rows(
    table: &Table,
    tracks: &Tracks,
    tracks_meta: &[TrackMeta],
) -> Result<(), RoundError> {
    let mut row = 0;
    for track in tracks_meta {
        for offset in 0..track.num_frames {
            let expected_frame = track.initial_frame + offset;
            if row >= tracks.len() {
                return Err(format_error(
                    &table.path,
                    row + 2,
                    None,
                    Problem::FrameGap,
                    format!(
                        "a row of track {} at frame {expected_frame}",
                        track.track_id
                    ),
                    "the end of the file",
                ));
            }
            if tracks.track_id[row] != track.track_id {
                return Err(table.error_at(
                    row,
                    "trackId",
                    Problem::FrameGap,
                    format!(
                        "track {} (its frames {}..={} come first, grouped by track in id order)",
                        track.track_id, track.initial_frame, track.final_frame
                    ),
                    tracks.track_id[row].to_string(),
                ));
            }
            if tracks.frame[row] != expected_frame {
                return Err(table.error_at(
                    row,
                    "frame",
                    Problem::FrameGap,
                    format!("frame {expected_frame} of track {}", track.track_id),
                    tracks.frame[row].to_string(),
                ));
            }
            if tracks.track_lifetime[row] != offset {
                return Err(table.error_at(
                    row,
                    "trackLifetime",
                    Problem::Inconsistent,
                    format!("{offset} (frame - initialFrame)"),
                    tracks.track_lifetime[row].to_string(),
                ));
            }
            for (name, value, expected) in [
                ("width", tracks.width_m[row], track.width_m),
                ("length", tracks.length_m[row], track.length_m),
            ] {
                if (value - expected).abs() > SIZE_TOLERANCE_M {
                    return Err(table.error_at(
                        row,
                        name,
                        Problem::Inconsistent,
                        format!("{expected:.4} (the track's {name} in tracksMeta)"),
                        format!("{value:.4}"),
                    ));
                }
            }
            row += 1;
        }
    }
    if row < tracks.len() {
        return Err(table.error_at(
            row,
            "trackId",
            Problem::Inconsistent,
            format!("no more rows ({} tracks in tracksMeta)", tracks_meta.len()),
            format!("a row of track {}", tracks.track_id[row]),
        ));
    }
    Ok(())
}

/// The counts of recordingMeta against tracksMeta. Which count a motorcycle goes into is not
/// settled (the levelX format notes disagree and files of both kinds exist): either is
/// accepted silently. Any other disagreement is a warning.
fn check_counts(
    path: &Path,
    meta: &RecordingMeta,
    tracks_meta: &[TrackMeta],
    warnings: &mut Vec<FormatError>,
) {
    let tracks = tracks_meta.len() as u32;
    let vrus = tracks_meta.iter().filter(|t| t.class.is_vru()).count() as u32;
    let motorcycles = tracks_meta
        .iter()
        .filter(|t| t.class == AgentClass::Motorcycle)
        .count() as u32;
    let motorcycles_as_vehicles = (tracks - vrus + motorcycles, vrus - motorcycles);
    let stated = (meta.num_vehicles, meta.num_vrus);
    let counts_agree = stated == (tracks - vrus, vrus) || stated == motorcycles_as_vehicles;
    let mut check = |column: usize, name: &str, stated: u32, counted: u32, how: &str| {
        if stated != counted {
            warnings.push(FormatError {
                path: path.to_path_buf(),
                line: 2,
                column: Some((column, name.to_string())),
                problem: Problem::Inconsistent,
                expected: format!("{counted} ({how})"),
                found: stated.to_string(),
            });
        }
    };
    check(
        8,
        "numTracks",
        meta.num_tracks,
        tracks,
        "counted in the tracksMeta file",
    );
    if !counts_agree {
        let how = "counted in the tracksMeta file, motorcycles among the VRUs or the vehicles";
        check(9, "numVehicles", meta.num_vehicles, tracks - vrus, how);
        check(10, "numVRUs", meta.num_vrus, vrus, how);
    }
}

/// The background image, or `None` when the file is not there.
fn read_background(path: &Path) -> Result<Option<Vec<u8>>, RoundError> {
    let bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RoundError::io(path, e)),
    };
    const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    if !bytes.starts_with(PNG_SIGNATURE) {
        return Err(format_error(
            path,
            1,
            None,
            Problem::Header,
            "a PNG image",
            "a file without the PNG signature",
        ));
    }
    Ok(Some(bytes))
}

/// Parses the recordingMeta row from (column, text) pairs, as roundview stores it in MCAP
/// metadata; the error names the column and what it holds.
pub fn recording_meta_from_fields(
    fields: &std::collections::BTreeMap<String, String>,
) -> Result<RecordingMeta, String> {
    let text = |name: &str| -> Result<&str, String> {
        fields
            .get(name)
            .map(String::as_str)
            .ok_or_else(|| format!("missing field {name}"))
    };
    let int = |name: &str| -> Result<u32, String> {
        let value = text(name)?;
        value
            .parse()
            .map_err(|_| format!("{name}: expected a non-negative integer, found `{value}`"))
    };
    let float = |name: &str| -> Result<f64, String> {
        let value = text(name)?;
        match value.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("{name}: expected a finite number, found `{value}`")),
        }
    };
    let start = text("startTime")?;
    Ok(RecordingMeta {
        recording_id: int("recordingId")?,
        location_id: int("locationId")?,
        frame_rate_hz: float("frameRate")?,
        speed_limit_mps: float("speedLimit")?,
        weekday: text("weekday")?.to_string(),
        start_time_h: start
            .parse()
            .map_err(|_| format!("startTime: expected an integer, found `{start}`"))?,
        duration_s: float("duration")?,
        num_tracks: int("numTracks")?,
        num_vehicles: int("numVehicles")?,
        num_vrus: int("numVRUs")?,
        lat_location_deg: float("latLocation")?,
        lon_location_deg: float("lonLocation")?,
        x_utm_origin_m: float("xUtmOrigin")?,
        y_utm_origin_m: float("yUtmOrigin")?,
        ortho_px_to_meter: float("orthoPxToMeter")?,
    })
}
