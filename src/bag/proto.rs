//! roundview's own lossless messages: every column of the RounD files, as protobuf with a
//! self-describing schema (a `FileDescriptorSet` built here, so any protobuf-aware MCAP
//! client decodes them without roundview).
//!
//! ```proto
//! syntax = "proto3";
//! package roundview;
//! // The rows of XX_tracks.csv at one frame, column by column.
//! message TrackFrame {
//!   uint32 recording_id = 1; uint32 frame = 2;
//!   repeated uint32 track_id = 3; repeated uint32 track_lifetime = 4;
//!   repeated double x_center = 5; ... repeated double lat_acceleration = 17;
//! }
//! // XX_tracksMeta.csv, column by column.
//! message TracksMeta {
//!   uint32 recording_id = 1; repeated uint32 track_id = 2; repeated uint32 initial_frame = 3;
//!   repeated uint32 final_frame = 4; repeated uint32 num_frames = 5;
//!   repeated double width = 6; repeated double length = 7; repeated string class = 8;
//! }
//! // How the three CSV files were spelled where the values do not say (only in files whose
//! // input was not in roundview's own spelling).
//! message Spelling {
//!   uint32 recording_id = 1; bytes recording_meta = 2; bytes tracks_meta = 3;
//!   bool tracks_crlf = 4; bool tracks_without_final_line_break = 5;
//!   repeated string tracks_styles = 6; repeated uint64 cell_row = 7;
//!   repeated uint32 cell_column = 8; repeated string cell_text = 9; bytes tracks_verbatim = 10;
//! }
//! // Every road user's speed at one frame, for Foxglove's Plot panel (derived from the
//! // velocity columns; a list of objects that a message path filters by track id).
//! message RoadUserSpeeds { uint32 frame = 1; repeated RoadUserSpeed road_users = 2; }
//! message RoadUserSpeed { uint32 track_id = 1; float speed_mps = 2; }
//! ```

use prost::Message;
use prost_types::{
    DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet,
    field_descriptor_proto::{Label, Type},
};

/// Schema name of [`TrackFrame`].
pub const TRACK_FRAME_SCHEMA: &str = "roundview.TrackFrame";
/// Schema name of [`TracksMeta`].
pub const TRACKS_META_SCHEMA: &str = "roundview.TracksMeta";
/// Schema name of [`Spelling`].
pub const SPELLING_SCHEMA: &str = "roundview.Spelling";

/// The rows of `XX_tracks.csv` at one frame, column by column.
#[derive(Clone, PartialEq, Message)]
pub struct TrackFrame {
    /// recordingId.
    #[prost(uint32, tag = "1")]
    pub recording_id: u32,
    /// frame.
    #[prost(uint32, tag = "2")]
    pub frame: u32,
    /// trackId of each row.
    #[prost(uint32, repeated, tag = "3")]
    pub track_id: Vec<u32>,
    /// trackLifetime of each row.
    #[prost(uint32, repeated, tag = "4")]
    pub track_lifetime: Vec<u32>,
    /// xCenter, m.
    #[prost(double, repeated, tag = "5")]
    pub x_center: Vec<f64>,
    /// yCenter, m.
    #[prost(double, repeated, tag = "6")]
    pub y_center: Vec<f64>,
    /// heading, degrees.
    #[prost(double, repeated, tag = "7")]
    pub heading: Vec<f64>,
    /// width, m.
    #[prost(double, repeated, tag = "8")]
    pub width: Vec<f64>,
    /// length, m.
    #[prost(double, repeated, tag = "9")]
    pub length: Vec<f64>,
    /// xVelocity, m/s.
    #[prost(double, repeated, tag = "10")]
    pub x_velocity: Vec<f64>,
    /// yVelocity, m/s.
    #[prost(double, repeated, tag = "11")]
    pub y_velocity: Vec<f64>,
    /// xAcceleration, m/s^2.
    #[prost(double, repeated, tag = "12")]
    pub x_acceleration: Vec<f64>,
    /// yAcceleration, m/s^2.
    #[prost(double, repeated, tag = "13")]
    pub y_acceleration: Vec<f64>,
    /// lonVelocity, m/s.
    #[prost(double, repeated, tag = "14")]
    pub lon_velocity: Vec<f64>,
    /// latVelocity, m/s.
    #[prost(double, repeated, tag = "15")]
    pub lat_velocity: Vec<f64>,
    /// lonAcceleration, m/s^2.
    #[prost(double, repeated, tag = "16")]
    pub lon_acceleration: Vec<f64>,
    /// latAcceleration, m/s^2.
    #[prost(double, repeated, tag = "17")]
    pub lat_acceleration: Vec<f64>,
}

