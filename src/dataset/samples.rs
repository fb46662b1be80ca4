//! Learning samples (METHOD.md): at 6.25 Hz, for every kept vehicle row with 2 s of history
//! and at least one future frame, the ego's 13-point history and 25-point masked future and
//! its neighbours' histories, all relative to the ego's pose at t (translation only), with
//! the maneuver labels and the 70/10/20 split by track.

use std::f64::consts::PI;

use super::labels::{RowLabels, label_rows};
use crate::config::MethodConfig;
use crate::round::Recording;
use crate::site::{Site, ZoneId, ZoneKind};

/// Which part of the data a track belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// The first 70 % of a recording's track ids.
    Train,
    /// The next 10 %.
    Validation,
    /// The last 20 %.
    Test,
}

/// Where a sample comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleMeta {
    /// Recording id.
    pub recording_id: u32,
    /// Track id of the ego.
    pub track_id: u32,
    /// Frame t.
    pub frame: u32,
    /// Zone of the ego at t.
    pub zone: ZoneId,
    /// The ego's pose at t in the site frame: x m, y m, heading rad.
    pub pose: [f64; 3],
    /// Speed at t in m/s.
    pub speed_mps: f64,
    /// The split of the ego's track.
    pub split: Split,
}

/// A set of samples, stored flat (f32, row-major) so that batches are cheap to cut.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampleSet {
    /// History points per sample.
    pub history_steps: usize,
    /// Future points per sample.
    pub future_steps: usize,
    /// n x history_steps x 3: ego (x, y, heading) relative to its pose at t.
    pub ego_history: Vec<f32>,
    /// n x future_steps x 3: the future relative to the pose at t.
    pub future: Vec<f32>,
    /// n x future_steps: 1 where the future point exists.
    pub future_mask: Vec<f32>,
    /// n + 1 offsets into the neighbour arrays.
    pub neighbour_offsets: Vec<usize>,
    /// m x history_steps x 3: neighbours' histories relative to the ego's pose at t.
    pub neighbour_history: Vec<f32>,
    /// m x 3: neighbours' poses at t relative to the ego's.
    pub neighbour_pose: Vec<f32>,
    /// Location class index 0..8 (class - 1).
    pub location: Vec<u8>,
    /// Acceleration class index 0..3.
    pub acceleration: Vec<u8>,
    /// For an ego in a ring sector at an exit, the seconds from t until it leaves that sector
    /// (into the exit lane or on round: where routes part); NaN for other samples. From the
    /// recording the set was made from (a replay window's set sees only its window).
    pub choice_lead_s: Vec<f32>,
    /// Where each sample comes from.
    pub meta: Vec<SampleMeta>,
}

impl SampleSet {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// Whether there is no sample.
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// The neighbours of sample `i` as a range into the neighbour arrays.
    pub fn neighbours(&self, i: usize) -> std::ops::Range<usize> {
        self.neighbour_offsets[i]..self.neighbour_offsets[i + 1]
    }

    /// Indices of the samples of one split.
    pub fn indices(&self, split: Split) -> Vec<usize> {
        (0..self.len())
            .filter(|&i| self.meta[i].split == split)
            .collect()
    }

    /// Appends another set (of the same shapes).
    pub fn extend(&mut self, other: SampleSet) {
        if self.neighbour_offsets.is_empty() {
            self.neighbour_offsets.push(0);
            self.history_steps = other.history_steps;
            self.future_steps = other.future_steps;
        }
        let base = self.neighbour_offsets[self.neighbour_offsets.len() - 1];
        self.neighbour_offsets
            .extend(other.neighbour_offsets.iter().skip(1).map(|o| o + base));
        self.ego_history.extend(other.ego_history);
        self.future.extend(other.future);
        self.future_mask.extend(other.future_mask);
        self.neighbour_history.extend(other.neighbour_history);
        self.neighbour_pose.extend(other.neighbour_pose);
        self.location.extend(other.location);
        self.acceleration.extend(other.acceleration);
        self.choice_lead_s.extend(other.choice_lead_s);
        self.meta.extend(other.meta);
    }

