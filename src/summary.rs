//! What a user wants to know first about a recording: its size, its road users, speeds on the
//! approaches and in the ring, how often vehicles keep, lose or gain speed, the zones they
//! visit and the entry -> exit matrix. `roundview inspect` prints it; it is also how the
//! simulator's realism is shown.

use std::collections::BTreeMap;
use std::fmt;

use serde::Serialize;

use crate::config::AccelerationClass;
use crate::round::{AgentClass, Recording};
use crate::site::{Outline, Site, ZoneId, ZoneKind};

/// The summary of one recording.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingSummary {
    /// Recording id.
    pub recording_id: u32,
    /// Location id.
    pub location_id: u32,
    /// The site the zones, areas and routes come from; `None` where roundview has no site
    /// for the location (they are then left out).
    pub site: Option<String>,
    /// The Lanelet2 map found for the location in the dataset's `maps/` folder, in one line
    /// (`None` where there is none).
    pub lanelet2: Option<String>,
    /// What the reader accepted but noticed (derived meta fields that disagree with the
    /// tracks, a missing background image), one line each.
    pub warnings: Vec<String>,
    /// Duration in s.
    pub duration_s: f64,
    /// Frame rate in Hz.
    pub frame_rate_hz: f64,
    /// Rows of the tracks file.
    pub rows: usize,
    /// Tracks per class, in [`AgentClass::ALL`] order.
    pub tracks_by_class: Vec<(AgentClass, usize)>,
    /// Median vehicle speed on entry lanes, in the ring and on exit lanes, m/s.
    pub median_speed_mps: SpeedsByArea,
    /// Share of vehicle rows per acceleration class.
    pub acceleration_shares: Vec<(AccelerationClass, f64)>,
    /// Vehicle rows per zone (ascending id); rows in no zone under `None`.
    pub rows_by_zone: Vec<(Option<ZoneId>, usize)>,
    /// Arm names, the order of the matrix.
    pub arms: Vec<String>,
    /// Vehicle tracks from entry arm (row) to exit arm (column).
    pub entry_exit: Vec<Vec<usize>>,
    /// Vehicle tracks whose entry or exit is outside the view or unknown.
    pub incomplete_routes: usize,
    /// Median time a vehicle track is in view, s.
    pub median_track_duration_s: f64,
    /// Share of vehicle rows with |lonAcceleration| above 3 m/s^2.
    pub hard_acceleration_share: f64,
    /// Pairs of road users, one of them a vehicle, whose bounding boxes overlap in at least
    /// one frame (pedestrians walking in groups may touch each other).
    pub overlapping_pairs: usize,
    /// Those pairs, by the frame they first touch.
    pub overlaps: Vec<Overlap>,
}

/// Two road users, one of them a vehicle, whose bounding boxes overlap.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Overlap {
    /// The two tracks (the lower id first).
    pub track_ids: [u32; 2],
    /// Their classes.
    pub classes: [AgentClass; 2],
    /// The first frame in which their boxes overlap.
    pub first_frame: u32,
    /// In how many frames they overlap.
    pub frames: usize,
    /// Their centres (x, y) in the first frame, m.
    pub positions_m: [[f64; 2]; 2],
}

/// Median speeds by area, m/s (NaN where no row is there).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SpeedsByArea {
    /// On the entry lanes.
    pub approach: f64,
    /// In the ring.
    pub ring: f64,
    /// On the exit lanes.
    pub exit: f64,
    /// When a vehicle comes into view (first row of tracks that start after frame 0).
    pub arrival: f64,
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

