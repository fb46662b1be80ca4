//! The replay as an MCAP for Foxglove: the recording's scene (the frame tree rooted at `map`,
//! the zones, the background on the ground and as an image, the road users) and what the
//! .rrd shows of every prediction: its drawn modes with their probabilities, the 1- and
//! 2-sigma ellipses as rotated line loops, the mixture mean, the truth and the baseline as
//! `foxglove.SceneUpdate` entities with lifetimes, and the per-horizon RMSE per prediction
//! frame and running, as JSON topics that Foxglove's Plot panel plots by message path
//! (`/metrics/rmse.predictor.running_m[3]`).
//!
//! The MCAP that `convert` wrote is only read; this is a new file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::schemas::{
    Color, Duration, KeyValuePair, LinePrimitive, Point3, Pose, SceneEntity, SceneUpdate,
    TextPrimitive, Vector3, line_primitive::Type as LineType,
};
use mcap::records::Metadata;

use super::ReplayError;
use super::draw::{ANCHOR_PEN, BASELINE_PEN, Drawing, EgoDrawing, MEAN_PEN, Pen, TRUTH_PEN};
use crate::bag::{self, BagError, SITE_FRAME, Sequencer};
use crate::metrics::Figures;
use crate::round::{Recording, RecordingMeta};
use crate::site::Site;
use crate::site::lanelet2::Lanelet2Map;

/// The modes of each prediction frame with their probabilities (JSON).
pub const MODES_TOPIC: &str = "/prediction/modes";
/// The per-horizon RMSE of the predictor and the baseline per prediction frame (JSON).
pub const RMSE_TOPIC: &str = "/metrics/rmse";
/// Name of the metadata record describing the replay (model, options).
pub const REPLAY_RECORD: &str = "roundview.replay";

/// Height of the prediction lines above the ground, m (over the ground image, under the
/// road users' boxes).
const LINE_Z_M: f64 = 0.05;

/// Every this many points of an ellipse's outline are kept in a loop.
const ELLIPSE_POINT_STEP: usize = 2;

/// JSON schema of [`MODES_TOPIC`].
const MODES_SCHEMA: &str = r##"{"title":"roundview.PredictionModes","type":"object","properties":{"frame":{"type":"integer"},"time_s":{"type":"number"},"egos":{"type":"array","items":{"type":"object","properties":{"track_id":{"type":"integer"},"fde_m":{"type":["number","null"]},"ade_m":{"type":["number","null"]},"nll":{"type":["number","null"]},"modes":{"type":"array","items":{"type":"object","properties":{"k":{"type":"integer"},"location":{"type":"integer"},"acceleration":{"type":"integer"},"probability":{"type":"number"}}}},"probabilities":{"type":"array","items":{"type":"number"}}}}}}}"##;
/// JSON schema of [`RMSE_TOPIC`].
const RMSE_SCHEMA: &str = r##"{"title":"roundview.HorizonRmse","type":"object","properties":{"frame":{"type":"integer"},"time_s":{"type":"number"},"predictor":{"$ref":"#/$defs/rmse"},"baseline":{"$ref":"#/$defs/rmse"}},"$defs":{"rmse":{"type":"object","properties":{"name":{"type":"string"},"samples":{"type":"integer"},"running_m":{"type":"array","items":{"type":["number","null"]}},"frame_m":{"type":"array","items":{"type":["number","null"]}},"running_paper_m":{"type":"array","items":{"type":["number","null"]}}}}}}"##;

struct Channels {
    tf: u16,
    site: u16,
    lanelet2: Option<u16>,
    background: u16,
    ground: u16,
    road_users: u16,
    speeds: u16,
    predictions: u16,
    modes: u16,
    rmse: u16,
}

/// An MCAP being written with a replay's review content.
pub(crate) struct ReviewMcap {
    writer: bag::McapWriter<BufWriter<File>>,
    path: PathBuf,
    sink: Sequencer,
    channels: Channels,
    buffer: Vec<u8>,
    rate_hz: f64,
    locations: usize,
    prediction_lifetime_nanos: u64,
    road_user_lifetime_nanos: u64,
}

fn color(pen: Pen) -> Color {
    bag::scene_color(pen.rgb, f64::from(pen.alpha) / 255.0)
}

fn point(p: [f64; 2]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: LINE_Z_M,
    }
}

fn line(kind: LineType, points: &[[f64; 2]], pen: Pen) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(Pose {
            position: Some(Vector3::default()),
            orientation: Some(bag::scene_yaw(0.0)),
        }),
        thickness: 2.0 * f64::from(pen.radius_m),
        scale_invariant: false,
        points: points.iter().map(|&p| point(p)).collect(),
        color: Some(color(pen)),
        colors: vec![],
        indices: vec![],
    }
}

