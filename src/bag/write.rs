//! RounD recording -> MCAP.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use foxglove::Encode;
use mcap::Attachment;
use mcap::records::Metadata;
use prost::Message;

#[cfg(test)]
use super::proto::TrackFrame;
use super::proto::{self, TracksMeta};
use super::{BagError, McapWriter, Sequencer, scene};
use crate::fsio::write_via_temporary;
use crate::round::{Recording, recording_meta_fields};
use crate::site::lanelet2::Lanelet2Map;
use crate::site::{Site, render_background_png};

/// What a conversion wrote.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvertStats {
    /// Messages written.
    pub messages: u64,
    /// Frames with at least one row.
    pub frames: u64,
    /// Size of the file in bytes.
    pub bytes: u64,
}

struct Channels {
    tracks: u16,
    speeds: u16,
    tracks_meta: u16,
    road_users: u16,
    site: Option<u16>,
    lanelet2: Option<u16>,
    poses: u16,
    tf: u16,
    spelling: Option<u16>,
    background: u16,
    ground: u16,
    location_fixes: u16,
}

/// The source record with the Lanelet2 map's file and reading added, where there is one.
pub(crate) fn with_lanelet2_source(
    mut source: BTreeMap<String, String>,
    lanelet2: Option<&Lanelet2Map>,
) -> BTreeMap<String, String> {
    if let Some(map) = lanelet2 {
        source.insert("lanelet2".into(), map.file_name.clone());
        source.insert("lanelet2_reading".into(), map.reading.describe().into());
    }
    source
}

fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> BagError + '_ {
    move |source| BagError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn add_foxglove_channel<T: Encode, W: std::io::Write>(
    writer: &mut McapWriter<W>,
    topic: &str,
    latched: bool,
) -> Result<u16, mcap::McapError> {
    let (name, encoding, data) = match T::get_schema() {
        Some(s) => (s.name, s.encoding, s.data.into_owned()),
        None => (String::new(), String::new(), Vec::new()),
    };
    let schema_id = writer.add_schema(&name, &encoding, &data)?;
    let metadata = channel_metadata(latched);
    writer.add_channel(schema_id, topic, &T::get_message_encoding(), &metadata)
}

fn channel_metadata(latched: bool) -> BTreeMap<String, String> {
    let mut metadata = BTreeMap::new();
    if latched {
        metadata.insert("latched".to_string(), "true".to_string());
    }
    metadata
}

fn add_channels<W: std::io::Write>(
    writer: &mut McapWriter<W>,
    with_site: bool,
    with_lanelet2: bool,
    with_spelling: bool,
) -> Result<Channels, mcap::McapError> {
    let tracks_schema = writer.add_schema(
        proto::TRACK_FRAME_SCHEMA,
        "protobuf",
        &proto::track_frame_descriptor(),
    )?;
    let meta_schema = writer.add_schema(
        proto::TRACKS_META_SCHEMA,
        "protobuf",
        &proto::tracks_meta_descriptor(),
    )?;
    let speeds_schema = writer.add_schema(
        proto::ROAD_USER_SPEEDS_SCHEMA,
        "protobuf",
        &proto::road_user_speeds_descriptor(),
    )?;
    Ok(Channels {
        tracks: writer.add_channel(
            tracks_schema,
            super::TRACKS_TOPIC,
            "protobuf",
            &channel_metadata(false),
        )?,
        speeds: writer.add_channel(
            speeds_schema,
            super::SPEEDS_TOPIC,
            "protobuf",
            &channel_metadata(false),
        )?,
        tracks_meta: writer.add_channel(
            meta_schema,
            super::TRACKS_META_TOPIC,
            "protobuf",
            &channel_metadata(true),
        )?,
        road_users: add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
            writer,
            super::ROAD_USERS_TOPIC,
            false,
        )?,
        site: match with_site {
            true => Some(add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
                writer,
                super::SITE_TOPIC,
                true,
            )?),
            false => None,
        },
        lanelet2: match with_lanelet2 {
            true => Some(add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
                writer,
                super::LANELET2_TOPIC,
                true,
            )?),
            false => None,
        },
        poses: add_foxglove_channel::<foxglove::schemas::PosesInFrame, _>(
            writer,
            super::POSES_TOPIC,
            false,
        )?,
        tf: add_foxglove_channel::<foxglove::schemas::FrameTransforms, _>(
            writer,
            super::TF_TOPIC,
            true,
        )?,
        location_fixes: add_foxglove_channel::<foxglove::schemas::LocationFixes, _>(
            writer,
            super::LOCATION_FIXES_TOPIC,
            false,
        )?,
        background: add_foxglove_channel::<foxglove::schemas::CompressedImage, _>(
            writer,
            super::BACKGROUND_TOPIC,
            true,
        )?,
        ground: add_foxglove_channel::<foxglove::schemas::Grid, _>(
            writer,
            super::GROUND_TOPIC,
            true,
        )?,
        spelling: match with_spelling {
            true => {
                let schema = writer.add_schema(
                    proto::SPELLING_SCHEMA,
                    "protobuf",
                    &proto::spelling_descriptor(),
                )?;
                Some(writer.add_channel(
                    schema,
                    super::SPELLING_TOPIC,
                    "protobuf",
                    &channel_metadata(true),
                )?)
            }
            false => None,
        },
    })
}

