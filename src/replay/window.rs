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

/// Reads a recording's positions frame by frame, once, and labels each track as soon as
/// all its rows are in (its zones are then dropped, so only the tracks in view hold theirs):
/// a replay asks for the tracks of each window before it predicts it, so the first window
/// does not wait for the whole recording.
pub(crate) struct LabelReader<'a> {
    site: &'a Site,
    tracks_meta: Vec<TrackMeta>,
    stream: Option<crate::bag::FrameStream<'a>>,
    zones: Vec<TrackZones>,
    settled: Vec<bool>,
    /// The last frame read.
    read_to: Option<u32>,
}

impl<'a> LabelReader<'a> {
    /// A reader of `bag`'s positions at `site`, and the labels it fills (none yet).
    pub(crate) fn new(
        bag: &'a Bag,
        tracks_meta: &[TrackMeta],
        site: &'a Site,
    ) -> (LabelReader<'a>, TrackLabels) {
        let n = tracks_meta.len();
        let reader = LabelReader {
            site,
            tracks_meta: tracks_meta.to_vec(),
            stream: Some(bag.frames(None)),
            zones: vec![TrackZones::default(); n],
            settled: vec![false; n],
            read_to: None,
        };
        let labels = TrackLabels {
            tracks: vec![TrackFacts::default(); n],
        };
        (reader, labels)
    }

    /// Reads on until every track that has a row by `frame` is labelled in `labels`.
    pub(crate) fn cover(&mut self, frame: u32, labels: &mut TrackLabels) -> Result<(), BagError> {
        let until = self
            .tracks_meta
            .iter()
            .filter(|m| m.initial_frame <= frame)
            .map(|m| m.final_frame)
            .max();
        let Some(until) = until else {
            return Ok(());
        };
        while self.read_to.is_none_or(|read| read < until) {
            let Some(next) = self.stream.as_mut().and_then(Iterator::next) else {
                self.stream = None;
                // The file ends before tracksMeta says: what was read is all there is.
                for id in 0..self.tracks_meta.len() {
                    self.settle(id, labels);
                }
                return Ok(());
            };
            let frame = next?;
            for (i, &track_id) in frame.track_id.iter().enumerate() {
                let id = track_id as usize;
                let (Some(track), Some(meta)) = (self.zones.get_mut(id), self.tracks_meta.get(id))
                else {
                    continue;
                };
                track.push(
                    self.site,
                    (frame.x_center[i], frame.y_center[i]),
                    frame.length[i],
                    meta.class.is_vru(),
                );
                if frame.frame >= meta.final_frame {
                    self.settle(id, labels);
                }
            }
            self.read_to = Some(frame.frame);
        }
        Ok(())
    }

    /// Labels track `id` from its zones (once).
    fn settle(&mut self, id: usize, labels: &mut TrackLabels) {
        if std::mem::replace(&mut self.settled[id], true) {
            return;
        }
        let zones = std::mem::take(&mut self.zones[id]);
        let (entry, exit) = self.site.route_of(zones.zones().iter().copied());
        labels.tracks[id] = TrackFacts {
            initial_frame: self.tracks_meta[id].initial_frame,
            location: zones.location_classes(self.site),
            entry_arm: entry.map(str::to_string),
            exit_arm: exit.map(str::to_string),
        };
    }
}

impl TrackLabels {
    /// Reads the positions of the whole recording once, frame by frame, and labels every
    /// track (a few bytes a row are kept, never the recording).
    pub(crate) fn of(
        bag: &Bag,
        tracks_meta: &[TrackMeta],
        site: &Site,
    ) -> Result<TrackLabels, BagError> {
        let (mut reader, mut labels) = LabelReader::new(bag, tracks_meta, site);
        reader.cover(u32::MAX, &mut labels)?;
        for id in 0..tracks_meta.len() {
            reader.settle(id, &mut labels);
        }
        Ok(labels)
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
