//! MCAP: one self-contained file per RounD recording, for Foxglove, for a user's own tools and
//! as the input of replay.
//!
//! A file holds roundview's lossless messages (every column of the tracks and tracksMeta
//! files), the recordingMeta row as a metadata record, the background image, the site file
//! and the location's Lanelet2 map (where the dataset has one) as attachments, and
//! Foxglove's well-known schemas for what Foxglove draws with no set-up.
//! Chunks are zstd-compressed and indexed; log time = publish time = frame / frameRate from
//! the recording's start; the same input always gives the same bytes.

mod container;
mod family;
mod file;
mod lanelets;
mod read;
mod scene;
mod wire;
mod write;

pub mod proto;

use std::path::PathBuf;

pub(crate) use container::McapWriter;
pub use family::{FamilyInfo, export_family, family_info, is_family, write_family_mcap};
pub use lanelets::dataset_map_file;
pub(crate) use lanelets::lanelet2_scene;
pub use read::{Bag, BagInfo, ChannelInfo, FrameStream};
pub use scene::{SITE_FRAME, UTM_FRAME};
pub(crate) use scene::{
    background_image, color as scene_color, encode_road_user_metadata, encode_road_users,
    frame_transforms, ground_grid, site_scene, timestamp as scene_timestamp, yaw as scene_yaw,
};
pub(crate) use write::add_foxglove_channel;
pub use write::{ConvertStats, write_mcap};

/// roundview's lossless per-frame rows (`roundview.TrackFrame`).
pub const TRACKS_TOPIC: &str = "/round/tracks";
/// roundview's lossless tracksMeta, once at time 0 (`roundview.TracksMeta`).
pub const TRACKS_META_TOPIC: &str = "/round/tracks_meta";
/// Every road user as an oriented box, per frame (`foxglove.SceneUpdate`).
pub const ROAD_USERS_TOPIC: &str = "/scene/road_users";
/// The site's zones and lanes, once at time 0 (`foxglove.SceneUpdate`).
pub const SITE_TOPIC: &str = "/scene/site";
/// The lane boundaries of the location's Lanelet2 map, once at time 0, in files converted
/// from a dataset folder with one (`foxglove.SceneUpdate`).
pub const LANELET2_TOPIC: &str = "/map/lanelet2";
/// Every road user's speed per frame, for the Plot panel (`roundview.RoadUserSpeeds`).
pub const SPEEDS_TOPIC: &str = "/round/speeds";
/// The predictions of a replay's review MCAP, per prediction frame (`foxglove.SceneUpdate`,
/// one entity per ego; written by `replay -o x.mcap`).
pub const PREDICTIONS_TOPIC: &str = "/prediction/scene";
/// The vehicles' poses, per frame (`foxglove.PosesInFrame`).
pub const POSES_TOPIC: &str = "/poses/vehicles";
/// The background image for Foxglove's Image panel, once at time 0
/// (`foxglove.CompressedImage`, PNG).
pub const BACKGROUND_TOPIC: &str = "/map/background";
/// The background image lying on the ground at its metric scale, once at time 0, for the 3D
/// panel (`foxglove.Grid`, coloured cells).
pub const GROUND_TOPIC: &str = "/map/ground";
/// Every road user's WGS84 position per frame, for the Map panel (`foxglove.LocationFixes`).
pub const LOCATION_FIXES_TOPIC: &str = "/map/location_fixes";
/// The frame tree, once at time 0 (`foxglove.FrameTransforms`).
pub const TF_TOPIC: &str = "/tf";
/// How the input files were spelled, once at time 0 (`roundview.Spelling`), only in files
/// whose input was not in roundview's own spelling.
pub const SPELLING_TOPIC: &str = "/round/spelling";
/// A levelX recording's rows as written, per frame (`roundview.LevelxRows`).
pub const LEVELX_ROWS_TOPIC: &str = "/levelx/tracks";
/// A levelX recording's meta files and tracks header as written, once at time 0
/// (`roundview.LevelxFiles`).
pub const LEVELX_FILES_TOPIC: &str = "/levelx/files";
/// Name of the metadata record with a levelX recordingMeta row (keys = its column names,
/// values as written).
pub const LEVELX_META_RECORD: &str = "levelx.recording_meta";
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
/// Media type of the Lanelet2 map attachment (OSM XML, as registered with IANA).
pub const OSM_MEDIA_TYPE: &str = "application/vnd.openstreetmap.data+xml";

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

impl From<crate::fsio::FsError> for BagError {
    fn from(e: crate::fsio::FsError) -> Self {
        BagError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

impl BagError {
    pub(crate) fn content(path: &std::path::Path, message: impl Into<String>) -> BagError {
        BagError::Content {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Writes messages in order, numbering them: log time = publish time.
#[derive(Debug, Default)]
pub(crate) struct Sequencer {
    sequence: u32,
    /// Messages written so far.
    pub(crate) messages: u64,
}

impl Sequencer {
    /// Writes one message on a channel the writer knows.
    pub(crate) fn put<W: std::io::Write>(
        &mut self,
        writer: &mut McapWriter<W>,
        channel_id: u16,
        nanos: u64,
        data: &[u8],
    ) -> Result<(), mcap::McapError> {
        self.put_encoded(writer, channel_id, nanos, |out| out.extend_from_slice(data))
    }

    /// Writes one message whose bytes `encode` appends straight into the writer's chunk.
    pub(crate) fn put_encoded<W: std::io::Write>(
        &mut self,
        writer: &mut McapWriter<W>,
        channel_id: u16,
        nanos: u64,
        encode: impl FnOnce(&mut Vec<u8>),
    ) -> Result<(), mcap::McapError> {
        self.sequence += 1;
        self.messages += 1;
        writer.write_encoded(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: nanos,
                publish_time: nanos,
            },
            encode,
        )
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
        write_mcap(&recording, Some(&site), None, &path, &mut |_, _| {}).unwrap();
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

    #[test]
    fn export_restores_a_map_only_to_a_path_inside_the_dataset_folder() {
        let site = Site::neuweiler();
        let recording = crate::synth::test_recording(10.0, 40.0, 7);
        let georeference = recording.meta.georeference();
        let (lat, lon) = georeference.to_wgs84([50.0, -40.0]);
        let osm = format!("<osm><node id='1' lat='{lat}' lon='{lon}'/></osm>").into_bytes();
        let dir = tempfile::tempdir().unwrap();
        for (name, restored) in [
            ("maps/lanelets/0_neuweiler/location0.osm", true),
            ("maps/../../outside.osm", false),
            ("/etc/location0.osm", false),
            ("location0.osm", false),
        ] {
            let map = crate::site::lanelet2::Lanelet2Map::from_osm(
                name.into(),
                osm.clone(),
                &georeference,
            )
            .unwrap();
            let path = dir.path().join("r.mcap");
            write_mcap(&recording, Some(&site), Some(&map), &path, &mut |_, _| {}).unwrap();
            let found = dataset_map_file(&path).unwrap();
            assert_eq!(found.is_some(), restored, "{name}");
            if let Some((relative, bytes)) = found {
                assert_eq!((relative.to_str().unwrap(), &bytes), (name, &osm));
            }
            assert_eq!(Bag::open(&path).unwrap().lanelet2().unwrap(), Some(map));
        }
    }
}