/// The frames that have rows, and their rows in track order.
fn rows_by_frame(recording: &Recording) -> (Vec<u32>, Vec<Vec<usize>>) {
    let buckets = recording.rows_by_frame();
    buckets
        .into_iter()
        .enumerate()
        .filter(|(_, rows)| !rows.is_empty())
        .map(|(frame, rows)| (frame as u32, rows))
        .unzip()
}

/// [`track_frame`] encoded straight to protobuf bytes, without building the message (a test
/// compares the bytes with prost's).
fn encode_track_frame(recording: &Recording, frame: u32, rows: &[usize], out: &mut Vec<u8>) {
    use super::wire::{packed_double, packed_uint32, uint};
    let t = &recording.tracks;
    uint(out, 1, recording.meta.recording_id.into());
    uint(out, 2, frame.into());
    packed_uint32(out, 3, rows.iter().map(|&r| t.track_id[r]));
    packed_uint32(out, 4, rows.iter().map(|&r| t.track_lifetime[r]));
    for (field, column) in (5..).zip(t.float_columns()) {
        packed_double(out, field, rows.len(), rows.iter().map(|&r| column[r]));
    }
}

/// The rows of one frame as the message (the reference that [`encode_track_frame`] is
/// tested against).
#[cfg(test)]
fn track_frame(recording: &Recording, frame: u32, rows: &[usize]) -> TrackFrame {
    let t = &recording.tracks;
    let mut message = TrackFrame {
        recording_id: recording.meta.recording_id,
        frame,
        track_id: rows.iter().map(|&r| t.track_id[r]).collect(),
        track_lifetime: rows.iter().map(|&r| t.track_lifetime[r]).collect(),
        ..Default::default()
    };
    for (column, source) in message
        .float_columns_mut()
        .into_iter()
        .zip(t.float_columns())
    {
        column.extend(rows.iter().map(|&r| source[r]));
    }
    message
}

fn tracks_meta(recording: &Recording) -> TracksMeta {
    let m = &recording.tracks_meta;
    TracksMeta {
        recording_id: recording.meta.recording_id,
        track_id: m.iter().map(|t| t.track_id).collect(),
        initial_frame: m.iter().map(|t| t.initial_frame).collect(),
        final_frame: m.iter().map(|t| t.final_frame).collect(),
        num_frames: m.iter().map(|t| t.num_frames).collect(),
        width: m.iter().map(|t| t.width_m).collect(),
        length: m.iter().map(|t| t.length_m).collect(),
        class: m.iter().map(|t| t.class.as_str().to_string()).collect(),
    }
}

/// Frames between two progress reports.
const FRAMES_PER_REPORT: usize = 64;

