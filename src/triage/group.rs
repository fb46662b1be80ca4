//! Grouping the cases: the situations a reviewer compares (where, which maneuver, which
//! vehicle, how crowded, how hard), each with the predictor's and the baseline's errors.
//!
//! Difficulty follows UniTraj's "Kalman difficulty" (Feng et al., "UniTraj: A Unified
//! Framework for Scalable Vehicle Trajectory Prediction", ECCV 2024; `get_kalman_difficulty`
//! in its `unitraj/datasets/common_utils.py`): how far a simple physical extrapolation ends
//! from the truth. UniTraj bins a Kalman filter's FDE at 6 s at fixed edges (30 and 60 m,
//! for highway-scale scenes); roundabout futures are 4 s and much shorter, so the bins here
//! are quantiles of the constant-velocity FDE over the cases triaged.

use serde::Serialize;

use crate::config::AccelerationClass;
use crate::metrics::MISS_DISTANCE_M;
use crate::replay::CaseRecord;

/// A way of grouping cases; every case falls in exactly one group of each grouping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grouping {
    /// True location class (the maneuver's target location, 1..8).
    LocationClass,
    /// True acceleration class.
    AccelerationClass,
    /// Zone at t.
    Zone,
    /// Entry -> exit arm.
    Route,
    /// Vehicle class.
    VehicleClass,
    /// Number of neighbours, binned.
    Neighbours,
    /// Whether the predictor's FDE is worse than the baseline's.
    VersusBaseline,
    /// Whether the maneuver (location or acceleration) was misclassified.
    Maneuver,
    /// Difficulty: quantile bins of the constant-velocity FDE.
    Difficulty,
    /// The recording's location.
    Location,
}

/// Quantile bins of the constant-velocity FDE in a set of cases.
pub const DIFFICULTY_BINS: usize = 5;

/// The difficulty bins of a set of cases: the inner edges of [`DIFFICULTY_BINS`] quantile
/// bins of their constant-velocity FDE.
#[derive(Debug, Clone, PartialEq)]
pub struct DifficultyBins {
    edges: Vec<f64>,
}

impl DifficultyBins {
    /// The bins of the cases `indices` (no edges when none has a constant-velocity FDE).
    pub fn of(cases: &[CaseRecord], indices: &[usize]) -> DifficultyBins {
        let mut values: Vec<f64> = indices
            .iter()
            .map(|&i| cases[i].cv_fde_m)
            .filter(|v| v.is_finite())
            .collect();
        if values.is_empty() {
            return DifficultyBins { edges: Vec::new() };
        }
        values.sort_by(f64::total_cmp);
        let edges = (1..DIFFICULTY_BINS)
            .map(|q| values[(q * values.len() / DIFFICULTY_BINS).min(values.len() - 1)])
            .collect();
        DifficultyBins { edges }
    }

    /// The bin (1 easiest .. [`DIFFICULTY_BINS`] hardest) of a constant-velocity FDE; None
    /// where it is undefined.
    pub fn bin(&self, cv_fde_m: f64) -> Option<u32> {
        if !cv_fde_m.is_finite() || self.edges.is_empty() {
            return None;
        }
        Some(self.edges.iter().filter(|&&e| cv_fde_m >= e).count() as u32 + 1)
    }

    /// The name of bin `q`: its quantile and its range of constant-velocity FDE.
    pub fn name(&self, q: u32) -> String {
        let q0 = q as usize - 1;
        let range = match (q0.checked_sub(1).map(|i| self.edges[i]), self.edges.get(q0)) {
            (None, Some(hi)) => format!("< {hi:.1} m"),
            (Some(lo), Some(hi)) => format!("{lo:.1}-{hi:.1} m"),
            (Some(lo), None) => format!(">= {lo:.1} m"),
            (None, None) => "all".to_string(),
        };
        format!("Q{q} of {DIFFICULTY_BINS} (CV FDE {range})")
    }
}

impl Grouping {
    /// Every grouping, in report order.
    pub const ALL: [Grouping; 10] = [
        Grouping::LocationClass,
        Grouping::AccelerationClass,
        Grouping::Zone,
        Grouping::Route,
        Grouping::VehicleClass,
        Grouping::Neighbours,
        Grouping::VersusBaseline,
        Grouping::Maneuver,
        Grouping::Difficulty,
        Grouping::Location,
    ];

