//! Text on video frames (track ids, the clock, the RMSE): glyphs of the embedded DejaVu Sans
//! Mono Bold (assets/fonts, Bitstream Vera licence) rasterised by ab_glyph and blended into
//! the frame, each glyph's coverage computed once per size.

use std::collections::HashMap;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use tiny_skia::Pixmap;

use crate::style::Rgb;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono-Bold.ttf");

/// A glyph's coverage, relative to the pen position on the baseline.
struct Coverage {
    left: i32,
    top: i32,
    width: usize,
    alpha: Vec<f32>,
}

/// Draws text in one font at any of a few sizes.
pub struct TextPainter {
    font: FontRef<'static>,
    glyphs: HashMap<(char, u32), Option<Coverage>>,
}

impl TextPainter {
    /// The painter of the embedded font.
    pub fn new() -> TextPainter {
        TextPainter {
            // The embedded font is a valid TrueType file (the tests draw with it).
            font: FontRef::try_from_slice(FONT).expect("the embedded font parses"),
            glyphs: HashMap::new(),
        }
    }

    /// The width of `text` at `size_px`, in px.
    pub fn width(&self, text: &str, size_px: f32) -> f32 {
        let scaled = self.font.as_scaled(PxScale::from(size_px));
        text.chars()
            .map(|c| scaled.h_advance(self.font.glyph_id(c)))
            .sum()
    }

    fn coverage(&mut self, c: char, size_px: f32) -> Option<&Coverage> {
        let font = &self.font;
        self.glyphs
            .entry((c, size_px.to_bits()))
            .or_insert_with(|| {
                let glyph = font
                    .glyph_id(c)
                    .with_scale_and_position(PxScale::from(size_px), ab_glyph::point(0.0, 0.0));
                let outlined = font.outline_glyph(glyph)?;
                let bounds = outlined.px_bounds();
                let width = bounds.width().ceil() as usize;
                let height = bounds.height().ceil() as usize;
                let mut alpha = vec![0.0f32; width * height];
                outlined.draw(|x, y, a| {
                    if let Some(v) = alpha.get_mut(y as usize * width + x as usize) {
                        *v = a;
                    }
                });
                Some(Coverage {
                    left: bounds.min.x.floor() as i32,
                    top: bounds.min.y.floor() as i32,
                    width,
                    alpha,
                })
            })
            .as_ref()
    }

    /// Draws `text` with its baseline starting at (x, y) px, in `rgb`.
    pub fn draw(
        &mut self,
        pixmap: &mut Pixmap,
        text: &str,
        (x, y): (f32, f32),
        size_px: f32,
        rgb: Rgb,
    ) {
        let (w, h) = (pixmap.width() as i32, pixmap.height() as i32);
        let mut pen = x;
        for c in text.chars() {
            let advance = {
                let scaled = self.font.as_scaled(PxScale::from(size_px));
                scaled.h_advance(self.font.glyph_id(c))
            };
            if let Some(glyph) = self.coverage(c, size_px) {
                let (gx, gy) = (
                    pen.round() as i32 + glyph.left,
                    y.round() as i32 + glyph.top,
                );
                let data = pixmap.data_mut();
                for (i, &a) in glyph.alpha.iter().enumerate() {
                    if a <= 0.0 {
                        continue;
                    }
                    let (px, py) = (gx + (i % glyph.width) as i32, gy + (i / glyph.width) as i32);
                    if px < 0 || py < 0 || px >= w || py >= h {
                        continue;
                    }
                    let at = ((py * w + px) * 4) as usize;
                    for (k, &channel) in rgb.iter().enumerate() {
                        let dst = f32::from(data[at + k]);
                        data[at + k] =
                            (dst + (f32::from(channel) - dst) * a.min(1.0)).round() as u8;
                    }
                    data[at + 3] = 255;
                }
            }
            pen += advance;
        }
    }

    /// Draws `text` on a dark box, its top-left corner at (x, y) px; returns the box's
    /// width and height.
    pub fn label(
        &mut self,
        pixmap: &mut Pixmap,
        text: &str,
        (x, y): (f32, f32),
        size_px: f32,
        rgb: Rgb,
    ) -> (f32, f32) {
        let (width, height) = (self.width(text, size_px) + 0.6 * size_px, 1.35 * size_px);
        if let Some(rect) = tiny_skia::Rect::from_xywh(x, y, width, height) {
            let mut paint = tiny_skia::Paint::default();
            paint.set_color_rgba8(0, 0, 0, 150);
            pixmap.fill_rect(rect, &paint, tiny_skia::Transform::identity(), None);
        }
        self.draw(
            pixmap,
            text,
            (x + 0.3 * size_px, y + 1.05 * size_px),
            size_px,
            rgb,
        );
        (width, height)
    }
}

impl Default for TextPainter {
    fn default() -> Self {
        TextPainter::new()
    }
}
