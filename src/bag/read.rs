//! MCAP -> RounD: opening a roundview MCAP file, streaming its frames in time order chunk by
//! chunk (memory bounded by one chunk), random access to a frame range through the chunk
//! index, and the whole recording back for export.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

use prost::Message;

use super::file::McapFile;
use super::proto::{self, TrackFrame, TracksMeta};
use super::{BagError, frame_nanos};
use crate::round::{
    AgentClass, Recording, RecordingMeta, Spelling, TrackMeta, Tracks, recording_meta_from_fields,
};
use crate::site::lanelet2::Lanelet2Map;

/// An open roundview MCAP file.
pub struct Bag {
    file: McapFile,
    tracks_channel: u16,
    tracks_meta_channel: u16,
    spelling_channel: Option<u16>,
    meta: RecordingMeta,
}

/// One channel of a file, for `info`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Number of messages.
    pub messages: u64,
}

/// What `info` shows about a file.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BagInfo {
    /// Size in bytes.
    pub bytes: u64,
    /// The recordingMeta row.
    pub recording_meta: BTreeMap<String, String>,
    /// Channels in topic order.
    pub channels: Vec<ChannelInfo>,
    /// First and last message time in ns from the recording's start.
    pub time_range_ns: (u64, u64),
    /// Attachments (name, media type, bytes).
    pub attachments: Vec<(String, String, u64)>,
    /// Names of the metadata records.
    pub metadata: Vec<String>,
    /// Number of chunks and their compression.
    pub chunks: (usize, String),
    /// Number of tracks.
    pub tracks: usize,
    /// The site the zones come from (`None`: roundview had no site for the location).
    pub site: Option<String>,
    /// The Lanelet2 map drawn and how it was read (`None`: the dataset had none).
    pub lanelet2: Option<String>,
}

