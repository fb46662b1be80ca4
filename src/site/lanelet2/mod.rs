//! A location's Lanelet2 map (RounD v1.1's `maps/lanelets/`, and the same folder in the other
//! levelX datasets): its lane boundaries, placed in a recording's local frame for drawing.
//!
//! The file format is Lanelet2's OSM XML (fzi-forschungszentrum-informatik/Lanelet2,
//! `lanelet2_io`, and its map specification `LaneletPrimitives.md`): `<node id lat lon>`
//! points, `<way>` line strings of `<nd ref>` with `type`/`subtype` tags (`line_thin` +
//! `dashed`, `curbstone`, `virtual`, ...), and `<relation>`s tagged `type=lanelet` whose
//! `left`/`right` way members bound a lane. What roundview draws is every line string that
//! bounds a lanelet or carries a `type` tag, styled by its type and subtype.
//!
//! Where the maps lie in a dataset folder follows lxd-io 0.4.10 (`Dataset._explore_maps_dir`,
//! `_find_lanelet2_maps`): `maps/lanelet2/`, `maps/lanelets/` or `maps/lanelet/`, searched
//! recursively for `*.osm`, the location id being the trailing number of a name that starts
//! with `location` (`location0.osm`) or else its leading number (`0_Neuweiler.osm`).
//!
//! Nodes carry WGS84 latitude and longitude. Two conventions of putting local coordinates
//! into them exist, and a file does not say which it follows:
//! - geo-referenced (the levelX maps are loaded with a `UtmProjector` at the location's
//!   latitude and longitude by their users): UTM in the zone of the recording's
//!   latLocation/lonLocation, minus the recording's xUtmOrigin/yUtmOrigin, is the tracks'
//!   frame;
//! - the origin (0, 0) convention (INTERACTION's maps, omega-prime's `MapLanelet`): UTM zone 31
//!   of the point minus UTM zone 31 of (0, 0), northern hemisphere, is the local frame.
//!
//! The map is read the way that puts its nodes near the recording's local origin (the
//! recordings' own coordinates lie within a few hundred metres of it), and is left out, with
//! a message that says where it would lie, when neither does.

mod find;
mod osm;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use find::{dataset_relative, find};
use osm::{Parsed, parse};

use super::wgs84::{Georeference, northern_utm};

/// Where a map's nodes may lie, in m from the recording's local origin, to be drawn.
const MAX_DISTANCE_M: f64 = 2_000.0;

/// Errors of reading a Lanelet2 map.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{}", path.display())]
    Io {
        /// The map file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not well-formed OSM XML, or an element lacks what the format requires.
    #[error("{file}, line {line}: {message}")]
    Format {
        /// The map file's name.
        file: String,
        /// The line (from 1) where the problem was found.
        line: usize,
        /// What is wrong, and what was expected.
        message: String,
    },
    /// The map parses but cannot be placed in the recording's frame.
    #[error("{file}: {message}")]
    Placement {
        /// The map file's name.
        file: String,
        /// Why not.
        message: String,
    },
}

/// How the nodes' latitudes and longitudes were read (see the module's documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// UTM in the recording's zone minus its UTM origin.
    Georeferenced,
    /// UTM zone 31 minus that of (0, 0).
    OriginZero,
}

impl Reading {
    /// A short description, for notes and metadata.
    pub fn describe(self) -> &'static str {
        match self {
            Reading::Georeferenced => "geo-referenced (UTM minus the recording's UTM origin)",
            Reading::OriginZero => "local coordinates about latitude and longitude (0, 0)",
        }
    }
}

/// How a lane boundary is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundaryStyle {
    /// A solid lane marking (`line_thin`/`line_thick` `solid`, `stop_line`, ...).
    Solid,
    /// A dashed lane marking (subtype `dashed`, `dashed_solid`, `solid_dashed`).
    Dashed,
    /// The edge of the road: a kerb, a road border, a guard rail, a wall or a fence.
    Edge,
    /// A boundary with no marking (`virtual`), or of a type roundview does not know.
    Virtual,
}

impl BoundaryStyle {
    fn of(kind: Option<&str>, subtype: Option<&str>) -> BoundaryStyle {
        match (kind, subtype) {
            (Some("curbstone" | "road_border" | "guard_rail" | "wall" | "fence"), _) => {
                BoundaryStyle::Edge
            }
            (Some("virtual") | None, _) => BoundaryStyle::Virtual,
            (_, Some(s)) if s.contains("dashed") => BoundaryStyle::Dashed,
            (Some("line_thin" | "line_thick" | "stop_line" | "zebra_marking"), _) => {
                BoundaryStyle::Solid
            }
            _ => BoundaryStyle::Virtual,
        }
    }
}

