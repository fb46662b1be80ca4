//! The triage report: markdown with the figures, the worst cases, the groups and SVG plots.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::group::GroupStats;
use super::names::{maneuver_name, predicted_name};
use super::plot;
use super::{Input, TriageError, TriageOptions, TriageReport};
use crate::config::AccelerationClass;
use crate::metrics::table;
use crate::replay::CaseRecord;

fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".to_string()
    }
}

fn percent(v: f64) -> String {
    if v.is_finite() {
        format!("{:.0}%", 100.0 * v)
    } else {
        "-".to_string()
    }
}

/// A markdown table of groups.
pub(crate) fn group_table(out: &mut String, groups: &[GroupStats], total: usize) {
    let _ = writeln!(
        out,
        "| group | cases | share | ADE | FDE | RMSE 1 s | 2 s | 3 s | 4 s | miss (minFDE > 2 m) | brier-minFDE | inside 1σ / 2σ at 4 s | baseline FDE | worse than baseline | maneuver right |"
    );
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for g in groups {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {} | {} | {} |",
            g.name,
            g.cases,
            percent(g.cases as f64 / total.max(1) as f64),
            cell(g.ade_m),
            cell(g.fde_m),
            cell(g.rmse_m[0]),
            cell(g.rmse_m[1]),
            cell(g.rmse_m[2]),
            cell(g.rmse_m[3]),
            percent(g.miss_rate),
            cell(g.brier_min_fde_m),
            percent(g.inside_1_sigma_4s),
            percent(g.inside_2_sigma_4s),
            cell(g.baseline_fde_m),
            percent(g.worse_than_baseline),
            g.maneuver_accuracy.map_or("-".to_string(), percent)
        );
    }
}

/// The RMSE at 1..4 s of the baseline over a set of cases.
fn baseline_rmse(cases: &[&CaseRecord]) -> [f64; 4] {
    let mut out = [f64::NAN; 4];
    for (h, slot) in out.iter_mut().enumerate() {
        let sq: Vec<f64> = cases
            .iter()
            .map(|c| c.baseline_errors.error_at_m[h])
            .filter(|v| v.is_finite())
            .map(|v| v * v)
            .collect();
        if !sq.is_empty() {
            *slot = (sq.iter().sum::<f64>() / sq.len() as f64).sqrt();
        }
    }
    out
}

