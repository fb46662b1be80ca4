//! A recording of highD, inD, exiD or uniD <-> MCAP. The lossless channel carries every row
//! of the tracks file as written (`/levelx/tracks`, per frame), the meta files and the tracks
//! header as written (`/levelx/files`, once), so that `export` gives the three files back byte
//! for byte with every column, whatever their spelling; Foxglove draws the road users
//! (`/scene/road_users`), and the recordingMeta row is a metadata record. The same input
//! always gives the same bytes.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use foxglove::schemas::{CubePrimitive, Duration, Pose, SceneEntity, SceneUpdate, Vector3};
use mcap::Attachment;

use crate::site::lanelet2::Lanelet2Map;
use mcap::records::Metadata;
use prost::Message;

use super::ChannelInfo;
use super::file::McapFile;
use super::proto::{self, LevelxFiles, LevelxRows};
use super::scene::{self, ROAD_USER_ALPHA, SITE_FRAME, color, yaw};
use super::{BagError, ConvertStats, Sequencer, frame_nanos};
use crate::fsio::{write_atomically, write_via_temporary};
use crate::levelx::FamilyRecording;
use crate::round::AgentClass;
use crate::style::{class_color, class_height_m};

/// The smallest box drawn: inD's and uniD's VRUs may be 0 m by 0 m.
const MIN_DRAWN_SIZE_M: f64 = 0.3;

/// The class roundview draws a class word as (highD writes `Car`, inD `truck_bus`).
fn drawn_class(word: &str) -> AgentClass {
    AgentClass::parse(&word.to_ascii_lowercase()).unwrap_or(AgentClass::Car)
}

/// The road users of one frame as Foxglove boxes, each with its track's id.
fn road_users(
    recording: &FamilyRecording,
    rows: &[usize],
    nanos: u64,
    lifetime_nanos: u64,
) -> SceneUpdate {
    let r = &recording.rows;
    let entities = rows
        .iter()
        .map(|&row| {
            let track = &recording.tracks[r.track[row] as usize];
            let class = drawn_class(&track.class);
            let height = class_height_m(class);
            SceneEntity {
                timestamp: Some(scene::timestamp(nanos)),
                frame_id: SITE_FRAME.into(),
                id: track.id.to_string(),
                lifetime: Some(Duration::new(0, lifetime_nanos as u32)),
                cubes: vec![CubePrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 {
                            x: r.x_m[row],
                            y: r.y_m[row],
                            z: height / 2.0,
                        }),
                        orientation: Some(yaw(r.heading_deg[row])),
                    }),
                    size: Some(Vector3 {
                        x: track.length_m.max(MIN_DRAWN_SIZE_M),
                        y: track.width_m.max(MIN_DRAWN_SIZE_M),
                        z: height,
                    }),
                    color: Some(color(class_color(class), ROAD_USER_ALPHA)),
                }],
                ..Default::default()
            }
        })
        .collect();
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}

fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> BagError + '_ {
    move |source| BagError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a levelX recording as an MCAP file at `path`, through a temporary file that
/// replaces `path` only when complete.
pub fn write_family_mcap(
    recording: &FamilyRecording,
    lanelet2: Option<&Lanelet2Map>,
    path: &Path,
) -> Result<ConvertStats, BagError> {
    write_via_temporary(
        path,
        |tmp| write_to(recording, lanelet2, tmp),
        |source| BagError::Io {
            path: path.to_path_buf(),
            source,
        },
    )
}

