//! A roundabout's geometry as data (`assets/sites/*.toml`): the ring, the arms, lane
//! centrelines, the method's zones as polygons, the lane reference points and the location
//! classes; zone lookup for a point, and the rendered background image.

pub mod lanelet2;
mod lookup;
mod outline;
mod render;
pub mod wgs84;

use std::path::{Path, PathBuf};

use geo::{Coord, LineString, Polygon};
use serde::Deserialize;

pub use lookup::ZoneIndex;
pub use outline::Outline;
pub(crate) use render::encode_rgb_png;
pub use render::render_background_png;

/// The Neuweiler site file, embedded so that the binary works from any folder.
pub const NEUWEILER_TOML: &str = include_str!("../../assets/sites/neuweiler.toml");

/// A zone id of the method (1..15 lanes, 101..118 ring sectors, 200 other).
pub type ZoneId = u16;

/// Errors of loading a site file.
#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    /// The file could not be read.
    #[error("{}", path.display())]
    Io {
        /// The site file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML of the site schema.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The site file.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// The file parses but its content is inconsistent.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The site file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The background image could not be rendered.
    #[error("cannot render the background of site {site}: {message}")]
    Render {
        /// The site's name.
        site: String,
        /// What failed.
        message: String,
    },
}

/// The background image's size and scale, as RounD's recordings use them.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct ImageSpec {
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// Metres per pixel of the full-resolution orthophoto.
    pub ortho_px_to_meter: f64,
    /// Downscale factor of the background image against the orthophoto (10 in RounD).
    pub downscale: f64,
}

impl ImageSpec {
    /// Metres per pixel of the background image.
    pub fn meters_per_px(&self) -> f64 {
        self.ortho_px_to_meter * self.downscale
    }

    /// Pixel coordinates (column, row) of a local metric point.
    pub fn px_from_local(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        (x_m / self.meters_per_px(), -y_m / self.meters_per_px())
    }

    /// Whether a local metric point lies inside the image.
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        let (px, py) = self.px_from_local(x_m, y_m);
        px >= 0.0 && py >= 0.0 && px < f64::from(self.width_px) && py < f64::from(self.height_px)
    }
}

/// The circulating carriageway.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Ring {
    /// Centre in local m.
    pub center_m: [f64; 2],
    /// Radius of the inner edge (the central island's edge) in m.
    pub inner_radius_m: f64,
    /// Width of each of the two circulating lanes in m.
    pub lane_width_m: f64,
    /// Zone id base of the outer lane's sectors (zone = base + sector).
    pub outer_lane_zone_base: ZoneId,
    /// Zone id base of the inner lane's sectors.
    pub inner_lane_zone_base: ZoneId,
    /// Counter-clockwise start angle of sectors 1..8 in degrees.
    pub sector_start_deg: [f64; 8],
}

impl Ring {
    /// Radius of the outer edge in m.
    pub fn outer_radius_m(&self) -> f64 {
        self.inner_radius_m + 2.0 * self.lane_width_m
    }

    /// Radius of a circulating lane's centreline (`inner` = the lane next to the island).
    pub fn lane_radius_m(&self, inner: bool) -> f64 {
        let offset = if inner { 0.5 } else { 1.5 };
        self.inner_radius_m + offset * self.lane_width_m
    }

    /// Polar coordinates (radius m, angle deg in [0, 360)) of a point around the centre.
    pub fn polar(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (dx, dy) = (x_m - self.center_m[0], y_m - self.center_m[1]);
        (dx.hypot(dy), dy.atan2(dx).to_degrees().rem_euclid(360.0))
    }

    /// The point at a radius and angle around the centre.
    pub fn point_at(&self, radius_m: f64, angle_deg: f64) -> [f64; 2] {
        let a = angle_deg.to_radians();
        [
            self.center_m[0] + radius_m * a.cos(),
            self.center_m[1] + radius_m * a.sin(),
        ]
    }

    /// The sector (1..8) that holds an angle.
    pub fn sector_at(&self, angle_deg: f64) -> u8 {
        let angle = angle_deg.rem_euclid(360.0);
        for k in 0..8 {
            let start = self.sector_start_deg[k];
            let end = self.sector_start_deg[(k + 1) % 8];
            let span = (end - start).rem_euclid(360.0);
            if (angle - start).rem_euclid(360.0) < span {
                return k as u8 + 1;
            }
        }
        1
    }
}

/// One arm of the roundabout.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Arm {
    /// Name (S, E, N, W).
    pub name: String,
    /// Outward direction of the arm in degrees.
    pub axis_deg: f64,
    /// Zone id of its exit lane.
    pub exit_lane: ZoneId,
    /// Zone ids of its entry lanes, left (next to the splitter island) first.
    pub entry_lanes: Vec<ZoneId>,
    /// The ring sector its exit leaves from.
    pub exit_sector: u8,
    /// The ring sector its entry feeds.
    pub entry_sector: u8,
}

