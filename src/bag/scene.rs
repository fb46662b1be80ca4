//! Foxglove's well-known messages for what Foxglove should draw: every road user as an
//! oriented box sized and coloured by class, the site's zones and lanes as lines, the vehicles'
//! poses, and the frame tree (`site` placed in UTM).

use foxglove::schemas::{
    Color, FrameTransform, FrameTransforms, KeyValuePair, LinePrimitive, Point3, Pose, Quaternion,
    SceneEntity, SceneUpdate, TextPrimitive, Timestamp, Vector3, line_primitive,
};

use crate::round::{Recording, RecordingMeta};
use crate::site::Site;
use crate::site::wgs84::LocalWgs84;
use crate::style::{Rgb, class_color, class_height_m, location_color};

/// The frame of RounD's local metric coordinates, the root of the frame tree: Foxglove's 3D
/// panel follows the root frame and picks `map` first, so it opens on the traffic.
pub const SITE_FRAME: &str = "map";
/// UTM (zone 32 for RounD's locations), a child of [`SITE_FRAME`] placed at minus the
/// recording's UTM origin, never the root (the 3D panel would open 5.6e6 m away).
pub const UTM_FRAME: &str = "utm";

pub(crate) fn color(rgb: Rgb, alpha: f64) -> Color {
    Color {
        r: f64::from(rgb[0]) / 255.0,
        g: f64::from(rgb[1]) / 255.0,
        b: f64::from(rgb[2]) / 255.0,
        a: alpha,
    }
}

/// A timestamp from nanoseconds since the recording's start.
pub fn timestamp(nanos: u64) -> Timestamp {
    Timestamp::new(
        (nanos / 1_000_000_000) as u32,
        (nanos % 1_000_000_000) as u32,
    )
}

pub(crate) fn yaw(heading_deg: f64) -> Quaternion {
    let half = heading_deg.to_radians() / 2.0;
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: half.sin(),
        w: half.cos(),
    }
}

/// The road users at one frame: one entity per track with its oriented box (the reference
/// that [`encode_road_users`] is tested against).
#[cfg(test)]
pub(crate) fn road_users(
    recording: &Recording,
    rows: &[usize],
    nanos: u64,
    lifetime_nanos: u64,
) -> SceneUpdate {
    use foxglove::schemas::{CubePrimitive, Duration};
    let t = &recording.tracks;
    let stamp = timestamp(nanos);
    let lifetime = Duration::new(0, lifetime_nanos as u32);
    let entities = rows
        .iter()
        .map(|&row| {
            let class = recording.tracks_meta[t.track_id[row] as usize].class;
            let height = class_height_m(class);
            SceneEntity {
                timestamp: Some(stamp),
                frame_id: SITE_FRAME.into(),
                id: t.track_id[row].to_string(),
                lifetime: Some(lifetime),
                frame_locked: false,
                cubes: vec![CubePrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 {
                            x: t.x_m[row],
                            y: t.y_m[row],
                            z: height / 2.0,
                        }),
                        orientation: Some(yaw(t.heading_deg[row])),
                    }),
                    size: Some(Vector3 {
                        x: t.length_m[row],
                        y: t.width_m[row],
                        z: height,
                    }),
                    color: Some(color(class_color(class), ROAD_USER_ALPHA)),
                }],
                metadata: road_user_metadata(recording, t.track_id[row])
                    .into_iter()
                    .map(|(key, value)| KeyValuePair { key, value })
                    .collect(),
                texts: vec![TextPrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 {
                            x: t.x_m[row],
                            y: t.y_m[row],
                            z: height + LABEL_HEIGHT_M,
                        }),
                        orientation: Some(yaw(0.0)),
                    }),
                    billboard: true,
                    font_size: LABEL_FONT_SIZE,
                    scale_invariant: true,
                    color: Some(color([255, 255, 255], 1.0)),
                    text: t.track_id[row].to_string(),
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