/// One line string of the map, in the recording's local frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Boundary {
    /// The way's id in the file.
    pub way_id: i64,
    /// How it is drawn.
    pub style: BoundaryStyle,
    /// Its points, m.
    pub points_m: Vec<[f64; 2]>,
}

/// A location's Lanelet2 map, as read for one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Lanelet2Map {
    /// The file's name: its path from the dataset folder on when it was found in one
    /// (`maps/lanelets/0_neuweiler/location0.osm`), which `export` restores.
    pub file_name: String,
    /// The file as it was read (attached to the MCAP unchanged).
    pub osm: Vec<u8>,
    /// How its coordinates were read.
    pub reading: Reading,
    /// The lanelets (`type=lanelet` relations) in the file.
    pub lanelets: usize,
    /// The line strings drawn.
    pub boundaries: Vec<Boundary>,
}

impl Lanelet2Map {
    /// Reads the map at `path` for a recording georeferenced by `georeference`.
    pub fn load(path: &Path, georeference: &Georeference) -> Result<Lanelet2Map, MapError> {
        let osm = std::fs::read(path).map_err(|source| MapError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        Lanelet2Map::from_osm(name, osm, georeference)
    }

    /// Reads a map from its bytes (`file_name` names it in errors).
    pub fn from_osm(
        file_name: String,
        osm: Vec<u8>,
        georeference: &Georeference,
    ) -> Result<Lanelet2Map, MapError> {
        let parsed = parse(&file_name, &osm)?;
        let (reading, points) = place(&file_name, &parsed, georeference)?;
        let mut referenced: Vec<i64> = parsed
            .lanelets
            .iter()
            .flat_map(|l| [l.left, l.right])
            .collect();
        referenced.sort_unstable();
        let mut boundaries = Vec::new();
        for way in &parsed.ways {
            let bounds_lanelet = referenced.binary_search(&way.id).is_ok();
            if way.nodes.len() < 2 || !(bounds_lanelet || way.kind.is_some()) {
                continue;
            }
            let mut points_m = Vec::with_capacity(way.nodes.len());
            for node in &way.nodes {
                let Some(point) = points.get(node) else {
                    return Err(MapError::Format {
                        file: file_name,
                        line: way.line,
                        message: format!(
                            "way {} refers to node {node}, which the file does not define",
                            way.id
                        ),
                    });
                };
                points_m.push(*point);
            }
            boundaries.push(Boundary {
                way_id: way.id,
                style: BoundaryStyle::of(way.kind.as_deref(), way.subtype.as_deref()),
                points_m,
            });
        }
        Ok(Lanelet2Map {
            file_name,
            osm,
            reading,
            lanelets: parsed.lanelets.len(),
            boundaries,
        })
    }

    /// One line describing the map, for `convert`'s and `inspect`'s notes.
    pub fn summary(&self) -> String {
        let plural = |n: usize, one: &str, many: &str| match n {
            1 => format!("1 {one}"),
            n => format!("{n} {many}"),
        };
        format!(
            "Lanelet2 map {}: {}, {}, read as {}",
            self.file_name,
            plural(self.lanelets, "lanelet", "lanelets"),
            plural(self.boundaries.len(), "line string", "line strings"),
            self.reading.describe()
        )
    }
}

/// The dashes of a dashed line: polylines `dash_m` long along it, one every
/// `dash_m + gap_m`, from its first point; a dash follows the line round its vertices.
pub fn dashes(points: &[[f64; 2]], dash_m: f64, gap_m: f64) -> Vec<Vec<[f64; 2]>> {
    let period = dash_m + gap_m;
    let mut out = Vec::new();
    let mut current: Vec<[f64; 2]> = Vec::new();
    // Distance along the line at the start of the segment, and the dash being looked at.
    let (mut along, mut k) = (0.0, 0.0);
    for pair in points.windows(2) {
        let ([x0, y0], [x1, y1]) = (pair[0], pair[1]);
        let length = (x1 - x0).hypot(y1 - y0);
        if length <= 0.0 {
            continue;
        }
        let end = along + length;
        let at = |s: f64| {
            let t = (s - along) / length;
            [x0 + t * (x1 - x0), y0 + t * (y1 - y0)]
        };
        let mut s = along;
        loop {
            let start = k * period;
            let dash_end = start + dash_m;
            s = s.max(start);
            if s >= end {
                break;
            }
            if s >= dash_end {
                k += 1.0;
                continue;
            }
            if current.is_empty() {
                current.push(at(s));
            }
            if dash_end > end {
                current.push(at(end));
                break;
            }
            current.push(at(dash_end));
            out.push(std::mem::take(&mut current));
            s = dash_end;
        }
        along = end;
    }
    if current.len() >= 2 {
        out.push(current);
    }
    out
}

/// Every node in the recording's local frame, read the first way that puts them near its
/// origin.
fn place(
    file: &str,
    parsed: &Parsed,
    georeference: &Georeference,
) -> Result<(Reading, HashMap<i64, [f64; 2]>), MapError> {
    if parsed.nodes.is_empty() {
        return Err(MapError::Placement {
            file: file.to_string(),
            message: "no nodes: nothing to draw".into(),
        });
    }
    let zone = utm::lat_lon_to_zone_number(georeference.lat_deg, georeference.lon_deg);
    let zero = northern_utm(0.0, 0.0, 31);
    let project = |reading: Reading, lat: f64, lon: f64| match reading {
        Reading::Georeferenced => {
            let [e, n] = northern_utm(lat, lon, zone);
            [
                e - georeference.x_utm_origin_m,
                n - georeference.y_utm_origin_m,
            ]
        }
        Reading::OriginZero => {
            let [e, n] = northern_utm(lat, lon, 31);
            [e - zero[0], n - zero[1]]
        }
    };
    let mut distances = Vec::new();
    for reading in [Reading::Georeferenced, Reading::OriginZero] {
        let points: HashMap<i64, [f64; 2]> = parsed
            .nodes
            .iter()
            .map(|(&id, &(lat, lon))| (id, project(reading, lat, lon)))
            .collect();
        let farthest = points
            .values()
            .map(|p| p[0].hypot(p[1]))
            .fold(0.0, f64::max);
        if farthest <= MAX_DISTANCE_M {
            return Ok((reading, points));
        }
        let nearest = points
            .values()
            .map(|p| p[0].hypot(p[1]))
            .fold(f64::INFINITY, f64::min);
        distances.push(nearest);
    }
    Err(MapError::Placement {
        file: file.to_string(),
        message: format!(
            "its nodes lie {:.1} km from the recording's origin read as geo-referenced \
             (UTM zone {zone} minus xUtmOrigin/yUtmOrigin) and {:.1} km read about (0, 0); \
             within {:.0} km was expected: not this location's map?",
            distances[0] / 1e3,
            distances[1] / 1e3,
            MAX_DISTANCE_M / 1e3
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Neuweiler's recordingMeta georeference (as `synth` writes it).
    fn neuweiler() -> Georeference {
        crate::site::Site::neuweiler().georeference()
    }

    /// An OSM file with the given ways (id, type, subtype, local points) and lanelets (id,
    /// left way, right way), its nodes geo-referenced like a levelX map.
    fn osm(ways: &[(i64, &str, &str, Vec<[f64; 2]>)], lanelets: &[(i64, i64, i64)]) -> String {
        let g = neuweiler();
        let mut nodes = String::new();
        let mut body = String::new();
        let mut next = 1000;
        for (id, kind, subtype, points) in ways {
            body.push_str(&format!(
                "  <way id=\"{id}\" visible=\"true\" version=\"1\">\n"
            ));
            for [x, y] in points {
                let (lat, lon) = g.to_wgs84([*x, *y]);
                nodes.push_str(&format!(
                    "  <node id=\"{next}\" visible=\"true\" version=\"1\" lat=\"{lat:.11}\" lon=\"{lon:.11}\"/>\n"
                ));
                body.push_str(&format!("    <nd ref=\"{next}\"/>\n"));
                next += 1;
            }
            body.push_str(&format!(
                "    <tag k=\"type\" v=\"{kind}\"/>\n    <tag k=\"subtype\" v=\"{subtype}\"/>\n  </way>\n"
            ));
        }
        for (id, left, right) in lanelets {
            body.push_str(&format!(
                "  <relation id=\"{id}\">\n    <member type=\"way\" role=\"left\" ref=\"{left}\"/>\n    \
                 <member type=\"way\" role=\"right\" ref=\"{right}\"/>\n    \
                 <tag k=\"type\" v=\"lanelet\"/>\n    <tag k=\"subtype\" v=\"road\"/>\n  </relation>\n"
            ));
        }
        format!(
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<osm version=\"0.6\" generator=\"hand\">\n{nodes}{body}</osm>\n"
        )
    }

    fn two_lanes() -> String {
        osm(
            &[
                (1, "line_thin", "solid", vec![[10.0, -20.0], [60.0, -20.0]]),
                (2, "line_thin", "dashed", vec![[10.0, -23.5], [60.0, -23.5]]),
                (
                    3,
                    "curbstone",
                    "high",
                    vec![[10.0, -27.0], [35.0, -27.5], [60.0, -27.0]],
                ),
                (4, "virtual", "", vec![[60.0, -20.0], [60.0, -27.0]]),
            ],
            &[(10, 1, 2), (11, 2, 3)],
        )
    }

    #[test]
    fn a_geo_referenced_map_lands_on_the_local_frame() {
        let map = Lanelet2Map::from_osm(
            "location0.osm".into(),
            two_lanes().into_bytes(),
            &neuweiler(),
        )
        .unwrap();
        assert_eq!(map.reading, Reading::Georeferenced);
        assert_eq!(map.lanelets, 2);
        let styles: Vec<BoundaryStyle> = map.boundaries.iter().map(|b| b.style).collect();
        assert_eq!(
            styles,
            [
                BoundaryStyle::Solid,
                BoundaryStyle::Dashed,
                BoundaryStyle::Edge,
                BoundaryStyle::Virtual
            ]
        );
        let kerb = &map.boundaries[2];
        assert_eq!(kerb.way_id, 3);
        for (got, want) in kerb
            .points_m
            .iter()
            .zip([[10.0, -27.0], [35.0, -27.5], [60.0, -27.0]])
        {
            assert!(
                (got[0] - want[0]).abs() < 1e-3 && (got[1] - want[1]).abs() < 1e-3,
                "{got:?}"
            );
        }
        assert!(
            map.summary().contains("2 lanelets, 4 line strings"),
            "{}",
            map.summary()
        );
    }

    #[test]
    fn a_map_about_latitude_and_longitude_zero_is_read_as_local() {
        let [e0, n0] = northern_utm(0.0, 0.0, 31);
        // The origin (0, 0) reading is the geo-referenced one about (0, 0) in zone 31.
        let about_zero = Georeference {
            lat_deg: 1e-9,
            lon_deg: 1e-9,
            x_utm_origin_m: e0,
            y_utm_origin_m: n0,
        };
        let node = |id: i64, x: f64, y: f64| {
            let (lat, lon) = about_zero.to_wgs84([x, y]);
            format!("<node id=\"{id}\" lat=\"{lat:.12}\" lon=\"{lon:.12}\"/>")
        };
        let text = format!(
            "<osm>{}{}<way id=\"5\"><nd ref=\"1\"/><nd ref=\"2\"/><tag k=\"type\" v=\"line_thick\"/>\
             <tag k=\"subtype\" v=\"solid\"/></way></osm>",
            node(1, 12.0, 40.0),
            node(2, 80.0, 45.0)
        );
        let map = Lanelet2Map::from_osm("x.osm".into(), text.into_bytes(), &neuweiler()).unwrap();
        assert_eq!(map.reading, Reading::OriginZero);
        let p = &map.boundaries[0].points_m;
        assert!(
            (p[0][0] - 12.0).abs() < 1e-3 && (p[1][1] - 45.0).abs() < 1e-3,
            "{p:?}"
        );
    }

    #[test]
    fn other_writers_spellings_read_the_same() {
        // JOSM's and other editors' spellings: a byte-order mark, CRLF, single quotes,
        // attributes in another order, negative ids of objects not yet uploaded, `action`
        // attributes, comments, <bounds>, escaped text in tags, members of other kinds.
        let g = neuweiler();
        let node = |id: i64, x: f64, y: f64| {
            let (lat, lon) = g.to_wgs84([x, y]);
            format!(
                "  <node action='modify' lon='{lon:.11}' id='{id}' lat='{lat:.11}' visible='true'>\r\n    <tag k='ele' v='0'/>\r\n  </node>\r\n"
            )
        };
        let text = format!(
            "{BOM}<?xml version='1.0' encoding='UTF-8'?>\r\n<!-- drawn by hand -->\r\n\
             <osm version='0.6' upload='false' generator='JOSM'>\r\n  <bounds minlat='50' minlon='6' maxlat='51' maxlon='7'/>\r\n\
             {}{}{}\
             <way action='modify' id='-5'>\r\n<nd ref='-1'/><nd ref='-2'/>\r\n<tag v='line_thin' k='type'/>\
             <tag k='subtype' v='dashed'/><tag k='name' v='A &amp; B &#x27;lane&#x27;'/></way>\r\n\
             <way id='-6'><nd ref='-2'/><nd ref='-3'/><tag k='type' v='road_border'/></way>\r\n\
             <relation id='-7'><member role='regulatory_element' type='relation' ref='99'/>\
             <member ref='-5' type='way' role='left'/><member type='way' role='right' ref='-6'/>\
             <member type='node' role='left' ref='-1'/><tag k='type' v='lanelet'/></relation>\r\n</osm>\r\n",
            node(-1, 10.0, -20.0),
            node(-2, 40.0, -20.0),
            node(-3, 40.0, -50.0),
            BOM = '\u{feff}',
        );
        let map = Lanelet2Map::from_osm("josm.osm".into(), text.into_bytes(), &g).unwrap();
        assert_eq!(map.lanelets, 1);
        assert_eq!(map.reading, Reading::Georeferenced);
        let got: Vec<(i64, BoundaryStyle, usize)> = map
            .boundaries
            .iter()
            .map(|b| (b.way_id, b.style, b.points_m.len()))
            .collect();
        assert_eq!(
            got,
            [(-5, BoundaryStyle::Dashed, 2), (-6, BoundaryStyle::Edge, 2)]
        );
        let end = map.boundaries[1].points_m[1];
        assert!(
            (end[0] - 40.0).abs() < 1e-3 && (end[1] + 50.0).abs() < 1e-3,
            "{end:?}"
        );
    }

    #[test]
    fn a_map_of_another_place_is_refused_with_its_distance() {
        let text = "<osm><node id=\"1\" lat=\"52.5\" lon=\"13.4\"/><node id=\"2\" lat=\"52.5001\" \
                    lon=\"13.4\"/><way id=\"3\"><nd ref=\"1\"/><nd ref=\"2\"/>\
                    <tag k=\"type\" v=\"line_thin\"/></way></osm>";
        let err =
            Lanelet2Map::from_osm("berlin.osm".into(), text.into(), &neuweiler()).unwrap_err();
        let message = err.to_string();
        assert!(matches!(err, MapError::Placement { .. }), "{message}");
        assert!(
            message.starts_with("berlin.osm: its nodes lie") && message.contains(" km "),
            "{message}"
        );
    }

    #[test]
    fn bad_files_name_the_line_and_what_was_expected() {
        let cases = [
            (
                "<osm>\n<node id=\"1\" lat=\"48.0\" lon=\"9.0\">\n</way></osm>",
                3,
                "well-formed",
            ),
            (
                "<osm>\n<node id=\"x\" lat=\"48\" lon=\"9\"/></osm>",
                2,
                "not an integer id",
            ),
            (
                "<osm>\n\n<node id=\"1\" lon=\"9\"/></osm>",
                3,
                "lacks its lat attribute",
            ),
            (
                "<osm><node id=\"1\" lat=\"95\" lon=\"9\"/></osm>",
                1,
                "not a WGS84 position",
            ),
            (
                "<osm>\n<relation id=\"7\">\n<member type=\"way\" role=\"left\" ref=\"1\"/>\n\
                 <tag k=\"type\" v=\"lanelet\"/></relation></osm>",
                2,
                "lanelet 7 lacks its left or right",
            ),
            (
                "<gpx><node id=\"1\" lat=\"48\" lon=\"9\"/></gpx>",
                1,
                "no <osm> element",
            ),
        ];
        for (text, line, expected) in cases {
            let err = Lanelet2Map::from_osm("m.osm".into(), text.into(), &neuweiler()).unwrap_err();
            let message = err.to_string();
            assert!(
                message.starts_with(&format!("m.osm, line {line}: ")) && message.contains(expected),
                "{text:?}: {message}"
            );
        }
        let missing = two_lanes().replace("<nd ref=\"1003\"/>", "<nd ref=\"99\"/>");
        let err = Lanelet2Map::from_osm("m.osm".into(), missing.into(), &neuweiler()).unwrap_err();
        assert!(
            err.to_string()
                .contains("refers to node 99, which the file does not define"),
            "{err}"
        );
    }

    #[test]
    fn dashes_follow_the_line_round_its_vertices() {
        let got = dashes(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]], 3.0, 6.0);
        let want = [
            vec![[0.0, 0.0], [3.0, 0.0]],
            vec![[9.0, 0.0], [10.0, 0.0], [10.0, 2.0]],
            vec![[10.0, 8.0], [10.0, 10.0]],
        ];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for (g, w) in got.iter().zip(want) {
            assert_eq!(g.len(), w.len(), "{got:?}");
            for (p, q) in g.iter().zip(w) {
                assert!(
                    (p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9,
                    "{got:?}"
                );
            }
        }
        assert!(dashes(&[[0.0, 0.0], [0.0, 0.0]], 3.0, 6.0).is_empty());
    }
}