/// Writes the plots of the selected cases into `dir/plots`; returns (title, file) pairs.
fn write_plots(
    report: &TriageReport,
    model: &str,
    baseline: &str,
    dir: &Path,
) -> Result<Vec<(String, PathBuf)>, TriageError> {
    let cases: Vec<&CaseRecord> = report.selected.iter().map(|&i| &report.cases[i]).collect();
    let all = super::stats("all", &cases);
    let mut plots = Vec::new();
    let mut save = |name: &str, title: &str, svg: String| -> Result<(), TriageError> {
        let path = dir.join("plots").join(format!("{name}.svg"));
        crate::fsio::write_atomically(&path, svg.as_bytes())?;
        plots.push((title.to_string(), path));
        Ok(())
    };
    save(
        "error_by_horizon",
        "RMSE by horizon",
        plot::horizons(
            "RMSE by horizon (position only, exactly 1..4 s)",
            &[
                (model.to_string(), all.rmse_m),
                (baseline.to_string(), baseline_rmse(&cases)),
            ],
        )?,
    )?;
    let zones = super::group(&report.cases, &report.selected, super::Grouping::Zone);
    save(
        "error_by_zone",
        "mean FDE by zone",
        plot::bars(
            "Mean FDE by zone at t",
            "FDE (m)",
            &zones.iter().map(|g| g.name.clone()).collect::<Vec<_>>(),
            &[
                (model.to_string(), zones.iter().map(|g| g.fde_m).collect()),
                (
                    baseline.to_string(),
                    zones.iter().map(|g| g.baseline_fde_m).collect(),
                ),
            ],
        )?,
    )?;
    // Mean FDE by true maneuver: acceleration class rows, location class columns.
    let mut sum = vec![vec![(0.0f64, 0usize); 8]; 3];
    for c in &cases {
        if c.errors.fde_m.is_finite() && (1..=8).contains(&c.true_location) {
            let cell =
                &mut sum[usize::from(c.true_acceleration).min(2)][usize::from(c.true_location - 1)];
            cell.0 += c.errors.fde_m;
            cell.1 += 1;
        }
    }
    let mean: Vec<Vec<f64>> = sum
        .iter()
        .map(|r| {
            r.iter()
                .map(|(s, n)| if *n > 0 { s / *n as f64 } else { f64::NAN })
                .collect()
        })
        .collect();
    let top = mean
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(1e-9, f64::max);
    let locations: Vec<String> = (1..=8).map(|l| format!("L{l}")).collect();
    let accelerations: Vec<String> = AccelerationClass::ALL
        .iter()
        .map(|a| a.as_str().to_string())
        .collect();
    save(
        "error_by_maneuver",
        "mean FDE by true maneuver",
        plot::heatmap(
            "Mean FDE (m) by true maneuver; cell: FDE (cases)",
            ("location class", "acceleration"),
            (&locations, &accelerations),
            &mean
                .iter()
                .zip(&sum)
                .map(|(r, s)| {
                    r.iter()
                        .zip(s)
                        .map(|(v, (_, n))| {
                            if *n > 0 {
                                format!("{v:.1} ({n})")
                            } else {
                                String::new()
                            }
                        })
                        .collect()
                })
                .collect::<Vec<_>>(),
            &mean
                .iter()
                .map(|r| r.iter().map(|v| v / top).collect())
                .collect::<Vec<_>>(),
        )?,
    )?;
    if let Some(coverage) = report
        .figures
        .iter()
        .rev()
        .find(|f| f.name == model)
        .and_then(|f| f.coverage.as_ref())
    {
        let mut series: Vec<(String, Vec<f64>)> = coverage
            .horizons
            .iter()
            .map(|h| {
                (
                    format!("{model} at {:.2} s", h.time_s),
                    h.reliability.clone(),
                )
            })
            .collect();
        series.push((
            format!("{model}, every step"),
            coverage.reliability_all_steps.clone(),
        ));
        save(
            "reliability",
            "reliability of the predicted uncertainty",
            plot::reliability(
                "Truths inside the most probable mode's ellipses",
                &coverage.levels,
                &series,
            )?,
        )?;
    }
    if cases.iter().any(|c| c.predicted_location.is_some()) {
        let confusion = |n: usize, pick: &dyn Fn(&CaseRecord) -> Option<(usize, usize)>| {
            let mut counts = vec![vec![0usize; n]; n];
            for c in &cases {
                if let Some((t, p)) = pick(c).filter(|(t, p)| *t < n && *p < n) {
                    counts[t][p] += 1;
                }
            }
            let text: Vec<Vec<String>> = counts
                .iter()
                .map(|r| r.iter().map(|v| v.to_string()).collect())
                .collect();
            let shade: Vec<Vec<f64>> = counts
                .iter()
                .map(|r| {
                    let total = r.iter().sum::<usize>().max(1) as f64;
                    r.iter().map(|v| *v as f64 / total).collect()
                })
                .collect();
            (text, shade)
        };
        let (text, shade) = confusion(8, &|c| {
            Some((
                usize::from(c.true_location.checked_sub(1)?),
                usize::from(c.predicted_location?.checked_sub(1)?),
            ))
        });
        save(
            "confusion_location",
            "confusion matrix of the location class",
            plot::heatmap(
                "Location class: true (rows) against predicted (columns), counts",
                ("predicted", "true"),
                (&locations, &locations),
                &text,
                &shade,
            )?,
        )?;
        let (text, shade) = confusion(3, &|c| {
            Some((
                usize::from(c.true_acceleration),
                usize::from(c.predicted_acceleration?),
            ))
        });
        save(
            "confusion_acceleration",
            "confusion matrix of the acceleration class",
            plot::heatmap(
                "Acceleration class: true (rows) against predicted (columns), counts",
                ("predicted", "true"),
                (&accelerations, &accelerations),
                &text,
                &shade,
            )?,
        )?;
    }
    Ok(plots)
}