pub(crate) const ROAD_USER_ALPHA: f64 = 0.9;
/// How far above a road user's box its label floats, m.
const LABEL_HEIGHT_M: f64 = 0.5;
/// The labels' size in screen pixels (scale invariant).
const LABEL_FONT_SIZE: f64 = 14.0;

/// What a road user's entity carries besides its shapes: its class and size.
pub(crate) fn road_user_metadata(recording: &Recording, track_id: u32) -> [(String, String); 3] {
    let track = &recording.tracks_meta[track_id as usize];
    [
        ("class".to_string(), track.class.as_str().to_string()),
        ("length_m".to_string(), format!("{:.2}", track.length_m)),
        ("width_m".to_string(), format!("{:.2}", track.width_m)),
    ]
}

/// The metadata entries of every track's entity, encoded once (field 6 of `SceneEntity`,
/// index = track id), for [`encode_road_users`].
pub fn encode_road_user_metadata(recording: &Recording) -> Vec<Vec<u8>> {
    use super::wire::bytes;
    (0..recording.num_tracks() as u32)
        .map(|id| {
            let mut out = Vec::new();
            let mut pair = Vec::new();
            for (key, value) in road_user_metadata(recording, id) {
                pair.clear();
                bytes(&mut pair, 1, key.as_bytes());
                bytes(&mut pair, 2, value.as_bytes());
                bytes(&mut out, 6, &pair);
            }
            out
        })
        .collect()
}

/// [`road_users`] encoded straight to protobuf bytes, without building the message: the
/// same message (a test decodes it with Foxglove's own types), several times faster.
pub fn encode_road_users(
    recording: &Recording,
    metadata: &[Vec<u8>],
    rows: &[usize],
    nanos: u64,
    lifetime_nanos: u64,
    out: &mut Vec<u8>,
) {
    use super::wire::{bytes, double, uint};
    let t = &recording.tracks;
    let mut time = Vec::with_capacity(16);
    uint(&mut time, 1, nanos / 1_000_000_000);
    uint(&mut time, 2, nanos % 1_000_000_000);
    let mut lifetime = Vec::with_capacity(16);
    uint(&mut lifetime, 1, lifetime_nanos / 1_000_000_000);
    uint(&mut lifetime, 2, lifetime_nanos % 1_000_000_000);
    let (mut entity, mut cube, mut part, mut inner) = (
        Vec::with_capacity(256),
        Vec::with_capacity(192),
        Vec::with_capacity(96),
        Vec::with_capacity(64),
    );
    let mut id = itoa_buffer();
    for &row in rows {
        let class = recording.tracks_meta[t.track_id[row] as usize].class;
        let height = class_height_m(class);
        let q = yaw(t.heading_deg[row]);
        cube.clear();
        // pose { position, orientation }
        part.clear();
        inner.clear();
        double(&mut inner, 1, t.x_m[row]);
        double(&mut inner, 2, t.y_m[row]);
        double(&mut inner, 3, height / 2.0);
        bytes(&mut part, 1, &inner);
        quaternion(&mut part, 2, &q, &mut inner);
        bytes(&mut cube, 1, &part);
        // size
        part.clear();
        double(&mut part, 1, t.length_m[row]);
        double(&mut part, 2, t.width_m[row]);
        double(&mut part, 3, height);
        bytes(&mut cube, 2, &part);
        // color
        let c = color(class_color(class), ROAD_USER_ALPHA);
        part.clear();
        double(&mut part, 1, c.r);
        double(&mut part, 2, c.g);
        double(&mut part, 3, c.b);
        double(&mut part, 4, c.a);
        bytes(&mut cube, 3, &part);
        entity.clear();
        bytes(&mut entity, 1, &time);
        bytes(&mut entity, 2, SITE_FRAME.as_bytes());
        bytes(&mut entity, 3, format_id(&mut id, t.track_id[row]));
        bytes(&mut entity, 4, &lifetime);
        if let Some(fields) = metadata.get(t.track_id[row] as usize) {
            entity.extend_from_slice(fields);
        }
        bytes(&mut entity, 8, &cube);
        // texts: the track id floating above the box, facing the camera.
        cube.clear();
        part.clear();
        inner.clear();
        double(&mut inner, 1, t.x_m[row]);
        double(&mut inner, 2, t.y_m[row]);
        double(&mut inner, 3, height + LABEL_HEIGHT_M);
        bytes(&mut part, 1, &inner);
        inner.clear();
        double(&mut inner, 4, 1.0);
        bytes(&mut part, 2, &inner);
        bytes(&mut cube, 1, &part);
        uint(&mut cube, 2, 1);
        double(&mut cube, 3, LABEL_FONT_SIZE);
        uint(&mut cube, 4, 1);
        part.clear();
        for channel in 1..=4 {
            double(&mut part, channel, 1.0);
        }
        bytes(&mut cube, 5, &part);
        bytes(&mut cube, 6, format_id(&mut id, t.track_id[row]));
        bytes(&mut entity, 13, &cube);
        bytes(out, 2, &entity);
    }
}

