//! Writing a [`Recording`] in RounD's format: the same headers, row order and number format
//! (4 decimals; frame rate, geographic metadata and orthoPxToMeter in full precision), so that
//! a file in RounD's number format reads and writes back byte for byte.

use std::io::Write as _;
use std::path::Path;

use crate::fsio::write_atomically;

use super::dataset::RecordingFiles;
use super::error::RoundError;
use super::number::{write_fixed4, write_shortest};
use super::schema::{
    RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_INT_COLUMNS, TRACKS_META_COLUMNS, header_line,
};
use super::spelling::{NumberStyle, TracksSpelling, finish_lines};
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
    match &recording.spelling.recording_meta {
        Some(text) => text.clone(),
        None => canonical_recording_meta_csv(recording),
    }
}

/// The recordingMeta file in roundview's own spelling.
pub(crate) fn canonical_recording_meta_csv(recording: &Recording) -> Vec<u8> {
    let fields = recording_meta_fields(&recording.meta);
    let mut out = header_line(&RECORDING_META_COLUMNS).into_bytes();
    out.push(b'\n');
    let values: Vec<&str> = fields.iter().map(|(_, v)| v.as_str()).collect();
    out.extend_from_slice(values.join(",").as_bytes());
    out.push(b'\n');
    out
}

fn tracks_meta_csv(recording: &Recording) -> Vec<u8> {
    match &recording.spelling.tracks_meta {
        Some(text) => text.clone(),
        None => canonical_tracks_meta_csv(recording),
    }
}

/// The tracksMeta file in roundview's own spelling.
pub(crate) fn canonical_tracks_meta_csv(recording: &Recording) -> Vec<u8> {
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
    tracks_csv_spelled(recording, &recording.spelling.tracks)
}

/// The tracks file as `spelling` says it was spelled (its styles, cells and line endings).
pub(crate) fn tracks_csv_spelled(recording: &Recording, spelling: &TracksSpelling) -> Vec<u8> {
    use rayon::prelude::*;
    if let Some(text) = &spelling.verbatim {
        return text.clone();
    }
    let rows = recording.tracks.len();
    let starts: Vec<usize> = (0..rows).step_by(CSV_BLOCK_ROWS).collect();
    let blocks: Vec<Vec<u8>> = starts
        .par_iter()
        .map(|&start| {
            let mut out = Vec::new();
            tracks_block(recording, spelling, start, &mut out);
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
    if !spelling.crlf && spelling.final_line_break {
        return out;
    }
    finish_lines(&mut out, spelling);
    out
}

/// Whether the tracks file in roundview's own spelling is exactly `input`: written and
/// compared a few blocks at a time, so that no copy of the file is made (the check that a
/// file needs no [`TracksSpelling`], on every conversion).
pub(crate) fn tracks_csv_is(recording: &Recording, input: &[u8]) -> bool {
    use rayon::prelude::*;
    let spelling = TracksSpelling::default();
    let header = header_line(&TRACKS_COLUMNS);
    let Some(mut rest) = input
        .strip_prefix(header.as_bytes())
        .and_then(|r| r.strip_prefix(b"\n"))
    else {
        return false;
    };
    // The text alone can tell for the writer's own number style (four decimals in every float
    // column); otherwise, and wherever the text cannot tell, the file is written back.
    let fixed4 = spelling.styles.iter().all(|s| *s == NumberStyle::Fixed(4));
    if fixed4 && super::canonical::tracks_text_is_canonical(recording, rest) {
        return true;
    }
    let rows = recording.tracks.len();
    let group = 8 * rayon::current_num_threads().max(1);
    let starts: Vec<usize> = (0..rows).step_by(CSV_BLOCK_ROWS).collect();
    let mut buffers: Vec<Vec<u8>> = vec![Vec::new(); group];
    for group_starts in starts.chunks(group) {
        group_starts
            .par_iter()
            .zip(buffers.par_iter_mut())
            .for_each(|(&start, out)| {
                out.clear();
                tracks_block(recording, &spelling, start, out);
            });
        for block in &buffers[..group_starts.len()] {
            match rest.strip_prefix(block.as_slice()) {
                Some(after) => rest = after,
                None => return false,
            }
        }
    }
    rest.is_empty()
}

/// Appends the rows of the block that starts at row `start` (at most [`CSV_BLOCK_ROWS`]),
/// spelled as `spelling` says.
fn tracks_block(recording: &Recording, spelling: &TracksSpelling, start: usize, out: &mut Vec<u8>) {
    let tracks = &recording.tracks;
    let floats = tracks.float_columns();
    let id = recording.meta.recording_id;
    let cells = &spelling.cells;
    let end = (start + CSV_BLOCK_ROWS).min(tracks.len());
    out.reserve((end - start) * 140);
    let mut integer = itoa::Buffer::new();
    let mut next_cell = cells.partition_point(|c| c.row < start as u64);
    // The cell kept as read at (row, column), if there is one; moves past it.
    let mut kept = |row: usize, column: usize| -> Option<&str> {
        let cell = cells.get(next_cell)?;
        (cell.row == row as u64 && usize::from(cell.column) == column).then(|| {
            next_cell += 1;
            cell.text.as_str()
        })
    };
    for row in start..end {
        for (column, value) in [
            id,
            tracks.track_id[row],
            tracks.frame[row],
            tracks.track_lifetime[row],
        ]
        .into_iter()
        .enumerate()
        {
            if column > 0 {
                out.push(b',');
            }
            match kept(row, column) {
                Some(text) => out.extend_from_slice(text.as_bytes()),
                None => out.extend_from_slice(integer.format(value).as_bytes()),
            }
        }
        for (c, column) in floats.iter().enumerate() {
            out.push(b',');
            match kept(row, TRACKS_INT_COLUMNS + c) {
                Some(text) => out.extend_from_slice(text.as_bytes()),
                None => spelling
                    .styles
                    .get(c)
                    .copied()
                    .unwrap_or(NumberStyle::Fixed(4))
                    .write(out, column[row]),
            }
        }
        out.push(b'\n');
    }
}

/// Writes the recording's four files into `data_dir` (created if needed) as
/// `XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv` and `XX_background.png` (the
/// last only when the recording has a background image), in the recording's spelling.
pub fn write_recording(
    recording: &Recording,
    data_dir: &Path,
) -> Result<RecordingFiles, RoundError> {
    std::fs::create_dir_all(data_dir).map_err(|e| RoundError::io(data_dir, e))?;
    let files = RecordingFiles::in_dir(data_dir, recording.meta.recording_id);
    let (recording_meta, tracks_meta, tracks) = recording_to_csv(recording);
    write_atomically(&files.tracks, &tracks)?;
    write_atomically(&files.tracks_meta, &tracks_meta)?;
    if !recording.background_png.is_empty() {
        write_atomically(&files.background, &recording.background_png)?;
    }
    write_atomically(&files.recording_meta, &recording_meta)?;
    Ok(files)
}
