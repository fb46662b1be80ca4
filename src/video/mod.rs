//! Videos of a replay: frames of the top view ([`frame::Renderer`]) encoded as H.264
//! (OpenH264, constrained baseline: plays in any browser) in an MP4 file (the mp4 crate's
//! writer), and small animated GIFs of the same frames for markdown reports.
//!
//! H.264 comes out of the encoder as Annex B NAL units (start codes); MP4 stores them
//! length-prefixed (AVCC), with the sequence and picture parameter sets in the track's
//! `avcC` box, which is why the track is added once the first frame is encoded.

pub mod frame;
pub mod text;

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use openh264::OpenH264API;
use openh264::encoder::{
    BitRate, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, QpRange,
    RateControlMode, UsageType,
};
use openh264::formats::{RgbaSliceU8, YUVBuffer};
use tiny_skia::Pixmap;

pub use frame::{FOLLOW_WIDTH_M, Panel, Renderer, StrokeRef};

/// The frame size of a video, px (720p).
pub const VIDEO_SIZE: (u32, u32) = (1280, 720);
/// The H.264 bit rate the encoder is told of, bits per second.
pub const BIT_RATE_BPS: u32 = 2_000_000;
/// The quantisation range of the H.264 encoder (0 best .. 51 coarsest): sharp lines and
/// text, and 60 s of 720p well under 20 MB.
pub const QP: (u8, u8) = (22, 30);
/// A key frame every this many frames (2 s at 25 Hz), so that a player seeks quickly.
pub const KEY_FRAME_PERIOD: u32 = 50;
/// MP4 ticks per second.
const TIMESCALE: u32 = 90_000;

/// Errors of writing a video.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The encoder failed.
    #[error("H.264 encoder: {0}")]
    Encoder(String),
    /// Writing the MP4 container failed.
    #[error("{}: {message}", path.display())]
    Mp4 {
        /// The file.
        path: PathBuf,
        /// What the muxer said.
        message: String,
    },
    /// Writing the GIF failed.
    #[error("{}: {message}", path.display())]
    Gif {
        /// The file.
        path: PathBuf,
        /// What the encoder said.
        message: String,
    },
    /// A file could not be created or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The frames asked for cannot be drawn.
    #[error("{0}")]
    Invalid(String),
}