/// Appends `q` as the message field `field`, encoded in `scratch`.
fn quaternion(out: &mut Vec<u8>, field: u32, q: &Quaternion, scratch: &mut Vec<u8>) {
    use super::wire::{bytes, double};
    scratch.clear();
    double(scratch, 1, q.x);
    double(scratch, 2, q.y);
    double(scratch, 3, q.z);
    double(scratch, 4, q.w);
    bytes(out, field, scratch);
}

fn itoa_buffer() -> [u8; 10] {
    [0; 10]
}

fn format_id(buffer: &mut [u8; 10], mut id: u32) -> &[u8] {
    let mut i = buffer.len();
    loop {
        i -= 1;
        buffer[i] = b'0' + (id % 10) as u8;
        id /= 10;
        if id == 0 {
            break;
        }
    }
    &buffer[i..]
}

/// [`vehicle_poses`] encoded straight to protobuf bytes, without building the message (a
/// test compares the bytes with prost's).
pub fn encode_vehicle_poses(recording: &Recording, rows: &[usize], nanos: u64, out: &mut Vec<u8>) {
    use super::wire::{bytes, double, uint};
    let t = &recording.tracks;
    let mut time = Vec::with_capacity(16);
    uint(&mut time, 1, nanos / 1_000_000_000);
    uint(&mut time, 2, nanos % 1_000_000_000);
    bytes(out, 1, &time);
    bytes(out, 2, SITE_FRAME.as_bytes());
    let (mut pose, mut part) = (Vec::with_capacity(80), Vec::with_capacity(40));
    for &row in rows {
        if recording.tracks_meta[t.track_id[row] as usize]
            .class
            .is_vru()
        {
            continue;
        }
        let q = yaw(t.heading_deg[row]);
        pose.clear();
        part.clear();
        double(&mut part, 1, t.x_m[row]);
        double(&mut part, 2, t.y_m[row]);
        bytes(&mut pose, 1, &part);
        quaternion(&mut pose, 2, &q, &mut part);
        bytes(out, 3, &pose);
    }
}

/// The poses of the vehicles (VRUs left out) at one frame (the reference that
/// [`encode_vehicle_poses`] is tested against).
#[cfg(test)]
pub fn vehicle_poses(
    recording: &Recording,
    rows: &[usize],
    nanos: u64,
) -> foxglove::schemas::PosesInFrame {
    let t = &recording.tracks;
    let poses = rows
        .iter()
        .filter(|&&row| {
            !recording.tracks_meta[t.track_id[row] as usize]
                .class
                .is_vru()
        })
        .map(|&row| Pose {
            position: Some(Vector3 {
                x: t.x_m[row],
                y: t.y_m[row],
                z: 0.0,
            }),
            orientation: Some(yaw(t.heading_deg[row])),
        })
        .collect();
    foxglove::schemas::PosesInFrame {
        timestamp: Some(timestamp(nanos)),
        frame_id: SITE_FRAME.into(),
        poses,
    }
}

