//! Per-row labels of the method (METHOD.md): the zone of every row, which rows the method
//! keeps, and the two maneuver labels (location class and acceleration class).

use crate::config::{AccelerationClass, MethodConfig};
use crate::round::Recording;
use crate::site::{Site, ZoneId, ZoneKind};

/// Zones the method leaves out: the bypasses and the irrelevant area.
pub const EXCLUDED_ZONES: [ZoneId; 4] = [5, 8, 11, 200];

/// The labels of every row of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RowLabels {
    /// The zone of each row (None outside every zone).
    pub zone: Vec<Option<ZoneId>>,
    /// Whether the method keeps the row (vehicle, relevant zone, not trimmed).
    pub kept: Vec<bool>,
    /// Location class 1..8 of each kept row (0 for rows not kept).
    pub location: Vec<u8>,
    /// Acceleration class of each row.
    pub acceleration: Vec<AccelerationClass>,
    /// For a row in a ring sector at an exit ([`Site::is_exit_sector`]), the frames until its
    /// track leaves that sector, into the exit lane or on round: the boundary where routes
    /// part, and the one its location class names. None for other rows, and where the track
    /// is not seen leaving.
    pub choice_lead_frames: Vec<Option<u32>>,
}

/// Labels every row of `recording` with the zones of `site`.
pub fn label_rows(recording: &Recording, site: &Site, config: &MethodConfig) -> RowLabels {
    let t = &recording.tracks;
    let n = t.len();
    let zone: Vec<Option<ZoneId>> = (0..n).map(|r| site.zone_at(t.x_m[r], t.y_m[r])).collect();
    let mut kept = vec![false; n];
    let mut location = vec![0u8; n];
    for (track, rows) in recording.tracks_meta.iter().zip(&recording.track_rows) {
        if track.class.is_vru() {
            continue;
        }
        for row in rows.clone() {
            kept[row] = keeps(site, zone[row], t.x_m[row], t.y_m[row], t.length_m[row]);
        }
        let kept_rows: Vec<usize> = rows.clone().filter(|&r| kept[r]).collect();
        for (row, class) in location_classes(site, &kept_rows, &zone) {
            location[row] = class;
        }
    }
    let acceleration = t
        .lon_acceleration_mps2
        .iter()
        .map(|&a| AccelerationClass::of(a, config.acceleration_threshold_mps2))
        .collect();
    let mut choice_lead_frames = vec![None; n];
    for rows in &recording.track_rows {
        let zones = &zone[rows.clone()];
        for (offset, lead) in choice_leads(site, zones).into_iter().enumerate() {
            choice_lead_frames[rows.start + offset] = lead;
        }
    }
    RowLabels {
        zone,
        kept,
        location,
        acceleration,
        choice_lead_frames,
    }
}

/// For each row of one track (consecutive frames) in a ring sector at an exit, how many
/// frames until the track leaves that sector; None elsewhere and after the last change.
fn choice_leads(site: &Site, zones: &[Option<ZoneId>]) -> Vec<Option<u32>> {
    let mut next_change: Option<usize> = None;
    let mut leads = vec![None; zones.len()];
    for i in (0..zones.len()).rev() {
        if i + 1 < zones.len() && zones[i + 1] != zones[i] {
            next_change = Some(i + 1);
        }
        if zones[i].is_some_and(|z| site.is_exit_sector(z)) {
            leads[i] = next_change.map(|c| (c - i) as u32);
        }
    }
    leads
}

/// The labels of one track as its rows arrive in frame order, without the track's other
/// columns: what a replay needs of whole tracks with memory of a few bytes a row.
#[derive(Debug, Clone, Default)]
pub struct TrackZones {
    zone: Vec<Option<ZoneId>>,
    kept: Vec<bool>,
}

impl TrackZones {
    /// Adds the track's next row: at (x, y), `length_m` long, of a vulnerable road user or
    /// not (the method keeps no VRU row).
    pub fn push(&mut self, site: &Site, (x_m, y_m): (f64, f64), length_m: f64, vru: bool) {
        let zone = site.zone_at(x_m, y_m);
        self.zone.push(zone);
        self.kept
            .push(!vru && keeps(site, zone, x_m, y_m, length_m));
    }

    /// The zone of every row, in order.
    pub fn zones(&self) -> &[Option<ZoneId>] {
        &self.zone
    }

    /// The location class of every row (0 for rows not kept), as [`label_rows`] gives it on
    /// the whole recording.
    pub fn location_classes(&self, site: &Site) -> Vec<u8> {
        let kept_rows: Vec<usize> = (0..self.kept.len()).filter(|&r| self.kept[r]).collect();
        let mut location = vec![0u8; self.kept.len()];
        for (row, class) in location_classes(site, &kept_rows, &self.zone) {
            location[row] = class;
        }
        location
    }
}