impl Bag {
    /// Opens and checks a file written by `roundview convert` from a rounD recording.
    pub fn open(path: &Path) -> Result<Bag, BagError> {
        let file = McapFile::open(path)?;
        let channel = |topic: &str| -> Result<u16, BagError> {
            file.channel(topic).ok_or_else(|| {
                let why = if file.channel(super::LEVELX_ROWS_TOPIC).is_some() {
                    "a recording of another levelX dataset (export and info read it; the method's commands are for rounD)"
                } else if file.channel(super::PREDICTIONS_TOPIC).is_some() {
                    "a replay's review MCAP (`replay -o x.mcap`), for Foxglove; replay, triage and info read the MCAP that `convert` writes"
                } else {
                    "not a recording written by `roundview convert`"
                };
                BagError::content(path, format!("no channel {topic}: {why}"))
            })
        };
        let tracks_channel = channel(super::TRACKS_TOPIC)?;
        let tracks_meta_channel = channel(super::TRACKS_META_TOPIC)?;
        let spelling_channel = channel(super::SPELLING_TOPIC).ok();
        let fields = file
            .metadata(super::RECORDING_META_RECORD)?
            .ok_or_else(|| {
                BagError::content(
                    path,
                    format!("no metadata record {}", super::RECORDING_META_RECORD),
                )
            })?;
        let meta = recording_meta_from_fields(&fields).map_err(|e| {
            BagError::content(
                path,
                format!("metadata {}: {e}", super::RECORDING_META_RECORD),
            )
        })?;
        Ok(Bag {
            file,
            tracks_channel,
            tracks_meta_channel,
            spelling_channel,
            meta,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.file.path
    }

    /// The recordingMeta row.
    pub fn recording_meta(&self) -> &RecordingMeta {
        &self.meta
    }

    /// The track frames of one chunk within a time range, in the chunk's order.
    fn frames_of_chunk(
        &self,
        index: &mcap::records::ChunkIndex,
        from_ns: u64,
        to_ns: u64,
    ) -> Result<Vec<TrackFrame>, BagError> {
        let mut frames = Vec::new();
        for (log_time, data) in self.file.chunk_messages(index, self.tracks_channel)? {
            if (from_ns..=to_ns).contains(&log_time) {
                frames.push(decode_frame(&self.file.path, &data)?);
            }
        }
        Ok(frames)
    }

    /// The tracksMeta rows.
    pub fn tracks_meta(&self) -> Result<Vec<TrackMeta>, BagError> {
        let messages = self
            .file
            .messages_in(self.tracks_meta_channel, 0, u64::MAX)?;
        let Some((_, data)) = messages.first() else {
            return Err(BagError::content(
                &self.file.path,
                format!("no message on {}", super::TRACKS_META_TOPIC),
            ));
        };
        let m = TracksMeta::decode(data.as_slice()).map_err(|e| {
            BagError::content(
                &self.file.path,
                format!("{}: {e}", super::TRACKS_META_TOPIC),
            )
        })?;
        let n = m.track_id.len();
        let lengths = [
            m.initial_frame.len(),
            m.final_frame.len(),
            m.num_frames.len(),
            m.width.len(),
            m.length.len(),
            m.class.len(),
        ];
        if lengths.iter().any(|&l| l != n) {
            return Err(BagError::content(
                &self.file.path,
                format!("{}: columns of different lengths", super::TRACKS_META_TOPIC),
            ));
        }
        (0..n)
            .map(|i| {
                let class = AgentClass::parse(&m.class[i]).ok_or_else(|| {
                    BagError::content(
                        &self.file.path,
                        format!(
                            "{}: track {}: unknown class `{}`",
                            super::TRACKS_META_TOPIC,
                            m.track_id[i],
                            m.class[i]
                        ),
                    )
                })?;
                Ok(TrackMeta {
                    track_id: m.track_id[i],
                    initial_frame: m.initial_frame[i],
                    final_frame: m.final_frame[i],
                    num_frames: m.num_frames[i],
                    width_m: m.width[i],
                    length_m: m.length[i],
                    class,
                })
            })
            .collect()
    }

    fn attachment_where(
        &self,
        wanted: impl Fn(&mcap::records::AttachmentIndex) -> bool,
    ) -> Result<Option<Vec<u8>>, BagError> {
        let Some(index) = self
            .file
            .summary
            .attachment_indexes
            .iter()
            .find(|a| wanted(a))
        else {
            return Ok(None);
        };
        let attachment =
            mcap::read::attachment(&self.file.data, index).map_err(self.file.fail())?;
        Ok(Some(attachment.data.into_owned()))
    }

    /// Hands back the file's pages that earlier reads left in the process's memory (the
    /// kernel maps the pages around each one read, and a chunk's read unmaps only its own):
    /// called between the windows of a long read on one thread, so that its resident memory
    /// does not grow with the file.
    pub fn unmap_pages(&self) {
        self.file.unmap_pages();
    }

    /// The recording's own background image (PNG bytes), if it came with one.
    pub fn background_png(&self) -> Result<Option<Vec<u8>>, BagError> {
        self.attachment_where(|a| {
            a.media_type == super::PNG_MEDIA_TYPE && a.name.ends_with(super::BACKGROUND_SUFFIX)
        })
    }

    /// The image to draw under the traffic: the recording's own background, else the one
    /// drawn from the site at conversion, else none.
    pub fn display_background_png(&self) -> Result<Option<Vec<u8>>, BagError> {
        match self.background_png()? {
            Some(png) => Ok(Some(png)),
            None => self.attachment_where(|a| a.name == super::DRAWN_BACKGROUND),
        }
    }

    /// The site file the recording was converted with, if it is attached (none for a
    /// location roundview has no site for).
    pub fn site_toml(&self) -> Result<Option<String>, BagError> {
        Ok(self
            .attachment_where(|a| a.media_type == super::SITE_MEDIA_TYPE)?
            .map(|bytes| String::from_utf8_lossy(&bytes).into_owned()))
    }

    /// The location's Lanelet2 map the recording was converted with, placed in its frame, if
    /// one is attached.
    pub fn lanelet2(&self) -> Result<Option<Lanelet2Map>, BagError> {
        let Some((name, osm)) = self.file.attachment_of_type(super::OSM_MEDIA_TYPE)? else {
            return Ok(None);
        };
        let georeference = self.recording_meta().georeference();
        Lanelet2Map::from_osm(name, osm, &georeference)
            .map(Some)
            .map_err(|e| BagError::content(&self.file.path, format!("the attached {e}")))
    }

    /// How the input files were spelled (roundview's own spelling when the file has no
    /// spelling channel).
    pub fn spelling(&self) -> Result<Spelling, BagError> {
        let Some(channel) = self.spelling_channel else {
            return Ok(Spelling::default());
        };
        let messages = self.file.messages_in(channel, 0, u64::MAX)?;
        let Some((_, data)) = messages.first() else {
            return Ok(Spelling::default());
        };
        let bad = |e: String| {
            BagError::content(&self.file.path, format!("{}: {e}", super::SPELLING_TOPIC))
        };
        proto::Spelling::decode(data.as_slice())
            .map_err(|e| bad(e.to_string()))?
            .to_spelling()
            .map_err(bad)
    }

    /// Frames in time order, optionally only `first..=last`, read one chunk at a time.
    pub fn frames(&self, range: Option<(u32, u32)>) -> FrameStream<'_> {
        let rate = self.meta.frame_rate_hz;
        let (from_ns, to_ns) = match range {
            Some((first, last)) => (frame_nanos(first, rate), frame_nanos(last, rate)),
            None => (0, u64::MAX),
        };
        FrameStream {
            bag: self,
            chunks: self.file.chunks_in(from_ns, to_ns).into(),
            from_ns,
            to_ns,
            pending: VecDeque::new(),
        }
    }

    /// The recording's frames `first..=last` as a recording, each track clipped to them (its
    /// tracksMeta row's frames and count are those of the window; a track without rows there
    /// keeps its row with no frames). Read frame by frame: the memory is the window's. A row
    /// of a track that tracksMeta does not list is an error. The background and the
    /// spelling stay with the whole file ([`Bag::to_recording`]).
    pub fn recording(&self, (first, last): (u32, u32)) -> Result<Recording, BagError> {
        let whole = self.tracks_meta()?;
        let frames: Vec<TrackFrame> = self.frames(Some((first, last))).collect::<Result<_, _>>()?;
        let mut clipped: Vec<TrackMeta> = whole
            .iter()
            .map(|meta| TrackMeta {
                num_frames: 0,
                ..meta.clone()
            })
            .collect();
        for frame in &frames {
            for &id in &frame.track_id {
                let Some(meta) = clipped.get_mut(id as usize) else {
                    return Err(BagError::content(
                        &self.file.path,
                        format!("frame {}: track {id} is not in tracksMeta", frame.frame),
                    ));
                };
                if meta.num_frames == 0 {
                    meta.initial_frame = frame.frame;
                }
                meta.final_frame = frame.frame;
                meta.num_frames += 1;
            }
        }
        let tracks = regroup_by_track(&self.file.path, &frames, &clipped)?;
        Ok(Recording::from_parts(
            self.meta.clone(),
            clipped,
            tracks,
            Vec::new(),
        ))
    }

    /// The whole recording, for export; every message is read with CRC checks.
    pub fn to_recording(&self) -> Result<Recording, BagError> {
        use rayon::prelude::*;
        let tracks_meta = self.tracks_meta()?;
        // Chunks decompress and decode independently: one task per chunk.
        let per_chunk: Vec<Vec<TrackFrame>> = self
            .file
            .chunks_in(0, u64::MAX)
            .par_iter()
            .map(|index| self.frames_of_chunk(index, 0, u64::MAX))
            .collect::<Result<_, _>>()?;
        let mut frames: Vec<TrackFrame> = per_chunk.into_iter().flatten().collect();
        frames.sort_by_key(|f| f.frame);
        let tracks = regroup_by_track(&self.file.path, &frames, &tracks_meta)?;
        let background = self.background_png()?.unwrap_or_default();
        let mut recording =
            Recording::from_parts(self.meta.clone(), tracks_meta, tracks, background);
        recording.spelling = self.spelling()?;
        check_consistent(&self.file.path, &recording)?;
        Ok(recording)
    }

    /// A summary of the file.
    pub fn info(&self) -> Result<BagInfo, BagError> {
        let stats = self.file.summary.stats.clone().unwrap_or_default();
        let channels = self.file.channel_infos();
        let mut metadata = BTreeMap::new();
        let mut site = None;
        let mut lanelet2 = None;
        for index in &self.file.summary.metadata_indexes {
            if index.name == super::RECORDING_META_RECORD {
                metadata = mcap::read::metadata(&self.file.data, index)
                    .map_err(self.file.fail())?
                    .metadata;
            } else if index.name == super::SOURCE_RECORD {
                let source = mcap::read::metadata(&self.file.data, index)
                    .map_err(self.file.fail())?
                    .metadata;
                site = source.get("site").filter(|name| *name != "none").cloned();
                lanelet2 =
                    source
                        .get("lanelet2")
                        .map(|name| match source.get("lanelet2_reading") {
                            Some(reading) => format!("{name}, read as {reading}"),
                            None => name.clone(),
                        });
            }
        }
        let compression = self
            .file
            .summary
            .chunk_indexes
            .first()
            .map(|c| c.compression.clone())
            .unwrap_or_default();
        Ok(BagInfo {
            bytes: self.file.data.len() as u64,
            recording_meta: metadata,
            channels,
            time_range_ns: (stats.message_start_time, stats.message_end_time),
            attachments: self.file.attachment_infos(),
            metadata: self
                .file
                .summary
                .metadata_indexes
                .iter()
                .map(|m| m.name.clone())
                .collect(),
            chunks: (self.file.summary.chunk_indexes.len(), compression),
            tracks: self.tracks_meta()?.len(),
            site,
            lanelet2,
        })
    }
}

fn decode_frame(path: &Path, data: &[u8]) -> Result<TrackFrame, BagError> {
    let frame = TrackFrame::decode(data)
        .map_err(|e| BagError::content(path, format!("{}: {e}", super::TRACKS_TOPIC)))?;
    let n = frame.track_id.len();
    if frame.track_lifetime.len() != n || frame.float_columns().iter().any(|c| c.len() != n) {
        return Err(BagError::content(
            path,
            format!(
                "{}: frame {}: columns of different lengths",
                super::TRACKS_TOPIC,
                frame.frame
            ),
        ));
    }
    Ok(frame)
}

/// Rebuilds the tracks table grouped by track in id order from per-frame messages.
fn regroup_by_track(
    path: &Path,
    frames: &[TrackFrame],
    tracks_meta: &[TrackMeta],
) -> Result<Tracks, BagError> {
    let mut starts = Vec::with_capacity(tracks_meta.len() + 1);
    let mut total = 0usize;
    for t in tracks_meta {
        starts.push(total);
        total += t.num_frames as usize;
    }
    let rows: usize = frames.iter().map(|f| f.track_id.len()).sum();
    if rows != total {
        return Err(BagError::content(
            path,
            format!(
                "{} holds {rows} rows but tracksMeta promises {total}",
                super::TRACKS_TOPIC
            ),
        ));
    }
    let mut tracks = Tracks {
        track_id: vec![0; total],
        frame: vec![0; total],
        track_lifetime: vec![0; total],
        ..Tracks::default()
    };
    for column in tracks.float_columns_mut() {
        column.resize(total, 0.0);
    }
    // Where each frame's i-th row goes, then every column moved with that map.
    let mut destination = Vec::with_capacity(total);
    let mut filled = vec![0usize; tracks_meta.len()];
    for frame in frames {
        for i in 0..frame.track_id.len() {
            let id = frame.track_id[i] as usize;
            let Some(&start) = starts.get(id) else {
                return Err(BagError::content(
                    path,
                    format!("frame {}: unknown track {id}", frame.frame),
                ));
            };
            if filled[id] >= tracks_meta[id].num_frames as usize {
                return Err(BagError::content(
                    path,
                    format!("track {id} has more rows than numFrames"),
                ));
            }
            let row = start + filled[id];
            filled[id] += 1;
            tracks.track_id[row] = id as u32;
            tracks.frame[row] = frame.frame;
            tracks.track_lifetime[row] = frame.track_lifetime[i];
            destination.push(row);
        }
    }
    for (c, column) in tracks.float_columns_mut().into_iter().enumerate() {
        let mut to = destination.iter();
        for frame in frames {
            for &value in frame.float_columns()[c] {
                if let Some(&row) = to.next() {
                    column[row] = value;
                }
            }
        }
    }
    Ok(tracks)
}

/// The same promises the CSV reader checks: one row per frame from initialFrame on.
fn check_consistent(path: &Path, recording: &Recording) -> Result<(), BagError> {
    for (track, rows) in recording.tracks_meta.iter().zip(&recording.track_rows) {
        for (offset, row) in rows.clone().enumerate() {
            let expected = track.initial_frame + offset as u32;
            if recording.tracks.frame[row] != expected {
                return Err(BagError::content(
                    path,
                    format!(
                        "track {}: expected frame {expected}, found {}",
                        track.track_id, recording.tracks.frame[row]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Frames of a [`Bag`] in time order; holds at most one chunk's frames at a time.
pub struct FrameStream<'a> {
    bag: &'a Bag,
    chunks: VecDeque<&'a mcap::records::ChunkIndex>,
    from_ns: u64,
    to_ns: u64,
    pending: VecDeque<TrackFrame>,
}

impl Iterator for FrameStream<'_> {
    type Item = Result<TrackFrame, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(frame) = self.pending.pop_front() {
                return Some(Ok(frame));
            }
            let chunk = self.chunks.pop_front()?;
            let mut frames = match self.bag.frames_of_chunk(chunk, self.from_ns, self.to_ns) {
                Ok(frames) => frames,
                Err(e) => return Some(Err(e)),
            };
            frames.sort_by_key(|f| f.frame);
            self.pending = frames.into();
        }
    }
}