/// The calibration of the uncertainty: shares inside the 1- and 2-sigma ellipses per
/// horizon and per maneuver group, against a Gaussian's.
fn coverage_section(md: &mut String, model: &str, coverage: &crate::metrics::Coverage) {
    let _ = writeln!(
        md,
        "## Calibration of the uncertainty

Where the truth falls in {model}'s most probable mode: the share inside its 1-sigma and 2-sigma ellipses, against a calibrated Gaussian's {} and {} (the reliability plot below shows every level). Verdict: **{}** (mean deviation from the diagonal {:+.1} points, {:+.1} in the tail, mean absolute {:.1}).
",
        percent1(coverage.expected_inside_1_sigma),
        percent1(coverage.expected_inside_2_sigma),
        coverage.verdict.as_str(),
        100.0 * coverage.mean_deviation,
        100.0 * coverage.tail_deviation,
        100.0 * coverage.calibration_error
    );
    let _ = write!(md, "| | ");
    for h in &coverage.horizons {
        let _ = write!(md, "{:.2} s | ", h.time_s);
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(coverage.horizons.len()));
    let _ = write!(md, "| all |");
    for h in &coverage.horizons {
        let _ = write!(
            md,
            " {} / {} ({}) |",
            percent1(h.inside_1_sigma),
            percent1(h.inside_2_sigma),
            h.samples
        );
    }
    let _ = writeln!(md);
    for g in coverage.by_acceleration.iter().chain(&coverage.by_location) {
        if g.samples.iter().all(|&n| n == 0) {
            continue;
        }
        let _ = write!(md, "| {} |", g.group);
        for h in 0..g.samples.len() {
            let _ = write!(
                md,
                " {} / {} ({}) |",
                percent1(g.inside_1_sigma[h]),
                percent1(g.inside_2_sigma[h]),
                g.samples[h]
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(
        md,
        "
Cells: inside 1σ / inside 2σ (predictions whose truth reaches the horizon).
"
    );
}

fn percent1(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}%", 100.0 * v)
    } else {
        "-".to_string()
    }
}

/// Writes `report.md` and its plots into `dir`; returns the files written.
pub(crate) fn write(
    report: &TriageReport,
    inputs: &[Input],
    model: &str,
    options: &TriageOptions,
    dir: &Path,
) -> Result<Vec<PathBuf>, TriageError> {
    let baseline = options.baseline.name();
    let plots = write_plots(report, model, baseline, dir)?;
    let mut md = String::new();
    let recordings: Vec<String> = inputs
        .iter()
        .map(|i| {
            format!(
                "{:02} ({})",
                i.bag.recording_meta().recording_id,
                i.bag.path().display()
            )
        })
        .collect();
    let _ = writeln!(md, "# Triage of {model}\n");
    let _ = writeln!(md, "- recordings: {}", recordings.join(", "));
    let _ = writeln!(
        md,
        "- frames: {}",
        options
            .frames
            .map_or("all".to_string(), |(a, b)| format!("{a}..={b}"))
    );
    let _ = writeln!(md, "- baseline: {baseline}");
    let _ = writeln!(
        md,
        "- predictions: {} (one every 4 frames per vehicle in a relevant zone)",
        report.predictions
    );
    let _ = writeln!(
        md,
        "- filter: {} ({} cases pass)",
        options.filter.describe(),
        report.selected.len()
    );
    let _ = writeln!(
        md,
        "- ranked by: {}, at most {} case(s) per track\n",
        options.metric.name(),
        options.per_track
    );
    let _ = writeln!(
        md,
        "## Figures over every prediction\n\nThe same figures as `roundview eval` on the same samples.\n\n```\n{}```\n",
        table(&report.figures)
    );
    if let Some(coverage) = report
        .figures
        .iter()
        .find(|f| f.name == model)
        .and_then(|f| f.coverage.as_ref())
    {
        coverage_section(&mut md, model, coverage);
    }
    let context = options.context_s;
    let _ = writeln!(
        md,
        "## Worst cases\n\nEach case is in [worst.rrd](worst.rrd) (`rerun worst.rrd`) with {context:.0} s of context before and after, on the `review` timeline at the time given below; in the viewer, the list `triage/cases` links each case's entity `world/cases/<rank>` and the state lane `triage/case` marks its span.\n"
    );
    let _ = writeln!(
        md,
        "| rank | recording | track | frame | time (s) | class | zone | route | true maneuver | predicted | {} | FDE | baseline FDE | speed (m/s) | neighbours | review time (s) |",
        options.metric.name()
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for (rank, &i) in report.worst.iter().enumerate() {
        let c = &report.cases[i];
        let start = super::worst::review_start_s(rank, context);
        let _ = writeln!(
            md,
            "| [{}](worst.rrd) | {:02} | {} | {} | {:.2} | {} | {} | {} -> {} | {} | {} | {} | {} | {} | {:.1} | {} | {:.0}-{:.0} |",
            rank + 1,
            c.recording_id,
            c.track_id,
            c.frame,
            c.time_s,
            c.class.as_str(),
            c.zone,
            c.entry_arm,
            c.exit_arm,
            maneuver_name(c.true_location, c.true_acceleration),
            predicted_name(c),
            cell(options.metric.of(c)),
            cell(c.errors.fde_m),
            cell(c.baseline_errors.fde_m),
            c.speed_mps,
            c.neighbours,
            start,
            start + 2.0 * context
        );
    }
    if options.clips {
        let _ = writeln!(
            md,
            "\nEach case as a clip ({context:.0} s before and after t, following the ego; the MP4 beside each):\n"
        );
        for (rank, &i) in report.worst.iter().enumerate() {
            let c = &report.cases[i];
            let _ = writeln!(
                md,
                "**{}.** recording {:02}, track {}, frame {} ([MP4]({}))\n\n![case {}]({})\n",
                rank + 1,
                c.recording_id,
                c.track_id,
                c.frame,
                super::clip_name(rank, "mp4"),
                rank + 1,
                super::clip_name(rank, "gif")
            );
        }
    }
    let _ = writeln!(md, "\n## Plots\n");
    for (title, path) in &plots {
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let _ = writeln!(md, "### {title}\n\n![{title}](plots/{name})\n");
    }
    let _ = writeln!(
        md,
        "## Groups\n\nEvery grouping splits the {} selected cases; RMSE over the cases whose truth reaches the horizon.\n",
        report.selected.len()
    );
    for (grouping, groups) in &report.groups {
        let _ = writeln!(md, "### {}\n", grouping.title());
        group_table(&mut md, groups, report.selected.len());
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "## The metrics table\n\n`{}` holds one row per selected case; its columns:\n",
        if options.csv {
            "metrics.csv"
        } else {
            "metrics.parquet"
        }
    );
    for (name, what) in super::COLUMNS {
        let _ = writeln!(md, "- `{name}`: {what}");
    }
    let path = dir.join("report.md");
    crate::fsio::write_atomically(&path, md.as_bytes())?;
    let mut files: Vec<PathBuf> = plots.into_iter().map(|(_, p)| p).collect();
    files.insert(0, path);
    Ok(files)
}
