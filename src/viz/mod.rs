//! Rerun recordings (rerun 0.36): the entity layout, the static site, the road users, the
//! predictions with their GMM ellipses, the metrics and the blueprint.
//!
//! The 2-D view is y-down: metric positions are logged as (x, -y) and the background image is
//! scaled so that one pixel is orthoPxToMeter * 10 m. Timelines are `frame` (sequence) and
//! `time` (duration); the wall-clock `log_time` is off and the start time fixed, so the same
//! input writes the same file. Each road user is its own entity (`world/agents/<id>`) with its
//! 2 s history and its prediction below it, cleared when its track ends.

mod footer;
mod lanelets;

use footer::file_sink;
pub use footer::finish;

use std::path::Path;

use rerun::{
    AnnotationContext, EncodedImage, LineStrips2D, RecordingStream, Scalars, TextDocument,
    Transform3D,
    blueprint::{
        BarChartView, Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, Tabs,
        TextDocumentView, TimePanel, TimeSeriesView, Vertical, components::PanelState,
    },
};

use crate::site::Site;
use crate::style::{Rgb, class_color, location_color};

pub use lanelets::{LANELET2, log_lanelet2};

/// Entity of the background image.
pub const BACKGROUND: &str = "world/background";
/// Entity of the zone outlines.
pub const ZONES: &str = "world/zones";
/// Root of the road users: one entity per track, `world/agents/<track_id>` (its box and its
/// history), with its prediction below it, so that selecting a vehicle follows it.
pub const AGENTS: &str = "world/agents";
/// Root of the predictions: one tree per model, `world/predictions/<model>/<track_id>`, so
/// that each model's top view shows its own.
pub const PREDICTIONS: &str = "world/predictions";
/// Root of the worst cases' entities (`world/worst/<model>/<rank>`, at its time).
pub const WORST: &str = "world/worst";
/// Entity of the anchors' legend (static, in a corner of the top view).
pub const ANCHOR_LEGEND: &str = "world/legend/anchors";
/// Root of the metric series.
pub const METRICS: &str = "metrics";
/// Entity of the maneuver probabilities of the focused vehicle.
pub const MANEUVERS: &str = "maneuvers";
/// Entity of the report.
pub const REPORT: &str = "report";
/// Root of the coverage series (shares of truths inside the 1- and 2-sigma ellipses).
pub const COVERAGE: &str = "coverage";
/// Root of the reliability diagram (static, drawn when the replay ends).
pub const RELIABILITY: &str = "reliability";

/// A viewer to stream a recording to while it is written, besides the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Live {
    /// Start a viewer (the `rerun` executable on PATH) and stream to it.
    Spawn,
    /// Stream to a running viewer or server at this gRPC URL
    /// (`rerun+http://127.0.0.1:9876/proxy`, the viewer's default).
    Connect(String),
}

/// The default gRPC URL of a Rerun viewer.
pub const DEFAULT_VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";
/// How long a connection to the viewer may take before `--connect` is an error.
const CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);
/// Rows of one entity gathered into a chunk (10 s of a road user at 25 Hz).
const CHUNK_ROWS: u64 = 250;
/// How often a live recording's chunks go out (the file's content is the same).
const LIVE_FLUSH: std::time::Duration = std::time::Duration::from_millis(100);

