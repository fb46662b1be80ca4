//! The RounD format (ROUND_FORMAT.md): typed, columnar, validated recordings in memory,
//! read from and written to the dataset's four files per recording.
//!
//! Reading checks everything the format promises and names the file, line and column of the
//! first violation; writing reproduces files in RounD's number format byte for byte.

mod canonical;
mod dataset;
mod error;
mod number;
mod read;
mod schema;
mod spelling;
mod table;
mod write;

#[cfg(test)]
pub(crate) mod tests;

use std::ops::Range;

use crate::site::wgs84::Georeference;

pub use dataset::{DatasetFolder, RecordingFiles, RecordingIds, resolve_all, resolve_recordings};
pub(crate) use error::format_error;
pub use error::{FormatError, Problem, RoundError};
pub use number::{write_fixed4, write_shortest};
pub use read::{
    ReadOptions, Reading, read_recording, read_recording_meta_file, read_recording_with,
    recording_meta_from_fields,
};
pub use schema::{
    AgentClass, Column, ColumnKind, RECORDING_META_COLUMNS, ROUND_BACKGROUND_DOWNSCALE,
    TRACKS_COLUMNS, TRACKS_FLOAT_COLUMNS, TRACKS_INT_COLUMNS, TRACKS_META_COLUMNS,
    float_column_names, header_line, snake_case,
};
pub use spelling::{Cell, NumberStyle, Spelling, TracksSpelling};
pub use write::{recording_meta_fields, recording_to_csv, write_recording};

/// The name of a RounD location (ROUND_FORMAT.md), for messages.
pub fn location_name(location_id: u32) -> Option<&'static str> {
    match location_id {
        0 => Some("Neuweiler"),
        1 => Some("Kackertstrasse"),
        2 => Some("Thiergarten"),
        _ => None,
    }
}

/// A location as a user reads it: `location 1 (Kackertstrasse)`.
pub fn location_label(location_id: u32) -> String {
    match location_name(location_id) {
        Some(name) => format!("location {location_id} ({name})"),
        None => format!("location {location_id}"),
    }
}

/// The one row of `XX_recordingMeta.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingMeta {
    /// Recording id (the `XX` of the file names).
    pub recording_id: u32,
    /// Location id (0 = Neuweiler).
    pub location_id: u32,
    /// Frames per second (25 in RounD).
    pub frame_rate_hz: f64,
    /// Speed limit in m/s.
    pub speed_limit_mps: f64,
    /// Day of the week, a lowercase word.
    pub weekday: String,
    /// Hour of the day the recording started.
    pub start_time_h: i64,
    /// Duration in seconds; frames run 0 ..= duration * frameRate.
    pub duration_s: f64,
    /// Number of tracks.
    pub num_tracks: u32,
    /// Number of tracks of class car, van, truck, bus or trailer.
    pub num_vehicles: u32,
    /// Number of tracks of class pedestrian, bicycle or motorcycle.
    pub num_vrus: u32,
    /// Latitude of the location in degrees.
    pub lat_location_deg: f64,
    /// Longitude of the location in degrees.
    pub lon_location_deg: f64,
    /// UTM easting of the local frame's origin in m.
    pub x_utm_origin_m: f64,
    /// UTM northing of the local frame's origin in m.
    pub y_utm_origin_m: f64,
    /// Metres per pixel of the full-resolution orthophoto.
    pub ortho_px_to_meter: f64,
}

impl RecordingMeta {
    /// The last frame of the recording (frames run 0 ..= this).
    pub fn last_frame(&self) -> u32 {
        (self.duration_s * self.frame_rate_hz).round() as u32
    }

    /// Where the recording's local frame lies on the earth.
    pub fn georeference(&self) -> Georeference {
        Georeference {
            lat_deg: self.lat_location_deg,
            lon_deg: self.lon_location_deg,
            x_utm_origin_m: self.x_utm_origin_m,
            y_utm_origin_m: self.y_utm_origin_m,
        }
    }
}

/// One row of `XX_tracksMeta.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackMeta {
    /// Track id, 0..N-1 within a recording.
    pub track_id: u32,
    /// First frame of the track.
    pub initial_frame: u32,
    /// Last frame of the track.
    pub final_frame: u32,
    /// The track's rows: finalFrame - initialFrame + 1 (a file whose numFrames says otherwise
    /// is read with a warning and this corrected; its own text survives in the
    /// [`Spelling`]).
    pub num_frames: u32,
    /// Width in m.
    pub width_m: f64,
    /// Length in m.
    pub length_m: f64,
    /// Road-user class.
    pub class: AgentClass,
}

