//! The evaluation table as text.

use super::accumulator::Figures;
use super::calibration::Coverage;

/// The evaluation table as text: both conventions and the other figures.
pub fn table(rows: &[Figures]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    // The name column fits the longest row name (models side by side have long ones).
    let w = rows.iter().map(|r| r.name.len()).max().unwrap_or(0).max(8);
    let cell = |v: f64| {
        if v.is_finite() {
            format!("{v:.2}")
        } else {
            "-".into()
        }
    };
    let block = |out: &mut String, title: &str, values: &dyn Fn(&Figures) -> [f64; 4]| {
        let _ = writeln!(out, "{title}");
        let _ = writeln!(
            out,
            "{:<w$} {:>6} {:>6} {:>6} {:>6}",
            "", "1 s", "2 s", "3 s", "4 s"
        );
        for r in rows {
            let v = values(r);
            let _ = writeln!(
                out,
                "{:<w$} {:>6} {:>6} {:>6} {:>6}",
                r.name,
                cell(v[0]),
                cell(v[1]),
                cell(v[2]),
                cell(v[3])
            );
        }
    };
    block(
        &mut out,
        "RMSE (m), paper convention (mean of per-step RMSEs over steps 1-6, 7-12, 13-18, 19-25; heading term for 3-D):",
        &|r| r.rmse_paper_m,
    );
    block(
        &mut out,
        "RMSE (m), position only at exactly 1, 2, 3, 4 s:",
        &|r| r.rmse_m,
    );
    let _ = writeln!(
        out,
        "{:<w$} {:>7} {:>6} {:>6} {:>7} {:>7} {:>6} {:>7} {:>7} {:>6} {:>6}",
        "", "samples", "ADE", "FDE", "minADE", "minFDE", "bminFDE", "miss", "NLL", "loc", "acc"
    );
    for r in rows {
        let opt = |v: Option<f64>, pct: bool| {
            v.map_or("-".to_string(), |v| {
                if pct {
                    format!("{:.0}%", 100.0 * v)
                } else {
                    format!("{v:.2}")
                }
            })
        };
        let _ = writeln!(
            out,
            "{:<w$} {:>7} {:>6} {:>6} {:>7} {:>7} {:>7} {:>6} {:>7} {:>6} {:>6}",
            r.name,
            r.samples,
            cell(r.ade_m),
            cell(r.fde_m),
            cell(r.min_ade_m),
            cell(r.min_fde_m),
            opt(r.brier_min_fde_m, false),
            format!("{:.0}%", 100.0 * r.miss_rate),
            opt(r.nll, false),
            opt(r.location_accuracy, true),
            opt(r.acceleration_accuracy, true)
        );
    }
    let calibrated: Vec<(&str, &Coverage)> = rows
        .iter()
        .filter_map(|r| Some((r.name.as_str(), r.coverage.as_ref()?)))
        .collect();
    if let Some((_, first)) = calibrated.first() {
        let _ = writeln!(
            out,
            "Share of truths inside the most probable mode's 1- and 2-sigma ellipses (a calibrated Gaussian: {:.1} % and {:.1} %):",
            100.0 * first.expected_inside_1_sigma,
            100.0 * first.expected_inside_2_sigma
        );
        let _ = write!(out, "{:<w$}", "");
        for h in &first.horizons {
            let _ = write!(out, " {:>13}", format!("{:.2} s", h.time_s));
        }
        let _ = writeln!(out, " {:>7}  verdict", "error");
        for (name, coverage) in &calibrated {
            let _ = write!(out, "{name:<w$}");
            for h in &coverage.horizons {
                let _ = write!(
                    out,
                    " {:>13}",
                    format!(
                        "{} / {}",
                        percent(h.inside_1_sigma),
                        percent(h.inside_2_sigma)
                    )
                );
            }
            let _ = writeln!(
                out,
                " {:>7}  {}",
                percent(coverage.calibration_error),
                coverage.verdict.as_str()
            );
        }
    }
    out
}

fn percent(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}%", 100.0 * v)
    } else {
        "-".into()
    }
}