/// Errors of writing a Rerun recording.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// The Rerun SDK failed.
    #[error("the Rerun SDK failed")]
    Rerun(#[source] Box<dyn std::error::Error + Send + Sync + 'static>),
    /// A viewer URL that is not one.
    #[error("{url}: not a Rerun viewer URL")]
    Url {
        /// The URL.
        url: String,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// The viewer could not be started.
    #[error("cannot start the Rerun viewer (`rerun` on PATH)")]
    Spawn(#[source] Box<dyn std::error::Error + Send + Sync + 'static>),
    /// The footer could not be appended to a written .rrd.
    #[error("{path}: cannot write the .rrd footer")]
    Footer {
        /// The .rrd.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// Nothing answers at the viewer URL.
    #[error("no Rerun viewer answers at {url} (start one with `rerun`, or pass --spawn)")]
    Connect {
        /// The URL.
        url: String,
        /// Why the connection failed.
        #[source]
        source: std::io::Error,
    },
}

/// A Rerun SDK error, kept as the source.
pub(crate) fn rerun_error(e: impl std::error::Error + Send + Sync + 'static) -> VizError {
    VizError::Rerun(Box::new(e))
}

/// A point of the site frame in the y-down 2-D view.
pub fn view_point(x_m: f64, y_m: f64) -> [f32; 2] {
    [x_m as f32, -y_m as f32]
}

fn rgba(rgb: Rgb, alpha: u8) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(rgb[0], rgb[1], rgb[2], alpha)
}

/// The application id of replay's recordings (replay and triage differ, so that files opened
/// together keep their own blueprints).
pub const REPLAY_APPLICATION: &str = "roundview-replay";
/// The application id of triage's recordings.
pub const TRIAGE_APPLICATION: &str = "roundview-triage";

/// The proxy URL of a viewer, checked: something must accept a connection there within
/// [`CONNECT_TIMEOUT`].
fn viewer_uri(url: &str) -> Result<rerun::external::re_uri::ProxyUri, VizError> {
    use std::net::ToSocketAddrs as _;
    let uri: rerun::external::re_uri::ProxyUri = url.parse().map_err(|e| VizError::Url {
        url: url.to_string(),
        source: Box::new(e),
    })?;
    let address = format!("{}:{}", uri.origin.host, uri.origin.port);
    let unreachable = |source| VizError::Connect {
        url: url.to_string(),
        source,
    };
    let socket = address
        .to_socket_addrs()
        .map_err(unreachable)?
        .next()
        .ok_or_else(|| unreachable(std::io::Error::other("the host has no address")))?;
    std::net::TcpStream::connect_timeout(&socket, CONNECT_TIMEOUT).map_err(unreachable)?;
    Ok(uri)
}

/// Opens a recording stream of `application_id` that writes `path`, deterministic for the
/// same `recording_id`; with `live`, it streams to a viewer as well.
pub fn create(
    path: &Path,
    application_id: &'static str,
    recording_id: &str,
    live: Option<&Live>,
) -> Result<RecordingStream, VizError> {
    // A file alone: chunks flush by size only, never by wall-clock time, so chunking is
    // deterministic. Live: they go out every LIVE_FLUSH, so the viewer shows them at once.
    // Every road user is its own entity, and the batcher holds each entity's rows until its
    // own threshold: a count of rows bounds the memory (and keeps chunking deterministic).
    let batcher = rerun::log::ChunkBatcherConfig {
        flush_tick: match live {
            Some(_) => LIVE_FLUSH,
            None => std::time::Duration::MAX,
        },
        flush_num_rows: CHUNK_ROWS,
        ..rerun::log::ChunkBatcherConfig::DEFAULT
    };
    let builder = rerun::RecordingStreamBuilder::new(application_id)
        .batcher_config(batcher)
        .recording_id(recording_id)
        .recording_name(recording_id)
        .recording_started(rerun::components::Timestamp::from(0i64));
    let rec = match live {
        None => builder
            .set_sinks((file_sink(path)?,))
            .map_err(rerun_error)?,
        Some(live) => {
            let url = match live {
                Live::Connect(url) => url.clone(),
                Live::Spawn => {
                    let spawned = rerun::spawn(&rerun::SpawnOptions::default())
                        .map_err(|e| VizError::Spawn(Box::new(e)))?;
                    format!("rerun+http://127.0.0.1:{}/proxy", spawned.port)
                }
            };
            let uri = viewer_uri(&url)?;
            builder
                .set_sinks((file_sink(path)?, rerun::sink::GrpcSink::new(uri)))
                .map_err(rerun_error)?
        }
    };
    rec.set_log_time_enabled(false);
    Ok(rec)
}

/// Sets the `frame` and `time` timelines.
pub fn set_frame(rec: &RecordingStream, frame: u32, frame_rate_hz: f64) {
    rec.set_time_sequence("frame", i64::from(frame));
    rec.set_duration_secs("time", f64::from(frame) / frame_rate_hz);
}

/// Logs the static site: the background at its metric scale (none when `background_png` is
/// empty), the zones coloured by location class (an annotation context names the classes)
/// with their ids as labels.
pub fn log_site(rec: &RecordingStream, site: &Site, background_png: &[u8]) -> Result<(), VizError> {
    let scale = site.image.meters_per_px() as f32;
    if !background_png.is_empty() {
        rec.log_static(
            BACKGROUND,
            &[
                &Transform3D::from_scale([scale, scale, 1.0]) as &dyn rerun::AsComponents,
                &EncodedImage::from_file_contents(background_png.to_vec()).with_draw_order(-10.0),
            ],
        )
        .map_err(rerun_error)?;
    }
    let rgba32 =
        |rgb: Rgb| rerun::datatypes::Rgba32::from_unmultiplied_rgba(rgb[0], rgb[1], rgb[2], 255);
    let classes: Vec<(u16, String, rerun::datatypes::Rgba32)> = (1..=8u8)
        .map(|c| {
            (
                u16::from(c),
                format!("location {c}"),
                rgba32(location_color(Some(c))),
            )
        })
        .chain(std::iter::once((
            0,
            "other".to_string(),
            rgba32(location_color(None)),
        )))
        .collect();
    rec.log_static(
        ZONES,
        &AnnotationContext::new(
            classes
                .iter()
                .map(|(id, label, color)| (*id, label.as_str(), *color)),
        ),
    )
    .map_err(rerun_error)?;
    let strips: Vec<Vec<[f32; 2]>> = site
        .zones
        .iter()
        .map(|z| {
            z.polygon
                .exterior()
                .points()
                .map(|p| view_point(p.x(), p.y()))
                .collect()
        })
        .collect();
    let class_ids: Vec<u16> = site
        .zones
        .iter()
        .map(|z| u16::from(site.location_class(z.id).unwrap_or(0)))
        .collect();
    let labels: Vec<String> = site.zones.iter().map(|z| z.id.to_string()).collect();
    rec.log_static(
        ZONES,
        &LineStrips2D::new(strips)
            .with_class_ids(class_ids)
            .with_labels(labels)
            // The viewer hides the labels of an entity with more than 30 instances unless
            // told to show them: the site has 33 zones.
            .with_show_labels(true)
            .with_radii([0.12])
            .with_draw_order(-5.0),
    )
    .map_err(rerun_error)
}

/// Logs the anchors (static) as a legend in the top-left corner of the view: every anchor
/// from one origin at 0.35 scale, coloured by location class, each location labelled once.
pub fn log_anchor_legend(
    rec: &RecordingStream,
    site: &Site,
    anchors: &crate::dataset::Anchors,
) -> Result<(), VizError> {
    let width_m = f64::from(site.image.width_px) * site.image.meters_per_px();
    let origin = [width_m * 0.12, -22.0];
    let scale = 0.35;
    let mut strips = Vec::new();
    let mut colors = Vec::new();
    let mut labels = Vec::new();
    for (k, trajectory) in anchors.trajectories.iter().enumerate() {
        let mode = crate::config::Mode::of(k, anchors.num_locations);
        let (location, acceleration) = (mode.location_class(), mode.acceleration);
        strips.push(
            std::iter::once(view_point(origin[0], origin[1]))
                .chain(trajectory.iter().map(|p| {
                    view_point(
                        origin[0] + scale * f64::from(p[0]),
                        origin[1] + scale * f64::from(p[1]),
                    )
                }))
                .collect::<Vec<_>>(),
        );
        colors.push(rgba(location_color(Some(location)), 220));
        // One label per location (on its constant-speed anchor) keeps the legend readable.
        labels.push(if acceleration == 0 {
            format!("loc {location}")
        } else {
            String::new()
        });
    }
    rec.log_static(
        ANCHOR_LEGEND,
        &LineStrips2D::new(strips)
            .with_colors(colors)
            .with_labels(labels)
            .with_radii([0.12])
            .with_draw_order(8.0),
    )
    .map_err(rerun_error)
}

/// One road user at one frame.
#[derive(Debug, Clone)]
pub struct AgentBox {
    /// Track id.
    pub track_id: u32,
    /// Class.
    pub class: crate::round::AgentClass,
    /// Centre in the site frame (m).
    pub center_m: [f64; 2],
    /// Heading (deg).
    pub heading_deg: f64,
    /// Length and width (m).
    pub size_m: [f64; 2],
}

/// The entity of road user `track_id` (its box).
pub fn agent_entity(track_id: u32) -> String {
    format!("{AGENTS}/{track_id}")
}

/// The entity of a road user's prediction by `model`.
pub fn prediction_entity(model: &str, track_id: u32) -> String {
    format!("{PREDICTIONS}/{}/{track_id}", entity_part(model))
}

/// The entity of `model`'s worst case of rank `rank` (1-based).
pub fn worst_entity(model: &str, rank: usize) -> String {
    format!("{WORST}/{}/{rank}", entity_part(model))
}

/// The entity of `model`'s maneuver probabilities.
pub fn maneuvers_entity(model: &str) -> String {
    format!("{MANEUVERS}/{}", entity_part(model))
}

/// Clears `entity` and everything below it at the current time.
pub fn clear(rec: &RecordingStream, entity: &str) -> Result<(), VizError> {
    rec.log(entity, &rerun::Clear::recursive())
        .map_err(rerun_error)
}

/// The outline of a road user's oriented box, closed, in the view's frame.
impl AgentBox {
    /// The corners of the oriented box in the site frame, closed (the first again last).
    pub fn corners_m(&self) -> [[f64; 2]; 5] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        let (hl, hw) = (self.size_m[0] / 2.0, self.size_m[1] / 2.0);
        [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw), (hl, hw)].map(|(u, v)| {
            [
                self.center_m[0] + u * c - v * s,
                self.center_m[1] + u * s + v * c,
            ]
        })
    }
}

