//! How road users and zones look wherever roundview draws them (Foxglove scenes, Rerun
//! recordings, reports): one colour and one height per class, one colour per location class.

use crate::round::AgentClass;

/// An sRGB colour.
pub type Rgb = [u8; 3];

/// The colour of a road-user class.
pub fn class_color(class: AgentClass) -> Rgb {
    match class {
        AgentClass::Car => [66, 135, 245],
        AgentClass::Van => [41, 182, 246],
        AgentClass::Truck => [255, 152, 0],
        AgentClass::Bus => [255, 87, 34],
        AgentClass::Trailer => [191, 120, 60],
        AgentClass::Motorcycle => [171, 71, 188],
        AgentClass::Bicycle => [102, 187, 106],
        AgentClass::Pedestrian => [255, 235, 59],
    }
}

/// A plausible height of a road-user class in m (RounD has none; used to draw boxes in 3-D).
pub fn class_height_m(class: AgentClass) -> f64 {
    match class {
        AgentClass::Car => 1.5,
        AgentClass::Van => 2.0,
        AgentClass::Truck | AgentClass::Trailer => 3.5,
        AgentClass::Bus => 3.2,
        AgentClass::Motorcycle | AgentClass::Bicycle | AgentClass::Pedestrian => 1.7,
    }
}

/// The colour of a location class (1..8); grey for zones outside the method's classes.
pub fn location_color(class: Option<u8>) -> Rgb {
    const COLORS: [Rgb; 8] = [
        [230, 25, 75],
        [60, 180, 75],
        [255, 225, 25],
        [0, 130, 200],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
    ];
    match class {
        Some(c @ 1..=8) => COLORS[usize::from(c) - 1],
        _ => [150, 150, 150],
    }
}

/// The colours of the series of a plot (horizons, models), in order.
pub const SERIES_COLORS: [Rgb; 5] = [
    [230, 80, 60],
    [60, 130, 230],
    [60, 180, 90],
    [200, 120, 220],
    [90, 90, 90],
];

/// How a line string of a Lanelet2 map is drawn: its colour, opacity (0..255) and width in m.
pub fn lane_marking(style: crate::site::lanelet2::BoundaryStyle) -> (Rgb, u8, f64) {
    use crate::site::lanelet2::BoundaryStyle;
    match style {
        BoundaryStyle::Solid | BoundaryStyle::Dashed => ([245, 245, 245], 230, 0.12),
        BoundaryStyle::Edge => ([235, 175, 60], 230, 0.2),
        BoundaryStyle::Virtual => ([170, 170, 170], 110, 0.05),
    }
}

/// The dashes of a dashed lane marking, m: a German urban guide line (Leitlinie) is 3 m of
/// line and 6 m of gap (RMS, Richtlinien für die Markierung von Straßen).
pub const LANE_DASH_M: (f64, f64) = (3.0, 6.0);
