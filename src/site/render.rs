//! Renders a site's top view as a recording background at RounD's scale: grass, asphalt
//! lanes and ring, the central island with its apron, splitter islands, lane markings, yield
//! lines and zebra crossings. Written as an RGB PNG like RounD's backgrounds.

use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform,
};

use super::{LaneKind, Site, SiteError};

const GRASS: [u8; 3] = [112, 134, 88];
const VERGE: [u8; 3] = [176, 172, 160];
const FOOTWAY: [u8; 3] = [196, 190, 176];
const ASPHALT: [u8; 3] = [78, 79, 82];
const APRON: [u8; 3] = [138, 120, 104];
const ISLAND: [u8; 3] = [96, 124, 76];
const PAINT: [u8; 3] = [232, 232, 226];

fn paint(rgb: [u8; 3]) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(rgb[0], rgb[1], rgb[2], 255));
    paint.anti_alias = true;
    paint
}

fn stroke(width_m: f64) -> Stroke {
    Stroke {
        width: width_m as f32,
        line_cap: LineCap::Butt,
        line_join: LineJoin::Round,
        ..Stroke::default()
    }
}

fn polyline(points: &[[f64; 2]]) -> Option<tiny_skia::Path> {
    let mut builder = PathBuilder::new();
    let first = points.first()?;
    builder.move_to(first[0] as f32, first[1] as f32);
    for p in &points[1..] {
        builder.line_to(p[0] as f32, p[1] as f32);
    }
    builder.finish()
}

fn circle(center: [f64; 2], radius_m: f64) -> Option<tiny_skia::Path> {
    PathBuilder::from_circle(center[0] as f32, center[1] as f32, radius_m as f32)
}

/// A lane's centreline, extended 3 m into the ring at its ring end so that the asphalt of
/// entries and exits joins the ring's.
fn reaching_the_ring(lane: &super::Lane) -> Vec<[f64; 2]> {
    let mut points = lane.centerline_m.clone();
    let extend = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
        let length = dx.hypot(dy).max(1e-9);
        [a[0] + 3.0 * dx / length, a[1] + 3.0 * dy / length]
    };
    match lane.kind {
        LaneKind::Entry if points.len() >= 2 => {
            let n = points.len();
            points.push(extend(points[n - 1], points[n - 2]));
        }
        LaneKind::Exit if points.len() >= 2 => {
            points.insert(0, extend(points[0], points[1]));
        }
        _ => {}
    }
    points
}

