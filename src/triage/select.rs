//! Which cases a reviewer looks at: the metric they are ranked by, the filters, the ranking.

use crate::config::AccelerationClass;
use crate::replay::CaseRecord;
use crate::round::AgentClass;

/// A per-case metric to rank by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Displacement at exactly 4 s (cases whose future ends earlier rank last).
    Fde4s,
    /// Displacement at the last step the truth has.
    Fde,
    /// Average displacement.
    Ade,
    /// Displacement at exactly 1 s.
    Rmse1s,
    /// Displacement at exactly 2 s.
    Rmse2s,
    /// Displacement at exactly 3 s.
    Rmse3s,
    /// minADE over the modes.
    MinAde,
    /// minFDE over the modes.
    MinFde,
    /// Mixture negative log-likelihood.
    Nll,
    /// FDE minus the baseline's FDE: where the predictor loses most against physics.
    VsBaseline,
}

impl Metric {
    /// Every metric.
    pub const ALL: [Metric; 10] = [
        Metric::Fde4s,
        Metric::Fde,
        Metric::Ade,
        Metric::Rmse1s,
        Metric::Rmse2s,
        Metric::Rmse3s,
        Metric::MinAde,
        Metric::MinFde,
        Metric::Nll,
        Metric::VsBaseline,
    ];

    /// How the command line spells it (`fde-4s`, `min-fde`, ...).
    pub fn cli_name(self) -> &'static str {
        match self {
            Metric::Fde4s => "fde-4s",
            Metric::Fde => "fde",
            Metric::Ade => "ade",
            Metric::Rmse1s => "rmse-1s",
            Metric::Rmse2s => "rmse-2s",
            Metric::Rmse3s => "rmse-3s",
            Metric::MinAde => "min-ade",
            Metric::MinFde => "min-fde",
            Metric::Nll => "nll",
            Metric::VsBaseline => "vs-baseline",
        }
    }

    /// The metric's value for a case (NaN where it is undefined).
    pub fn of(self, case: &CaseRecord) -> f64 {
        let e = &case.errors;
        match self {
            Metric::Fde4s => e.error_at_m[3],
            Metric::Fde => e.fde_m,
            Metric::Ade => e.ade_m,
            Metric::Rmse1s => e.error_at_m[0],
            Metric::Rmse2s => e.error_at_m[1],
            Metric::Rmse3s => e.error_at_m[2],
            Metric::MinAde => e.min_ade_m,
            Metric::MinFde => e.min_fde_m,
            Metric::Nll => case.nll,
            Metric::VsBaseline => e.fde_m - case.baseline_errors.fde_m,
        }
    }

    /// The name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Fde4s => "FDE at 4 s (m)",
            Metric::Fde => "FDE (m)",
            Metric::Ade => "ADE (m)",
            Metric::Rmse1s => "error at 1 s (m)",
            Metric::Rmse2s => "error at 2 s (m)",
            Metric::Rmse3s => "error at 3 s (m)",
            Metric::MinAde => "minADE (m)",
            Metric::MinFde => "minFDE (m)",
            Metric::Nll => "NLL",
            Metric::VsBaseline => "FDE - baseline FDE (m)",
        }
    }
}

/// A maneuver to select: a location class, optionally with an acceleration class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ManeuverFilter {
    /// Location class, 1..8.
    pub location: u8,
    /// Acceleration class, any when None.
    pub acceleration: Option<AccelerationClass>,
}

impl std::str::FromStr for ManeuverFilter {
    type Err = String;

    /// `LOCATION` or `LOCATION:ACCELERATION`, e.g. `3` or `3:slowing_down`.
    fn from_str(text: &str) -> Result<ManeuverFilter, String> {
        let (location, acceleration) = match text.split_once(':') {
            Some((l, a)) => (l, Some(a)),
            None => (text, None),
        };
        let location: u8 = location
            .trim()
            .parse()
            .ok()
            .filter(|l| (1..=8).contains(l))
            .ok_or_else(|| format!("expected a location class 1..8, found {location:?}"))?;
        let acceleration = match acceleration {
            None => None,
            Some(a) => Some(
                AccelerationClass::ALL
                    .into_iter()
                    .find(|c| {
                        let words = c.as_str().replace(' ', "_");
                        words == a.trim() || c.as_str() == a.trim()
                    })
                    .ok_or_else(|| {
                        format!(
                            "expected an acceleration class (constant_speed, slowing_down, speeding_up), found {a:?}"
                        )
                    })?,
            ),
        };
        Ok(ManeuverFilter {
            location,
            acceleration,
        })
    }
}

/// The filters a reviewer sets; a case passes when it passes every one that is set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    /// Only these vehicle classes.
    pub classes: Option<Vec<AgentClass>>,
    /// Only cases in these zones at t.
    pub zones: Option<Vec<u16>>,
    /// Only these true maneuvers.
    pub maneuvers: Option<Vec<ManeuverFilter>>,
    /// Only cases with at least this FDE, m.
    pub min_fde_m: Option<f64>,
}

impl Filter {
    /// Whether `case` passes.
    pub fn accepts(&self, case: &CaseRecord) -> bool {
        self.classes
            .as_ref()
            .is_none_or(|c| c.contains(&case.class))
            && self.zones.as_ref().is_none_or(|z| z.contains(&case.zone))
            && self.maneuvers.as_ref().is_none_or(|m| {
                m.iter().any(|f| {
                    f.location == case.true_location
                        && f.acceleration
                            .is_none_or(|a| a as u8 == case.true_acceleration)
                })
            })
            && self.min_fde_m.is_none_or(|min| case.errors.fde_m >= min)
    }