    /// The grouping's title.
    pub fn title(self) -> &'static str {
        match self {
            Grouping::LocationClass => "by true location class",
            Grouping::AccelerationClass => "by true acceleration class",
            Grouping::Zone => "by zone at t",
            Grouping::Route => "by route (entry -> exit arm)",
            Grouping::VehicleClass => "by vehicle class",
            Grouping::Neighbours => "by number of neighbours",
            Grouping::VersusBaseline => "predictor against the baseline (FDE)",
            Grouping::Maneuver => "by maneuver classification",
            Grouping::Difficulty => "by difficulty (quantile bins of the constant-velocity FDE)",
            Grouping::Location => "by recording location",
        }
    }

    /// The group of a case, with a sort key (`bins`: the difficulty bins of the cases
    /// grouped).
    pub fn key(self, case: &CaseRecord, bins: &DifficultyBins) -> (u32, String) {
        match self {
            Grouping::LocationClass => (
                u32::from(case.true_location),
                format!("location {}", case.true_location),
            ),
            Grouping::AccelerationClass => (
                u32::from(case.true_acceleration),
                AccelerationClass::ALL
                    .get(usize::from(case.true_acceleration))
                    .map_or("?", |c| c.as_str())
                    .to_string(),
            ),
            Grouping::Zone => (u32::from(case.zone), format!("zone {}", case.zone)),
            Grouping::Route => (0, format!("{} -> {}", case.entry_arm, case.exit_arm)),
            Grouping::VehicleClass => (case.class.index() as u32, case.class.as_str().to_string()),
            Grouping::Neighbours => {
                let n = case.neighbours;
                let (key, name) = match n {
                    0 => (0, "0"),
                    1 => (1, "1"),
                    2 => (2, "2"),
                    3..=4 => (3, "3-4"),
                    5..=8 => (5, "5-8"),
                    _ => (9, "9+"),
                };
                (key, format!("{name} neighbours"))
            }
            Grouping::VersusBaseline => {
                if case.errors.fde_m > case.baseline_errors.fde_m {
                    (0, "worse than the baseline".to_string())
                } else {
                    (1, "as good or better".to_string())
                }
            }
            Grouping::Maneuver => match case.misclassified() {
                Some(true) => (0, "misclassified".to_string()),
                Some(false) => (1, "right".to_string()),
                None => (2, "no maneuver heads".to_string()),
            },
            Grouping::Difficulty => match bins.bin(case.cv_fde_m) {
                Some(q) => (q, bins.name(q)),
                None => (u32::MAX, "no constant-velocity FDE".to_string()),
            },
            Grouping::Location => (
                case.location_id,
                crate::round::location_label(case.location_id),
            ),
        }
    }
}

/// The errors of one group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupStats {
    /// The group's name.
    pub name: String,
    /// Cases in it.
    pub cases: usize,
    /// Mean ADE, m.
    pub ade_m: f64,
    /// Mean FDE, m.
    pub fde_m: f64,
    /// RMSE at exactly 1..4 s over the cases whose truth reaches it, m.
    pub rmse_m: [f64; 4],
    /// Share of cases with minFDE above the miss distance.
    pub miss_rate: f64,
    /// Mean brier-minFDE, m.
    pub brier_min_fde_m: f64,
    /// Share of the cases whose truth reaches 4 s that lie inside the most probable mode's
    /// 1-sigma ellipse there (a calibrated Gaussian: 39.3 %).
    pub inside_1_sigma_4s: f64,
    /// ... inside its 2-sigma ellipse (a calibrated Gaussian: 86.5 %).
    pub inside_2_sigma_4s: f64,
    /// The baseline's mean FDE, m.
    pub baseline_fde_m: f64,
    /// Share of cases where the predictor's FDE is worse than the baseline's.
    pub worse_than_baseline: f64,
    /// Share of cases with the maneuver right (None without maneuver heads).
    pub maneuver_accuracy: Option<f64>,
}

/// Figures of a set of cases.
pub fn stats(name: &str, cases: &[&CaseRecord]) -> GroupStats {
    let n = cases.len().max(1) as f64;
    let mean = |f: &dyn Fn(&CaseRecord) -> f64| {
        let values: Vec<f64> = cases
            .iter()
            .map(|c| f(c))
            .filter(|v| v.is_finite())
            .collect();
        if values.is_empty() {
            f64::NAN
        } else {
            values.iter().sum::<f64>() / values.len() as f64
        }
    };
    let mut rmse_m = [f64::NAN; 4];
    for (h, slot) in rmse_m.iter_mut().enumerate() {
        *slot = mean(&|c| c.errors.error_at_m[h].powi(2)).sqrt();
    }
    let inside = |sigmas: f64| {
        mean(&|c| match c.radius_at[3] {
            r if r.is_finite() => f64::from(u8::from(r <= sigmas)),
            _ => f64::NAN,
        })
    };
    let judged: Vec<bool> = cases.iter().filter_map(|c| c.misclassified()).collect();
    GroupStats {
        name: name.to_string(),
        cases: cases.len(),
        ade_m: mean(&|c| c.errors.ade_m),
        fde_m: mean(&|c| c.errors.fde_m),
        rmse_m,
        miss_rate: cases
            .iter()
            .filter(|c| c.errors.min_fde_m > MISS_DISTANCE_M)
            .count() as f64
            / n,
        brier_min_fde_m: mean(&|c| c.brier_min_fde_m),
        inside_1_sigma_4s: inside(1.0),
        inside_2_sigma_4s: inside(2.0),
        baseline_fde_m: mean(&|c| c.baseline_errors.fde_m),
        worse_than_baseline: cases
            .iter()
            .filter(|c| c.errors.fde_m > c.baseline_errors.fde_m)
            .count() as f64
            / n,
        maneuver_accuracy: (!judged.is_empty())
            .then(|| judged.iter().filter(|m| !**m).count() as f64 / judged.len() as f64),
    }
}