/// The channels of the per-frame messages, and the conversion of the location fixes (none
/// outside UTM's latitudes).
struct FrameChannels {
    tracks: u16,
    speeds: u16,
    road_users: u16,
    poses: u16,
    location_fixes: u16,
    wgs84: Option<crate::site::wgs84::LocalWgs84>,
}

/// What every frame's messages share: the recording, its road users' metadata, the frame rate
/// and the road users' lifetime.
struct FrameContext<'a> {
    recording: &'a Recording,
    metadata: &'a [Vec<u8>],
    rate: f64,
    lifetime_nanos: u64,
    channels: FrameChannels,
}

/// Writes one frame's messages, each encoded straight into the writer's chunk: the track
/// frame, the speeds, the road users, the vehicles' poses and (where the recording has a
/// place on the globe) the location fixes.
fn write_frame<W: std::io::Write>(
    writer: &mut McapWriter<W>,
    sink: &mut Sequencer,
    context: &FrameContext,
    frame: u32,
    rows: &[usize],
) -> Result<(), mcap::McapError> {
    let FrameContext {
        recording,
        metadata,
        rate,
        lifetime_nanos,
        channels,
    } = context;
    let nanos = super::frame_nanos(frame, *rate);
    sink.put_encoded(writer, channels.tracks, nanos, |out| {
        encode_track_frame(recording, frame, rows, out)
    })?;
    let speeds = proto::RoadUserSpeeds::at(recording, frame, rows);
    sink.put_encoded(writer, channels.speeds, nanos, |out| speeds.encode_raw(out))?;
    sink.put_encoded(writer, channels.road_users, nanos, |out| {
        scene::encode_road_users(recording, metadata, rows, nanos, *lifetime_nanos, out)
    })?;
    sink.put_encoded(writer, channels.poses, nanos, |out| {
        scene::encode_vehicle_poses(recording, rows, nanos, out)
    })?;
    if let Some(wgs84) = &channels.wgs84 {
        sink.put_encoded(writer, channels.location_fixes, nanos, |out| {
            scene::encode_location_fixes(recording, rows, nanos, wgs84, out)
        })?;
    }
    Ok(())
}

fn encode<T: Encode>(message: &T, buffer: &mut Vec<u8>) -> Result<(), String> {
    buffer.clear();
    message.encode(buffer).map_err(|e| e.to_string())
}