/// The NAL units of an Annex B byte stream, without their start codes.
fn nal_units(stream: &[u8]) -> impl Iterator<Item = &[u8]> {
    let mut starts = Vec::new();
    let mut i = 0;
    while i + 3 <= stream.len() {
        if stream[i] == 0 && stream[i + 1] == 0 && stream[i + 2] == 1 {
            starts.push(i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    let ends: Vec<usize> = starts
        .iter()
        .skip(1)
        .map(|&s| {
            // The next start code, with the zero byte of a 4-byte one left out.
            let end = s - 3;
            if end > 0 && stream[end - 1] == 0 {
                end - 1
            } else {
                end
            }
        })
        .chain(std::iter::once(stream.len()))
        .collect();
    starts
        .into_iter()
        .zip(ends)
        .map(move |(s, e)| &stream[s..e])
}

/// An H.264 MP4 being written, frame by frame.
pub struct Mp4Video {
    path: PathBuf,
    encoder: Encoder,
    writer: Option<mp4::Mp4Writer<BufWriter<std::fs::File>>>,
    file: Option<BufWriter<std::fs::File>>,
    size: (u32, u32),
    fps: f64,
    frames: u64,
    yuv: YUVBuffer,
}

impl Mp4Video {
    /// Creates `path` for frames of `size` px at `fps`.
    pub fn create(path: &Path, size: (u32, u32), fps: f64) -> Result<Mp4Video, VideoError> {
        let config = EncoderConfig::new()
            .usage_type(UsageType::ScreenContentRealTime)
            .adaptive_quantization(false)
            .background_detection(false)
            // A fixed quality: the encoder's bit-rate control needs frame skipping, and a
            // video of a replay must keep every frame.
            .rate_control_mode(RateControlMode::Off)
            .qp(QpRange::new(QP.0, QP.1))
            .bitrate(BitRate::from_bps(BIT_RATE_BPS))
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            .intra_frame_period(IntraFramePeriod::from_num_frames(KEY_FRAME_PERIOD))
            .skip_frames(false);
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| VideoError::Encoder(e.to_string()))?;
        let file = std::fs::File::create(path).map_err(|source| VideoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Mp4Video {
            path: path.to_path_buf(),
            encoder,
            writer: None,
            file: Some(BufWriter::new(file)),
            size,
            fps,
            frames: 0,
            yuv: YUVBuffer::new(size.0 as usize, size.1 as usize),
        })
    }

    fn mp4_error(&self, e: impl std::fmt::Display) -> VideoError {
        VideoError::Mp4 {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Encodes and writes one frame (the size the video was created with).
    pub fn push(&mut self, frame: &Pixmap) -> Result<(), VideoError> {
        if (frame.width(), frame.height()) != self.size {
            return Err(VideoError::Invalid(format!(
                "a frame of {}x{} px in a video of {}x{}",
                frame.width(),
                frame.height(),
                self.size.0,
                self.size.1
            )));
        }
        self.yuv.read_rgba8(RgbaSliceU8::new(
            frame.data(),
            (self.size.0 as usize, self.size.1 as usize),
        ));
        let encoded = self
            .encoder
            .encode(&self.yuv)
            .map_err(|e| VideoError::Encoder(e.to_string()))?;
        let is_sync = matches!(encoded.frame_type(), FrameType::IDR | FrameType::I);
        let stream = encoded.to_vec();
        let (mut sps, mut pps, mut sample) = (None, None, Vec::with_capacity(stream.len() + 16));
        for nal in nal_units(&stream) {
            match nal.first().map(|b| b & 0x1f) {
                Some(7) => sps = Some(nal.to_vec()),
                Some(8) => pps = Some(nal.to_vec()),
                Some(_) => {
                    sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                    sample.extend_from_slice(nal);
                }
                None => {}
            }
        }
        if self.writer.is_none() {
            let (Some(sps), Some(pps)) = (sps, pps) else {
                return Err(VideoError::Encoder(
                    "the first frame came without its parameter sets".to_string(),
                ));
            };
            let file = self.file.take().ok_or_else(|| self.mp4_error("closed"))?;
            let config = mp4::Mp4Config {
                major_brand: str::parse("isom").map_err(|e| self.mp4_error(e))?,
                minor_version: 512,
                compatible_brands: ["isom", "iso2", "avc1", "mp41"]
                    .iter()
                    .map(|b| str::parse(b))
                    .collect::<Result<_, _>>()
                    .map_err(|e| self.mp4_error(e))?,
                timescale: 1000,
            };
            let mut writer =
                mp4::Mp4Writer::write_start(file, &config).map_err(|e| self.mp4_error(e))?;
            writer
                .add_track(&mp4::TrackConfig {
                    track_type: mp4::TrackType::Video,
                    timescale: TIMESCALE,
                    language: "und".to_string(),
                    media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                        width: self.size.0 as u16,
                        height: self.size.1 as u16,
                        seq_param_set: sps,
                        pic_param_set: pps,
                    }),
                })
                .map_err(|e| self.mp4_error(e))?;
            self.writer = Some(writer);
        }
        let duration = (f64::from(TIMESCALE) / self.fps).round() as u32;
        let sample = mp4::Mp4Sample {
            start_time: self.frames * u64::from(duration),
            duration,
            rendering_offset: 0,
            is_sync,
            bytes: mp4::Bytes::from(sample),
        };
        let result = match self.writer.as_mut() {
            Some(writer) => writer.write_sample(1, &sample).map_err(|e| e.to_string()),
            None => Err("no track".to_string()),
        };
        result.map_err(|e| self.mp4_error(e))?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Writes the index (moov) and closes the file.
    pub fn finish(mut self) -> Result<(), VideoError> {
        let Some(mut writer) = self.writer.take() else {
            return Err(VideoError::Invalid(format!(
                "{}: no frame to write (the frame range is empty)",
                self.path.display()
            )));
        };
        writer.write_end().map_err(|e| self.mp4_error(e))?;
        let mut file = writer.into_writer();
        file.flush().map_err(|source| VideoError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

/// An animated GIF of every `every`-th frame, scaled down by `shrink`.
pub struct GifClip {
    path: PathBuf,
    encoder: gif::Encoder<BufWriter<std::fs::File>>,
    shrink: u32,
    every: u64,
    delay_cs: u16,
    seen: u64,
    size: (u16, u16),
}

impl GifClip {
    /// Creates `path` for frames of `size` px at `fps`, keeping every `every`-th frame
    /// scaled down `shrink` times (a GIF of 1280x720 frames is too heavy for a report).
    pub fn create(
        path: &Path,
        size: (u32, u32),
        fps: f64,
        shrink: u32,
        every: u64,
    ) -> Result<GifClip, VideoError> {
        let shrink = shrink.max(1);
        let gif_size = ((size.0 / shrink) as u16, (size.1 / shrink) as u16);
        let file = std::fs::File::create(path).map_err(|source| VideoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let gif_error = |e: gif::EncodingError| VideoError::Gif {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut encoder = gif::Encoder::new(BufWriter::new(file), gif_size.0, gif_size.1, &[])
            .map_err(gif_error)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(gif_error)?;
        Ok(GifClip {
            path: path.to_path_buf(),
            encoder,
            shrink,
            every: every.max(1),
            delay_cs: (100.0 * every.max(1) as f64 / fps).round() as u16,
            seen: 0,
            size: gif_size,
        })
    }

    /// Adds a frame (kept when it is an `every`-th one).
    pub fn push(&mut self, frame: &Pixmap) -> Result<(), VideoError> {
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.every) {
            return Ok(());
        }
        let (w, h) = (usize::from(self.size.0), usize::from(self.size.1));
        let s = self.shrink as usize;
        let source = frame.data();
        let stride = frame.width() as usize * 4;
        // A box filter of shrink x shrink pixels.
        let mut rgba = vec![0u8; w * h * 4];
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                for dy in 0..s {
                    for dx in 0..s {
                        let at = (y * s + dy) * stride + (x * s + dx) * 4;
                        for (c, total) in sum.iter_mut().enumerate() {
                            *total += u32::from(source[at + c]);
                        }
                    }
                }
                let out = (y * w + x) * 4;
                for c in 0..3 {
                    rgba[out + c] = (sum[c] / (s * s) as u32) as u8;
                }
                rgba[out + 3] = 255;
            }
        }
        let mut gif_frame = gif::Frame::from_rgba_speed(self.size.0, self.size.1, &mut rgba, 20);
        gif_frame.delay = self.delay_cs;
        self.encoder
            .write_frame(&gif_frame)
            .map_err(|e| VideoError::Gif {
                path: self.path.clone(),
                message: e.to_string(),
            })
    }

    /// Closes the file.
    pub fn finish(self) -> Result<(), VideoError> {
        let path = self.path.clone();
        let mut file = self.encoder.into_inner().map_err(|source| VideoError::Io {
            path: path.clone(),
            source,
        })?;
        file.flush()
            .map_err(|source| VideoError::Io { path, source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::AgentBox;

    #[test]
    fn annex_b_streams_split_into_their_nal_units() {
        let stream = [
            0, 0, 0, 1, 0x67, 1, 2, 0, 0, 1, 0x68, 3, 0, 0, 0, 1, 0x65, 4, 5,
        ];
        let units: Vec<&[u8]> = nal_units(&stream).collect();
        assert_eq!(units, [&[0x67, 1, 2][..], &[0x68, 3], &[0x65, 4, 5]]);
    }

    /// Frames of the renderer (the site's background, a car driving across it, a
    /// predicted stroke): the MP4 reads back with the muxer's own reader (size, frame count,
    /// key frames), and its first frame decodes to the renderer's image.
    #[test]
    fn an_mp4_reads_back_and_decodes_to_the_frames_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.mp4");
        let size = (320u32, 240u32);
        let site = crate::site::Site::neuweiler();
        let background = crate::site::render_background_png(&site).unwrap();
        let mut renderer = Renderer::new(&background, site.image.meters_per_px(), size, 1).unwrap();
        let mut video = Mp4Video::create(&path, size, 25.0).unwrap();
        let mut first: Option<Pixmap> = None;
        let path_m = [[40.0, -40.0], [90.0, -60.0]];
        for i in 0..60u32 {
            let car = AgentBox {
                track_id: 7,
                class: crate::round::AgentClass::Car,
                center_m: [40.0 + f64::from(i), -40.0],
                heading_deg: 0.0,
                size_m: [4.5, 1.9],
            };
            let panel = Panel {
                title: "3D-A",
                lines: vec![format!("frame {i}")],
                strokes: vec![StrokeRef {
                    points: &path_m,
                    rgb: [255, 255, 255],
                    alpha: 255,
                    radius_m: 0.5,
                }],
            };
            let pixmap = renderer.render(&[car], &[], &[panel], "t = 0.00 s", None);
            video.push(pixmap).unwrap();
            first.get_or_insert_with(|| pixmap.clone());
        }
        video.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let mut reader =
            mp4::Mp4Reader::read_header(std::io::Cursor::new(&bytes), bytes.len() as u64).unwrap();
        let (&id, track) = reader.tracks().iter().next().unwrap();
        assert_eq!((track.width(), track.height()), (320, 240));
        let avc = &track.trak.mdia.minf.stbl.stsd.avc1.as_ref().unwrap().avcc;
        let sets = [
            avc.sequence_parameter_sets[0].bytes.clone(),
            avc.picture_parameter_sets[0].bytes.clone(),
        ];
        assert_eq!(reader.sample_count(id).unwrap(), 60);
        assert!((reader.duration().as_secs_f64() - 60.0 / 25.0).abs() < 0.05);
        let sample = reader.read_sample(id, 1).unwrap().unwrap();
        assert!(sample.is_sync);
        // Back to Annex B with the parameter sets, decoded.
        let mut stream = Vec::new();
        for set in &sets {
            stream.extend_from_slice(&[0, 0, 0, 1]);
            stream.extend_from_slice(set);
        }
        let mut at = 0;
        while at + 4 <= sample.bytes.len() {
            let n = u32::from_be_bytes(sample.bytes[at..at + 4].try_into().unwrap()) as usize;
            stream.extend_from_slice(&[0, 0, 0, 1]);
            stream.extend_from_slice(&sample.bytes[at + 4..at + 4 + n]);
            at += 4 + n;
        }
        let mut decoder = openh264::decoder::Decoder::new().unwrap();
        let decoded = decoder.decode(&stream).unwrap().expect("a decoded frame");
        let mut rgb = vec![0u8; 320 * 240 * 3];
        decoded.write_rgb8(&mut rgb);
        let drawn = first.unwrap();
        let error: f64 = rgb
            .chunks(3)
            .zip(drawn.data().chunks(4))
            .map(|(a, b)| {
                (0..3)
                    .map(|c| (f64::from(a[c]) - f64::from(b[c])).abs())
                    .sum::<f64>()
            })
            .sum::<f64>()
            / (320.0 * 240.0 * 3.0);
        assert!(error < 8.0, "mean absolute error {error}");
        // Nearly every pixel is within a few levels of the renderer's.
        let close = rgb
            .chunks(3)
            .zip(drawn.data().chunks(4))
            .filter(|(a, b)| (0..3).all(|c| (i32::from(a[c]) - i32::from(b[c])).abs() <= 24))
            .count();
        assert!(close as f64 > 0.95 * 320.0 * 240.0, "{close} pixels close");
    }
}
