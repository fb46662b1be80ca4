//! Cases in words: maneuvers as the report, the table and the viewer name them.

use crate::config::AccelerationClass;
use crate::replay::CaseRecord;

/// A maneuver in words: location class and acceleration class.
pub(crate) fn maneuver_name(location: u8, acceleration: u8) -> String {
    let a = AccelerationClass::ALL
        .get(usize::from(acceleration))
        .map_or("?", |c| c.as_str());
    format!("L{location} {a}")
}

/// The predicted maneuver of a case in words ("-" without maneuver heads).
pub(crate) fn predicted_name(case: &CaseRecord) -> String {
    match (case.predicted_location, case.predicted_acceleration) {
        (Some(l), Some(a)) => maneuver_name(l, a),
        _ => "-".to_string(),
    }
}