impl ReviewMcap {
    /// Starts the file at `path`: the metadata records, the frame tree, the site and the
    /// Lanelet2 map where there is one, the background (as an image and on the ground) and
    /// the channels of the per-frame topics.
    pub fn create(
        path: &Path,
        meta: &RecordingMeta,
        (site, lanelet2): (&Site, Option<&Lanelet2Map>),
        background_png: &[u8],
        replay: BTreeMap<String, String>,
        (rate_frames, locations): (u32, usize),
    ) -> Result<ReviewMcap, ReplayError> {
        let fail = |source| {
            ReplayError::Bag(BagError::Mcap {
                path: path.to_path_buf(),
                source,
            })
        };
        let file = File::create(path).map_err(|source| ReplayError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut writer =
            bag::McapWriter::new(BufWriter::with_capacity(1 << 20, file)).map_err(fail)?;
        let channels = Channels {
            tf: bag::add_foxglove_channel::<foxglove::schemas::FrameTransforms, _>(
                &mut writer,
                bag::TF_TOPIC,
                true,
            )
            .map_err(fail)?,
            site: bag::add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
                &mut writer,
                bag::SITE_TOPIC,
                true,
            )
            .map_err(fail)?,
            lanelet2: match lanelet2 {
                Some(_) => Some(
                    bag::add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
                        &mut writer,
                        bag::LANELET2_TOPIC,
                        true,
                    )
                    .map_err(fail)?,
                ),
                None => None,
            },
            background: bag::add_foxglove_channel::<foxglove::schemas::CompressedImage, _>(
                &mut writer,
                bag::BACKGROUND_TOPIC,
                true,
            )
            .map_err(fail)?,
            ground: bag::add_foxglove_channel::<foxglove::schemas::Grid, _>(
                &mut writer,
                bag::GROUND_TOPIC,
                true,
            )
            .map_err(fail)?,
            road_users: bag::add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
                &mut writer,
                bag::ROAD_USERS_TOPIC,
                false,
            )
            .map_err(fail)?,
            speeds: {
                let schema = writer
                    .add_schema(
                        bag::proto::ROAD_USER_SPEEDS_SCHEMA,
                        "protobuf",
                        &bag::proto::road_user_speeds_descriptor(),
                    )
                    .map_err(fail)?;
                writer
                    .add_channel(schema, bag::SPEEDS_TOPIC, "protobuf", &BTreeMap::new())
                    .map_err(fail)?
            },
            predictions: bag::add_foxglove_channel::<foxglove::schemas::SceneUpdate, _>(
                &mut writer,
                bag::PREDICTIONS_TOPIC,
                false,
            )
            .map_err(fail)?,
            modes: add_json_channel(&mut writer, MODES_TOPIC, MODES_SCHEMA).map_err(fail)?,
            rmse: add_json_channel(&mut writer, RMSE_TOPIC, RMSE_SCHEMA).map_err(fail)?,
        };
        for (name, record) in [
            (
                bag::RECORDING_META_RECORD,
                crate::round::recording_meta_fields(meta)
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v))
                    .collect(),
            ),
            (REPLAY_RECORD, replay),
        ] {
            writer
                .write_metadata(&Metadata {
                    name: name.into(),
                    metadata: record,
                })
                .map_err(fail)?;
        }
        let mut review = ReviewMcap {
            writer,
            path: path.to_path_buf(),
            sink: Sequencer::default(),
            channels,
            buffer: Vec::with_capacity(1 << 16),
            rate_hz: meta.frame_rate_hz,
            locations,
            prediction_lifetime_nanos: bag::frame_nanos(rate_frames, meta.frame_rate_hz),
            road_user_lifetime_nanos: bag::frame_nanos(2, meta.frame_rate_hz),
        };
        review.encode(review.channels.tf, 0, &bag::frame_transforms(meta))?;
        review.encode(review.channels.site, 0, &bag::site_scene(site))?;
        if let (Some(map), Some(channel)) = (lanelet2, review.channels.lanelet2) {
            review.encode(channel, 0, &bag::lanelet2_scene(map))?;
        }
        if !background_png.is_empty() {
            let image = bag::background_image(background_png);
            review.encode(review.channels.background, 0, &image)?;
            let grid = bag::ground_grid(background_png, site.image.meters_per_px())
                .map_err(|e| BagError::content(path, e))?;
            review.encode(review.channels.ground, 0, &grid)?;
        }
        Ok(review)
    }

    fn fail(&self) -> impl Fn(mcap::McapError) -> ReplayError + '_ {
        |source| {
            ReplayError::Bag(BagError::Mcap {
                path: self.path.clone(),
                source,
            })
        }
    }

    fn encode<T: foxglove::Encode>(
        &mut self,
        channel: u16,
        nanos: u64,
        message: &T,
    ) -> Result<(), ReplayError> {
        self.buffer.clear();
        message
            .encode(&mut self.buffer)
            .map_err(|e| BagError::content(&self.path, format!("cannot encode a message: {e}")))?;
        let buffer = std::mem::take(&mut self.buffer);
        let result = self
            .sink
            .put(&mut self.writer, channel, nanos, &buffer)
            .map_err(self.fail());
        self.buffer = buffer;
        result
    }

    fn json(
        &mut self,
        channel: u16,
        nanos: u64,
        value: &serde_json::Value,
    ) -> Result<(), ReplayError> {
        let bytes = serde_json::to_vec(value)
            .map_err(|e| BagError::content(&self.path, format!("cannot encode a message: {e}")))?;
        self.sink
            .put(&mut self.writer, channel, nanos, &bytes)
            .map_err(self.fail())
    }

    /// The road users at `frame` (`rows` of the window `recording`), with `metadata` the
    /// window's encoded road-user metadata.
    pub fn road_users(
        &mut self,
        recording: &Recording,
        metadata: &[Vec<u8>],
        frame: u32,
        rows: &[usize],
    ) -> Result<(), ReplayError> {
        let nanos = bag::frame_nanos(frame, self.rate_hz);
        self.buffer.clear();
        bag::encode_road_users(
            recording,
            metadata,
            rows,
            nanos,
            self.road_user_lifetime_nanos,
            &mut self.buffer,
        );
        let buffer = std::mem::take(&mut self.buffer);
        let result = self
            .sink
            .put(&mut self.writer, self.channels.road_users, nanos, &buffer)
            .map_err(self.fail());
        self.buffer = buffer;
        result?;
        let speeds =
            prost::Message::encode_to_vec(&bag::proto::RoadUserSpeeds::at(recording, frame, rows));
        self.sink
            .put(&mut self.writer, self.channels.speeds, nanos, &speeds)
            .map_err(self.fail())
    }

    /// The predictions of `frame`: one scene entity per ego, living until the next
    /// prediction frame, and their modes with the errors of `cases` (the frame's cases, in
    /// the order of `drawing`).
    pub fn predictions(
        &mut self,
        frame: u32,
        drawing: &Drawing,
        cases: &[super::CaseRecord],
    ) -> Result<(), ReplayError> {
        let nanos = bag::frame_nanos(frame, self.rate_hz);
        let stamp = bag::scene_timestamp(nanos);
        let lifetime = Duration::new(
            (self.prediction_lifetime_nanos / 1_000_000_000) as i32,
            (self.prediction_lifetime_nanos % 1_000_000_000) as u32,
        );
        let entities = drawing
            .egos
            .iter()
            .zip(cases)
            .map(|(ego, case)| SceneEntity {
                timestamp: Some(stamp),
                frame_id: SITE_FRAME.into(),
                id: ego.track_id.to_string(),
                lifetime: Some(lifetime),
                frame_locked: false,
                metadata: [
                    ("track_id", ego.track_id.to_string()),
                    ("frame", frame.to_string()),
                    ("fde_m", format!("{:.2}", case.errors.fde_m)),
                    ("ade_m", format!("{:.2}", case.errors.ade_m)),
                    (
                        "baseline_fde_m",
                        format!("{:.2}", case.baseline_errors.fde_m),
                    ),
                ]
                .into_iter()
                .map(|(key, value)| KeyValuePair {
                    key: key.into(),
                    value,
                })
                .collect(),
                lines: ego_lines(ego),
                texts: ego
                    .modes
                    .iter()
                    .filter_map(|m| {
                        let end = *m.path.last()?;
                        Some(TextPrimitive {
                            pose: Some(Pose {
                                position: Some(Vector3 {
                                    x: end[0],
                                    y: end[1],
                                    z: 1.0,
                                }),
                                orientation: Some(bag::scene_yaw(0.0)),
                            }),
                            billboard: true,
                            font_size: 12.0,
                            scale_invariant: true,
                            color: Some(color(Pen {
                                alpha: 255,
                                ..m.pen
                            })),
                            text: format!("{} p={:.2}", ego.track_id, m.probability),
                        })
                    })
                    .collect(),
                ..Default::default()
            })
            .collect();
        self.encode(
            self.channels.predictions,
            nanos,
            &SceneUpdate {
                deletions: vec![],
                entities,
            },
        )?;
        let locations = self.locations;
        let egos: Vec<serde_json::Value> = drawing
            .egos
            .iter()
            .zip(cases)
            .map(|(ego, case)| {
                serde_json::json!({
                    "track_id": ego.track_id,
                    "fde_m": case.errors.fde_m,
                    "ade_m": case.errors.ade_m,
                    "nll": case.nll,
                    "modes": ego.modes.iter().map(|m| {
                        let mode = crate::config::Mode::of(m.k, locations);
                        serde_json::json!({
                            "k": m.k,
                            "location": mode.location_class(),
                            "acceleration": mode.acceleration,
                            "probability": m.probability,
                        })
                    }).collect::<Vec<_>>(),
                    "probabilities": ego.probabilities,
                })
            })
            .collect();
        let message = serde_json::json!({
            "frame": frame,
            "time_s": f64::from(frame) / self.rate_hz,
            "egos": egos,
        });
        self.json(self.channels.modes, nanos, &message)
    }

    /// The per-horizon RMSE at `frame`: the predictor's and the baseline's, running over
    /// the replay so far and over this frame's predictions.
    pub fn rmse(
        &mut self,
        frame: u32,
        predictor: (&Figures, &Figures),
        baseline: (&Figures, &Figures),
    ) -> Result<(), ReplayError> {
        let nanos = bag::frame_nanos(frame, self.rate_hz);
        let rmse = |(running, now): (&Figures, &Figures)| {
            serde_json::json!({
                "name": running.name,
                "samples": running.samples,
                "running_m": running.rmse_m,
                "frame_m": now.rmse_m,
                "running_paper_m": running.rmse_paper_m,
            })
        };
        let message = serde_json::json!({
            "frame": frame,
            "time_s": f64::from(frame) / self.rate_hz,
            "predictor": rmse(predictor),
            "baseline": rmse(baseline),
        });
        self.json(self.channels.rmse, nanos, &message)
    }

    /// Writes the summary and the index; the file is complete.
    pub fn finish(self) -> Result<(), ReplayError> {
        let path = self.path.clone();
        let inner = self.writer.finish().map_err(|source| {
            ReplayError::Bag(BagError::Mcap {
                path: path.clone(),
                source,
            })
        })?;
        inner.into_inner().map_err(|e| ReplayError::Io {
            path: self.path.clone(),
            source: e.into_error(),
        })?;
        Ok(())
    }
}

