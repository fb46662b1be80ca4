//! Grouping the cases: the situations a reviewer compares (where, which maneuver, which
//! vehicle, how crowded), each with the predictor's and the baseline's errors.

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
}

impl Grouping {
    /// Every grouping, in report order.
    pub const ALL: [Grouping; 8] = [
        Grouping::LocationClass,
        Grouping::AccelerationClass,
        Grouping::Zone,
        Grouping::Route,
        Grouping::VehicleClass,
        Grouping::Neighbours,
        Grouping::VersusBaseline,
        Grouping::Maneuver,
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
        }
    }

    /// The group of a case, with a sort key.
    pub fn key(self, case: &CaseRecord) -> (u32, String) {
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
    let mut groups: std::collections::BTreeMap<(u32, String), Vec<&CaseRecord>> =
        Default::default();
    for &i in indices {
        groups
            .entry(grouping.key(&cases[i]))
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
    }
}
