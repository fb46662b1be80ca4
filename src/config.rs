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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