/// Summarises a recording, with zones, areas and routes from `site` (left out without one).
pub fn summarize(
    recording: &Recording,
    site: Option<&Site>,
    acceleration_threshold_mps2: f64,
) -> RecordingSummary {
    let tracks = &recording.tracks;
    let mut by_class = [0usize; 8];
    let (mut approach, mut ring, mut exit) = (Vec::new(), Vec::new(), Vec::new());
    let mut acceleration = [0usize; 3];
    let mut zones: BTreeMap<Option<ZoneId>, usize> = BTreeMap::new();
    let arms: Vec<String> = site
        .map(|s| s.arms.iter().map(|a| a.name.clone()).collect())
        .unwrap_or_default();
    let mut entry_exit = vec![vec![0usize; arms.len()]; arms.len()];
    let mut incomplete = 0;
    let mut durations = Vec::new();
    let mut arrival = Vec::new();
    let mut hard = 0usize;
    let arm_index = |name: &str| arms.iter().position(|a| a == name);
    for (track, rows) in recording.tracks_meta.iter().zip(&recording.track_rows) {
        by_class[track.class.index()] += 1;
        if track.class.is_vru() {
            continue;
        }
        durations.push(f64::from(track.num_frames) / recording.meta.frame_rate_hz);
        if track.initial_frame > 0 {
            arrival.push(tracks.speed_mps(rows.start));
        }
        let (mut entry_arm, mut exit_arm) = (None, None);
        for row in rows.clone() {
            let acceleration_class = AccelerationClass::of(
                tracks.lon_acceleration_mps2[row],
                acceleration_threshold_mps2,
            );
            acceleration[acceleration_class as usize] += 1;
            hard += usize::from(tracks.lon_acceleration_mps2[row].abs() > 3.0);
            let Some(site) = site else { continue };
            let zone = site.zone_at(tracks.x_m[row], tracks.y_m[row]);
            *zones.entry(zone).or_default() += 1;
            let speed = tracks.speed_mps(row);
            let Some(zone) = zone else { continue };
            match site.zone_kind(zone) {
                Some(ZoneKind::Entry) => {
                    approach.push(speed);
                    if entry_arm.is_none() {
                        entry_arm = site.arm_of_lane(zone).and_then(|a| arm_index(&a.name));
                    }
                }
                Some(ZoneKind::Bypass) if entry_arm.is_none() => {
                    entry_arm = site
                        .lanes
                        .iter()
                        .find(|l| l.zone == zone && l.kind == crate::site::LaneKind::Bypass)
                        .and_then(|l| arm_index(&l.arm));
                }
                Some(ZoneKind::Ring) => ring.push(speed),
                Some(ZoneKind::Exit) => {
                    exit.push(speed);
                    exit_arm = site.arm_of_lane(zone).and_then(|a| arm_index(&a.name));
                }
                _ => {}
            }
        }
        match (entry_arm, exit_arm) {
            (Some(from), Some(to)) => entry_exit[from][to] += 1,
            _ if site.is_some() => incomplete += 1,
            _ => {}
        }
    }
    let vehicle_rows: usize = acceleration.iter().sum();
    let overlaps = overlaps(recording);
    RecordingSummary {
        recording_id: recording.meta.recording_id,
        location_id: recording.meta.location_id,
        site: site.map(|s| s.name.clone()),
        lanelet2: None,
        warnings: Vec::new(),
        duration_s: recording.meta.duration_s,
        frame_rate_hz: recording.meta.frame_rate_hz,
        rows: tracks.len(),
        tracks_by_class: AgentClass::ALL
            .iter()
            .map(|c| (*c, by_class[c.index()]))
            .collect(),
        median_speed_mps: SpeedsByArea {
            approach: median(&mut approach),
            ring: median(&mut ring),
            exit: median(&mut exit),
            arrival: median(&mut arrival),
        },
        acceleration_shares: AccelerationClass::ALL
            .iter()
            .map(|c| {
                (
                    *c,
                    acceleration[*c as usize] as f64 / vehicle_rows.max(1) as f64,
                )
            })
            .collect(),
        rows_by_zone: zones.into_iter().collect(),
        arms,
        entry_exit,
        incomplete_routes: incomplete,
        median_track_duration_s: median(&mut durations),
        hard_acceleration_share: hard as f64 / vehicle_rows.max(1) as f64,
        overlapping_pairs: overlaps.len(),
        overlaps,
    }
}

/// A road user's bounding box at a row.
fn outline(recording: &Recording, row: usize) -> Outline {
    let t = &recording.tracks;
    Outline::new(
        t.x_m[row],
        t.y_m[row],
        t.heading_deg[row].to_radians(),
        t.length_m[row],
        t.width_m[row],
    )
}

/// The pairs of tracks whose boxes overlap in some frame (not two pedestrians), by the frame
/// they first touch.
pub fn overlaps(recording: &Recording) -> Vec<Overlap> {
    let t = &recording.tracks;
    let mut by_frame: Vec<(u32, usize)> = (0..t.len()).map(|row| (t.frame[row], row)).collect();
    by_frame.sort_unstable();
    let mut pairs: BTreeMap<(u32, u32), Overlap> = BTreeMap::new();
    for group in by_frame.chunk_by(|a, b| a.0 == b.0) {
        for (i, &(frame, a)) in group.iter().enumerate() {
            for &(_, b) in &group[i + 1..] {
                let class = |row: usize| recording.tracks_meta[t.track_id[row] as usize].class;
                if class(a) == AgentClass::Pedestrian && class(b) == AgentClass::Pedestrian {
                    continue;
                }
                if !outline(recording, a).overlaps(&outline(recording, b)) {
                    continue;
                }
                let (a, b) = if t.track_id[a] < t.track_id[b] {
                    (a, b)
                } else {
                    (b, a)
                };
                pairs
                    .entry((t.track_id[a], t.track_id[b]))
                    .or_insert_with(|| Overlap {
                        track_ids: [t.track_id[a], t.track_id[b]],
                        classes: [class(a), class(b)],
                        first_frame: frame,
                        frames: 0,
                        positions_m: [[t.x_m[a], t.y_m[a]], [t.x_m[b], t.y_m[b]]],
                    })
                    .frames += 1;
            }
        }
    }
    let mut list: Vec<Overlap> = pairs.into_values().collect();
    list.sort_by_key(|o| (o.first_frame, o.track_ids));
    list
}

