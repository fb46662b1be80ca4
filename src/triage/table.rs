//! The per-case metrics table: one row per prediction, as a polars frame written to Parquet
//! (and CSV on request).

use std::path::Path;

use polars::prelude::*;

use super::group::DifficultyBins;
use crate::config::AccelerationClass;
use crate::metrics::{MISS_DISTANCE_M, SampleErrors};
use crate::replay::CaseRecord;

/// The table's columns and what each holds (README documents the same list).
pub const COLUMNS: [(&str, &str); 49] = [
    (
        "model",
        "the predictor's name (3D-A-W is the anchor model's mixture mean)",
    ),
    ("recording_id", "recording id"),
    (
        "location_id",
        "the recording's location id (RounD: 0 Neuweiler, 1 Kackertstrasse, 2 Thiergarten)",
    ),
    ("track_id", "the ego's track id"),
    ("frame", "frame t of the prediction"),
    ("time_s", "time of frame t in the recording, s"),
    ("class", "the ego's class (RounD's word)"),
    ("zone", "zone id at t"),
    (
        "zone_location_class",
        "location class (1..8) of the zone at t",
    ),
    ("entry_arm", "arm the ego entered from (- when not seen)"),
    ("exit_arm", "arm the ego left by (- when not seen)"),
    ("route", "entry -> exit arm"),
    ("true_location", "true location class, 1..8"),
    ("true_acceleration", "true acceleration class"),
    (
        "predicted_location",
        "argmax of the location head (null without maneuvers)",
    ),
    ("predicted_acceleration", "argmax of the acceleration head"),
    ("p_true_location", "probability of the true location class"),
    (
        "p_true_acceleration",
        "probability of the true acceleration class",
    ),
    (
        "p_predicted_location",
        "probability of the predicted location class",
    ),
    (
        "p_predicted_acceleration",
        "probability of the predicted acceleration class",
    ),
    (
        "maneuver_right",
        "both heads right (null without maneuvers)",
    ),
    ("neighbours", "neighbours pooled"),
    ("speed_mps", "speed at t, m/s"),
    ("ade_m", "average displacement of the point estimate, m"),
    ("fde_m", "displacement at the last step the truth has, m"),
    (
        "rmse_1s_m",
        "displacement at exactly 1 s (a group's RMSE is the root of the mean of the squares), m",
    ),
    ("rmse_2s_m", "displacement at exactly 2 s, m"),
    ("rmse_3s_m", "displacement at exactly 3 s, m"),
    (
        "rmse_4s_m",
        "displacement at exactly 4 s (null when the truth ends earlier), m",
    ),
    ("min_ade_m", "minADE over the modes, m"),
    ("min_fde_m", "minFDE over the modes, m"),
    (
        "brier_min_fde_m",
        "brier-minFDE (Argoverse 2): FDE of the mode with the lowest FDE plus (1 - its probability)^2, m",
    ),
    (
        "nll",
        "mean negative log-likelihood of the truth under the mixture",
    ),
    (
        "radius_1s",
        "Mahalanobis radius of the truth in the most probable mode at the step nearest 1 s (inside its 1-sigma ellipse: at most 1)",
    ),
    ("radius_2s", "the same at the step nearest 2 s"),
    ("radius_3s", "the same at the step nearest 3 s"),
    (
        "radius_4s",
        "the same at 4 s (null when the truth ends earlier)",
    ),
    ("miss", "FDE above 2 m"),
    ("min_miss", "minFDE above 2 m"),
    ("baseline_ade_m", "the baseline's ADE, m"),
    ("baseline_fde_m", "the baseline's FDE, m"),
    (
        "baseline_rmse_1s_m",
        "the baseline's displacement at 1 s, m",
    ),
    (
        "baseline_rmse_2s_m",
        "the baseline's displacement at 2 s, m",
    ),
    (
        "baseline_rmse_3s_m",
        "the baseline's displacement at 3 s, m",
    ),
    (
        "baseline_rmse_4s_m",
        "the baseline's displacement at 4 s, m",
    ),
    ("baseline_miss", "the baseline's FDE above 2 m"),
    (
        "worse_than_baseline",
        "the predictor's FDE above the baseline's",
    ),
    (
        "cv_fde_m",
        "the constant-velocity FDE, whatever the baseline: the case's difficulty, m",
    ),
    (
        "difficulty",
        "quantile bin of cv_fde_m among the cases in the table: 1 (easiest) .. 5 (hardest)",
    ),
];

