//! The RounD schema: the columns of the three CSV files, their types, and the road-user
//! classes (ROUND_FORMAT.md).

use serde::{Deserialize, Serialize};

/// The background images of the levelX datasets are the orthophoto downscaled by a factor,
/// so one background pixel is `orthoPxToMeter * downscale` m. The factors per dataset, from
/// the datasets' own visualiser (ika-rwth-aachen/drone-dataset-tools,
/// `data/visualizer_params/visualizer_params.json`, `scale_down_factor`) and lxd-io
/// (`lxd_io/background_image_scale_factors.json`, which agrees and adds versions): rounD 10
/// (v1.0, v1.1), inD 12, exiD 6 (1, from exiD v2.1 on), uniD 2, highD 4.
pub const ROUND_BACKGROUND_DOWNSCALE: f64 = 10.0;

/// The type of a CSV column as RounD writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// An integer (ids, frames, counts).
    Int,
    /// A float written with 4 decimals.
    Float,
    /// A float written with full precision (geographic and scale metadata).
    PreciseFloat,
    /// A word (class, weekday).
    Text,
}

/// A column of a RounD CSV file.
#[derive(Debug, Clone, Copy)]
pub struct Column {
    /// The header name, exactly as in RounD.
    pub name: &'static str,
    /// How the column is typed and written.
    pub kind: ColumnKind,
}

const fn col(name: &'static str, kind: ColumnKind) -> Column {
    Column { name, kind }
}

use ColumnKind::{Float, Int, PreciseFloat, Text};

/// Columns of `XX_recordingMeta.csv`, in order.
pub const RECORDING_META_COLUMNS: [Column; 15] = [
    col("recordingId", Int),
    col("locationId", Int),
    col("frameRate", PreciseFloat),
    col("speedLimit", Float),
    col("weekday", Text),
    col("startTime", Int),
    col("duration", Float),
    col("numTracks", Int),
    col("numVehicles", Int),
    col("numVRUs", Int),
    col("latLocation", PreciseFloat),
    col("lonLocation", PreciseFloat),
    col("xUtmOrigin", PreciseFloat),
    col("yUtmOrigin", PreciseFloat),
    col("orthoPxToMeter", PreciseFloat),
];

/// Columns of `XX_tracksMeta.csv`, in order.
pub const TRACKS_META_COLUMNS: [Column; 8] = [
    col("recordingId", Int),
    col("trackId", Int),
    col("initialFrame", Int),
    col("finalFrame", Int),
    col("numFrames", Int),
    col("width", Float),
    col("length", Float),
    col("class", Text),
];

/// Number of integer columns that open `XX_tracks.csv` (recordingId .. trackLifetime).
pub const TRACKS_INT_COLUMNS: usize = 4;
/// Number of float columns after them (xCenter .. latAcceleration).
pub const TRACKS_FLOAT_COLUMNS: usize = 13;

/// Columns of `XX_tracks.csv`, in order.
pub const TRACKS_COLUMNS: [Column; 17] = [
    col("recordingId", Int),
    col("trackId", Int),
    col("frame", Int),
    col("trackLifetime", Int),
    col("xCenter", Float),
    col("yCenter", Float),
    col("heading", Float),
    col("width", Float),
    col("length", Float),
    col("xVelocity", Float),
    col("yVelocity", Float),
    col("xAcceleration", Float),
    col("yAcceleration", Float),
    col("lonVelocity", Float),
    col("latVelocity", Float),
    col("lonAcceleration", Float),
    col("latAcceleration", Float),
];

/// The names of the float columns, in file order.
pub fn float_column_names() -> [&'static str; TRACKS_FLOAT_COLUMNS] {
    std::array::from_fn(|k| TRACKS_COLUMNS[TRACKS_INT_COLUMNS + k].name)
}

/// A column's name in snake case (`xCenter` -> `x_center`), as roundview's protobuf messages
/// name their fields.
pub fn snake_case(name: &str) -> String {
    let mut out = String::with_capacity(name.len() + 4);
    for c in name.chars() {
        if c.is_ascii_uppercase() {
            out.push('_');
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// The class of a road user, as RounD's `class` column names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentClass {
    /// Passenger car.
    Car,
    /// Van.
    Van,
    /// Truck (inD's `truck_bus` reads as this).
    Truck,
    /// Bus.
    Bus,
    /// Truck with trailer, or car with trailer.
    Trailer,
    /// Motorcycle (a vulnerable road user in RounD's counts).
    Motorcycle,
    /// Bicycle.
    Bicycle,
    /// Pedestrian.
    Pedestrian,
}

impl AgentClass {
    /// Every class, vehicles first.
    pub const ALL: [AgentClass; 8] = [
        AgentClass::Car,
        AgentClass::Van,
        AgentClass::Truck,
        AgentClass::Bus,
        AgentClass::Trailer,
        AgentClass::Motorcycle,
        AgentClass::Bicycle,
        AgentClass::Pedestrian,
    ];

    /// The word RounD writes for this class.
    pub fn as_str(self) -> &'static str {
        match self {
            AgentClass::Car => "car",
            AgentClass::Van => "van",
            AgentClass::Truck => "truck",
            AgentClass::Bus => "bus",
            AgentClass::Trailer => "trailer",
            AgentClass::Motorcycle => "motorcycle",
            AgentClass::Bicycle => "bicycle",
            AgentClass::Pedestrian => "pedestrian",
        }
    }

    /// Parses RounD's word for a class; accepts inD's `truck_bus` as a truck.
    pub fn parse(word: &str) -> Option<AgentClass> {
        let class = match word {
            "car" => AgentClass::Car,
            "van" => AgentClass::Van,
            "truck" | "truck_bus" => AgentClass::Truck,
            "bus" => AgentClass::Bus,
            "trailer" => AgentClass::Trailer,
            "motorcycle" => AgentClass::Motorcycle,
            "bicycle" => AgentClass::Bicycle,
            "pedestrian" => AgentClass::Pedestrian,
            _ => return None,
        };
        Some(class)
    }

    /// Whether RounD counts this class among the vulnerable road users (numVRUs).
    pub fn is_vru(self) -> bool {
        matches!(
            self,
            AgentClass::Pedestrian | AgentClass::Bicycle | AgentClass::Motorcycle
        )
    }

    /// A small integer id (0..8) for class-keyed colours and annotation contexts.
    pub fn index(self) -> usize {
        AgentClass::ALL
            .iter()
            .position(|c| *c == self)
            .unwrap_or_default()
    }
}

impl std::fmt::Display for AgentClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The header line of a file with these columns (without the line break).
pub fn header_line(columns: &[Column]) -> String {
    columns.iter().map(|c| c.name).collect::<Vec<_>>().join(",")
}