fn box_outline(a: &AgentBox) -> Vec<[f32; 2]> {
    a.corners_m()
        .iter()
        .map(|p| view_point(p[0], p[1]))
        .collect()
}

/// Logs one road user at the current time at [`agent_entity`]: its oriented box outline in
/// its class's colour, labelled with its track id, and its `history` (site frame, oldest
/// first; none when it has fewer than two points), fainter.
///
/// With `styled`, the outline and the history are logged alone: the colours, widths and
/// labels logged before at this entity (the same while its history has two points or more)
/// stay in effect, as every component does in Rerun until it is logged again or cleared. A
/// frame's rows then carry one component instead of six, which is what the recording
/// stream holds for every road user until its rows are flushed.
pub fn log_agent(
    rec: &RecordingStream,
    agent: &AgentBox,
    history: &[[f64; 2]],
    styled: bool,
) -> Result<(), VizError> {
    let mut strips = vec![box_outline(agent)];
    if history.len() > 1 {
        strips.push(history.iter().map(|q| view_point(q[0], q[1])).collect());
    }
    let entity = agent_entity(agent.track_id);
    if styled && strips.len() > 1 {
        let update = LineStrips2D::update_fields().with_strips(strips);
        return rec.log(entity, &update).map_err(rerun_error);
    }
    let rgb = class_color(agent.class);
    let (colors, radii) = ([rgba(rgb, 255), rgba(rgb, 170)], [0.18f32, 0.12]);
    let labels = [agent.track_id.to_string(), String::new()];
    let n = strips.len();
    rec.log(
        entity,
        &LineStrips2D::new(strips)
            .with_colors(colors.into_iter().take(n))
            .with_radii(radii.into_iter().take(n))
            .with_labels(labels.into_iter().take(n))
            .with_show_labels(true)
            .with_draw_order(5.0),
    )
    .map_err(rerun_error)
}

