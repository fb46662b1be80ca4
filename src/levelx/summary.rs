//! What `inspect` says about a recording of highD, inD, exiD or uniD: its size, its road
//! users by class, how long they stay and how fast they go. Zones, maneuver labels and
//! predictions are the method's, for rounD's Neuweiler, and do not apply.

use std::fmt;

use serde::Serialize;

use super::read::FamilyRecording;

/// The summary of one levelX recording.
#[derive(Debug, Clone, Serialize)]
pub struct FamilySummary {
    /// The dataset's name.
    pub dataset: String,
    /// Recording id.
    pub recording_id: u32,
    /// Location id.
    pub location_id: u32,
    /// Duration, s.
    pub duration_s: f64,
    /// Frame rate, Hz.
    pub frame_rate_hz: f64,
    /// Rows of the tracks file.
    pub rows: usize,
    /// Columns of the tracks file.
    pub columns: usize,
    /// Tracks per class word as written, most first.
    pub tracks_by_class: Vec<(String, usize)>,
    /// Median time a track is in view, s.
    pub median_track_duration_s: f64,
    /// Median speed over all rows, m/s.
    pub median_speed_mps: f64,
    /// What the reader accepted but noticed, one line each.
    pub warnings: Vec<String>,
    /// The Lanelet2 map found for the location in the dataset's `maps/` folder, in one line
    /// (`None` where there is none).
    pub lanelet2: Option<String>,
}

fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

impl FamilySummary {
    /// Summarises a recording.
    pub fn of(recording: &FamilyRecording) -> FamilySummary {
        let mut classes: Vec<(String, usize)> = Vec::new();
        for track in &recording.tracks {
            match classes.iter_mut().find(|(c, _)| *c == track.class) {
                Some((_, n)) => *n += 1,
                None => classes.push((track.class.clone(), 1)),
            }
        }
        classes.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let header = &recording.tracks_file[recording.tracks_header.clone()];
        FamilySummary {
            dataset: recording.dataset.name().to_string(),
            recording_id: recording.recording_id,
            location_id: recording.location_id,
            duration_s: recording.duration_s,
            frame_rate_hz: recording.frame_rate_hz,
            rows: recording.rows.frame.len(),
            columns: header.iter().filter(|&&b| b == b',').count() + 1,
            tracks_by_class: classes,
            median_track_duration_s: median(
                recording
                    .tracks
                    .iter()
                    .map(|t| {
                        f64::from(t.final_frame - t.initial_frame + 1) / recording.frame_rate_hz
                    })
                    .collect(),
            ),
            median_speed_mps: median(recording.rows.speed_mps.clone()),
            warnings: Vec::new(),
            lanelet2: None,
        }
    }
}

impl fmt::Display for FamilySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let tracks: usize = self.tracks_by_class.iter().map(|(_, n)| n).sum();
        writeln!(
            f,
            "recording {:02} ({}, location {}): {:.1} s at {} Hz, {} tracks, {} rows of {} columns",
            self.recording_id,
            self.dataset,
            self.location_id,
            self.duration_s,
            self.frame_rate_hz,
            tracks,
            self.rows,
            self.columns
        )?;
        let classes: Vec<String> = self
            .tracks_by_class
            .iter()
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        writeln!(f, "  tracks by class: {}", classes.join(", "))?;
        for warning in &self.warnings {
            writeln!(f, "  warning: {warning}")?;
        }
        if let Some(map) = &self.lanelet2 {
            writeln!(f, "  {map}")?;
        }
        writeln!(
            f,
            "  median time in view per track: {:.1} s; median speed: {:.1} m/s",
            self.median_track_duration_s, self.median_speed_mps
        )?;
        writeln!(
            f,
            "  zones, maneuver labels and predictions: the method's are rounD's (Neuweiler), so they do not apply to {}",
            self.dataset
        )
    }
}
