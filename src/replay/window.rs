//! The labels of a replay's windows that need whole tracks (the windows themselves are
//! [`crate::bag::Bag::recording`]).

use crate::bag::{Bag, BagError};
use crate::config::MethodConfig;
use crate::dataset::{RowLabels, SampleSet, TrackZones, label_rows, samples_labelled};
use crate::round::{Recording, TrackMeta};
use crate::site::Site;

/// Frames read before a window so that every sample in it has its 2 s of history.
pub(crate) const HISTORY_MARGIN_FRAMES: u32 = 52;

/// What only a whole track tells: the location class of each of its rows (the next zone it
/// enters may lie beyond a window) and its route.
#[derive(Debug, Clone, Default)]
struct TrackFacts {
    initial_frame: u32,
    location: Vec<u8>,
    entry_arm: Option<String>,
    exit_arm: Option<String>,
}

/// The whole-track labels of a recording, so that a windowed replay labels every sample as
/// `roundview eval` does on the whole recording.
#[derive(Debug, Clone, Default)]
pub(crate) struct TrackLabels {
    tracks: Vec<TrackFacts>,
}

impl TrackLabels {
    /// Reads the positions of the whole recording once, frame by frame, and labels every
    /// track: a few bytes a row are kept, never the recording, so a replay's memory stays
    /// bounded by its window.
    pub(crate) fn of(
        bag: &Bag,
        tracks_meta: &[TrackMeta],
        site: &Site,
    ) -> Result<TrackLabels, BagError> {
        let mut zones: Vec<TrackZones> = vec![TrackZones::default(); tracks_meta.len()];
        let mut tracks = vec![TrackFacts::default(); tracks_meta.len()];
        // A track's facts once its rows are all in; its zones are then dropped, so only the
        // tracks in view hold theirs.
        let settle = |zones: &mut TrackZones, facts: &mut TrackFacts, meta: &TrackMeta| {
            let zones = std::mem::take(zones);
            let (entry, exit) = site.route_of(zones.zones().iter().copied());
            *facts = TrackFacts {
                initial_frame: meta.initial_frame,
                location: zones.location_classes(site),
                entry_arm: entry.map(str::to_string),
                exit_arm: exit.map(str::to_string),
            };
        };
        let mut settled = vec![false; tracks_meta.len()];
        for frame in bag.frames(None) {
            let frame = frame?;
            for (i, &track_id) in frame.track_id.iter().enumerate() {
                let id = track_id as usize;
                let (Some(track), Some(meta)) = (zones.get_mut(id), tracks_meta.get(id)) else {
                    continue;
                };
                track.push(
                    site,
                    (frame.x_center[i], frame.y_center[i]),
                    frame.length[i],
                    meta.class.is_vru(),
                );
                if frame.frame >= meta.final_frame && !settled[id] {
                    settle(track, &mut tracks[id], meta);
                    settled[id] = true;
                }
            }
        }
        for (id, meta) in tracks_meta.iter().enumerate() {
            if !settled[id] {
                settle(&mut zones[id], &mut tracks[id], meta);
            }
        }
        Ok(TrackLabels { tracks })
    }

    /// The entry and exit arms of a track ("-" where it was not seen there).
    pub(crate) fn route(&self, track_id: u32) -> (String, String) {
        let facts = self.tracks.get(track_id as usize);
        let name = |arm: Option<&String>| arm.map_or("-".to_string(), String::clone);
        (
            name(facts.and_then(|f| f.entry_arm.as_ref())),
            name(facts.and_then(|f| f.exit_arm.as_ref())),
        )
    }

    /// The samples of a window, labelled with the whole tracks' location classes.
    pub(crate) fn samples(
        &self,
        window: &Recording,
        site: &Site,
        method: &MethodConfig,
    ) -> SampleSet {
        let mut labels: RowLabels = label_rows(window, site, method);
        let t = &window.tracks;
        for row in 0..t.len() {
            if !labels.kept[row] {
                continue;
            }
            let whole = self.tracks.get(t.track_id[row] as usize).and_then(|f| {
                let at = t.frame[row].checked_sub(f.initial_frame)? as usize;
                f.location.get(at).copied()
            });
            if let Some(class) = whole {
                labels.location[row] = class;
            }
        }
        samples_labelled(window, site, method, &labels)
    }
}