/// Logs polylines (site frame) as one entity, each with its colour and half width, labelled
/// (an empty label shows none).
pub fn log_strokes(
    rec: &RecordingStream,
    entity: &str,
    paths: &[&[[f64; 2]]],
    pens: &[(rerun::Color, f32)],
    labels: Vec<String>,
) -> Result<(), VizError> {
    let strips: Vec<Vec<[f32; 2]>> = paths
        .iter()
        .map(|p| p.iter().map(|q| view_point(q[0], q[1])).collect())
        .collect();
    rec.log(
        entity,
        &LineStrips2D::new(strips)
            .with_colors(pens.iter().map(|p| p.0))
            .with_radii(pens.iter().map(|p| p.1))
            .with_labels(labels)
            .with_show_labels(true)
            .with_draw_order(3.0),
    )
    .map_err(rerun_error)
}

/// Logs polylines (site frame) under `entity` with one colour and width.
pub fn log_paths(
    rec: &RecordingStream,
    entity: &str,
    paths: &[Vec<[f64; 2]>],
    colors: &[rerun::Color],
    radius_m: f32,
    labels: Option<Vec<String>>,
) -> Result<(), VizError> {
    let strips: Vec<Vec<[f32; 2]>> = paths
        .iter()
        .map(|p| p.iter().map(|q| view_point(q[0], q[1])).collect())
        .collect();
    let mut archetype = LineStrips2D::new(strips)
        .with_colors(colors.to_vec())
        .with_radii([radius_m])
        .with_draw_order(3.0);
    if let Some(labels) = labels {
        archetype = archetype.with_labels(labels).with_show_labels(true);
    }
    rec.log(entity, &archetype).map_err(rerun_error)
}