/// Writes `recording` (at `site`, when roundview has a site for its location) as an MCAP
/// file at `path`, through a temporary file that replaces `path` only when complete.
/// Without a site the file holds no zones; without a background image of its own it holds
/// one drawn from the site (or none). `progress(done, total)` is called per frame.
pub fn write_mcap(
    recording: &Recording,
    site: Option<&Site>,
    lanelet2: Option<&Lanelet2Map>,
    path: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ConvertStats, BagError> {
    write_via_temporary(
        path,
        |tmp| write_to(recording, site, lanelet2, tmp, path, progress),
        |source| BagError::Io {
            path: path.to_path_buf(),
            source,
        },
    )
}

/// Writes the records before the messages: the recording's metadata, the source record and
/// the attachments.
fn write_start_records<W: std::io::Write>(
    writer: &mut McapWriter<W>,
    recording: &Recording,
    site: Option<&Site>,
    lanelet2: Option<&Lanelet2Map>,
    drawn_background: Option<&[u8]>,
    path: &Path,
) -> Result<(), BagError> {
    let fail = mcap_error(path);
    let meta: BTreeMap<String, String> = recording_meta_fields(&recording.meta)
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    writer
        .write_metadata(&Metadata {
            name: super::RECORDING_META_RECORD.into(),
            metadata: meta,
        })
        .map_err(&fail)?;
    let background = if !recording.background_png.is_empty() {
        "the recording's own"
    } else if drawn_background.is_some() {
        "drawn from the site"
    } else {
        "none"
    };
    let source = BTreeMap::from([
        (
            "writer".to_string(),
            format!("roundview {}", env!("CARGO_PKG_VERSION")),
        ),
        ("dataset".to_string(), "rounD".to_string()),
        (
            "recording_id".to_string(),
            format!("{:02}", recording.meta.recording_id),
        ),
        (
            "location".to_string(),
            crate::round::location_label(recording.meta.location_id),
        ),
        (
            "site".to_string(),
            site.map_or("none".to_string(), |s| s.name.clone()),
        ),
        ("background".to_string(), background.to_string()),
        (
            "background_m_per_px".to_string(),
            format!(
                "{}",
                recording.meta.ortho_px_to_meter * crate::round::ROUND_BACKGROUND_DOWNSCALE
            ),
        ),
    ]);
    let source = with_lanelet2_source(source, lanelet2);
    writer
        .write_metadata(&Metadata {
            name: super::SOURCE_RECORD.into(),
            metadata: source,
        })
        .map_err(&fail)?;
    let id = recording.meta.recording_id;
    let mut attachments = Vec::new();
    if !recording.background_png.is_empty() {
        attachments.push((
            format!("{id:02}{}", super::BACKGROUND_SUFFIX),
            super::PNG_MEDIA_TYPE,
            recording.background_png.as_slice(),
        ));
    }
    if let Some(drawn) = drawn_background {
        attachments.push((
            super::DRAWN_BACKGROUND.to_string(),
            super::PNG_MEDIA_TYPE,
            drawn,
        ));
    }
    if let Some(site) = site {
        attachments.push((
            "site.toml".to_string(),
            super::SITE_MEDIA_TYPE,
            site.source_toml.as_bytes(),
        ));
    }
    if let Some(map) = lanelet2 {
        attachments.push((
            map.file_name.clone(),
            super::OSM_MEDIA_TYPE,
            map.osm.as_slice(),
        ));
    }
    for (name, media_type, data) in attachments {
        writer
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name,
                media_type: media_type.into(),
                data: Cow::Borrowed(data),
            })
            .map_err(&fail)?;
    }

    Ok(())
}