fn write_to(
    recording: &FamilyRecording,
    lanelet2: Option<&Lanelet2Map>,
    path: &Path,
) -> Result<ConvertStats, BagError> {
    let io_error = |source| BagError::Io {
        path: path.to_path_buf(),
        source,
    };
    let fail = mcap_error(path);
    let file = File::create(path).map_err(io_error)?;
    let mut writer =
        super::McapWriter::new(BufWriter::with_capacity(1 << 20, file)).map_err(&fail)?;
    let rows_schema = writer
        .add_schema(
            proto::LEVELX_ROWS_SCHEMA,
            "protobuf",
            &proto::levelx_rows_descriptor(),
        )
        .map_err(&fail)?;
    let files_schema = writer
        .add_schema(
            proto::LEVELX_FILES_SCHEMA,
            "protobuf",
            &proto::levelx_files_descriptor(),
        )
        .map_err(&fail)?;
    let latched = BTreeMap::from([("latched".to_string(), "true".to_string())]);
    let rows_channel = writer
        .add_channel(
            rows_schema,
            super::LEVELX_ROWS_TOPIC,
            "protobuf",
            &BTreeMap::new(),
        )
        .map_err(&fail)?;
    let files_channel = writer
        .add_channel(
            files_schema,
            super::LEVELX_FILES_TOPIC,
            "protobuf",
            &latched,
        )
        .map_err(&fail)?;
    let scene_schema = foxglove::schemas::SceneUpdate::get_schema()
        .map(|s| (s.name, s.encoding, s.data.into_owned()))
        .unwrap_or_default();
    let scene_schema = writer
        .add_schema(&scene_schema.0, &scene_schema.1, &scene_schema.2)
        .map_err(&fail)?;
    let scene_channel = writer
        .add_channel(
            scene_schema,
            super::ROAD_USERS_TOPIC,
            "protobuf",
            &BTreeMap::new(),
        )
        .map_err(&fail)?;
    let lanelet2_channel = match lanelet2 {
        Some(_) => Some(
            writer
                .add_channel(scene_schema, super::LANELET2_TOPIC, "protobuf", &latched)
                .map_err(&fail)?,
        ),
        None => None,
    };

    writer
        .write_metadata(&Metadata {
            name: super::LEVELX_META_RECORD.into(),
            metadata: recording.meta.iter().cloned().collect(),
        })
        .map_err(&fail)?;
    let dataset = recording.dataset;
    let scale =
        recording.meta_number("orthoPxToMeter").unwrap_or(0.1) * dataset.background_downscale();
    let source = BTreeMap::from([
        (
            "writer".to_string(),
            format!("roundview {}", env!("CARGO_PKG_VERSION")),
        ),
        ("dataset".to_string(), dataset.name().to_string()),
        (
            "recording_id".to_string(),
            format!("{:02}", recording.recording_id),
        ),
        (
            "location".to_string(),
            format!("location {}", recording.location_id),
        ),
        ("site".to_string(), "none".to_string()),
        (
            "background".to_string(),
            match &recording.background {
                Some(_) => "the recording's own".to_string(),
                None => "none".to_string(),
            },
        ),
        ("background_m_per_px".to_string(), format!("{scale}")),
    ]);
    writer
        .write_metadata(&Metadata {
            name: super::SOURCE_RECORD.into(),
            metadata: super::write::with_lanelet2_source(source, lanelet2),
        })
        .map_err(&fail)?;
    if let Some(map) = lanelet2 {
        writer
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name: map.file_name.clone(),
                media_type: super::OSM_MEDIA_TYPE.into(),
                data: Cow::Borrowed(&map.osm),
            })
            .map_err(&fail)?;
    }
    if let Some((name, png)) = &recording.background {
        let media_type = match name.ends_with(".jpg") {
            true => "image/jpeg",
            false => super::PNG_MEDIA_TYPE,
        };
        writer
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name: name.clone(),
                media_type: media_type.into(),
                data: Cow::Borrowed(png),
            })
            .map_err(&fail)?;
    }

    let mut sink = Sequencer::default();
    let files = LevelxFiles {
        dataset: dataset.name().to_string(),
        recording_id: recording.recording_id,
        recording_meta: recording.recording_meta_file.clone(),
        tracks_meta: recording.tracks_meta_file.clone(),
        tracks_header: recording.tracks_file[recording.tracks_header.clone()].to_vec(),
        rows: recording.rows.frame.len() as u64,
        background_name: recording
            .background
            .as_ref()
            .map(|(n, _)| n.clone())
            .unwrap_or_default(),
    };
    sink.put(&mut writer, files_channel, 0, &files.encode_to_vec())
        .map_err(&fail)?;
    if let (Some(map), Some(channel)) = (lanelet2, lanelet2_channel) {
        let mut bytes = Vec::new();
        Encode::encode(&super::lanelet2_scene(map), &mut bytes)
            .map_err(|e| BagError::content(path, format!("cannot encode the Lanelet2 map: {e}")))?;
        sink.put(&mut writer, channel, 0, &bytes).map_err(&fail)?;
    }
    let rate = recording.frame_rate_hz;
    let lifetime_nanos = frame_nanos(2, rate);
    let by_frame = recording.rows_by_frame();
    let mut scene_bytes = Vec::new();
    for (frame, rows) in &by_frame {
        let nanos = frame_nanos(*frame, rate);
        let message = LevelxRows {
            frame: *frame,
            row: rows.iter().map(|&r| r as u64).collect(),
            line: rows
                .iter()
                .map(|&r| recording.tracks_file[recording.rows.spans[r].clone()].to_vec())
                .collect(),
        };
        sink.put(&mut writer, rows_channel, nanos, &message.encode_to_vec())
            .map_err(&fail)?;
        scene_bytes.clear();
        Encode::encode(
            &road_users(recording, rows, nanos, lifetime_nanos),
            &mut scene_bytes,
        )
        .map_err(|e| BagError::content(path, format!("cannot encode a scene: {e}")))?;
        sink.put(&mut writer, scene_channel, nanos, &scene_bytes)
            .map_err(&fail)?;
    }
    let file = writer
        .finish()
        .map_err(&fail)?
        .into_inner()
        .map_err(|e| io_error(e.into_error()))?;
    Ok(ConvertStats {
        messages: sink.messages,
        frames: by_frame.len() as u64,
        bytes: file.metadata().map_err(io_error)?.len(),
    })
}

/// Whether `path` is an MCAP of a levelX recording other than rounD.
pub fn is_family(path: &Path) -> Result<bool, BagError> {
    Ok(McapFile::open(path)?
        .channel(super::LEVELX_ROWS_TOPIC)
        .is_some())
}