    /// Whether sample `i` has its whole future.
    pub fn complete_future(&self, i: usize) -> bool {
        let f = self.future_steps;
        self.future_mask[i * f..(i + 1) * f]
            .iter()
            .all(|&m| m > 0.5)
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI { PI } else { w }
}

/// The split of each track id of a recording.
pub fn split_of_tracks(num_tracks: usize) -> Vec<Split> {
    let train = (num_tracks as f64 * 0.7).floor() as usize;
    let validation = (num_tracks as f64 * 0.8).floor() as usize;
    (0..num_tracks)
        .map(|i| {
            if i < train {
                Split::Train
            } else if i < validation {
                Split::Validation
            } else {
                Split::Test
            }
        })
        .collect()
}

/// Which neighbours the method gives an ego in `ego_zone`: ring vehicles, plus the paired
/// entry lane on an entry; only the same exit lane on an exit.
fn neighbour_zone(site: &Site, ego_zone: ZoneId, other: ZoneId) -> bool {
    match site.zone_kind(ego_zone) {
        Some(ZoneKind::Ring) => site.zone_kind(other) == Some(ZoneKind::Ring),
        Some(ZoneKind::Entry) => {
            let paired = site
                .arms
                .iter()
                .find(|a| a.entry_lanes.contains(&ego_zone))
                .and_then(|a| a.entry_lanes.iter().copied().find(|&z| z != ego_zone));
            site.zone_kind(other) == Some(ZoneKind::Ring) || Some(other) == paired
        }
        Some(ZoneKind::Exit) => other == ego_zone,
        _ => false,
    }
}

/// All samples of one recording.
pub fn samples(recording: &Recording, site: &Site, config: &MethodConfig) -> SampleSet {
    samples_labelled(
        recording,
        site,
        config,
        &label_rows(recording, site, config),
    )
}

/// All samples of one recording with its rows' labels given (replay labels a window of a
/// recording with the location classes of the whole tracks).
pub fn samples_labelled(
    recording: &Recording,
    site: &Site,
    config: &MethodConfig,
    labels: &RowLabels,
) -> SampleSet {
    let by_frame = recording.rows_by_frame();
    let splits = split_of_tracks(recording.num_tracks());
    let mut set = SampleSet {
        history_steps: config.history_steps,
        future_steps: config.future_steps,
        neighbour_offsets: vec![0],
        ..SampleSet::default()
    };
    let step = config.downsample as u32;
    let t = &recording.tracks;
    for (track, rows) in recording.tracks_meta.iter().zip(&recording.track_rows) {
        if track.class.is_vru() {
            continue;
        }
        for row in rows.clone() {
            let frame = t.frame[row];
            let enough_history =
                (frame - track.initial_frame) as usize >= config.min_history_frames;
            if !frame.is_multiple_of(step)
                || !labels.kept[row]
                || !enough_history
                || frame >= track.final_frame
            {
                continue;
            }
            add_sample(
                recording,
                site,
                config,
                labels,
                &by_frame,
                row,
                splits[track.track_id as usize],
                &mut set,
            );
        }
    }
    set
}

/// The pose (x, y, heading rad) of a row.
fn pose(recording: &Recording, row: usize) -> [f64; 3] {
    let t = &recording.tracks;
    [t.x_m[row], t.y_m[row], t.heading_deg[row].to_radians()]
}

fn push_relative(out: &mut Vec<f32>, p: [f64; 3], origin: [f64; 3]) {
    out.push((p[0] - origin[0]) as f32);
    out.push((p[1] - origin[1]) as f32);
    out.push(wrap_angle(p[2] - origin[2]) as f32);
}

/// A track's history points ending at `row`, holding its first pose where it started later.
fn push_history(
    recording: &Recording,
    row: usize,
    config: &MethodConfig,
    origin: [f64; 3],
    out: &mut Vec<f32>,
) {
    let track = recording.tracks.track_id[row] as usize;
    let start = recording.track_rows[track].start;
    let step = config.downsample;
    for k in (0..config.history_steps).rev() {
        let back = k * step;
        let at = if row - start >= back {
            row - back
        } else {
            start
        };
        push_relative(out, pose(recording, at), origin);
    }
}

#[allow(clippy::too_many_arguments)]
fn add_sample(
    recording: &Recording,
    site: &Site,
    config: &MethodConfig,
    labels: &RowLabels,
    by_frame: &[Vec<usize>],
    row: usize,
    split: crate::dataset::Split,
    set: &mut SampleSet,
) {
    let t = &recording.tracks;
    let origin = pose(recording, row);
    let track = t.track_id[row] as usize;
    let end = recording.track_rows[track].end;
    let Some(zone) = labels.zone[row] else { return };
    push_history(recording, row, config, origin, &mut set.ego_history);
    for k in 1..=config.future_steps {
        let at = row + k * config.downsample;
        if at < end {
            push_relative(&mut set.future, pose(recording, at), origin);
            set.future_mask.push(1.0);
        } else {
            set.future.extend_from_slice(&[0.0; 3]);
            set.future_mask.push(0.0);
        }
    }
    for &other in &by_frame[t.frame[row] as usize] {
        let other_track = t.track_id[other] as usize;
        if other_track == track || recording.tracks_meta[other_track].class.is_vru() {
            continue;
        }
        let Some(other_zone) = labels.zone[other] else {
            continue;
        };
        if !neighbour_zone(site, zone, other_zone) {
            continue;
        }
        push_history(recording, other, config, origin, &mut set.neighbour_history);
        push_relative(&mut set.neighbour_pose, pose(recording, other), origin);
    }
    set.neighbour_offsets.push(set.neighbour_pose.len() / 3);
    set.location.push(labels.location[row].saturating_sub(1));
    set.acceleration.push(labels.acceleration[row] as u8);
    set.choice_lead_s
        .push(labels.choice_lead_frames[row].map_or(f32::NAN, |f| {
            (f64::from(f) / recording.meta.frame_rate_hz) as f32
        }));
    set.meta.push(SampleMeta {
        recording_id: recording.meta.recording_id,
        track_id: track as u32,
        frame: t.frame[row],
        zone,
        pose: origin,
        speed_mps: t.speed_mps(row),
        split,
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_wrap_to_minus_pi_exclusive() {
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(PI), PI);
    }

    #[test]
    fn the_split_is_70_10_20_by_track_id() {
        let s = split_of_tracks(10);
        assert_eq!(s.iter().filter(|x| **x == Split::Train).count(), 7);
        assert_eq!(s[7], Split::Validation);
        assert_eq!(s[8], Split::Test);
    }

    #[test]
    fn samples_are_relative_to_the_pose_at_t_and_masked_past_the_end() {
        let site = Site::neuweiler();
        let recording = crate::synth::test_recording(60.0, 40.0, 7);
        let method = MethodConfig::default();
        let set = samples(&recording, &site, &method);
        assert!(set.len() > 100, "{} samples", set.len());
        let (h, f) = (method.history_steps, method.future_steps);
        for i in 0..set.len() {
            // The last history point is the pose at t itself.
            let last = &set.ego_history[(i * h + h - 1) * 3..(i * h + h) * 3];
            assert_eq!(last, &[0.0, 0.0, 0.0]);
            assert!(set.location[i] < 8 && set.acceleration[i] < 3);
            assert_eq!(set.meta[i].frame % 4, 0);
            let mask = &set.future_mask[i * f..(i + 1) * f];
            // Masked steps come only at the end.
            assert!(mask.windows(2).all(|w| w[0] >= w[1]));
        }
        assert!(set.neighbour_offsets.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(
            *set.neighbour_offsets.last().unwrap() * 3,
            set.neighbour_pose.len()
        );
        assert!((0..set.len()).any(|i| !set.complete_future(i)));
        assert!((0..set.len()).any(|i| set.neighbours(i).len() > 2));
    }
}