/// Errors of writing the table.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// polars failed to build or write the table.
    #[error("{}: {message}", path.display())]
    Polars {
        /// The file.
        path: std::path::PathBuf,
        /// What polars said.
        message: String,
    },
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn acceleration_name(index: u8) -> String {
    AccelerationClass::ALL
        .get(usize::from(index))
        .map_or("?", |c| c.as_str())
        .to_string()
}

/// The cases `indices` of `cases` as a frame with the columns of [`COLUMNS`].
pub fn frame(model: &str, cases: &[CaseRecord], indices: &[usize]) -> PolarsResult<DataFrame> {
    let rows: Vec<&CaseRecord> = indices.iter().map(|&i| &cases[i]).collect();
    let bins = DifficultyBins::of(cases, indices);
    let f64s = |f: &dyn Fn(&CaseRecord) -> f64| -> Vec<Option<f64>> {
        rows.iter().map(|c| finite(f(c))).collect()
    };
    let u32s = |f: &dyn Fn(&CaseRecord) -> u32| -> Vec<u32> { rows.iter().map(|c| f(c)).collect() };
    let strings =
        |f: &dyn Fn(&CaseRecord) -> String| -> Vec<String> { rows.iter().map(|c| f(c)).collect() };
    let bools =
        |f: &dyn Fn(&CaseRecord) -> bool| -> Vec<bool> { rows.iter().map(|c| f(c)).collect() };
    let errors = |prefix: &str, e: &dyn Fn(&CaseRecord) -> SampleErrors| -> Vec<Column> {
        let mut out = vec![
            Column::new(format!("{prefix}ade_m").into(), f64s(&|c| e(c).ade_m)),
            Column::new(format!("{prefix}fde_m").into(), f64s(&|c| e(c).fde_m)),
        ];
        for h in 0..4 {
            out.push(Column::new(
                format!("{prefix}rmse_{}s_m", h + 1).into(),
                f64s(&|c| e(c).error_at_m[h]),
            ));
        }
        out
    };
    let n = rows.len();
    let mut columns = vec![
        Column::new("model".into(), vec![model.to_string(); n]),
        Column::new("recording_id".into(), u32s(&|c| c.recording_id)),
        Column::new("location_id".into(), u32s(&|c| c.location_id)),
        Column::new("track_id".into(), u32s(&|c| c.track_id)),
        Column::new("frame".into(), u32s(&|c| c.frame)),
        Column::new("time_s".into(), f64s(&|c| c.time_s)),
        Column::new("class".into(), strings(&|c| c.class.as_str().to_string())),
        Column::new("zone".into(), u32s(&|c| u32::from(c.zone))),
        Column::new(
            "zone_location_class".into(),
            rows.iter()
                .map(|c| (c.zone_location_class > 0).then_some(u32::from(c.zone_location_class)))
                .collect::<Vec<_>>(),
        ),
        Column::new("entry_arm".into(), strings(&|c| c.entry_arm.clone())),
        Column::new("exit_arm".into(), strings(&|c| c.exit_arm.clone())),
        Column::new(
            "route".into(),
            strings(&|c| format!("{} -> {}", c.entry_arm, c.exit_arm)),
        ),
        Column::new(
            "true_location".into(),
            u32s(&|c| u32::from(c.true_location)),
        ),
        Column::new(
            "true_acceleration".into(),
            strings(&|c| acceleration_name(c.true_acceleration)),
        ),
        Column::new(
            "predicted_location".into(),
            rows.iter()
                .map(|c| c.predicted_location.map(u32::from))
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "predicted_acceleration".into(),
            rows.iter()
                .map(|c| c.predicted_acceleration.map(acceleration_name))
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "p_true_location".into(),
            rows.iter()
                .map(|c| c.true_location_probability)
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "p_true_acceleration".into(),
            rows.iter()
                .map(|c| c.true_acceleration_probability)
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "p_predicted_location".into(),
            rows.iter()
                .map(|c| c.predicted_location_probability)
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "p_predicted_acceleration".into(),
            rows.iter()
                .map(|c| c.predicted_acceleration_probability)
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "maneuver_right".into(),
            rows.iter()
                .map(|c| c.misclassified().map(|m| !m))
                .collect::<Vec<_>>(),
        ),
        Column::new("neighbours".into(), u32s(&|c| c.neighbours as u32)),
        Column::new("speed_mps".into(), f64s(&|c| c.speed_mps)),
    ];
    columns.extend(errors("", &|c| c.errors));
    columns.extend([
        Column::new("min_ade_m".into(), f64s(&|c| c.errors.min_ade_m)),
        Column::new("min_fde_m".into(), f64s(&|c| c.errors.min_fde_m)),
        Column::new("brier_min_fde_m".into(), f64s(&|c| c.brier_min_fde_m)),
        Column::new("nll".into(), f64s(&|c| c.nll)),
    ]);
    for h in 0..4 {
        columns.push(Column::new(
            format!("radius_{}s", h + 1).into(),
            f64s(&|c| c.radius_at[h]),
        ));
    }
    columns.extend([
        Column::new("miss".into(), bools(&|c| c.errors.fde_m > MISS_DISTANCE_M)),
        Column::new(
            "min_miss".into(),
            bools(&|c| c.errors.min_fde_m > MISS_DISTANCE_M),
        ),
    ]);
    columns.extend(errors("baseline_", &|c| c.baseline_errors));
    columns.extend([
        Column::new(
            "baseline_miss".into(),
            bools(&|c| c.baseline_errors.fde_m > MISS_DISTANCE_M),
        ),
        Column::new(
            "worse_than_baseline".into(),
            bools(&|c| c.errors.fde_m > c.baseline_errors.fde_m),
        ),
        Column::new("cv_fde_m".into(), f64s(&|c| c.cv_fde_m)),
        Column::new(
            "difficulty".into(),
            rows.iter()
                .map(|c| bins.bin(c.cv_fde_m))
                .collect::<Vec<_>>(),
        ),
    ]);
    DataFrame::new(n, columns)
}

