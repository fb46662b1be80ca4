//! Reading one recording's four files into a validated [`Recording`].

use std::path::Path;

use super::dataset::RecordingFiles;
use super::error::{Problem, RoundError, format_error};
use super::schema::{AgentClass, RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS};
use super::table::Table;
use super::{Recording, RecordingMeta, TrackMeta, Tracks};

/// Sizes in a track's rows may differ from its tracksMeta entry by rounding only.
const SIZE_TOLERANCE_M: f64 = 1e-3;

/// Reads and validates one recording.
pub fn read_recording(files: &RecordingFiles) -> Result<Recording, RoundError> {
    let meta = read_recording_meta(&files.recording_meta)?;
    let tracks_meta = read_tracks_meta(&files.tracks_meta, &meta)?;
    let tracks = read_tracks(&files.tracks, &meta, &tracks_meta)?;
    check_counts(&files.recording_meta, &meta, &tracks_meta)?;
    let background_png = read_background(&files.background)?;
    Ok(Recording::from_parts(
        meta,
        tracks_meta,
        tracks,
        background_png,
    ))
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

fn read_tracks_meta(path: &Path, meta: &RecordingMeta) -> Result<Vec<TrackMeta>, RoundError> {
    let table = Table::read(path, &TRACKS_META_COLUMNS)?;
    check_recording_id(&table, &table.ints("recordingId"), meta)?;
    let track_id = non_negative(&table, "trackId", &table.ints("trackId"))?;
    let initial = non_negative(&table, "initialFrame", &table.ints("initialFrame"))?;
    let last = non_negative(&table, "finalFrame", &table.ints("finalFrame"))?;
    let num_frames = non_negative(&table, "numFrames", &table.ints("numFrames"))?;
    let width = table.floats("width");
    let length = table.floats("length");
    positive(&table, "width", &width)?;
    positive(&table, "length", &length)?;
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
        if last[row] < initial[row] || last[row] > last_frame {
            return Err(table.error_at(
                row,
                "finalFrame",
                Problem::OutOfRange,
                format!("a frame in {} ..= {last_frame}", initial[row]),
                last[row].to_string(),
            ));
        }
        let expected_frames = last[row] - initial[row] + 1;
        if num_frames[row] != expected_frames {
            return Err(table.error_at(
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
            num_frames: num_frames[row],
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
    check_recording_id(&table, &table.ints("recordingId"), meta)?;
    let tracks = Tracks {
        track_id: non_negative(&table, "trackId", &table.ints("trackId"))?,
        frame: non_negative(&table, "frame", &table.ints("frame"))?,
        track_lifetime: non_negative(&table, "trackLifetime", &table.ints("trackLifetime"))?,
        x_m: table.floats("xCenter"),
        y_m: table.floats("yCenter"),
        heading_deg: table.floats("heading"),
        width_m: table.floats("width"),
        length_m: table.floats("length"),
        vx_mps: table.floats("xVelocity"),
        vy_mps: table.floats("yVelocity"),
        ax_mps2: table.floats("xAcceleration"),
        ay_mps2: table.floats("yAcceleration"),
        lon_velocity_mps: table.floats("lonVelocity"),
        lat_velocity_mps: table.floats("latVelocity"),
        lon_acceleration_mps2: table.floats("lonAcceleration"),
        lat_acceleration_mps2: table.floats("latAcceleration"),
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

fn check_counts(
    path: &Path,
    meta: &RecordingMeta,
    tracks_meta: &[TrackMeta],
) -> Result<(), RoundError> {
    let vrus = tracks_meta.iter().filter(|t| t.class.is_vru()).count() as u32;
    let vehicles = tracks_meta.len() as u32 - vrus;
    for (column, name, stated, counted) in [
        (8, "numTracks", meta.num_tracks, tracks_meta.len() as u32),
        (9, "numVehicles", meta.num_vehicles, vehicles),
        (10, "numVRUs", meta.num_vrus, vrus),
    ] {
        if stated != counted {
            return Err(format_error(
                path,
                2,
                Some((column, name)),
                Problem::Inconsistent,
                format!("{counted} (counted in the tracksMeta file)"),
                stated.to_string(),
            ));
        }
    }
    Ok(())
}

fn read_background(path: &Path) -> Result<Vec<u8>, RoundError> {
    let bytes = std::fs::read(path).map_err(|e| RoundError::io(path, e))?;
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
    Ok(bytes)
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
