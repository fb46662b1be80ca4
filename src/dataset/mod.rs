//! Learning samples of the method: per-row zone and maneuver labels (`labels`), history and
//! future windows with neighbours and the split (`samples`), the anchors (`anchors`), and
//! batches of tensors with a variable number of neighbours (`batch`).

mod anchors;
mod batch;
mod labels;
mod samples;

pub use anchors::{AnchorError, Anchors, compute_anchors, render_anchors_png};
pub use batch::{Batch, make_batch};
pub use labels::{EXCLUDED_ZONES, RowLabels, TrackZones, label_rows};
pub use samples::{
    SampleMeta, SampleSet, Split, samples, samples_labelled, split_of_tracks, wrap_angle,
};

use crate::config::MethodConfig;
use crate::round::{RecordingFiles, RoundError, read_recording};
use crate::site::Site;

/// The samples of these recordings, labelled with `site`'s zones (the recordings must be at
/// its location: the caller chooses them).
pub fn samples_of(
    recordings: &[RecordingFiles],
    site: &Site,
    config: &MethodConfig,
) -> Result<SampleSet, RoundError> {
    let mut set = SampleSet::default();
    for files in recordings {
        let recording = read_recording(files)?;
        set.extend(samples(&recording, site, config));
    }
    Ok(set)
}

/// At most `max` of `indices`, evenly spaced (all when `max` is 0 or larger than the set).
pub fn evenly(indices: Vec<usize>, max: usize) -> Vec<usize> {
    if max == 0 || indices.len() <= max {
        return indices;
    }
    (0..max).map(|k| indices[k * indices.len() / max]).collect()
}
