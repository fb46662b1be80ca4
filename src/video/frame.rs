//! One frame of a replay's top view, drawn with tiny-skia: the recording's background at its
//! metric scale, the road users' boxes with their ids and histories, each ego's predicted
//! strokes (modes, 1- and 2-sigma ellipses, truth, baseline, mixture mean, as the .rrd draws
//! them), a title and lines of text. Several panels (models) side by side in one frame.

use tiny_skia::{
    FillRule, FilterQuality, LineCap, LineJoin, Paint, PathBuilder, Pixmap, PixmapPaint, Stroke,
    Transform,
};

use super::VideoError;
use super::text::TextPainter;
use crate::style::{Rgb, class_color};
use crate::viz::AgentBox;

/// How wide a follow-one-track panel is, m.
pub const FOLLOW_WIDTH_M: f64 = 70.0;

/// One polyline in the site frame with its look.
#[derive(Debug, Clone, Copy)]
pub struct StrokeRef<'a> {
    /// Its points, m.
    pub points: &'a [[f64; 2]],
    /// Colour.
    pub rgb: Rgb,
    /// Opacity.
    pub alpha: u8,
    /// Half its width, m.
    pub radius_m: f32,
}

/// What one panel shows.
pub struct Panel<'a> {
    /// Its title (the model), top left.
    pub title: &'a str,
    /// Lines of text below the title (the running RMSE).
    pub lines: Vec<String>,
    /// The predicted strokes, drawn in order.
    pub strokes: Vec<StrokeRef<'a>>,
}

/// Where the site frame lies in a panel: pixel = (ox + k x, oy - k y).
#[derive(Debug, Clone, Copy, PartialEq)]
struct View {
    k: f32,
    ox: f32,
    oy: f32,
}

impl View {
    fn px(&self, p: [f64; 2]) -> (f32, f32) {
        (
            self.ox + self.k * p[0] as f32,
            self.oy - self.k * p[1] as f32,
        )
    }
}

/// Draws frames of `panels` panels side by side into `size` px.
pub struct Renderer {
    background: Pixmap,
    meters_per_px: f64,
    size: (u32, u32),
    panels: u32,
    /// The whole-site background of one panel, drawn once.
    site_background: Option<Pixmap>,
    frame: Pixmap,
    panel: Pixmap,
    text: TextPainter,
}

fn paint(rgb: Rgb, alpha: u8) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    paint.anti_alias = true;
    paint
}

fn polyline(points: impl IntoIterator<Item = (f32, f32)>) -> Option<tiny_skia::Path> {
    let mut builder = PathBuilder::new();
    for (i, (x, y)) in points.into_iter().enumerate() {
        if i == 0 {
            builder.move_to(x, y);
        } else {
            builder.line_to(x, y);
        }
    }
    builder.finish()
}

impl Renderer {
    /// A renderer of frames `size` px wide and high, `panels` panels side by side, on the
    /// recording's background (PNG; a grey ground when empty) at `meters_per_px`.
    pub fn new(
        background_png: &[u8],
        meters_per_px: f64,
        size: (u32, u32),
        panels: u32,
    ) -> Result<Renderer, VideoError> {
        let invalid = |what: String| VideoError::Invalid(what);
        if size.0 < 16 || size.1 < 16 || size.0 % 2 == 1 || size.1 % 2 == 1 {
            return Err(invalid(format!(
                "a video frame of {}x{} px: expected even sizes of at least 16 px",
                size.0, size.1
            )));
        }
        let panels = panels.max(1);
        let background = match background_png {
            [] => {
                let mut ground =
                    Pixmap::new(1000, 600).ok_or_else(|| invalid("no ground".into()))?;
                ground.fill(tiny_skia::Color::from_rgba8(90, 90, 90, 255));
                ground
            }
            png => Pixmap::decode_png(png)
                .map_err(|e| invalid(format!("the background image does not decode: {e}")))?,
        };
        let frame = Pixmap::new(size.0, size.1).ok_or_else(|| invalid("no frame".into()))?;
        let panel =
            Pixmap::new(size.0 / panels, size.1).ok_or_else(|| invalid("no panel".into()))?;
        Ok(Renderer {
            background,
            meters_per_px,
            size,
            panels,
            site_background: None,
            frame,
            panel,
            text: TextPainter::new(),
        })
    }

    /// The frame size, px.
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The view of the whole site in a panel, or of [`FOLLOW_WIDTH_M`] around `follow`.
    fn view(&self, follow: Option<[f64; 2]>) -> View {
        let (pw, ph) = (self.panel.width() as f32, self.panel.height() as f32);
        match follow {
            Some(c) => {
                let k = pw / FOLLOW_WIDTH_M as f32;
                View {
                    k,
                    ox: pw / 2.0 - k * c[0] as f32,
                    oy: ph / 2.0 + k * c[1] as f32,
                }
            }
            None => {
                let mpp = self.meters_per_px as f32;
                let (wm, hm) = (
                    self.background.width() as f32 * mpp,
                    self.background.height() as f32 * mpp,
                );
                let k = (pw / wm).min(ph / hm);
                View {
                    k,
                    ox: (pw - k * wm) / 2.0,
                    oy: (ph - k * hm) / 2.0,
                }
            }
        }
    }