/// Whether the method keeps a vehicle row in `zone` at (x, y).
fn keeps(site: &Site, zone: Option<ZoneId>, x_m: f64, y_m: f64, length_m: f64) -> bool {
    let Some(zone) = zone else { return false };
    if EXCLUDED_ZONES.contains(&zone) || site.location_class(zone).is_none() {
        return false;
    }
    match site.zone_kind(zone) {
        Some(ZoneKind::Ring) => true,
        // Outside the ring, only within one vehicle length of the lane's reference point.
        _ => site
            .reference_point(zone)
            .is_some_and(|[px, py]| (x_m - px).hypot(y_m - py) <= length_m),
    }
}

/// The location class of each kept row of one track: the class of the next zone the track
/// enters; after its last change, the class of its final zone.
fn location_classes(site: &Site, rows: &[usize], zone: &[Option<ZoneId>]) -> Vec<(usize, u8)> {
    let zones: Vec<ZoneId> = rows.iter().filter_map(|&r| zone[r]).collect();
    if zones.len() != rows.len() || zones.is_empty() {
        return Vec::new();
    }
    let class = |z: ZoneId| site.location_class(z).unwrap_or(0);
    let final_class = class(zones[zones.len() - 1]);
    let mut out = vec![(0, 0u8); rows.len()];
    let mut next = final_class;
    for i in (0..rows.len()).rev() {
        if i + 1 < rows.len() && zones[i + 1] != zones[i] {
            next = class(zones[i + 1]);
        }
        out[i] = (rows[i], next);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::Site;

    #[test]
    fn a_row_gets_the_class_of_the_next_zone_and_the_last_rows_the_final_one() {
        let site = Site::neuweiler();
        // S entry (1) -> ring 106 -> 107 -> exit 13: classes 1, 1, 2, 2.
        let zone = vec![
            Some(1),
            Some(1),
            Some(106),
            Some(106),
            Some(107),
            Some(13),
            Some(13),
        ];
        let rows: Vec<usize> = (0..zone.len()).collect();
        let classes: Vec<u8> = location_classes(&site, &rows, &zone)
            .into_iter()
            .map(|(_, c)| c)
            .collect();
        assert_eq!(classes, vec![1, 1, 2, 2, 2, 2, 2]);
    }

    #[test]
    fn the_choice_lead_counts_frames_to_the_end_of_an_exit_sector() {
        let site = Site::neuweiler();
        // S entry (1) -> ring 106 (an entry's sector) -> 107 (the sector at exit 13) -> exit
        // 13, then out of every zone: only the rows in 107 have a lead.
        let zone = vec![
            Some(1),
            Some(106),
            Some(107),
            Some(107),
            Some(13),
            Some(13),
            None,
        ];
        assert!(site.is_exit_sector(107) && !site.is_exit_sector(106));
        assert_eq!(
            choice_leads(&site, &zone),
            vec![None, None, Some(2), Some(1), None, None, None]
        );
        // A track that is not seen leaving its exit sector has no lead.
        assert_eq!(
            choice_leads(&site, &[Some(106), Some(107)]),
            vec![None, None]
        );
    }

    #[test]
    fn a_track_in_one_zone_has_its_class() {
        let site = Site::neuweiler();
        let zone = vec![Some(113); 4];
        let classes: Vec<u8> = location_classes(&site, &[0, 1, 2, 3], &zone)
            .into_iter()
            .map(|(_, c)| c)
            .collect();
        assert_eq!(classes, vec![6; 4]);
    }

    #[test]
    fn a_change_between_the_lanes_of_one_sector_counts() {
        let site = Site::neuweiler();
        // 101 (class 4) -> 111 (class 4) -> 102 (class 5).
        let zone = vec![Some(101), Some(111), Some(102)];
        let classes: Vec<u8> = location_classes(&site, &[0, 1, 2], &zone)
            .into_iter()
            .map(|(_, c)| c)
            .collect();
        assert_eq!(classes, vec![4, 5, 5]);
    }

    #[test]
    fn rows_far_from_the_reference_point_are_trimmed_and_bypasses_excluded() {
        let site = Site::neuweiler();
        let [px, py] = site.reference_point(1).unwrap();
        assert!(keeps(&site, Some(1), px + 1.0, py, 4.5));
        assert!(!keeps(&site, Some(1), px - 6.0, py - 6.0, 4.5));
        assert!(!keeps(&site, Some(5), 0.0, 0.0, 4.5));
        assert!(!keeps(&site, None, 0.0, 0.0, 4.5));
        let [x, y] = site.ring.point_at(site.ring.lane_radius_m(true), 100.0);
        assert!(keeps(&site, site.zone_at(x, y), x, y, 4.5));
    }
}