/// Every row of `XX_tracks.csv`, column by column (the recordingId column is the
/// recording's and is checked, not stored).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tracks {
    /// trackId.
    pub track_id: Vec<u32>,
    /// frame.
    pub frame: Vec<u32>,
    /// trackLifetime: frames since the track's initialFrame.
    pub track_lifetime: Vec<u32>,
    /// xCenter in m.
    pub x_m: Vec<f64>,
    /// yCenter in m.
    pub y_m: Vec<f64>,
    /// heading in degrees, counter-clockwise from +x.
    pub heading_deg: Vec<f64>,
    /// width in m.
    pub width_m: Vec<f64>,
    /// length in m.
    pub length_m: Vec<f64>,
    /// xVelocity in m/s.
    pub vx_mps: Vec<f64>,
    /// yVelocity in m/s.
    pub vy_mps: Vec<f64>,
    /// xAcceleration in m/s^2.
    pub ax_mps2: Vec<f64>,
    /// yAcceleration in m/s^2.
    pub ay_mps2: Vec<f64>,
    /// lonVelocity in m/s.
    pub lon_velocity_mps: Vec<f64>,
    /// latVelocity in m/s.
    pub lat_velocity_mps: Vec<f64>,
    /// lonAcceleration in m/s^2.
    pub lon_acceleration_mps2: Vec<f64>,
    /// latAcceleration in m/s^2.
    pub lat_acceleration_mps2: Vec<f64>,
}

impl Tracks {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.frame.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }

    /// The float columns in file order (xCenter .. latAcceleration).
    pub fn float_columns(&self) -> [&[f64]; TRACKS_FLOAT_COLUMNS] {
        [
            &self.x_m,
            &self.y_m,
            &self.heading_deg,
            &self.width_m,
            &self.length_m,
            &self.vx_mps,
            &self.vy_mps,
            &self.ax_mps2,
            &self.ay_mps2,
            &self.lon_velocity_mps,
            &self.lat_velocity_mps,
            &self.lon_acceleration_mps2,
            &self.lat_acceleration_mps2,
        ]
    }

    /// Mutable float columns in file order (xCenter .. latAcceleration).
    pub fn float_columns_mut(&mut self) -> [&mut Vec<f64>; TRACKS_FLOAT_COLUMNS] {
        [
            &mut self.x_m,
            &mut self.y_m,
            &mut self.heading_deg,
            &mut self.width_m,
            &mut self.length_m,
            &mut self.vx_mps,
            &mut self.vy_mps,
            &mut self.ax_mps2,
            &mut self.ay_mps2,
            &mut self.lon_velocity_mps,
            &mut self.lat_velocity_mps,
            &mut self.lon_acceleration_mps2,
            &mut self.lat_acceleration_mps2,
        ]
    }

    /// Speed (norm of the velocity) of a row in m/s.
    pub fn speed_mps(&self, row: usize) -> f64 {
        self.vx_mps[row].hypot(self.vy_mps[row])
    }
}

/// A whole recording: the three tables and the background image.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The recording's metadata.
    pub meta: RecordingMeta,
    /// One entry per track, index = track id.
    pub tracks_meta: Vec<TrackMeta>,
    /// Every row of every track, grouped by track in id order.
    pub tracks: Tracks,
    /// The rows of each track in `tracks`, index = track id.
    pub track_rows: Vec<Range<usize>>,
    /// The background image, the PNG file's bytes as they are (empty when the recording
    /// came without one).
    pub background_png: Vec<u8>,
    /// How the CSV files were spelled where the values do not say (roundview's own spelling
    /// unless the recording was read with [`ReadOptions::keep_spelling`]).
    pub spelling: Spelling,
}

impl Recording {
    /// Builds a recording from its parts, in roundview's own spelling, and computes the
    /// per-track row ranges; the rows must be grouped by track in id order (as
    /// [`read_recording`] guarantees).
    pub fn from_parts(
        meta: RecordingMeta,
        tracks_meta: Vec<TrackMeta>,
        tracks: Tracks,
        background_png: Vec<u8>,
    ) -> Recording {
        let mut track_rows = Vec::with_capacity(tracks_meta.len());
        let mut start = 0;
        for track in &tracks_meta {
            let end = start + track.num_frames as usize;
            track_rows.push(start..end.min(tracks.len()));
            start = end;
        }
        Recording {
            meta,
            tracks_meta,
            tracks,
            track_rows,
            background_png,
            spelling: Spelling::default(),
        }
    }

    /// Number of tracks.
    pub fn num_tracks(&self) -> usize {
        self.tracks_meta.len()
    }

    /// The rows of every frame (index = frame, 0 ..= the last frame with a row), each in track
    /// order: a counting sort of the rows by frame.
    pub fn rows_by_frame(&self) -> Vec<Vec<usize>> {
        let Some(&last) = self.tracks.frame.iter().max() else {
            return Vec::new();
        };
        let mut counts = vec![0usize; last as usize + 1];
        for &frame in &self.tracks.frame {
            counts[frame as usize] += 1;
        }
        let mut buckets: Vec<Vec<usize>> = counts.iter().map(|&n| Vec::with_capacity(n)).collect();
        for (row, &frame) in self.tracks.frame.iter().enumerate() {
            buckets[frame as usize].push(row);
        }
        buckets
    }
}