    fn draw_background(&mut self, view: View, follow: bool) {
        if !follow && let Some(cached) = &self.site_background {
            self.panel.data_mut().copy_from_slice(cached.data());
            return;
        }
        self.panel
            .fill(tiny_skia::Color::from_rgba8(20, 20, 20, 255));
        let scale = view.k * self.meters_per_px as f32;
        self.panel.draw_pixmap(
            0,
            0,
            self.background.as_ref(),
            &PixmapPaint {
                quality: FilterQuality::Bilinear,
                ..PixmapPaint::default()
            },
            Transform::from_row(scale, 0.0, 0.0, scale, view.ox, view.oy),
            None,
        );
        if !follow {
            self.site_background = Some(self.panel.clone());
        }
    }

    /// Draws one frame: in each panel the background, `road_users` with their `histories`,
    /// the panel's strokes and text; `clock` bottom left of the frame. Centred on `follow`
    /// (a position, m) when given.
    pub fn render(
        &mut self,
        road_users: &[AgentBox],
        histories: &[Vec<[f64; 2]>],
        panels: &[Panel],
        clock: &str,
        follow: Option<[f64; 2]>,
    ) -> &Pixmap {
        let view = self.view(follow);
        let pw = self.panel.width();
        for (index, panel) in panels.iter().enumerate().take(self.panels as usize) {
            self.draw_background(view, follow.is_some());
            let width = |radius_m: f32| (2.0 * radius_m * view.k).max(1.0);
            for history in histories {
                if let Some(path) = polyline(history.iter().map(|p| view.px(*p))) {
                    self.panel.stroke_path(
                        &path,
                        &paint([250, 250, 250], 110),
                        &Stroke {
                            width: width(0.12),
                            line_cap: LineCap::Round,
                            line_join: LineJoin::Round,
                            ..Stroke::default()
                        },
                        Transform::identity(),
                        None,
                    );
                }
            }
            for agent in road_users {
                let Some(path) = polyline(agent.corners_m().iter().map(|p| view.px(*p))) else {
                    continue;
                };
                let rgb = class_color(agent.class);
                self.panel.fill_path(
                    &path,
                    &paint(rgb, 170),
                    FillRule::Winding,
                    Transform::identity(),
                    None,
                );
                self.panel.stroke_path(
                    &path,
                    &paint([15, 15, 15], 230),
                    &Stroke {
                        width: 1.0,
                        ..Stroke::default()
                    },
                    Transform::identity(),
                    None,
                );
            }
            for stroke in &panel.strokes {
                if let Some(path) = polyline(stroke.points.iter().map(|p| view.px(*p))) {
                    self.panel.stroke_path(
                        &path,
                        &paint(stroke.rgb, stroke.alpha),
                        &Stroke {
                            width: width(stroke.radius_m),
                            line_cap: LineCap::Round,
                            line_join: LineJoin::Round,
                            ..Stroke::default()
                        },
                        Transform::identity(),
                        None,
                    );
                }
            }
            let id_size = (0.9 * view.k).clamp(9.0, 16.0);
            for agent in road_users {
                let (x, y) = view.px(agent.center_m);
                if x >= 0.0 && y >= 0.0 && x < pw as f32 && y < self.panel.height() as f32 {
                    let id = agent.track_id.to_string();
                    self.text.draw(
                        &mut self.panel,
                        &id,
                        (x - self.text.width(&id, id_size) / 2.0, y - 0.9 * view.k),
                        id_size,
                        [255, 255, 255],
                    );
                }
            }
            let mut y = 6.0;
            let (_, h) = self.text.label(
                &mut self.panel,
                panel.title,
                (6.0, y),
                18.0,
                [255, 255, 255],
            );
            y += h + 2.0;
            for line in &panel.lines {
                let (_, h) =
                    self.text
                        .label(&mut self.panel, line, (6.0, y), 15.0, [235, 235, 235]);
                y += h + 2.0;
            }
            // Into its place in the frame, row by row.
            let (fw, x0) = (self.frame.width() as usize * 4, index * pw as usize * 4);
            let row = pw as usize * 4;
            let source = self.panel.data();
            let target = self.frame.data_mut();
            for r in 0..self.panel.height() as usize {
                target[r * fw + x0..r * fw + x0 + row]
                    .copy_from_slice(&source[r * row..(r + 1) * row]);
            }
        }
        let h = self.frame.height() as f32;
        self.text.label(
            &mut self.frame,
            clock,
            (6.0, h - 30.0),
            18.0,
            [255, 255, 255],
        );
        &self.frame
    }
}