fn files_message(file: &McapFile) -> Result<LevelxFiles, BagError> {
    let channel = file.channel(super::LEVELX_FILES_TOPIC).ok_or_else(|| {
        BagError::content(
            &file.path,
            format!("no channel {}", super::LEVELX_FILES_TOPIC),
        )
    })?;
    let messages = file.messages_in(channel, 0, u64::MAX)?;
    let (_, data) = messages.first().ok_or_else(|| {
        BagError::content(
            &file.path,
            format!("no message on {}", super::LEVELX_FILES_TOPIC),
        )
    })?;
    LevelxFiles::decode(data.as_slice())
        .map_err(|e| BagError::content(&file.path, format!("{}: {e}", super::LEVELX_FILES_TOPIC)))
}

/// Writes the files of the levelX recording in `path` into `data_dir`, byte for byte as they
/// were converted; returns (dataset, recording id, rows, the tracks file written).
pub fn export_family(
    path: &Path,
    data_dir: &Path,
) -> Result<(String, u32, u64, PathBuf), BagError> {
    let file = McapFile::open(path)?;
    let files = files_message(&file)?;
    let channel = file.channel(super::LEVELX_ROWS_TOPIC).ok_or_else(|| {
        BagError::content(path, format!("no channel {}", super::LEVELX_ROWS_TOPIC))
    })?;
    let mut lines: Vec<(u64, Vec<u8>)> = Vec::with_capacity(files.rows as usize);
    for (_, data) in file.messages_in(channel, 0, u64::MAX)? {
        let message = LevelxRows::decode(data.as_slice())
            .map_err(|e| BagError::content(path, format!("{}: {e}", super::LEVELX_ROWS_TOPIC)))?;
        if message.row.len() != message.line.len() {
            return Err(BagError::content(
                path,
                format!(
                    "{}: frame {}: columns of different lengths",
                    super::LEVELX_ROWS_TOPIC,
                    message.frame
                ),
            ));
        }
        lines.extend(message.row.into_iter().zip(message.line));
    }
    lines.sort_by_key(|(row, _)| *row);
    if lines.len() as u64 != files.rows
        || lines.iter().enumerate().any(|(i, (r, _))| *r != i as u64)
    {
        return Err(BagError::content(
            path,
            format!(
                "{} holds {} rows, not rows 0..{} of the tracks file",
                super::LEVELX_ROWS_TOPIC,
                lines.len(),
                files.rows
            ),
        ));
    }
    let mut tracks = files.tracks_header.clone();
    for (_, line) in &lines {
        tracks.extend_from_slice(line);
    }
    std::fs::create_dir_all(data_dir).map_err(|source| BagError::Io {
        path: data_dir.to_path_buf(),
        source,
    })?;
    let id = files.recording_id;
    let file_of = |suffix: &str| data_dir.join(format!("{id:02}_{suffix}"));
    let tracks_path = file_of("tracks.csv");
    write_atomically(&tracks_path, &tracks)?;
    let meta = file_of("tracksMeta.csv");
    write_atomically(&meta, &files.tracks_meta)?;
    if !files.background_name.is_empty() {
        let index = file
            .summary
            .attachment_indexes
            .iter()
            .find(|a| a.name == files.background_name)
            .ok_or_else(|| {
                BagError::content(path, format!("no attachment {}", files.background_name))
            })?;
        let attachment = mcap::read::attachment(&file.data, index).map_err(file.fail())?;
        // The name comes from the recording id, never from the file: only its ending is kept.
        let ending = files
            .background_name
            .split_once('_')
            .map_or("background.png", |(_, rest)| rest);
        let image = file_of(ending);
        write_atomically(&image, &attachment.data)?;
    }
    let recording_meta = file_of("recordingMeta.csv");
    write_atomically(&recording_meta, &files.recording_meta)?;
    Ok((files.dataset, id, files.rows, tracks_path))
}

/// What `info` shows about a levelX MCAP.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FamilyInfo {
    /// Size in bytes.
    pub bytes: u64,
    /// The dataset.
    pub dataset: String,
    /// The recording id.
    pub recording_id: u32,
    /// Rows of the tracks file.
    pub rows: u64,
    /// The recordingMeta row, as written.
    pub recording_meta: BTreeMap<String, String>,
    /// Channels in topic order.
    pub channels: Vec<ChannelInfo>,
    /// Attachments (name, media type, bytes).
    pub attachments: Vec<(String, String, u64)>,
}

/// A summary of a levelX MCAP.
pub fn family_info(path: &Path) -> Result<FamilyInfo, BagError> {
    let file = McapFile::open(path)?;
    let files = files_message(&file)?;
    Ok(FamilyInfo {
        bytes: file.data.len() as u64,
        dataset: files.dataset,
        recording_id: files.recording_id,
        rows: files.rows,
        recording_meta: file
            .metadata(super::LEVELX_META_RECORD)?
            .unwrap_or_default(),
        channels: file.channel_infos(),
        attachments: file.attachment_infos(),
    })
}
