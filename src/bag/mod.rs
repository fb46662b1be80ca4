//! MCAP: one self-contained file per RounD recording, for Foxglove, for a user's own tools and
//! as the input of replay.
//!
//! A file holds roundview's lossless messages (every column of the tracks and tracksMeta
//! files), the recordingMeta row as a metadata record, the background image and the site file
//! as attachments, and Foxglove's well-known schemas for what Foxglove draws with no set-up.
//! Chunks are zstd-compressed and indexed; log time = publish time = frame / frameRate from
//! the recording's start; the same input always gives the same bytes.

mod read;
mod scene;
mod write;

pub mod proto;

use std::path::PathBuf;

pub use read::{Bag, BagInfo, ChannelInfo, FrameStream};
pub use scene::{SITE_FRAME, UTM_FRAME};
pub use write::{ConvertStats, write_mcap};

/// roundview's lossless per-frame rows (`roundview.TrackFrame`).
pub const TRACKS_TOPIC: &str = "/round/tracks";
/// roundview's lossless tracksMeta, once at time 0 (`roundview.TracksMeta`).
pub const TRACKS_META_TOPIC: &str = "/round/tracks_meta";
/// Every road user as an oriented box, per frame (`foxglove.SceneUpdate`).
pub const ROAD_USERS_TOPIC: &str = "/scene/road_users";
/// The site's zones and lanes, once at time 0 (`foxglove.SceneUpdate`).
pub const SITE_TOPIC: &str = "/scene/site";
/// The vehicles' poses, per frame (`foxglove.PosesInFrame`).
pub const POSES_TOPIC: &str = "/poses/vehicles";
/// The frame tree, once at time 0 (`foxglove.FrameTransforms`).
pub const TF_TOPIC: &str = "/tf";
/// How the input files were spelled, once at time 0 (`roundview.Spelling`), only in files
/// whose input was not in roundview's own spelling.
pub const SPELLING_TOPIC: &str = "/round/spelling";
/// Name of the metadata record with the recordingMeta row (keys = RounD's column names).
pub const RECORDING_META_RECORD: &str = "round.recording_meta";
/// Name of the metadata record that says what wrote the file.
pub const SOURCE_RECORD: &str = "roundview.source";
/// Media type of the background attachment.
pub const PNG_MEDIA_TYPE: &str = "image/png";
/// Name ending of the recording's own background image attachment (`02_background.png`).
pub const BACKGROUND_SUFFIX: &str = "_background.png";
/// Name of the background attachment drawn from the site for a recording without one.
pub const DRAWN_BACKGROUND: &str = "background_from_site.png";
/// Media type of the site-file attachment.
pub const SITE_MEDIA_TYPE: &str = "application/toml";

/// Errors of writing and reading roundview's MCAP files.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A file could not be opened, read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library rejected the file (truncated, corrupt, CRC mismatch).
    #[error("{}: not a readable MCAP file: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP library's error.
        #[source]
        source: mcap::McapError,
    },
    /// The file is MCAP but lacks what roundview needs.
    #[error("{}: {message}", path.display())]
    Content {
        /// The file.
        path: PathBuf,
        /// What is missing or wrong.
        message: String,
    },
}

impl BagError {
    pub(crate) fn content(path: &std::path::Path, message: impl Into<String>) -> BagError {
        BagError::Content {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Nanoseconds from the recording's start of a frame.
pub fn frame_nanos(frame: u32, frame_rate_hz: f64) -> u64 {
    (f64::from(frame) / frame_rate_hz * 1e9).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::Site;

    #[test]
    fn frames_stream_in_time_order_and_a_range_reads_only_its_frames() {
        let site = Site::neuweiler();
        let recording = crate::synth::test_recording(60.0, 40.0, 7);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        write_mcap(&recording, Some(&site), &path, &mut |_, _| {}).unwrap();
        let bag = Bag::open(&path).unwrap();
        let frames: Vec<_> = bag.frames(None).map(Result::unwrap).collect();
        assert!(frames.windows(2).all(|w| w[0].frame < w[1].frame));
        let rows: usize = frames.iter().map(|f| f.track_id.len()).sum();
        assert_eq!(rows, recording.tracks.len());
        let part: Vec<u32> = bag
            .frames(Some((700, 800)))
            .map(|f| f.unwrap().frame)
            .collect();
        assert_eq!(part, (700..=800).collect::<Vec<_>>());
        assert_eq!(bag.to_recording().unwrap(), recording);
    }
}