/// What a lane is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LaneKind {
    /// Leads into the ring.
    Entry,
    /// Leads out of the ring.
    Exit,
    /// A right-turn bypass outside the ring.
    Bypass,
}

/// A lane's centreline in the direction of travel.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Lane {
    /// The zone id of the lane.
    pub zone: ZoneId,
    /// Entry, exit or bypass.
    pub kind: LaneKind,
    /// The arm the lane belongs to (for a bypass: the arm it starts on).
    pub arm: String,
    /// For a bypass, the arm it leads to.
    #[serde(default)]
    pub to_arm: Option<String>,
    /// Lane width in m.
    pub width_m: f64,
    /// Centreline points in local m, in the direction of travel.
    pub centerline_m: Vec<[f64; 2]>,
}

/// The point of an entry or exit lane where the method trims tracks.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct ReferencePoint {
    /// The lane's zone id.
    pub lane: ZoneId,
    /// The point in local m.
    pub point_m: [f64; 2],
}

/// A zebra crossing over an arm, from kerb to kerb.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Crossing {
    /// The arm it crosses.
    pub arm: String,
    /// One kerb in local m.
    pub from_m: [f64; 2],
    /// The other kerb in local m.
    pub to_m: [f64; 2],
}

/// One of the method's 8 location classes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct LocationClass {
    /// The class, 1..8.
    pub class: u8,
    /// The zones that make it up.
    pub zones: Vec<ZoneId>,
}

/// What kind of area a zone is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZoneKind {
    /// An entry lane.
    Entry,
    /// An exit lane.
    Exit,
    /// A right-turn bypass.
    Bypass,
    /// A sector of a circulating lane.
    Ring,
    /// An area that is not relevant to the method.
    Other,
}

#[derive(Debug, Deserialize)]
struct ZoneFile {
    id: ZoneId,
    kind: ZoneKind,
    polygon_m: Vec<[f64; 2]>,
}

#[derive(Debug, Deserialize)]
struct SiteFile {
    name: String,
    location_id: u32,
    speed_limit_mps: f64,
    lat_location_deg: f64,
    lon_location_deg: f64,
    x_utm_origin_m: f64,
    y_utm_origin_m: f64,
    image: ImageSpec,
    ring: Ring,
    arms: Vec<Arm>,
    lanes: Vec<Lane>,
    reference_points: Vec<ReferencePoint>,
    #[serde(default)]
    crossings: Vec<Crossing>,
    location_classes: Vec<LocationClass>,
    zones: Vec<ZoneFile>,
}

/// A zone: an id of the method and its polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// The method's zone id.
    pub id: ZoneId,
    /// What kind of area it is.
    pub kind: ZoneKind,
    /// The polygon in local m.
    pub polygon: Polygon<f64>,
}

/// A roundabout site, loaded and checked.
#[derive(Debug, Clone)]
pub struct Site {
    /// Name of the site.
    pub name: String,
    /// RounD location id.
    pub location_id: u32,
    /// Speed limit in m/s.
    pub speed_limit_mps: f64,
    /// Latitude of the site in degrees.
    pub lat_location_deg: f64,
    /// Longitude of the site in degrees.
    pub lon_location_deg: f64,
    /// UTM easting of the local origin in m.
    pub x_utm_origin_m: f64,
    /// UTM northing of the local origin in m.
    pub y_utm_origin_m: f64,
    /// The background image's size and scale.
    pub image: ImageSpec,
    /// The ring.
    pub ring: Ring,
    /// The arms in counter-clockwise order.
    pub arms: Vec<Arm>,
    /// Lane centrelines.
    pub lanes: Vec<Lane>,
    /// Reference points of entry and exit lanes.
    pub reference_points: Vec<ReferencePoint>,
    /// Zebra crossings.
    pub crossings: Vec<Crossing>,
    /// The 8 location classes.
    pub location_classes: Vec<LocationClass>,
    /// Zones in lookup order.
    pub zones: Vec<Zone>,
    /// The site file's text, kept to embed it in outputs.
    pub source_toml: String,
    index: ZoneIndex,
}

impl Site {
    /// Where the site's recordings' local frame lies on the earth (its recordingMeta
    /// latitude, longitude and UTM origin).
    pub fn georeference(&self) -> wgs84::Georeference {
        wgs84::Georeference {
            lat_deg: self.lat_location_deg,
            lon_deg: self.lon_location_deg,
            x_utm_origin_m: self.x_utm_origin_m,
            y_utm_origin_m: self.y_utm_origin_m,
        }
    }