/// A colour with an alpha.
pub fn color(rgb: Rgb, alpha: u8) -> rerun::Color {
    rgba(rgb, alpha)
}

/// The outline of the 2-D Gaussian (covariance [[a, b], [b, c]] in m^2) at `sigmas`
/// standard deviations around `center`, as a closed polyline of 32 points.
pub fn ellipse(center: [f64; 2], a: f64, b: f64, c: f64, sigmas: f64) -> Vec<[f64; 2]> {
    // Eigen-decomposition of the symmetric 2x2 covariance.
    let mean = (a + c) / 2.0;
    let diff = ((a - c) / 2.0).hypot(b);
    let (l1, l2) = ((mean + diff).max(1e-9), (mean - diff).max(1e-9));
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    let (s, co) = angle.sin_cos();
    let (r1, r2) = (sigmas * l1.sqrt(), sigmas * l2.sqrt());
    (0..=32)
        .map(|k| {
            let t = k as f64 / 32.0 * std::f64::consts::TAU;
            let (u, v) = (r1 * t.cos(), r2 * t.sin());
            [center[0] + u * co - v * s, center[1] + u * s + v * co]
        })
        .collect()
}

/// Logs one scalar series value.
pub fn log_scalar(rec: &RecordingStream, entity: &str, value: f64) -> Result<(), VizError> {
    rec.log(entity, &Scalars::single(value))
        .map_err(rerun_error)
}

/// Logs `model`'s maneuver probabilities (24, k = acceleration * 8 + location) of the
/// focused vehicle, in the model's colour.
pub fn log_maneuvers(
    rec: &RecordingStream,
    model: &str,
    rgb: Rgb,
    probabilities: &[f32],
) -> Result<(), VizError> {
    rec.log(
        maneuvers_entity(model),
        &rerun::BarChart::new(probabilities.to_vec()).with_color(rgba(rgb, 255)),
    )
    .map_err(rerun_error)
}

/// One top view per model, titled `title` (with the model's name beside other models).
pub fn model_views(title: &str, models: &[String]) -> Vec<rerun::blueprint::ContainerLike> {
    models
        .iter()
        .map(|model| {
            let title = match models.len() {
                1 => title.to_string(),
                _ => format!("{title}: {model}"),
            };
            model_view(&title, model, models).into()
        })
        .collect()
}

/// `views` side by side, sharing what `side` leaves, and `side` on the right: a share of
/// `alone` beside one view, `beside_several` beside more.
pub fn side_by_side(
    views: Vec<rerun::blueprint::ContainerLike>,
    side: rerun::blueprint::ContainerLike,
    alone: f32,
    beside_several: f32,
) -> Horizontal {
    let side_share = if views.len() > 1 {
        beside_several
    } else {
        alone
    };
    let mut shares = vec![(1.0 - side_share) / views.len().max(1) as f32; views.len()];
    shares.push(side_share);
    let mut columns = views;
    columns.push(side);
    Horizontal::new(columns).with_column_shares(shares)
}

/// The top view of `model` among `models`: the world with that model's predictions and
/// worst cases only (every view when there is one model).
pub fn model_view(title: &str, model: &str, models: &[String]) -> Spatial2DView {
    let mut contents = vec!["+ /world/**".to_string()];
    if models.len() > 1 {
        for root in [PREDICTIONS, WORST] {
            contents.push(format!("- /{root}/**"));
            contents.push(format!("+ /{root}/{}/**", entity_part(model)));
        }
    }
    Spatial2DView::new(title)
        .with_origin("/world")
        .with_contents(contents)
}

