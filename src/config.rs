//! The method's constants (METHOD.md) as one serde configuration with the paper's defaults,
//! saved with every model so that a model directory explains itself.

use serde::{Deserialize, Serialize};

/// The three acceleration classes of the method, in index order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AccelerationClass {
    /// |lonAcceleration| within the threshold.
    ConstantSpeed = 0,
    /// lonAcceleration below minus the threshold.
    SlowingDown = 1,
    /// lonAcceleration above the threshold.
    SpeedingUp = 2,
}

impl AccelerationClass {
    /// Every class in index order.
    pub const ALL: [AccelerationClass; 3] = [
        AccelerationClass::ConstantSpeed,
        AccelerationClass::SlowingDown,
        AccelerationClass::SpeedingUp,
    ];

    /// The class of a longitudinal acceleration.
    pub fn of(lon_acceleration_mps2: f64, threshold_mps2: f64) -> AccelerationClass {
        if lon_acceleration_mps2 > threshold_mps2 {
            AccelerationClass::SpeedingUp
        } else if lon_acceleration_mps2 < -threshold_mps2 {
            AccelerationClass::SlowingDown
        } else {
            AccelerationClass::ConstantSpeed
        }
    }

    /// A short human name.
    pub fn as_str(self) -> &'static str {
        match self {
            AccelerationClass::ConstantSpeed => "constant speed",
            AccelerationClass::SlowingDown => "slowing down",
            AccelerationClass::SpeedingUp => "speeding up",
        }
    }
}

/// A maneuver of the method: a location class (0-based: location class `location + 1` of the
/// zones) and an acceleration class (0 constant speed, 1 slowing down, 2 speeding up), and
/// its mode index `k = acceleration * locations + location`, the one encoding of the anchors,
/// the modes and the maneuver probabilities.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mode {
    /// Location class, 0-based.
    pub location: usize,
    /// Acceleration class index.
    pub acceleration: usize,
}

impl Mode {
    /// The maneuver of mode `k` among `locations` location classes.
    pub fn of(k: usize, locations: usize) -> Mode {
        Mode {
            location: k % locations,
            acceleration: k / locations,
        }
    }

    /// Its mode index among `locations` location classes.
    pub fn index(self, locations: usize) -> usize {
        self.acceleration * locations + self.location
    }

    /// Its location class as the zones number it, 1-based.
    pub fn location_class(self) -> u8 {
        self.location as u8 + 1
    }
}

/// The index of the largest value (the last of equal ones; 0 for none).
pub fn argmax(values: &[f32]) -> usize {
    values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

/// The sample and label conventions of the method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MethodConfig {
    /// Source frames per sample step (25 Hz / 4 = 6.25 Hz).
    pub downsample: usize,
    /// History points, the current pose included (t-48 .. t).
    pub history_steps: usize,
    /// Future points (t+4 .. t+100).
    pub future_steps: usize,
    /// Source frames a track needs before t to make a sample.
    pub min_history_frames: usize,
    /// Threshold of the acceleration classes in m/s^2.
    pub acceleration_threshold_mps2: f64,
    /// Number of location classes.
    pub num_locations: usize,
    /// Number of acceleration classes.
    pub num_acceleration_classes: usize,
    /// Frame rate of the recordings the steps are counted in (RounD's 25 Hz). Written to a
    /// model's config.json only when it is another, so the shipped files keep their bytes.
    #[serde(skip_serializing_if = "is_round_frame_rate")]
    pub frame_rate_hz: f64,
}

/// RounD's frame rate, Hz.
const ROUND_FRAME_RATE_HZ: f64 = 25.0;

fn is_round_frame_rate(hz: &f64) -> bool {
    *hz == ROUND_FRAME_RATE_HZ
}

impl MethodConfig {
    /// Seconds per sample step (0.16 s: 4 frames at 25 Hz).
    pub fn step_s(&self) -> f64 {
        self.downsample as f64 / self.frame_rate_hz
    }
}

impl Default for MethodConfig {
    fn default() -> Self {
        MethodConfig {
            downsample: 4,
            history_steps: 13,
            future_steps: 25,
            min_history_frames: 50,
            acceleration_threshold_mps2: 0.2,
            num_locations: 8,
            num_acceleration_classes: 3,
            frame_rate_hz: ROUND_FRAME_RATE_HZ,
        }
    }
}

/// The fields in which two configurations differ, as `field: a against b` (their
/// serialized values; nested fields as `outer.inner`).
pub fn differences<T: Serialize>(a: &T, b: &T) -> Vec<String> {
    fn walk(prefix: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for key in keys {
                    let null = serde_json::Value::Null;
                    let name = match prefix {
                        "" => key.clone(),
                        _ => format!("{prefix}.{key}"),
                    };
                    walk(
                        &name,
                        x.get(key).unwrap_or(&null),
                        y.get(key).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push(format!("{prefix}: {a} against {b}")),
            _ => {}
        }
    }
    let (a, b) = (serde_json::to_value(a), serde_json::to_value(b));
    let mut out = Vec::new();
    match (a, b) {
        (Ok(a), Ok(b)) => walk("", &a, &b, &mut out),
        _ => out.push("(not comparable)".to_string()),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mode_index_encodes_its_maneuver_once() {
        for k in 0..24 {
            let mode = Mode::of(k, 8);
            assert_eq!(mode.index(8), k);
            assert!(mode.location < 8 && mode.acceleration < 3);
        }
        assert_eq!(
            Mode::of(19, 8),
            Mode {
                location: 3,
                acceleration: 2
            }
        );
        assert_eq!(Mode::of(19, 8).location_class(), 4);
        assert_eq!(argmax(&[0.1, 0.7, 0.7, 0.2]), 2);
        assert_eq!(argmax(&[]), 0);
    }

    #[test]
    fn acceleration_classes_split_at_the_threshold() {
        assert_eq!(
            AccelerationClass::of(0.2, 0.2),
            AccelerationClass::ConstantSpeed
        );
        assert_eq!(
            AccelerationClass::of(-0.2, 0.2),
            AccelerationClass::ConstantSpeed
        );
        assert_eq!(
            AccelerationClass::of(0.21, 0.2),
            AccelerationClass::SpeedingUp
        );
        assert_eq!(
            AccelerationClass::of(-0.21, 0.2),
            AccelerationClass::SlowingDown
        );
    }
}