/// The site once: zone outlines coloured by location class with their ids, lane centrelines.
pub fn site_scene(site: &Site) -> SceneUpdate {
    let stamp = timestamp(0);
    let mut entities = Vec::new();
    for (i, zone) in site.zones.iter().enumerate() {
        let rgb = location_color(site.location_class(zone.id));
        let exterior = zone.polygon.exterior();
        let points: Vec<Point3> = exterior
            .points()
            .map(|p| Point3 {
                x: p.x(),
                y: p.y(),
                z: 0.02,
            })
            .collect();
        let n = points.len().max(1) as f64;
        let (cx, cy) = points
            .iter()
            .fold((0.0, 0.0), |(x, y), p| (x + p.x / n, y + p.y / n));
        entities.push(SceneEntity {
            timestamp: Some(stamp),
            frame_id: SITE_FRAME.into(),
            id: format!("zone/{}/{i}", zone.id),
            frame_locked: true,
            metadata: vec![KeyValuePair {
                key: "zone".into(),
                value: zone.id.to_string(),
            }],
            lines: vec![LinePrimitive {
                r#type: line_primitive::Type::LineLoop as i32,
                pose: None,
                thickness: 0.15,
                scale_invariant: false,
                points,
                color: Some(color(rgb, 0.9)),
                colors: vec![],
                indices: vec![],
            }],
            texts: vec![TextPrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: cx,
                        y: cy,
                        z: 0.1,
                    }),
                    orientation: Some(yaw(0.0)),
                }),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: Some(color(rgb, 1.0)),
                text: zone.id.to_string(),
            }],
            ..Default::default()
        });
    }
    for lane in &site.lanes {
        entities.push(SceneEntity {
            timestamp: Some(stamp),
            frame_id: SITE_FRAME.into(),
            id: format!("lane/{:?}/{}", lane.kind, lane.zone),
            frame_locked: true,
            lines: vec![LinePrimitive {
                r#type: line_primitive::Type::LineStrip as i32,
                pose: None,
                thickness: 0.08,
                scale_invariant: false,
                points: lane
                    .centerline_m
                    .iter()
                    .map(|p| Point3 {
                        x: p[0],
                        y: p[1],
                        z: 0.01,
                    })
                    .collect(),
                color: Some(color([255, 255, 255], 0.5)),
                colors: vec![],
                indices: vec![],
            }],
            ..Default::default()
        });
    }
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}

/// How a recording's local frame converts to WGS84 ([`LocalWgs84`]), or `None` where its
/// latLocation lies outside UTM's latitudes (80 S to 84 N).
pub fn wgs84_of(recording: &Recording) -> Option<LocalWgs84> {
    utm::lat_to_zone_letter(recording.meta.lat_location_deg)?;
    Some(LocalWgs84::new(recording.meta.georeference()))
}

/// Every road user of a frame as a WGS84 position for Foxglove's Map panel; each fix's frame
/// is its track id. (The reference that [`encode_location_fixes`] is tested against.)
#[cfg(test)]
pub(crate) fn location_fixes(
    recording: &Recording,
    rows: &[usize],
    nanos: u64,
    wgs84: &LocalWgs84,
) -> foxglove::schemas::LocationFixes {
    use foxglove::schemas::{LocationFix, LocationFixes};
    let t = &recording.tracks;
    let fixes = rows
        .iter()
        .map(|&row| {
            let (latitude, longitude) = wgs84.to_wgs84([t.x_m[row], t.y_m[row]]);
            LocationFix {
                timestamp: Some(timestamp(nanos)),
                frame_id: t.track_id[row].to_string(),
                latitude,
                longitude,
                altitude: 0.0,
                ..Default::default()
            }
        })
        .collect();
    LocationFixes { fixes }
}

