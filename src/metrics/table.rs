//! The evaluation table as text.

use super::accumulator::Figures;
use super::calibration::Coverage;
use super::legibility::LegibilityBin;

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
    let legible: Vec<(&str, &Vec<LegibilityBin>)> = rows
        .iter()
        .filter_map(|r| Some((r.name.as_str(), r.legibility.as_ref()?)))
        .collect();
    if let Some((_, first)) = legible.first() {
        let _ = writeln!(
            out,
            "Location head right in the ring sectors at exits, by time before the vehicle leaves the sector, into the exit or on round (samples in brackets):"
        );
        let _ = write!(out, "{:<w$}", "");
        for bin in first.iter() {
            let label = match bin.to_s {
                Some(to) => format!("{}-{} s", bin.from_s, to),
                None => format!(">= {} s", bin.from_s),
            };
            let _ = write!(out, " {label:>14}");
        }
        let _ = writeln!(out);
        for (name, bins) in &legible {
            let _ = write!(out, "{name:<w$}");
            for bin in bins.iter() {
                let cell = if bin.samples > 0 {
                    format!("{:.0}% ({})", 100.0 * bin.location_accuracy, bin.samples)
                } else {
                    "-".into()
                };
                let _ = write!(out, " {cell:>14}");
            }
            let _ = writeln!(out);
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

/// In against out of distribution, one line per row name found in both: the position RMSE at
/// 4 s on each and their ratio, that RMSE as a share of constant velocity's on the same set,
/// minFDE, the miss rate, NLL and the share of truths inside the 2-sigma ellipse at 4 s.
pub fn generalisation_table(inside: &[Figures], outside: &[Figures]) -> String {
    use std::fmt::Write as _;
    let w = inside
        .iter()
        .map(|r| r.name.len())
        .max()
        .unwrap_or(0)
        .max(8);
    let cv = |rows: &[Figures]| {
        rows.iter()
            .find(|r| r.name == "CV")
            .map_or(f64::NAN, |r| r.rmse_m[3])
    };
    let (cv_in, cv_out) = (cv(inside), cv(outside));
    let pair = |a: Option<f64>, b: Option<f64>, pct: bool| {
        let one = |v: Option<f64>| match v {
            Some(v) if v.is_finite() && pct => format!("{:.0}%", 100.0 * v),
            Some(v) if v.is_finite() => format!("{v:.2}"),
            _ => "-".into(),
        };
        format!("{} / {}", one(a), one(b))
    };
    let inside_2_sigma = |r: &Figures| {
        r.coverage
            .as_ref()
            .and_then(|c| c.horizons.last())
            .map(|h| h.inside_2_sigma)
    };
    let mut out = String::from(
        "in / out of distribution (RMSE position only at 4 s; xCV: as a share of constant \
         velocity's on the same set; 2-sigma: truths inside the 2-sigma ellipse at 4 s, 86.5 % \
         if calibrated):\n",
    );
    let _ = writeln!(
        out,
        "{:<w$} {:>15} {:>6} {:>13} {:>13} {:>11} {:>15} {:>11}",
        "", "RMSE 4 s (m)", "ratio", "xCV", "minFDE (m)", "miss", "NLL", "2-sigma"
    );
    for a in inside {
        let Some(b) = outside.iter().find(|b| b.name == a.name) else {
            continue;
        };
        let (ra, rb) = (a.rmse_m[3], b.rmse_m[3]);
        let _ = writeln!(
            out,
            "{:<w$} {:>15} {:>6} {:>13} {:>13} {:>11} {:>15} {:>11}",
            a.name,
            pair(Some(ra), Some(rb), false),
            format!("{:.2}x", rb / ra),
            pair(Some(ra / cv_in), Some(rb / cv_out), false),
            pair(Some(a.min_fde_m), Some(b.min_fde_m), false),
            pair(Some(a.miss_rate), Some(b.miss_rate), true),
            pair(a.nll, b.nll, false),
            pair(inside_2_sigma(a), inside_2_sigma(b), true),
        );
    }
    out
}