impl TrackFrame {
    /// The 13 float columns in file order (xCenter .. latAcceleration).
    pub fn float_columns(&self) -> [&Vec<f64>; crate::round::TRACKS_FLOAT_COLUMNS] {
        [
            &self.x_center,
            &self.y_center,
            &self.heading,
            &self.width,
            &self.length,
            &self.x_velocity,
            &self.y_velocity,
            &self.x_acceleration,
            &self.y_acceleration,
            &self.lon_velocity,
            &self.lat_velocity,
            &self.lon_acceleration,
            &self.lat_acceleration,
        ]
    }

    /// Mutable float columns in file order.
    pub fn float_columns_mut(&mut self) -> [&mut Vec<f64>; crate::round::TRACKS_FLOAT_COLUMNS] {
        [
            &mut self.x_center,
            &mut self.y_center,
            &mut self.heading,
            &mut self.width,
            &mut self.length,
            &mut self.x_velocity,
            &mut self.y_velocity,
            &mut self.x_acceleration,
            &mut self.y_acceleration,
            &mut self.lon_velocity,
            &mut self.lat_velocity,
            &mut self.lon_acceleration,
            &mut self.lat_acceleration,
        ]
    }
}

/// `XX_tracksMeta.csv`, column by column.
#[derive(Clone, PartialEq, Message)]
pub struct TracksMeta {
    /// recordingId.
    #[prost(uint32, tag = "1")]
    pub recording_id: u32,
    /// trackId.
    #[prost(uint32, repeated, tag = "2")]
    pub track_id: Vec<u32>,
    /// initialFrame.
    #[prost(uint32, repeated, tag = "3")]
    pub initial_frame: Vec<u32>,
    /// finalFrame.
    #[prost(uint32, repeated, tag = "4")]
    pub final_frame: Vec<u32>,
    /// numFrames.
    #[prost(uint32, repeated, tag = "5")]
    pub num_frames: Vec<u32>,
    /// width, m.
    #[prost(double, repeated, tag = "6")]
    pub width: Vec<f64>,
    /// length, m.
    #[prost(double, repeated, tag = "7")]
    pub length: Vec<f64>,
    /// class.
    #[prost(string, repeated, tag = "8")]
    pub class: Vec<String>,
}

/// How the three CSV files were spelled where their values do not say
/// ([`crate::round::Spelling`]); an empty `recording_meta`, `tracks_meta` or `tracks_verbatim`
/// means "written back from the values".
#[derive(Clone, PartialEq, Message)]
pub struct Spelling {
    /// recordingId.
    #[prost(uint32, tag = "1")]
    pub recording_id: u32,
    /// `XX_recordingMeta.csv` as read, when its values write back otherwise.
    #[prost(bytes = "vec", tag = "2")]
    pub recording_meta: Vec<u8>,
    /// `XX_tracksMeta.csv` as read, when its values write back otherwise.
    #[prost(bytes = "vec", tag = "3")]
    pub tracks_meta: Vec<u8>,
    /// `XX_tracks.csv`'s lines end with CRLF.
    #[prost(bool, tag = "4")]
    pub tracks_crlf: bool,
    /// `XX_tracks.csv`'s last line has no line break.
    #[prost(bool, tag = "5")]
    pub tracks_without_final_line_break: bool,
    /// The style of each float column of `XX_tracks.csv` (`fixed4`, `shortest`, `python_repr`).
    #[prost(string, repeated, tag = "6")]
    pub tracks_styles: Vec<String>,
    /// Data row (0-based) of each cell kept as read.
    #[prost(uint64, repeated, tag = "7")]
    pub cell_row: Vec<u64>,
    /// Column (0-based) of each cell kept as read.
    #[prost(uint32, repeated, tag = "8")]
    pub cell_column: Vec<u32>,
    /// Text of each cell kept as read.
    #[prost(string, repeated, tag = "9")]
    pub cell_text: Vec<String>,
    /// `XX_tracks.csv` as read, when styles and cells cannot reproduce it.
    #[prost(bytes = "vec", tag = "10")]
    pub tracks_verbatim: Vec<u8>,
}