/// [`location_fixes`] encoded straight to protobuf bytes (`foxglove.LocationFixes`), without
/// a `String` per fix.
pub fn encode_location_fixes(
    recording: &Recording,
    rows: &[usize],
    nanos: u64,
    wgs84: &LocalWgs84,
    out: &mut Vec<u8>,
) {
    use super::wire::{bytes, double, uint};
    let t = &recording.tracks;
    let mut time = Vec::with_capacity(16);
    uint(&mut time, 1, nanos / 1_000_000_000);
    uint(&mut time, 2, nanos % 1_000_000_000);
    let mut fix = Vec::with_capacity(64);
    let mut id = itoa_buffer();
    for &row in rows {
        let (latitude, longitude) = wgs84.to_wgs84([t.x_m[row], t.y_m[row]]);
        fix.clear();
        double(&mut fix, 1, latitude);
        double(&mut fix, 2, longitude);
        bytes(&mut fix, 6, &time);
        bytes(&mut fix, 7, format_id(&mut id, t.track_id[row]));
        bytes(out, 1, &fix);
    }
}

/// The frame tree: `map` (the recording's local frame) the root, UTM its child, whose
/// origin lies at minus the recording's UTM origin.
pub fn frame_transforms(meta: &RecordingMeta) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![FrameTransform {
            timestamp: Some(timestamp(0)),
            parent_frame_id: SITE_FRAME.into(),
            child_frame_id: UTM_FRAME.into(),
            translation: Some(Vector3 {
                x: -meta.x_utm_origin_m,
                y: -meta.y_utm_origin_m,
                z: 0.0,
            }),
            rotation: Some(yaw(0.0)),
        }],
    }
}

/// The background image for the Image panel (PNG, in the site frame).
pub fn background_image(png: &[u8]) -> foxglove::schemas::CompressedImage {
    foxglove::schemas::CompressedImage {
        timestamp: Some(timestamp(0)),
        frame_id: SITE_FRAME.into(),
        data: png.to_vec().into(),
        format: "png".into(),
    }
}

/// Pixels of the background averaged into one cell of the ground grid (per side).
const GROUND_CELL_PX: usize = 2;

/// The background image lying on the ground at its metric scale, for the 3D panel: a
/// `foxglove.Grid` whose cells hold the image's colours (the `red`, `green`, `blue` and
/// `alpha` UINT8 fields the 3D panel colours a grid by), each cell the mean of
/// [`GROUND_CELL_PX`]^2 pixels. A grid rather than a textured model: it is one of Foxglove's
/// own schemas, needs no glTF file built around the image, and a reader can decode its cells
/// without a renderer. The image's top-left corner is the site frame's origin and its rows
/// run towards -y, so the grid starts at the bottom-left corner and its rows run up.
pub fn ground_grid(png: &[u8], meters_per_px: f64) -> Result<foxglove::schemas::Grid, String> {
    use foxglove::schemas::{Grid, PackedElementField, Vector2, packed_element_field::NumericType};
    let mut decoder = png::Decoder::new(std::io::Cursor::new(png));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder
        .read_info()
        .map_err(|e| format!("the background is not a readable PNG: {e}"))?;
    let mut pixels = vec![
        0;
        reader
            .output_buffer_size()
            .ok_or("the background is too large")?
    ];
    let info = reader
        .next_frame(&mut pixels)
        .map_err(|e| format!("the background is not a readable PNG: {e}"))?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = info.color_type.samples();
    let rgba = |x: usize, y: usize| -> [u32; 4] {
        let p = &pixels[y * info.line_size + x * channels..][..channels];
        match channels {
            1 => [p[0].into(), p[0].into(), p[0].into(), 255],
            2 => [p[0].into(), p[0].into(), p[0].into(), p[1].into()],
            3 => [p[0].into(), p[1].into(), p[2].into(), 255],
            _ => [p[0].into(), p[1].into(), p[2].into(), p[3].into()],
        }
    };
    let (columns, rows) = (width / GROUND_CELL_PX, height / GROUND_CELL_PX);
    let mut data = Vec::with_capacity(columns * rows * 4);
    for row in (0..rows).rev() {
        for column in 0..columns {
            let mut sum = [0u32; 4];
            for dy in 0..GROUND_CELL_PX {
                for dx in 0..GROUND_CELL_PX {
                    let p = rgba(column * GROUND_CELL_PX + dx, row * GROUND_CELL_PX + dy);
                    for c in 0..4 {
                        sum[c] += p[c];
                    }
                }
            }
            let n = (GROUND_CELL_PX * GROUND_CELL_PX) as u32;
            data.extend(sum.map(|v| ((v + n / 2) / n) as u8));
        }
    }
    let cell_m = meters_per_px * GROUND_CELL_PX as f64;
    let field = |name: &str, offset: u32| PackedElementField {
        name: name.into(),
        offset,
        r#type: NumericType::Uint8 as i32,
    };
    Ok(Grid {
        timestamp: Some(timestamp(0)),
        frame_id: SITE_FRAME.into(),
        pose: Some(Pose {
            position: Some(Vector3 {
                x: 0.0,
                y: -(rows as f64) * cell_m,
                z: 0.0,
            }),
            orientation: Some(yaw(0.0)),
        }),
        column_count: columns as u32,
        cell_size: Some(Vector2 {
            x: cell_m,
            y: cell_m,
        }),
        row_stride: (columns * 4) as u32,
        cell_stride: 4,
        fields: vec![
            field("red", 0),
            field("green", 1),
            field("blue", 2),
            field("alpha", 3),
        ],
        data: data.into(),
    })
}

