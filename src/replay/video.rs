//! A replay as a video: every frame of the replay's range drawn by
//! [`crate::video::Renderer`] (the road users, their histories, each model's predictions on
//! screen, the clock and the running RMSE) into an MP4 and, if asked, an animated GIF.

use super::ReplayOutputs;
use super::draw::{EgoDrawing, Pen, Stroke, history};
use crate::metrics::Figures;
use crate::round::Recording;
use crate::video::{GifClip, Mp4Video, Panel, Renderer, StrokeRef, VIDEO_SIZE, VideoError};

use crate::viz::AgentBox;

/// A GIF is this many times smaller than the video, and keeps every this many frames.
const GIF_SHRINK: u32 = 4;
const GIF_EVERY: u64 = 2;

/// What one model's panel shows at a frame.
pub(crate) struct PanelState<'a> {
    /// The model's name.
    pub name: &'a str,
    /// Its variant.
    pub variant: &'a str,
    /// Whether other models are beside it.
    pub several: bool,
    /// Its running figures (the main row).
    pub running: Figures,
    /// The baseline's running figures.
    pub baseline: Figures,
    /// Its predictions on screen.
    pub shown: &'a [EgoDrawing],
    /// How its mixture means look.
    pub mean_pen: Pen,
}

/// The video outputs of a replay: frames drawn here, encoded on a thread of their own (the
/// drawing and the replay's predictions take one core, H.264 the other).
pub(crate) struct ReplayVideo {
    renderer: Renderer,
    frames: Option<std::sync::mpsc::SyncSender<tiny_skia::Pixmap>>,
    encoder: Option<std::thread::JoinHandle<Result<(), VideoError>>>,
    follow_at: Option<[f64; 2]>,
}

/// Encodes the frames received into `mp4` and `gif` until the sender closes.
fn encode_all(
    frames: std::sync::mpsc::Receiver<tiny_skia::Pixmap>,
    mut mp4: Option<Mp4Video>,
    mut gif: Option<GifClip>,
) -> Result<(), VideoError> {
    for pixmap in frames {
        if let Some(mp4) = mp4.as_mut() {
            mp4.push(&pixmap)?;
        }
        if let Some(gif) = gif.as_mut() {
            gif.push(&pixmap)?;
        }
    }
    if let Some(mp4) = mp4 {
        mp4.finish()?;
    }
    if let Some(gif) = gif {
        gif.finish()?;
    }
    Ok(())
}

impl ReplayVideo {
    /// The video (and GIF) of `outputs`, with `panels` panels on the recording's background.
    pub fn create(
        outputs: &ReplayOutputs,
        background_png: &[u8],
        meters_per_px: f64,
        panels: usize,
        fps: f64,
    ) -> Result<ReplayVideo, VideoError> {
        let renderer = Renderer::new(background_png, meters_per_px, VIDEO_SIZE, panels as u32)?;
        let mp4 = outputs
            .video
            .as_deref()
            .map(|path| Mp4Video::create(path, VIDEO_SIZE, fps))
            .transpose()?;
        let gif = outputs
            .gif
            .as_deref()
            .map(|path| GifClip::create(path, VIDEO_SIZE, fps, GIF_SHRINK, GIF_EVERY))
            .transpose()?;
        let (sender, receiver) = std::sync::mpsc::sync_channel(2);
        let encoder = std::thread::Builder::new()
            .name("video-encoder".to_string())
            .spawn(move || encode_all(receiver, mp4, gif))
            .map_err(|e| VideoError::Encoder(format!("no encoder thread: {e}")))?;
        Ok(ReplayVideo {
            renderer,
            frames: Some(sender),
            encoder: Some(encoder),
            follow_at: None,
        })
    }

    /// Draws and writes frame `frame` (the recording's rows `rows` at it).
    pub fn frame(
        &mut self,
        recording: &Recording,
        rows: &[usize],
        frame: u32,
        frame_rate_hz: f64,
        follow: Option<u32>,
        panels: &[PanelState],
    ) -> Result<(), VideoError> {
        let t = &recording.tracks;
        let boxes: Vec<AgentBox> = rows
            .iter()
            .map(|&r| AgentBox {
                track_id: t.track_id[r],
                class: recording.tracks_meta[t.track_id[r] as usize].class,
                center_m: [t.x_m[r], t.y_m[r]],
                heading_deg: t.heading_deg[r],
                size_m: [t.length_m[r], t.width_m[r]],
            })
            .collect();
        let histories: Vec<Vec<[f64; 2]>> = rows.iter().map(|&r| history(recording, r)).collect();
        if let Some(id) = follow
            && let Some(b) = boxes.iter().find(|b| b.track_id == id)
        {
            self.follow_at = Some(b.center_m);
        }
        let strokes: Vec<Vec<Stroke>> = panels
            .iter()
            .map(|p| {
                p.shown
                    .iter()
                    .flat_map(|ego| ego.strokes(p.mean_pen))
                    .collect()
            })
            .collect();
        let titles: Vec<String> = panels
            .iter()
            .map(|p| match p.several {
                true => format!("{} ({})", p.name, p.variant),
                false => p.variant.to_string(),
            })
            .collect();
        let drawn: Vec<Panel> = panels
            .iter()
            .zip(&strokes)
            .zip(&titles)
            .map(|((p, strokes), title)| Panel {
                title,
                lines: rmse_lines(&p.running, &p.baseline),
                strokes: strokes
                    .iter()
                    .map(|(points, pen, _)| StrokeRef {
                        points,
                        rgb: pen.rgb,
                        alpha: pen.alpha,
                        radius_m: pen.radius_m,
                    })
                    .collect(),
            })
            .collect();
        let clock = format!(
            "frame {frame}   t = {:.2} s",
            f64::from(frame) / frame_rate_hz
        );
        let follow_at = follow.and(self.follow_at);
        let pixmap = self
            .renderer
            .render(&boxes, &histories, &drawn, &clock, follow_at)
            .clone();
        let sent = self.frames.as_ref().map(|f| f.send(pixmap));
        match sent {
            Some(Ok(())) => Ok(()),
            // The encoder stopped: its error says why.
            _ => self.join(),
        }
    }

    fn join(&mut self) -> Result<(), VideoError> {
        self.frames = None;
        match self.encoder.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(VideoError::Encoder(
                "the encoder thread panicked".to_string(),
            )),
            None => Err(VideoError::Encoder("the encoder has stopped".to_string())),
        }
    }

    /// Encodes the frames still queued and closes the files.
    pub fn finish(mut self) -> Result<(), VideoError> {
        self.join()
    }
}

/// The running RMSE at 2 and 4 s of a model and of the baseline, as lines of text.
fn rmse_lines(running: &Figures, baseline: &Figures) -> Vec<String> {
    let m = |v: f64| {
        if v.is_finite() {
            format!("{v:.2} m")
        } else {
            "-".to_string()
        }
    };
    vec![
        format!(
            "RMSE 2 s {}   4 s {}",
            m(running.rmse_m[1]),
            m(running.rmse_m[3])
        ),
        format!(
            "{} 2 s {}   4 s {}",
            baseline.name,
            m(baseline.rmse_m[1]),
            m(baseline.rmse_m[3])
        ),
    ]
}