/// Renders the site's background image and returns it as PNG bytes.
pub fn render_background_png(site: &Site) -> Result<Vec<u8>, SiteError> {
    let render_error = |message: String| SiteError::Render {
        site: site.name.clone(),
        message,
    };
    let image = site.image;
    let mut pixmap = Pixmap::new(image.width_px, image.height_px).ok_or_else(|| {
        render_error(format!(
            "invalid size {}x{}",
            image.width_px, image.height_px
        ))
    })?;
    pixmap.fill(Color::from_rgba8(GRASS[0], GRASS[1], GRASS[2], 255));
    let scale = (1.0 / image.meters_per_px()) as f32;
    let to_px = Transform::from_row(scale, 0.0, 0.0, -scale, 0.0, 0.0);
    let ring = &site.ring;
    let lanes: Vec<_> = site
        .lanes
        .iter()
        .filter_map(|lane| polyline(&reaching_the_ring(lane)).map(|p| (lane, p)))
        .collect();

    // Footways: from each crossing's kerbs outwards along its arm.
    for crossing in &site.crossings {
        let Some(arm) = site.arms.iter().find(|a| a.name == crossing.arm) else {
            continue;
        };
        let (dx, dy) = (
            arm.axis_deg.to_radians().cos(),
            arm.axis_deg.to_radians().sin(),
        );
        for kerb in [crossing.from_m, crossing.to_m] {
            let far = [kerb[0] + 150.0 * dx, kerb[1] + 150.0 * dy];
            if let Some(path) = polyline(&[kerb, far]) {
                pixmap.stroke_path(&path, &paint(FOOTWAY), &stroke(2.2), to_px, None);
            }
        }
        if let Some(path) = polyline(&[crossing.from_m, crossing.to_m]) {
            pixmap.stroke_path(&path, &paint(FOOTWAY), &stroke(3.4), to_px, None);
        }
    }
    // Verges and kerbs: a light band around every carriageway.
    for (lane, path) in &lanes {
        pixmap.stroke_path(
            path,
            &paint(VERGE),
            &stroke(lane.width_m + 2.4),
            to_px,
            None,
        );
    }
    if let Some(outer) = circle(ring.center_m, ring.outer_radius_m() + 1.2) {
        pixmap.fill_path(&outer, &paint(VERGE), FillRule::Winding, to_px, None);
    }
    // Lane edges in paint, then asphalt inside them, so each lane keeps a thin edge line.
    for (lane, path) in &lanes {
        pixmap.stroke_path(
            path,
            &paint(PAINT),
            &stroke(lane.width_m + 0.3),
            to_px,
            None,
        );
    }
    if let Some(outer) = circle(ring.center_m, ring.outer_radius_m() + 0.15) {
        pixmap.fill_path(&outer, &paint(PAINT), FillRule::Winding, to_px, None);
    }
    for (lane, path) in &lanes {
        pixmap.stroke_path(path, &paint(ASPHALT), &stroke(lane.width_m), to_px, None);
    }
    if let Some(outer) = circle(ring.center_m, ring.outer_radius_m()) {
        pixmap.fill_path(&outer, &paint(ASPHALT), FillRule::Winding, to_px, None);
    }
    // Central island: apron, then planted island.
    if let Some(apron) = circle(ring.center_m, ring.inner_radius_m) {
        pixmap.fill_path(&apron, &paint(APRON), FillRule::Winding, to_px, None);
    }
    if let Some(island) = circle(ring.center_m, ring.inner_radius_m - 2.0) {
        pixmap.fill_path(&island, &paint(ISLAND), FillRule::Winding, to_px, None);
    }
    // Dashed line between the two circulating lanes.
    let dashed = |width_m: f64, on_m: f32, off_m: f32| Stroke {
        dash: StrokeDash::new(vec![on_m, off_m], 0.0),
        ..stroke(width_m)
    };
    if let Some(divider) = circle(ring.center_m, ring.inner_radius_m + ring.lane_width_m) {
        pixmap.stroke_path(
            &divider,
            &paint(PAINT),
            &dashed(0.15, 3.0, 3.0),
            to_px,
            None,
        );
    }
    // Dashed line between the two entry lanes of each arm, and a yield line at each entry.
    for arm in &site.arms {
        let entry: Vec<_> = arm
            .entry_lanes
            .iter()
            .filter_map(|z| site.lane(*z, LaneKind::Entry))
            .collect();
        if let [left, right] = entry.as_slice() {
            let n = left.centerline_m.len().min(right.centerline_m.len());
            let (l, r) = (&left.centerline_m, &right.centerline_m);
            let mid: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    let (a, b) = (l[l.len() - n + i], r[r.len() - n + i]);
                    [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]
                })
                .collect();
            if let Some(path) = polyline(&mid) {
                pixmap.stroke_path(&path, &paint(PAINT), &dashed(0.15, 3.0, 6.0), to_px, None);
            }
        }
        for lane in &entry {
            let pts = &lane.centerline_m;
            let (end, before) = (pts[pts.len() - 1], pts[pts.len() - 2]);
            let (dx, dy) = (end[0] - before[0], end[1] - before[1]);
            let len = dx.hypot(dy).max(1e-9);
            let (nx, ny) = (
                -dy / len * lane.width_m / 2.0,
                dx / len * lane.width_m / 2.0,
            );
            let line = [[end[0] - nx, end[1] - ny], [end[0] + nx, end[1] + ny]];
            if let Some(path) = polyline(&line) {
                pixmap.stroke_path(&path, &paint(PAINT), &dashed(0.4, 0.5, 0.3), to_px, None);
            }
        }
    }
    // Zebra crossings: bars across the crossing line, parallel to the traffic.
    for crossing in &site.crossings {
        let (a, b) = (crossing.from_m, crossing.to_m);
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        if length < 1e-6 {
            continue;
        }
        let (ux, uy) = ((b[0] - a[0]) / length, (b[1] - a[1]) / length);
        let mut at = 2.0;
        while at <= length - 2.0 {
            let c = [a[0] + ux * at, a[1] + uy * at];
            let bar = [
                [c[0] - 1.5 * uy, c[1] + 1.5 * ux],
                [c[0] + 1.5 * uy, c[1] - 1.5 * ux],
            ];
            if let Some(path) = polyline(&bar) {
                pixmap.stroke_path(&path, &paint(PAINT), &stroke(0.5), to_px, None);
            }
            at += 1.0;
        }
    }
    encode_rgb_png(&pixmap).map_err(render_error)
}

/// Encodes an opaque pixmap as an 8-bit RGB PNG (RounD's backgrounds have no alpha).
pub(crate) fn encode_rgb_png(pixmap: &Pixmap) -> Result<Vec<u8>, String> {
    let rgb: Vec<u8> = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, pixmap.width(), pixmap.height());
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(&rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())?;
    Ok(out)
}