/// Writes `frame` as Parquet (zstd), or as CSV when `csv`, through a temporary file.
pub fn write(frame: &mut DataFrame, path: &Path, csv: bool) -> Result<(), TableError> {
    let error = |message: String| TableError::Polars {
        path: path.to_path_buf(),
        message,
    };
    crate::fsio::write_via_temporary(
        path,
        |tmp| {
            let file = std::fs::File::create(tmp).map_err(|e| error(e.to_string()))?;
            let mut out = std::io::BufWriter::new(file);
            if csv {
                CsvWriter::new(&mut out)
                    .include_header(true)
                    .finish(frame)
                    .map_err(|e| error(e.to_string()))?;
            } else {
                ParquetWriter::new(&mut out)
                    .with_compression(ParquetCompression::Zstd(None))
                    .finish(frame)
                    .map_err(|e| error(e.to_string()))?;
            }
            use std::io::Write as _;
            out.flush().map_err(|e| error(e.to_string()))
        },
        |e| error(e.to_string()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_has_the_documented_columns() {
        let df = frame("3D-A-W", &[], &[]).unwrap();
        let names: Vec<String> = df
            .get_column_names()
            .iter()
            .map(|n| n.to_string())
            .collect();
        let documented: Vec<String> = COLUMNS.iter().map(|(n, _)| n.to_string()).collect();
        assert_eq!(names, documented);
    }
}
