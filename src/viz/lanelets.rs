//! The location's Lanelet2 map in a Rerun recording: its line strings, static, between the
//! background and the zones, dashed markings as dashes.

use rerun::{LineStrips2D, RecordingStream};

use super::{VizError, color, rerun_error, view_point};
use crate::site::lanelet2::{BoundaryStyle, Lanelet2Map, dashes};
use crate::style::{LANE_DASH_M, lane_marking};

/// Entity of the Lanelet2 map's line strings.
pub const LANELET2: &str = "world/lanelet2";

/// Logs the map's line strings (static).
pub fn log_lanelet2(rec: &RecordingStream, map: &Lanelet2Map) -> Result<(), VizError> {
    let mut strips: Vec<Vec<[f32; 2]>> = Vec::new();
    let mut colors = Vec::new();
    let mut radii = Vec::new();
    for boundary in &map.boundaries {
        let (rgb, alpha, width_m) = lane_marking(boundary.style);
        let pieces: Vec<Vec<[f64; 2]>> = match boundary.style {
            BoundaryStyle::Dashed => dashes(&boundary.points_m, LANE_DASH_M.0, LANE_DASH_M.1),
            _ => vec![boundary.points_m.clone()],
        };
        for piece in pieces {
            strips.push(piece.iter().map(|p| view_point(p[0], p[1])).collect());
            colors.push(color(rgb, alpha));
            radii.push(width_m as f32 / 2.0);
        }
    }
    rec.log_static(
        LANELET2,
        &LineStrips2D::new(strips)
            .with_colors(colors)
            .with_radii(radii)
            .with_draw_order(-7.0),
    )
    .map_err(rerun_error)
}