#[cfg(test)]
mod tests {
    use prost::Message;

    use super::*;

    #[test]
    fn hand_encoded_road_users_decode_as_the_foxglove_message() {
        let recording = crate::synth::test_recording(8.0, 40.0, 7);
        let rows: Vec<usize> = (0..recording.tracks.len())
            .filter(|&r| recording.tracks.frame[r] == 100)
            .collect();
        assert!(rows.len() > 3);
        let nanos = 4_000_000_123;
        let mut bytes = Vec::new();
        let metadata = encode_road_user_metadata(&recording);
        encode_road_users(&recording, &metadata, &rows, nanos, 80_000_000, &mut bytes);
        let decoded = SceneUpdate::decode(bytes.as_slice()).unwrap();
        assert_eq!(decoded, road_users(&recording, &rows, nanos, 80_000_000));
    }

    #[test]
    fn hand_encoded_vehicle_poses_are_prosts_bytes() {
        let recording = crate::synth::test_recording(8.0, 40.0, 7);
        let rows: Vec<usize> = (0..recording.tracks.len())
            .filter(|&r| recording.tracks.frame[r] == 100)
            .collect();
        assert!(rows.len() > 3);
        let mut bytes = Vec::new();
        encode_vehicle_poses(&recording, &rows, 4_000_000_123, &mut bytes);
        let reference = vehicle_poses(&recording, &rows, 4_000_000_123);
        assert!(!reference.poses.is_empty());
        assert_eq!(bytes, reference.encode_to_vec());
    }

    #[test]
    fn hand_encoded_location_fixes_decode_as_the_foxglove_message() {
        let recording = crate::synth::test_recording(8.0, 40.0, 7);
        let rows: Vec<usize> = (0..recording.tracks.len())
            .filter(|&r| recording.tracks.frame[r] == 100)
            .collect();
        let wgs84 = wgs84_of(&recording).unwrap();
        let mut bytes = Vec::new();
        encode_location_fixes(&recording, &rows, 4_000_000_123, &wgs84, &mut bytes);
        let decoded = foxglove::schemas::LocationFixes::decode(bytes.as_slice()).unwrap();
        let reference = location_fixes(&recording, &rows, 4_000_000_123, &wgs84);
        assert_eq!(decoded.fixes.len(), rows.len());
        assert_eq!(decoded, reference);
    }
}