/// The groups of one grouping, in key order.
pub fn group(cases: &[CaseRecord], indices: &[usize], grouping: Grouping) -> Vec<GroupStats> {
    let bins = match grouping {
        Grouping::Difficulty => DifficultyBins::of(cases, indices),
        _ => DifficultyBins { edges: Vec::new() },
    };
    let mut groups: std::collections::BTreeMap<(u32, String), Vec<&CaseRecord>> =
        Default::default();
    for &i in indices {
        groups
            .entry(grouping.key(&cases[i], &bins))
            .or_default()
            .push(&cases[i]);
    }
    groups
        .into_iter()
        .map(|((_, name), members)| stats(&name, &members))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::triage::select::tests::case;

    #[test]
    fn every_grouping_partitions_the_cases() {
        let mut cases: Vec<CaseRecord> =
            (0..40).map(|i| case(i % 7, i * 4, f64::from(i))).collect();
        for (i, c) in cases.iter_mut().enumerate() {
            c.neighbours = i % 11;
            c.zone = [1, 101, 112][i % 3];
            c.true_location = (i % 8) as u8 + 1;
            c.baseline_errors.fde_m = 20.0;
        }
        let among: Vec<usize> = (0..cases.len()).filter(|i| i % 5 != 0).collect();
        for grouping in Grouping::ALL {
            let groups = group(&cases, &among, grouping);
            assert_eq!(
                groups.iter().map(|g| g.cases).sum::<usize>(),
                among.len(),
                "{grouping:?}"
            );
        }
        let versus = group(&cases, &among, Grouping::VersusBaseline);
        assert_eq!(versus[0].name, "worse than the baseline");
        assert_eq!(versus[0].cases, among.iter().filter(|&&i| i > 20).count());
        let all: Vec<&CaseRecord> = among.iter().map(|&i| &cases[i]).collect();
        let s = stats("all", &all);
        let rmse4 =
            (all.iter().map(|c| c.errors.fde_m.powi(2)).sum::<f64>() / all.len() as f64).sqrt();
        assert!((s.rmse_m[3] - rmse4).abs() < 1e-12);
        assert_eq!(s.maneuver_accuracy, Some(0.0));
        // The test cases' radius at 4 s is 2.5: outside both ellipses.
        assert_eq!((s.inside_1_sigma_4s, s.inside_2_sigma_4s), (0.0, 0.0));
    }

    #[test]
    fn difficulty_bins_are_quantiles_of_the_constant_velocity_fde() {
        let mut cases: Vec<CaseRecord> = (0..100).map(|i| case(i, 4, 1.0)).collect();
        for (i, c) in cases.iter_mut().enumerate() {
            c.cv_fde_m = i as f64 / 10.0;
        }
        cases[7].cv_fde_m = f64::NAN;
        let all: Vec<usize> = (0..cases.len()).collect();
        let bins = DifficultyBins::of(&cases, &all);
        assert_eq!(bins.edges.len(), DIFFICULTY_BINS - 1);
        let groups = group(&cases, &all, Grouping::Difficulty);
        assert_eq!(groups.len(), DIFFICULTY_BINS + 1);
        // 99 defined values in five bins of 19 or 20, the undefined one last.
        assert!(
            groups[..DIFFICULTY_BINS]
                .iter()
                .all(|g| (19..=20).contains(&g.cases))
        );
        assert_eq!(groups[DIFFICULTY_BINS].name, "no constant-velocity FDE");
        assert!(
            groups[0].name.starts_with("Q1 of 5 (CV FDE < "),
            "{}",
            groups[0].name
        );
        assert!(groups[4].name.contains(">= "), "{}", groups[4].name);
        assert_eq!(bins.bin(0.0), Some(1));
        assert_eq!(bins.bin(1e9), Some(DIFFICULTY_BINS as u32));
        cases[3].location_id = 1;
        let locations = group(&cases, &all, Grouping::Location);
        assert_eq!(locations.len(), 2);
        assert_eq!(locations[1].cases, 1);
        assert!(
            locations[0].name.contains("Neuweiler"),
            "{}",
            locations[0].name
        );
    }
}