/// Logs the reliability diagram (static) as bars over the expected coverage levels: the
/// level itself (grey, what calibrated uncertainty gives) and each named series' observed
/// share of truths at or below it, side by side.
pub fn log_reliability(
    rec: &RecordingStream,
    levels: &[f64],
    series: &[(String, Vec<f64>)],
) -> Result<(), VizError> {
    let width = 0.1 / (series.len() + 1) as f64;
    let bars = |entity: String, k: usize, values: Vec<f64>, rgb: Rgb| {
        let abscissa: Vec<f64> = levels
            .iter()
            .map(|l| l - 0.05 + width * (k as f64 + 0.5))
            .collect();
        rec.log_static(
            entity,
            &rerun::BarChart::new(values)
                .with_abscissa(abscissa)
                .with_widths([width as f32])
                .with_color(rgba(rgb, 255)),
        )
        .map_err(rerun_error)
    };
    bars(
        format!("{RELIABILITY}/expected"),
        0,
        levels.to_vec(),
        [150, 150, 150],
    )?;
    for (k, (name, observed)) in series.iter().enumerate() {
        let rgb = crate::style::SERIES_COLORS[k % crate::style::SERIES_COLORS.len()];
        bars(
            format!("{RELIABILITY}/{}", entity_part(name)),
            k + 1,
            observed
                .iter()
                .map(|v| if v.is_finite() { *v } else { 0.0 })
                .collect(),
            rgb,
        )?;
    }
    Ok(())
}

/// A name as one part of an entity path (spaces and slashes become underscores).
pub fn entity_part(name: &str) -> String {
    name.chars()
        .map(|c| match c {
            c if c.is_ascii_alphanumeric() || c == '-' || c == '.' => c,
            _ => '_',
        })
        .collect()
}

/// Logs a markdown document (static).
pub fn log_report(rec: &RecordingStream, entity: &str, markdown: &str) -> Result<(), VizError> {
    rec.log_static(entity, &TextDocument::from_markdown(markdown))
        .map_err(rerun_error)
}

/// Sends the layout: one top view per model, side by side on the same time cursor; beside
/// them the RMSE plots of every model (a tab: the coverage of the ellipses), the maneuver
/// probabilities with the reliability diagram, and the report.
pub fn send_blueprint(
    rec: &RecordingStream,
    live: bool,
    models: &[String],
) -> Result<(), VizError> {
    let rmse = TimeSeriesView::new("RMSE per horizon (m)").with_origin(format!("/{METRICS}"));
    let coverage = TimeSeriesView::new("Inside 1σ / 2σ").with_origin(format!("/{COVERAGE}"));
    let maneuvers = BarChartView::new("Maneuver probabilities (k = acc * 8 + location)")
        .with_origin(format!("/{MANEUVERS}"));
    let reliability = BarChartView::new("Reliability: expected (grey) and observed coverage")
        .with_origin(format!("/{RELIABILITY}"));
    let report = TextDocumentView::new("Report").with_origin(format!("/{REPORT}"));
    let side = Vertical::new([
        Tabs::new([rmse.into(), coverage.into()]).into(),
        Horizontal::new([maneuvers.into(), reliability.into()])
            .with_column_shares([0.55, 0.45])
            .into(),
        report.into(),
    ])
    .with_row_shares([0.4, 0.28, 0.32]);
    let root = side_by_side(model_views("Roundabout", models), side.into(), 0.32, 0.26);
    activate(
        rec,
        Blueprint::new(root)
            .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
            .with_time_panel(time_panel("time", live)),
    )
}

/// The time panel of a layout: the play bar without the streams tree (the views get the
/// height), on `timeline`; a file opens paused at its start for review, a live stream
/// follows the latest data.
pub fn time_panel(timeline: &str, live: bool) -> TimePanel {
    TimePanel::new()
        .with_state(PanelState::Collapsed)
        .with_timeline(timeline)
        .with_play_state(match live {
            true => rerun::blueprint::components::PlayState::Following,
            false => rerun::blueprint::components::PlayState::Paused,
        })
}

/// Sends a layout as the recording's active and default blueprint.
pub fn activate(rec: &RecordingStream, blueprint: Blueprint) -> Result<(), VizError> {
    blueprint
        .send(
            rec,
            rerun::blueprint::BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
        .map_err(rerun_error)
}