    /// The embedded Neuweiler site.
    pub fn neuweiler() -> Site {
        // The embedded file is checked by the unit tests; failing here is a build defect.
        Site::from_toml(NEUWEILER_TOML, Path::new("assets/sites/neuweiler.toml"))
            .unwrap_or_else(|e| panic!("the embedded Neuweiler site is invalid: {e}"))
    }

    /// The embedded site of a location, where roundview has one: Neuweiler (RounD's location
    /// 0). RounD's Kackertstrasse (1) and Thiergarten (2) have none: their recordings are read,
    /// converted and summarised without zones.
    pub fn embedded(location_id: u32) -> Option<Site> {
        let neuweiler = Site::neuweiler();
        (neuweiler.location_id == location_id).then_some(neuweiler)
    }

    /// The site of `location_id`: `chosen` (a site file the user passed) when it is at that
    /// location, else the embedded one, if any.
    pub fn for_location(location_id: u32, chosen: Option<&Site>) -> Option<Site> {
        match chosen {
            Some(site) if site.location_id == location_id => Some(site.clone()),
            _ => Site::embedded(location_id),
        }
    }

    /// Loads a site file.
    pub fn load(path: &Path) -> Result<Site, SiteError> {
        let text = std::fs::read_to_string(path).map_err(|source| SiteError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Site::from_toml(&text, path)
    }

    /// Parses and checks a site file's text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Site, SiteError> {
        let file: SiteFile = toml::from_str(text).map_err(|e| SiteError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |message: String| SiteError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let mut zones = Vec::with_capacity(file.zones.len());
        for zone in file.zones {
            if zone.polygon_m.len() < 3 {
                return Err(invalid(format!(
                    "zone {}: a polygon needs at least 3 points, found {}",
                    zone.id,
                    zone.polygon_m.len()
                )));
            }
            let ring: Vec<Coord<f64>> = zone
                .polygon_m
                .iter()
                .map(|p| Coord { x: p[0], y: p[1] })
                .collect();
            zones.push(Zone {
                id: zone.id,
                kind: zone.kind,
                polygon: Polygon::new(LineString::new(ring), vec![]),
            });
        }
        let has_zone = |id: ZoneId| zones.iter().any(|z| z.id == id);
        for arm in &file.arms {
            for lane in arm.entry_lanes.iter().chain([&arm.exit_lane]) {
                if !has_zone(*lane) {
                    return Err(invalid(format!(
                        "arm {}: lane {lane} has no zone",
                        arm.name
                    )));
                }
            }
        }
        for point in &file.reference_points {
            if !has_zone(point.lane) {
                return Err(invalid(format!(
                    "reference point of lane {}: no such zone",
                    point.lane
                )));
            }
        }
        for class in &file.location_classes {
            if let Some(zone) = class.zones.iter().find(|z| !has_zone(**z)) {
                return Err(invalid(format!(
                    "location class {}: zone {zone} does not exist",
                    class.class
                )));
            }
        }
        for crossing in &file.crossings {
            if !file.arms.iter().any(|a| a.name == crossing.arm) {
                return Err(invalid(format!(
                    "crossing over arm {}: no such arm",
                    crossing.arm
                )));
            }
        }
        for lane in &file.lanes {
            if lane.centerline_m.len() < 2 {
                return Err(invalid(format!(
                    "lane {}: a centreline needs at least 2 points",
                    lane.zone
                )));
            }
        }
        let index = ZoneIndex::new(&zones);
        Ok(Site {
            name: file.name,
            location_id: file.location_id,
            speed_limit_mps: file.speed_limit_mps,
            lat_location_deg: file.lat_location_deg,
            lon_location_deg: file.lon_location_deg,
            x_utm_origin_m: file.x_utm_origin_m,
            y_utm_origin_m: file.y_utm_origin_m,
            image: file.image,
            ring: file.ring,
            arms: file.arms,
            lanes: file.lanes,
            reference_points: file.reference_points,
            crossings: file.crossings,
            location_classes: file.location_classes,
            zones,
            source_toml: text.to_string(),
            index,
        })
    }

    /// The zone that holds a point (the first in lookup order), if any.
    pub fn zone_at(&self, x_m: f64, y_m: f64) -> Option<ZoneId> {
        self.index.zone_at(&self.zones, x_m, y_m)
    }

    /// The kind of a zone id.
    pub fn zone_kind(&self, id: ZoneId) -> Option<ZoneKind> {
        self.zones.iter().find(|z| z.id == id).map(|z| z.kind)
    }

    /// The location class (1..8) of a zone, if it belongs to one.
    pub fn location_class(&self, zone: ZoneId) -> Option<u8> {
        self.location_classes
            .iter()
            .find(|c| c.zones.contains(&zone))
            .map(|c| c.class)
    }

    /// Whether a zone is a ring sector at an exit: its location class holds an exit lane, so
    /// a vehicle in it either leaves there or goes on round (where routes part).
    pub fn is_exit_sector(&self, zone: ZoneId) -> bool {
        self.zone_kind(zone) == Some(ZoneKind::Ring)
            && self.location_classes.iter().any(|c| {
                c.zones.contains(&zone)
                    && c.zones
                        .iter()
                        .any(|&z| self.zone_kind(z) == Some(ZoneKind::Exit))
            })
    }

    /// The arm whose entry or exit lane is this zone.
    pub fn arm_of_lane(&self, zone: ZoneId) -> Option<&Arm> {
        self.arms
            .iter()
            .find(|a| a.exit_lane == zone || a.entry_lanes.contains(&zone))
    }

    /// The route of a track through the site from the zones of its rows in order: the arm it
    /// entered from (its first entry lane or bypass) and the arm it left by (its last exit
    /// lane, or where its last bypass leads). None where the track was not seen there.
    pub fn route_of(
        &self,
        zones: impl IntoIterator<Item = Option<ZoneId>>,
    ) -> (Option<&str>, Option<&str>) {
        let (mut entry, mut exit) = (None, None);
        let mut last = None;
        for zone in zones.into_iter().flatten() {
            if last == Some(zone) {
                continue;
            }
            last = Some(zone);
            match self.zone_kind(zone) {
                Some(ZoneKind::Entry) if entry.is_none() => {
                    entry = self.arm_of_lane(zone).map(|a| a.name.as_str());
                }
                Some(ZoneKind::Exit) => exit = self.arm_of_lane(zone).map(|a| a.name.as_str()),
                Some(ZoneKind::Bypass) => {
                    if let Some(lane) = self.lane(zone, LaneKind::Bypass) {
                        entry = entry.or(Some(lane.arm.as_str()));
                        exit = lane.to_arm.as_deref().or(exit);
                    }
                }
                _ => {}
            }
        }
        (entry, exit)
    }

    /// The lane with this zone id and kind.
    pub fn lane(&self, zone: ZoneId, kind: LaneKind) -> Option<&Lane> {
        self.lanes.iter().find(|l| l.zone == zone && l.kind == kind)
    }

    /// The reference point of an entry or exit lane.
    pub fn reference_point(&self, lane: ZoneId) -> Option<[f64; 2]> {
        self.reference_points
            .iter()
            .find(|p| p.lane == lane)
            .map(|p| p.point_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_reference_point_lies_in_its_lane_zone() {
        let site = Site::neuweiler();
        assert_eq!(site.reference_points.len(), 12);
        for point in &site.reference_points {
            let [x, y] = point.point_m;
            assert_eq!(
                site.zone_at(x, y),
                Some(point.lane),
                "reference point of lane {}",
                point.lane
            );
        }
    }

    #[test]
    fn the_centre_is_in_no_ring_zone() {
        let site = Site::neuweiler();
        let [x, y] = site.ring.center_m;
        let zone = site.zone_at(x, y);
        assert!(
            zone.is_none_or(|z| site.zone_kind(z) != Some(ZoneKind::Ring)),
            "{zone:?}"
        );
    }

    #[test]
    fn ring_points_fall_in_the_sector_and_lane_of_their_angle() {
        let site = Site::neuweiler();
        let ring = &site.ring;
        for (angle, sector) in [
            (40.0, 1),
            (90.0, 2),
            (130.0, 3),
            (180.0, 4),
            (220.0, 5),
            (270.0, 6),
            (320.0, 7),
            (0.0, 8),
        ] {
            assert_eq!(ring.sector_at(angle), sector);
            let [x, y] = ring.point_at(ring.lane_radius_m(false), angle);
            assert_eq!(
                site.zone_at(x, y),
                Some(ring.outer_lane_zone_base + sector as ZoneId)
            );
            let [x, y] = ring.point_at(ring.lane_radius_m(true), angle);
            assert_eq!(
                site.zone_at(x, y),
                Some(ring.inner_lane_zone_base + sector as ZoneId)
            );
        }
    }

    #[test]
    fn location_classes_follow_the_method() {
        let site = Site::neuweiler();
        for (zone, class) in [
            (106, 1),
            (116, 1),
            (1, 1),
            (2, 1),
            (13, 2),
            (3, 3),
            (14, 4),
            (112, 5),
            (15, 6),
            (9, 7),
            (10, 7),
            (12, 8),
            (105, 8),
        ] {
            assert_eq!(site.location_class(zone), Some(class), "zone {zone}");
        }
        assert_eq!(site.location_class(5), None);
        assert_eq!(site.location_class(200), None);
    }

    #[test]
    fn a_broken_site_file_is_a_clear_error() {
        let err = Site::from_toml("name = 3", Path::new("bad.toml")).unwrap_err();
        assert!(err.to_string().starts_with("bad.toml: "), "{err}");
    }
}