    /// The filter in words, for reports ("none" when nothing is set).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(c) = &self.classes {
            let names: Vec<&str> = c.iter().map(|c| c.as_str()).collect();
            parts.push(format!("class {}", names.join(", ")));
        }
        if let Some(z) = &self.zones {
            parts.push(format!("zone {z:?}"));
        }
        if let Some(m) = &self.maneuvers {
            let names: Vec<String> = m
                .iter()
                .map(|f| match f.acceleration {
                    Some(a) => format!("{}:{}", f.location, a.as_str()),
                    None => f.location.to_string(),
                })
                .collect();
            parts.push(format!("maneuver {}", names.join(", ")));
        }
        if let Some(min) = self.min_fde_m {
            parts.push(format!("FDE >= {min} m"));
        }
        if parts.is_empty() {
            "none".to_string()
        } else {
            parts.join("; ")
        }
    }
}

/// The cases `among` ordered worst first by `metric` (undefined values last), keeping at
/// most `per_track` cases of one track so that the top of the list shows distinct
/// situations, and at most `top` in all.
pub fn rank(
    cases: &[CaseRecord],
    among: &[usize],
    metric: Metric,
    per_track: usize,
    top: usize,
) -> Vec<usize> {
    let mut order: Vec<usize> = among.to_vec();
    let key = |i: usize| {
        let v = metric.of(&cases[i]);
        if v.is_nan() { f64::NEG_INFINITY } else { v }
    };
    order.sort_by(|&a, &b| {
        key(b).total_cmp(&key(a)).then_with(|| {
            let (x, y) = (&cases[a], &cases[b]);
            (x.recording_id, x.track_id, x.frame).cmp(&(y.recording_id, y.track_id, y.frame))
        })
    });
    let mut taken: std::collections::HashMap<(u32, u32), usize> = Default::default();
    let mut out = Vec::new();
    for i in order {
        if out.len() >= top {
            break;
        }
        let count = taken
            .entry((cases[i].recording_id, cases[i].track_id))
            .or_default();
        if *count < per_track.max(1) {
            *count += 1;
            out.push(i);
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::metrics::SampleErrors;

    pub(crate) fn case(track_id: u32, frame: u32, fde: f64) -> CaseRecord {
        let errors = SampleErrors {
            ade_m: fde / 2.0,
            fde_m: fde,
            error_at_m: [fde / 8.0, fde / 4.0, fde / 2.0, fde],
            min_ade_m: fde / 3.0,
            min_fde_m: fde / 2.0,
        };
        CaseRecord {
            recording_id: 2,
            location_id: 0,
            track_id,
            frame,
            time_s: f64::from(frame) / 25.0,
            class: AgentClass::Car,
            zone: 101,
            zone_location_class: 4,
            entry_arm: "S".into(),
            exit_arm: "N".into(),
            true_location: 4,
            true_acceleration: 0,
            predicted_location: Some(4),
            predicted_acceleration: Some(1),
            true_location_probability: Some(0.7),
            true_acceleration_probability: Some(0.2),
            predicted_location_probability: Some(0.7),
            predicted_acceleration_probability: Some(0.6),
            neighbours: 2,
            speed_mps: 6.0,
            errors,
            nll: 1.0,
            brier_min_fde_m: fde / 2.0 + 0.25,
            radius_at: [0.5, 1.0, 1.5, 2.5],
            baseline_errors: errors,
            cv_fde_m: fde,
        }
    }

    #[test]
    fn ranking_is_worst_first_with_one_case_per_track_and_undefined_last() {
        let mut cases = vec![
            case(1, 4, 3.0),
            case(1, 8, 9.0),
            case(2, 4, 5.0),
            case(3, 4, 1.0),
        ];
        cases[3].errors.error_at_m[3] = f64::NAN;
        let all: Vec<usize> = (0..cases.len()).collect();
        assert_eq!(rank(&cases, &all, Metric::Fde4s, 1, 10), vec![1, 2, 3]);
        assert_eq!(rank(&cases, &all, Metric::Fde4s, 2, 10), vec![1, 2, 0, 3]);
        assert_eq!(rank(&cases, &all, Metric::Fde4s, 2, 2), vec![1, 2]);
        assert_eq!(rank(&cases, &[0, 3], Metric::Fde4s, 1, 10), vec![0, 3]);
    }

    #[test]
    fn maneuver_filters_parse_and_select() {
        let f: ManeuverFilter = "3:slowing_down".parse().unwrap();
        assert_eq!(f.location, 3);
        assert_eq!(f.acceleration, Some(AccelerationClass::SlowingDown));
        assert!("9".parse::<ManeuverFilter>().is_err());
        assert!(
            "2:fast"
                .parse::<ManeuverFilter>()
                .unwrap_err()
                .contains("fast")
        );
        let c = case(1, 4, 3.0);
        let only = |m: &str| Filter {
            maneuvers: Some(vec![m.parse().unwrap()]),
            ..Filter::default()
        };
        assert!(only("4").accepts(&c) && only("4:constant_speed").accepts(&c));
        assert!(!only("4:speeding_up").accepts(&c) && !only("5").accepts(&c));
        let fde = Filter {
            min_fde_m: Some(3.5),
            classes: Some(vec![AgentClass::Car]),
            ..Filter::default()
        };
        assert!(!fde.accepts(&c) && fde.accepts(&case(1, 4, 4.0)));
    }
}
