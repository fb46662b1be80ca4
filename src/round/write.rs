//! Writing a [`Recording`] in RounD's format: the same headers, row order and number format
//! (4 decimals; frame rate, geographic metadata and orthoPxToMeter in full precision), so that
//! a file in RounD's number format reads and writes back byte for byte.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::dataset::RecordingFiles;
use super::error::RoundError;
use super::number::{write_fixed4, write_shortest};
use super::schema::{RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS, header_line};
use super::{Recording, RecordingMeta};

/// The three CSV files of a recording, as bytes: (recordingMeta, tracksMeta, tracks).
pub fn recording_to_csv(recording: &Recording) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    (
        recording_meta_csv(recording),
        tracks_meta_csv(recording),
        tracks_csv(recording),
    )
}

/// The recordingMeta row as (column, text) pairs, in file order and number format.
pub fn recording_meta_fields(m: &RecordingMeta) -> Vec<(&'static str, String)> {
    let fixed4 = |v: f64| {
        let mut out = Vec::new();
        write_fixed4(&mut out, v);
        String::from_utf8(out).unwrap_or_default()
    };
    let shortest = |v: f64| {
        let mut out = Vec::new();
        write_shortest(&mut out, v);
        String::from_utf8(out).unwrap_or_default()
    };
    vec![
        ("recordingId", m.recording_id.to_string()),
        ("locationId", m.location_id.to_string()),
        ("frameRate", shortest(m.frame_rate_hz)),
        ("speedLimit", fixed4(m.speed_limit_mps)),
        ("weekday", m.weekday.clone()),
        ("startTime", m.start_time_h.to_string()),
        ("duration", fixed4(m.duration_s)),
        ("numTracks", m.num_tracks.to_string()),
        ("numVehicles", m.num_vehicles.to_string()),
        ("numVRUs", m.num_vrus.to_string()),
        ("latLocation", shortest(m.lat_location_deg)),
        ("lonLocation", shortest(m.lon_location_deg)),
        ("xUtmOrigin", shortest(m.x_utm_origin_m)),
        ("yUtmOrigin", shortest(m.y_utm_origin_m)),
        ("orthoPxToMeter", shortest(m.ortho_px_to_meter)),
    ]
}

fn recording_meta_csv(recording: &Recording) -> Vec<u8> {
    let fields = recording_meta_fields(&recording.meta);
    let mut out = header_line(&RECORDING_META_COLUMNS).into_bytes();
    out.push(b'\n');
    let values: Vec<&str> = fields.iter().map(|(_, v)| v.as_str()).collect();
    out.extend_from_slice(values.join(",").as_bytes());
    out.push(b'\n');
    out
}

fn tracks_meta_csv(recording: &Recording) -> Vec<u8> {
    let mut out = header_line(&TRACKS_META_COLUMNS).into_bytes();
    out.push(b'\n');
    for t in &recording.tracks_meta {
        let _ = write!(
            out,
            "{},{},{},{},{},",
            recording.meta.recording_id, t.track_id, t.initial_frame, t.final_frame, t.num_frames
        );
        write_fixed4(&mut out, t.width_m);
        out.push(b',');
        write_fixed4(&mut out, t.length_m);
        out.push(b',');
        out.extend_from_slice(t.class.as_str().as_bytes());
        out.push(b'\n');
    }
    out
}

/// Rows formatted per block, the blocks in parallel.
const CSV_BLOCK_ROWS: usize = 8192;

fn tracks_csv(recording: &Recording) -> Vec<u8> {
    use rayon::prelude::*;
    let tracks = &recording.tracks;
    let floats = tracks.float_columns();
    let id = recording.meta.recording_id;
    let starts: Vec<usize> = (0..tracks.len()).step_by(CSV_BLOCK_ROWS).collect();
    let blocks: Vec<Vec<u8>> = starts
        .par_iter()
        .map(|&start| {
            let end = (start + CSV_BLOCK_ROWS).min(tracks.len());
            let mut out = Vec::with_capacity((end - start) * 140);
            let mut integer = itoa::Buffer::new();
            for row in start..end {
                out.extend_from_slice(integer.format(id).as_bytes());
                for value in [
                    tracks.track_id[row],
                    tracks.frame[row],
                    tracks.track_lifetime[row],
                ] {
                    out.push(b',');
                    out.extend_from_slice(integer.format(value).as_bytes());
                }
                for column in &floats {
                    out.push(b',');
                    write_fixed4(&mut out, column[row]);
                }
                out.push(b'\n');
            }
            out
        })
        .collect();
    let header = header_line(&TRACKS_COLUMNS);
    let mut out = Vec::with_capacity(header.len() + 1 + blocks.iter().map(Vec::len).sum::<usize>());
    out.extend_from_slice(header.as_bytes());
    out.push(b'\n');
    for block in &blocks {
        out.extend_from_slice(block);
    }
    out
}

/// Writes `bytes` to `path` through a temporary file in the same folder, so that `path` is
/// either the old file or the complete new one.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), RoundError> {
    let tmp = temporary_path(path);
    let result = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        RoundError::io(path, e)
    })
}

/// Runs `write` on the temporary file beside `path` and renames it into place when it
/// succeeds; when it fails, removes the temporary file and leaves an existing `path` as it was.
pub fn write_via_temporary<T, E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
    io_error: impl FnOnce(std::io::Error) -> E,
) -> Result<T, E> {
    let tmp = temporary_path(path);
    match write(&tmp) {
        Ok(value) => match std::fs::rename(&tmp, path) {
            Ok(()) => Ok(value),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(io_error(e))
            }
        },
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// The temporary file beside `path` that an atomic write goes through.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Writes the recording's four files into `data_dir` (created if needed) as
/// `XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv` and `XX_background.png`.
pub fn write_recording(
    recording: &Recording,
    data_dir: &Path,
) -> Result<RecordingFiles, RoundError> {
    std::fs::create_dir_all(data_dir).map_err(|e| RoundError::io(data_dir, e))?;
    let files = RecordingFiles::in_dir(data_dir, recording.meta.recording_id);
    let (recording_meta, tracks_meta, tracks) = recording_to_csv(recording);
    write_atomically(&files.tracks, &tracks)?;
    write_atomically(&files.tracks_meta, &tracks_meta)?;
    write_atomically(&files.background, &recording.background_png)?;
    write_atomically(&files.recording_meta, &recording_meta)?;
    Ok(files)
}
