//! A recording's Lanelet2 map as a Foxglove scene: one entity per line string, styled by its
//! type, with its way id in the entity's metadata.

use foxglove::schemas::{
    KeyValuePair, LinePrimitive, Point3, SceneEntity, SceneUpdate, line_primitive,
};

use std::path::{Path, PathBuf};

use super::BagError;
use super::file::McapFile;
use super::scene::{SITE_FRAME, color, timestamp};
use crate::site::lanelet2::{BoundaryStyle, Lanelet2Map, dashes};
use crate::style::{LANE_DASH_M, lane_marking};

/// The map's line strings, once at time 0 (dashed markings as dashes).
pub fn lanelet2_scene(map: &Lanelet2Map) -> SceneUpdate {
    let point = |p: [f64; 2]| Point3 {
        x: p[0],
        y: p[1],
        z: 0.015,
    };
    let entities = map
        .boundaries
        .iter()
        .map(|boundary| {
            let (rgb, alpha, width_m) = lane_marking(boundary.style);
            let (kind, points) = match boundary.style {
                BoundaryStyle::Dashed => (
                    line_primitive::Type::LineList,
                    dashes(&boundary.points_m, LANE_DASH_M.0, LANE_DASH_M.1)
                        .iter()
                        .flat_map(|dash| dash.windows(2).flatten().copied())
                        .map(point)
                        .collect(),
                ),
                _ => (
                    line_primitive::Type::LineStrip,
                    boundary.points_m.iter().copied().map(point).collect(),
                ),
            };
            SceneEntity {
                timestamp: Some(timestamp(0)),
                frame_id: SITE_FRAME.into(),
                id: format!("lanelet2/{}", boundary.way_id),
                frame_locked: true,
                metadata: vec![
                    KeyValuePair {
                        key: "way".into(),
                        value: boundary.way_id.to_string(),
                    },
                    KeyValuePair {
                        key: "style".into(),
                        value: format!("{:?}", boundary.style).to_lowercase(),
                    },
                ],
                lines: vec![LinePrimitive {
                    r#type: kind as i32,
                    pose: None,
                    thickness: width_m,
                    scale_invariant: false,
                    points,
                    color: Some(color(rgb, f64::from(alpha) / 255.0)),
                    colors: vec![],
                    indices: vec![],
                }],
                ..Default::default()
            }
        })
        .collect();
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}

/// The Lanelet2 map attached to the MCAP at `path` (rounD or another levelX dataset), as the
/// path it had in the dataset folder (`maps/lanelets/0_neuweiler/location0.osm`) and its
/// bytes, for `export` to put back; `None` where there is none, or where the name is not such
/// a path (a file roundview did not write: nothing is written outside the output folder).
pub fn dataset_map_file(path: &Path) -> Result<Option<(PathBuf, Vec<u8>)>, BagError> {
    let file = McapFile::open(path)?;
    let Some((name, osm)) = file.attachment_of_type(super::OSM_MEDIA_TYPE)? else {
        return Ok(None);
    };
    let relative = PathBuf::from(&name);
    let inside = relative.starts_with("maps")
        && relative
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)));
    Ok(inside.then_some((relative, osm)))
}