fn field(name: &str, number: i32, kind: Type, repeated: bool) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(if repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(kind as i32),
        json_name: Some(name.to_string()),
        ..Default::default()
    }
}

fn descriptor_set(message: DescriptorProto) -> Vec<u8> {
    descriptor_set_of(vec![message])
}

/// A `FileDescriptorSet` of one file with `messages`, named after the first.
fn descriptor_set_of(messages: Vec<DescriptorProto>) -> Vec<u8> {
    let file = FileDescriptorProto {
        name: Some(format!(
            "roundview/{}.proto",
            messages[0].name.clone().unwrap_or_default()
        )),
        package: Some("roundview".into()),
        message_type: messages,
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

/// The `FileDescriptorSet` of [`TrackFrame`].
pub fn track_frame_descriptor() -> Vec<u8> {
    // The field names are the tracks file's float columns in snake case.
    let floats = crate::round::float_column_names().map(crate::round::snake_case);
    let mut fields = vec![
        field("recording_id", 1, Type::Uint32, false),
        field("frame", 2, Type::Uint32, false),
        field("track_id", 3, Type::Uint32, true),
        field("track_lifetime", 4, Type::Uint32, true),
    ];
    for (i, name) in floats.iter().enumerate() {
        fields.push(field(name, 5 + i as i32, Type::Double, true));
    }
    descriptor_set(DescriptorProto {
        name: Some("TrackFrame".into()),
        field: fields,
        ..Default::default()
    })
}

/// The `FileDescriptorSet` of [`TracksMeta`].
pub fn tracks_meta_descriptor() -> Vec<u8> {
    descriptor_set(DescriptorProto {
        name: Some("TracksMeta".into()),
        field: vec![
            field("recording_id", 1, Type::Uint32, false),
            field("track_id", 2, Type::Uint32, true),
            field("initial_frame", 3, Type::Uint32, true),
            field("final_frame", 4, Type::Uint32, true),
            field("num_frames", 5, Type::Uint32, true),
            field("width", 6, Type::Double, true),
            field("length", 7, Type::Double, true),
            field("class", 8, Type::String, true),
        ],
        ..Default::default()
    })
}

/// The `FileDescriptorSet` of [`Spelling`].
pub fn spelling_descriptor() -> Vec<u8> {
    descriptor_set(DescriptorProto {
        name: Some("Spelling".into()),
        field: vec![
            field("recording_id", 1, Type::Uint32, false),
            field("recording_meta", 2, Type::Bytes, false),
            field("tracks_meta", 3, Type::Bytes, false),
            field("tracks_crlf", 4, Type::Bool, false),
            field("tracks_without_final_line_break", 5, Type::Bool, false),
            field("tracks_styles", 6, Type::String, true),
            field("cell_row", 7, Type::Uint64, true),
            field("cell_column", 8, Type::Uint32, true),
            field("cell_text", 9, Type::String, true),
            field("tracks_verbatim", 10, Type::Bytes, false),
        ],
        ..Default::default()
    })
}

impl Spelling {
    /// The message of a recording's spelling.
    pub fn of(recording_id: u32, spelling: &crate::round::Spelling) -> Spelling {
        let tracks = &spelling.tracks;
        Spelling {
            recording_id,
            recording_meta: spelling.recording_meta.clone().unwrap_or_default(),
            tracks_meta: spelling.tracks_meta.clone().unwrap_or_default(),
            tracks_crlf: tracks.crlf,
            tracks_without_final_line_break: !tracks.final_line_break,
            tracks_styles: tracks.styles.iter().map(|s| s.name()).collect(),
            cell_row: tracks.cells.iter().map(|c| c.row).collect(),
            cell_column: tracks.cells.iter().map(|c| u32::from(c.column)).collect(),
            cell_text: tracks.cells.iter().map(|c| c.text.clone()).collect(),
            tracks_verbatim: tracks.verbatim.clone().unwrap_or_default(),
        }
    }

    /// The spelling this message describes, or what is wrong with it.
    pub fn to_spelling(&self) -> Result<crate::round::Spelling, String> {
        use crate::round::{Cell, NumberStyle, TRACKS_FLOAT_COLUMNS, TracksSpelling};
        let non_empty = |bytes: &Vec<u8>| (!bytes.is_empty()).then(|| bytes.clone());
        let styles = self
            .tracks_styles
            .iter()
            .map(|name| NumberStyle::parse(name).ok_or_else(|| format!("unknown style `{name}`")))
            .collect::<Result<Vec<_>, _>>()?;
        if styles.len() != TRACKS_FLOAT_COLUMNS {
            return Err(format!(
                "{} styles for the {TRACKS_FLOAT_COLUMNS} float columns",
                styles.len()
            ));
        }
        let n = self.cell_row.len();
        if self.cell_column.len() != n || self.cell_text.len() != n {
            return Err("cell columns of different lengths".into());
        }
        let cells = (0..n)
            .map(|i| {
                Ok(Cell {
                    row: self.cell_row[i],
                    column: u16::try_from(self.cell_column[i])
                        .map_err(|_| format!("cell column {} out of range", self.cell_column[i]))?,
                    text: self.cell_text[i].clone(),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        if cells
            .windows(2)
            .any(|w| (w[0].row, w[0].column) >= (w[1].row, w[1].column))
        {
            return Err("cells out of order".into());
        }
        Ok(crate::round::Spelling {
            recording_meta: non_empty(&self.recording_meta),
            tracks_meta: non_empty(&self.tracks_meta),
            tracks: TracksSpelling {
                crlf: self.tracks_crlf,
                final_line_break: !self.tracks_without_final_line_break,
                styles,
                cells,
                verbatim: non_empty(&self.tracks_verbatim),
            },
        })
    }
}

/// Schema name of [`LevelxRows`].
pub const LEVELX_ROWS_SCHEMA: &str = "roundview.LevelxRows";
/// Schema name of [`LevelxFiles`].
pub const LEVELX_FILES_SCHEMA: &str = "roundview.LevelxFiles";

/// The rows of a levelX tracks file at one frame, each as written (every column, in its own
/// spelling, with its line break), with its place in the file.
#[derive(Clone, PartialEq, Message)]
pub struct LevelxRows {
    /// frame.
    #[prost(uint32, tag = "1")]
    pub frame: u32,
    /// Data row (0-based) of each line in the tracks file.
    #[prost(uint64, repeated, tag = "2")]
    pub row: Vec<u64>,
    /// Each row as written, with its line break.
    #[prost(bytes = "vec", repeated, tag = "3")]
    pub line: Vec<Vec<u8>>,
}

/// What a levelX recording's files hold besides the tracks' rows, as written.
#[derive(Clone, PartialEq, Message)]
pub struct LevelxFiles {
    /// The dataset (`highD`, `inD`, `exiD`, `uniD`).
    #[prost(string, tag = "1")]
    pub dataset: String,
    /// The recording id.
    #[prost(uint32, tag = "2")]
    pub recording_id: u32,
    /// `XX_recordingMeta.csv` as written.
    #[prost(bytes = "vec", tag = "3")]
    pub recording_meta: Vec<u8>,
    /// `XX_tracksMeta.csv` as written.
    #[prost(bytes = "vec", tag = "4")]
    pub tracks_meta: Vec<u8>,
    /// The header line of `XX_tracks.csv`, with its line break.
    #[prost(bytes = "vec", tag = "5")]
    pub tracks_header: Vec<u8>,
    /// Data rows of `XX_tracks.csv`.
    #[prost(uint64, tag = "6")]
    pub rows: u64,
    /// The background image's file name (its attachment's), empty when there is none.
    #[prost(string, tag = "7")]
    pub background_name: String,
}

/// The `FileDescriptorSet` of [`LevelxRows`].
pub fn levelx_rows_descriptor() -> Vec<u8> {
    descriptor_set(DescriptorProto {
        name: Some("LevelxRows".into()),
        field: vec![
            field("frame", 1, Type::Uint32, false),
            field("row", 2, Type::Uint64, true),
            field("line", 3, Type::Bytes, true),
        ],
        ..Default::default()
    })
}

/// The `FileDescriptorSet` of [`LevelxFiles`].
pub fn levelx_files_descriptor() -> Vec<u8> {
    descriptor_set(DescriptorProto {
        name: Some("LevelxFiles".into()),
        field: vec![
            field("dataset", 1, Type::String, false),
            field("recording_id", 2, Type::Uint32, false),
            field("recording_meta", 3, Type::Bytes, false),
            field("tracks_meta", 4, Type::Bytes, false),
            field("tracks_header", 5, Type::Bytes, false),
            field("rows", 6, Type::Uint64, false),
            field("background_name", 7, Type::String, false),
        ],
        ..Default::default()
    })
}

/// Schema name of [`RoadUserSpeeds`].
pub const ROAD_USER_SPEEDS_SCHEMA: &str = "roundview.RoadUserSpeeds";

/// Every road user's speed at one frame, for Foxglove's Plot panel: a list of objects, so
/// that a message path picks one road user by its track id
/// (`/round/speeds.road_users[:]{track_id==12}.speed_mps`). Derived from the velocity
/// columns (the lossless values are in [`TrackFrame`]).
#[derive(Clone, PartialEq, Message)]
pub struct RoadUserSpeeds {
    /// frame.
    #[prost(uint32, tag = "1")]
    pub frame: u32,
    /// The road users at the frame.
    #[prost(message, repeated, tag = "2")]
    pub road_users: Vec<RoadUserSpeed>,
}

impl RoadUserSpeeds {
    /// The speeds at `frame`, of the road users at `rows` of `recording`.
    pub fn at(recording: &crate::round::Recording, frame: u32, rows: &[usize]) -> RoadUserSpeeds {
        let t = &recording.tracks;
        RoadUserSpeeds {
            frame,
            road_users: rows
                .iter()
                .map(|&r| RoadUserSpeed {
                    track_id: t.track_id[r],
                    speed_mps: t.vx_mps[r].hypot(t.vy_mps[r]) as f32,
                })
                .collect(),
        }
    }
}

/// One road user's speed.
#[derive(Clone, PartialEq, Message)]
pub struct RoadUserSpeed {
    /// trackId.
    #[prost(uint32, tag = "1")]
    pub track_id: u32,
    /// Speed (the norm of xVelocity, yVelocity), m/s.
    #[prost(float, tag = "2")]
    pub speed_mps: f32,
}

/// The `FileDescriptorSet` of [`RoadUserSpeeds`].
pub fn road_user_speeds_descriptor() -> Vec<u8> {
    let mut road_users = field("road_users", 2, Type::Message, true);
    road_users.type_name = Some(".roundview.RoadUserSpeed".into());
    descriptor_set_of(vec![
        DescriptorProto {
            name: Some("RoadUserSpeeds".into()),
            field: vec![field("frame", 1, Type::Uint32, false), road_users],
            ..Default::default()
        },
        DescriptorProto {
            name: Some("RoadUserSpeed".into()),
            field: vec![
                field("track_id", 1, Type::Uint32, false),
                field("speed_mps", 2, Type::Float, false),
            ],
            ..Default::default()
        },
    ])
}