/// Writes the MCAP into `path` (the temporary file); errors of the content name the
/// `destination` that would have been written.
fn write_to(
    recording: &Recording,
    site: Option<&Site>,
    lanelet2: Option<&Lanelet2Map>,
    path: &Path,
    destination: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ConvertStats, BagError> {
    let io_error = |source| BagError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create(path).map_err(io_error)?;
    let fail = mcap_error(path);
    let mut writer = McapWriter::new(BufWriter::with_capacity(1 << 20, file)).map_err(&fail)?;
    let channels = add_channels(
        &mut writer,
        site.is_some(),
        lanelet2.is_some(),
        !recording.spelling.is_default(),
    )
    .map_err(&fail)?;
    let drawn_background = match (recording.background_png.is_empty(), site) {
        (true, Some(site)) => Some(render_background_png(site).map_err(|e| {
            BagError::content(path, format!("cannot draw the site's background: {e}"))
        })?),
        _ => None,
    };

    let image = match (&drawn_background, recording.background_png.is_empty()) {
        (_, false) => Some(recording.background_png.as_slice()),
        (Some(drawn), true) => Some(drawn.as_slice()),
        (None, true) => None,
    };
    let meters_per_px = recording.meta.ortho_px_to_meter * crate::round::ROUND_BACKGROUND_DOWNSCALE;
    let rate = recording.meta.frame_rate_hz;
    let lifetime_nanos = super::frame_nanos(2, rate);
    let (frames, rows) = rows_by_frame(recording);
    let total = frames.len() as u64;
    let metadata = &scene::encode_road_user_metadata(recording);
    let mut sink = Sequencer::default();
    // The ground grid is decoded from the background on a thread of its own while this one
    // writes the records before it; then this one encodes the frames into the chunks, which
    // the writer's threads compress.
    std::thread::scope(|scope| -> Result<(), BagError> {
        let grid = image.map(|png| scope.spawn(move || scene::ground_grid(png, meters_per_px)));
        let context = FrameContext {
            recording,
            metadata,
            rate,
            lifetime_nanos,
            channels: FrameChannels {
                tracks: channels.tracks,
                speeds: channels.speeds,
                road_users: channels.road_users,
                poses: channels.poses,
                location_fixes: channels.location_fixes,
                wgs84: scene::wgs84_of(recording),
            },
        };
        write_start_records(
            &mut writer,
            recording,
            site,
            lanelet2,
            drawn_background.as_deref(),
            path,
        )?;
        let mut buffer = Vec::with_capacity(1 << 16);
        let encode_error =
            |what: &str, e: String| BagError::content(path, format!("cannot encode {what}: {e}"));
        let meta_bytes = tracks_meta(recording).encode_to_vec();
        sink.put(&mut writer, channels.tracks_meta, 0, &meta_bytes)
            .map_err(&fail)?;
        if let (Some(site), Some(channel)) = (site, channels.site) {
            encode(&scene::site_scene(site), &mut buffer)
                .map_err(|e| encode_error("the site scene", e))?;
            sink.put(&mut writer, channel, 0, &buffer).map_err(&fail)?;
        }
        if let (Some(map), Some(channel)) = (lanelet2, channels.lanelet2) {
            encode(&super::lanelet2_scene(map), &mut buffer)
                .map_err(|e| encode_error("the Lanelet2 map", e))?;
            sink.put(&mut writer, channel, 0, &buffer).map_err(&fail)?;
        }
        if let Some(channel) = channels.spelling {
            let spelling = proto::Spelling::of(recording.meta.recording_id, &recording.spelling)
                .encode_to_vec();
            sink.put(&mut writer, channel, 0, &spelling)
                .map_err(&fail)?;
        }
        if let (Some(png), Some(grid)) = (image, grid) {
            encode(&scene::background_image(png), &mut buffer)
                .map_err(|e| encode_error("the background image", e))?;
            sink.put(&mut writer, channels.background, 0, &buffer)
                .map_err(&fail)?;
            let grid = grid
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                .map_err(|e| {
                    let image = match recording.background_png.is_empty() {
                        false => format!(
                            "{:02}{}",
                            recording.meta.recording_id,
                            super::BACKGROUND_SUFFIX
                        ),
                        true => "the background drawn from the site".to_string(),
                    };
                    BagError::content(destination, format!("{image}: {e}"))
                })?;
            encode(&grid, &mut buffer).map_err(|e| encode_error("the ground grid", e))?;
            sink.put(&mut writer, channels.ground, 0, &buffer)
                .map_err(&fail)?;
        }
        encode(&scene::frame_transforms(&recording.meta), &mut buffer)
            .map_err(|e| encode_error("the frame tree", e))?;
        sink.put(&mut writer, channels.tf, 0, &buffer)
            .map_err(&fail)?;

        for (i, (&frame, rows)) in frames.iter().zip(&rows).enumerate() {
            write_frame(&mut writer, &mut sink, &context, frame, rows).map_err(&fail)?;
            if (i + 1) % FRAMES_PER_REPORT == 0 {
                progress(i as u64 + 1, total);
            }
        }
        Ok(())
    })?;
    let inner = writer.finish().map_err(&fail)?;
    let file = inner.into_inner().map_err(|e| io_error(e.into_error()))?;
    let bytes = file.metadata().map_err(io_error)?.len();
    progress(total, total);
    Ok(ConvertStats {
        messages: sink.messages,
        frames: total,
        bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_encoded_track_frames_are_prosts_bytes() {
        let recording = crate::synth::test_recording(8.0, 40.0, 7);
        let (frames, rows) = rows_by_frame(&recording);
        let mut checked = 0;
        for (&frame, rows) in frames.iter().zip(&rows).step_by(37) {
            let mut bytes = Vec::new();
            encode_track_frame(&recording, frame, rows, &mut bytes);
            assert_eq!(bytes, track_frame(&recording, frame, rows).encode_to_vec());
            checked += 1;
        }
        assert!(checked > 3);
        // A frame without rows, and frame 0, are left out as prost leaves out defaults.
        let mut bytes = Vec::new();
        encode_track_frame(&recording, 0, &[], &mut bytes);
        assert_eq!(bytes, track_frame(&recording, 0, &[]).encode_to_vec());
    }
}