/// An ego's strokes: the truth, the baseline, the anchors, the ellipses (loops of
/// [`ELLIPSE_POINT_STEP`]-th points), the modes and the mixture mean on top.
fn ego_lines(ego: &EgoDrawing) -> Vec<LinePrimitive> {
    let mut lines = vec![
        line(LineType::LineStrip, &ego.truth, TRUTH_PEN),
        line(LineType::LineStrip, &ego.baseline, BASELINE_PEN),
    ];
    for mode in &ego.modes {
        if let Some(anchor) = &mode.anchor {
            lines.push(line(LineType::LineStrip, anchor, ANCHOR_PEN));
        }
        for (ellipse, pen) in &mode.ellipses {
            // Every other point of the closed outline: 16 points draw an ellipse smoothly at
            // its size and halve the file (ellipses are most of its bytes).
            let open: Vec<[f64; 2]> = ellipse[..ellipse.len().saturating_sub(1)]
                .iter()
                .step_by(ELLIPSE_POINT_STEP)
                .copied()
                .collect();
            lines.push(line(LineType::LineLoop, &open, *pen));
        }
    }
    for mode in &ego.modes {
        lines.push(line(LineType::LineStrip, &mode.path, mode.pen));
    }
    lines.push(line(LineType::LineStrip, &ego.mean, MEAN_PEN));
    lines
}

fn add_json_channel<W: std::io::Write>(
    writer: &mut bag::McapWriter<W>,
    topic: &str,
    schema: &str,
) -> Result<u16, mcap::McapError> {
    let title = serde_json::from_str::<serde_json::Value>(schema)
        .ok()
        .and_then(|v| v["title"].as_str().map(str::to_string))
        .unwrap_or_else(|| topic.to_string());
    let schema_id = writer.add_schema(&title, "jsonschema", schema.as_bytes())?;
    writer.add_channel(schema_id, topic, "json", &BTreeMap::new())
}