/// The overlapping pairs as a table, a line each: first frame, frames, the two tracks with
/// their classes and positions.
pub fn overlaps_table(overlaps: &[Overlap]) -> String {
    let mut out = format!(
        "overlapping pairs (boxes that touch, one of them a vehicle): {}\n",
        overlaps.len()
    );
    if !overlaps.is_empty() {
        out.push_str(
            "  first frame  frames  track (class) at x, y m        track (class) at x, y m\n",
        );
    }
    for o in overlaps {
        let side = |k: usize| {
            format!(
                "{} ({}) at {:.1}, {:.1}",
                o.track_ids[k], o.classes[k], o.positions_m[k][0], o.positions_m[k][1]
            )
        };
        out.push_str(&format!(
            "  {:>11}  {:>6}  {:<30} {}\n",
            o.first_frame,
            o.frames,
            side(0),
            side(1)
        ));
    }
    out
}

impl fmt::Display for RecordingSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let tracks: usize = self.tracks_by_class.iter().map(|(_, n)| n).sum();
        writeln!(
            f,
            "recording {:02} (location {}): {:.1} s at {} Hz, {} tracks, {} rows",
            self.recording_id,
            self.location_id,
            self.duration_s,
            self.frame_rate_hz,
            tracks,
            self.rows
        )?;
        let classes: Vec<String> = self
            .tracks_by_class
            .iter()
            .filter(|(_, n)| *n > 0)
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
            "  median time in view per vehicle: {:.1} s",
            self.median_track_duration_s
        )?;
        let s = self.median_speed_mps;
        if self.site.is_some() {
            writeln!(
                f,
                "  median vehicle speed: on arrival {:.1} m/s, approach lanes {:.1} m/s, ring {:.1} m/s, exit {:.1} m/s",
                s.arrival, s.approach, s.ring, s.exit
            )?;
        } else {
            writeln!(f, "  median vehicle speed on arrival: {:.1} m/s", s.arrival)?;
        }
        let shares: Vec<String> = self
            .acceleration_shares
            .iter()
            .map(|(c, share)| format!("{} {:.1} %", c.as_str(), 100.0 * share))
            .collect();
        writeln!(
            f,
            "  vehicle rows by acceleration class: {}",
            shares.join(", ")
        )?;
        writeln!(
            f,
            "  vehicle rows with |lonAcceleration| > 3 m/s^2: {:.2} %; overlapping pairs with a vehicle: {}",
            100.0 * self.hard_acceleration_share,
            self.overlapping_pairs
        )?;
        if self.site.is_none() {
            return writeln!(
                f,
                "  zones, areas and routes: roundview has no site for {}, so they do not apply",
                crate::round::location_label(self.location_id)
            );
        }
        let zones: Vec<String> = self
            .rows_by_zone
            .iter()
            .map(|(z, n)| match z {
                Some(z) => format!("{z}:{n}"),
                None => format!("none:{n}"),
            })
            .collect();
        writeln!(f, "  vehicle rows by zone: {}", zones.join(" "))?;
        writeln!(
            f,
            "  entry -> exit (vehicle tracks; rows enter, columns exit):"
        )?;
        write!(f, "         ")?;
        for arm in &self.arms {
            write!(f, "{arm:>6}")?;
        }
        writeln!(f)?;
        for (from, row) in self.arms.iter().zip(&self.entry_exit) {
            write!(f, "    {from:>4} ")?;
            for n in row {
                write!(f, "{n:>6}")?;
            }
            writeln!(f)?;
        }
        writeln!(
            f,
            "  vehicle tracks with entry or exit out of view: {}",
            self.incomplete_routes
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::round::{TrackMeta, Tracks};

    /// Two cars 4.5 m long on one line: car 0 stands at x = 70 m, car 1 comes from 80 m, is
    /// 3 and 1 m from it in frames 2 and 3 (overlapping), then jumps away.
    fn two_cars() -> Recording {
        let meta = crate::round::tests::hand_made_meta(2, 0);
        let car = |track_id| TrackMeta {
            track_id,
            initial_frame: 0,
            final_frame: 4,
            num_frames: 5,
            width_m: 1.8,
            length_m: 4.5,
            class: AgentClass::Car,
        };
        let mut tracks = Tracks::default();
        for (track, xs) in [(0u32, [70.0; 5]), (1, [80.0, 76.0, 73.0, 71.0, 78.0])] {
            for (frame, x) in xs.into_iter().enumerate() {
                tracks.track_id.push(track);
                tracks.frame.push(frame as u32);
                tracks.track_lifetime.push(frame as u32);
                let values = [
                    x, -60.0, 0.0, 1.8, 4.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                ];
                for (column, value) in tracks.float_columns_mut().into_iter().zip(values) {
                    column.push(value);
                }
            }
        }
        Recording::from_parts(meta, vec![car(0), car(1)], tracks, Vec::new())
    }

    #[test]
    fn an_overlap_is_listed_with_its_first_frame_duration_and_positions() {
        let list = overlaps(&two_cars());
        assert_eq!(
            list,
            vec![Overlap {
                track_ids: [0, 1],
                classes: [AgentClass::Car, AgentClass::Car],
                first_frame: 2,
                frames: 2,
                positions_m: [[70.0, -60.0], [73.0, -60.0]],
            }]
        );
        let table = overlaps_table(&list);
        assert!(table.contains("0 (car) at 70.0, -60.0"), "{table}");
    }
}
