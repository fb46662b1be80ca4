//! Comparing two models on the same predictions: joined by (recording, track, frame), the
//! cases where model A is worse than model B by the ranking metric, listed and grouped.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::group::{DifficultyBins, Grouping};
use super::names::maneuver_name;
use super::{Input, TableError, TriageError, TriageOptions, io_error, measure};
use crate::replay::{CaseRecord, ReplayModel};

/// What a comparison found and wrote.
#[derive(Debug, Clone)]
pub struct CompareReport {
    /// The two models' names.
    pub names: [String; 2],
    /// Cases both models predicted (and that pass the filter): (index in A's, index in B's).
    pub pairs: Vec<(usize, usize)>,
    /// Pairs where A is worse than B, worst first (indices into `pairs`).
    pub a_worse: Vec<usize>,
    /// Pairs where B is worse than A, worst first.
    pub b_worse: Vec<usize>,
    /// A's and B's cases.
    pub cases: [Vec<CaseRecord>; 2],
    /// The files written.
    pub files: Vec<PathBuf>,
}

impl CompareReport {
    /// The metric of both models for pair `p` and A minus B.
    pub fn values(&self, p: usize, options: &TriageOptions) -> (f64, f64, f64) {
        let (a, b) = self.pairs[p];
        let (va, vb) = (
            options.metric.of(&self.cases[0][a]),
            options.metric.of(&self.cases[1][b]),
        );
        (va, vb, va - vb)
    }
}

fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".to_string()
    }
}

/// Compares `models` (A, B, with display names `names`) on `inputs`; writes
/// `compare.md`, `compare.parquet` (or `.csv`), `a_worse.rrd` (the cases where A loses
/// most against B, one per track, drawn with both models' predictions) and `b_worse.rrd`
/// (where B loses most) into `out_dir`.
pub fn compare(
    inputs: &[Input],
    models: [ReplayModel; 2],
    names: [String; 2],
    options: &TriageOptions,
    out_dir: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<CompareReport, TriageError> {
    let a = measure(inputs, models[0].predictor, options, progress)?;
    let b = measure(inputs, models[1].predictor, options, progress)?;
    let key = |c: &CaseRecord| (c.recording_id, c.track_id, c.frame);
    let in_b: HashMap<(u32, u32, u32), usize> = b
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| (key(c), i))
        .collect();
    let pairs: Vec<(usize, usize)> = a
        .cases
        .iter()
        .enumerate()
        .filter(|(_, c)| options.filter.accepts(c))
        .filter_map(|(i, c)| in_b.get(&key(c)).map(|&j| (i, j)))
        .collect();
    let mut report = CompareReport {
        names,
        pairs,
        a_worse: Vec::new(),
        b_worse: Vec::new(),
        cases: [a.cases, b.cases],
        files: Vec::new(),
    };
    let diffs: Vec<f64> = (0..report.pairs.len())
        .map(|p| report.values(p, options).2)
        .collect();
    let mut order: Vec<usize> = (0..diffs.len()).filter(|&p| diffs[p].is_finite()).collect();
    order.sort_by(|&x, &y| diffs[y].total_cmp(&diffs[x]));
    report.a_worse = order.iter().copied().filter(|&p| diffs[p] > 0.0).collect();
    report.b_worse = order
        .iter()
        .rev()
        .copied()
        .filter(|&p| diffs[p] < 0.0)
        .collect();
    std::fs::create_dir_all(out_dir).map_err(io_error(out_dir))?;
    let table_path = out_dir.join(if options.csv {
        "compare.csv"
    } else {
        "compare.parquet"
    });
    let mut df = compare_frame(&report, options).map_err(|e| TableError::Polars {
        path: table_path.clone(),
        message: e.to_string(),
    })?;
    super::table::write(&mut df, &table_path, options.csv)?;
    let md_path = out_dir.join("compare.md");
    let md = markdown(&report, options, &diffs);
    crate::fsio::write_atomically(&md_path, md.as_bytes())?;
    // The cases where A loses most (and where B does), one per track, each drawn with both
    // models' predictions side by side (the loser's view first).
    let mut files = vec![md_path, table_path];
    for (loser, file) in [(0, "a_worse.rrd"), (1, "b_worse.rrd")] {
        let rrd = out_dir.join(file);
        let losses = if loser == 0 {
            &report.a_worse
        } else {
            &report.b_worse
        };
        let mut seen = std::collections::HashSet::new();
        let top: Vec<usize> = losses
            .iter()
            .map(|&p| {
                let (a, b) = report.pairs[p];
                if loser == 0 { a } else { b }
            })
            .filter(|&i| {
                let c = &report.cases[loser][i];
                seen.insert((c.recording_id, c.track_id))
            })
            .take(options.top)
            .collect();
        let order = [models[loser], models[1 - loser]];
        let title = format!(
            "The {} cases where {} loses most against {} ({}, one per track)",
            top.len(),
            models[loser].name,
            models[1 - loser].name,
            options.metric.name()
        );
        super::worst::write(
            inputs,
            &order,
            &report.cases[loser],
            &top,
            options,
            &title,
            &rrd,
        )?;
        files.push(rrd);
    }
    report.files = files;
    Ok(report)
}

fn compare_frame(report: &CompareReport, options: &TriageOptions) -> PolarsResult<DataFrame> {
    let n = report.pairs.len();
    let a = |p: usize| &report.cases[0][report.pairs[p].0];
    let b = |p: usize| &report.cases[1][report.pairs[p].1];
    let finite = |v: f64| v.is_finite().then_some(v);
    let f =
        |g: &dyn Fn(usize) -> f64| -> Vec<Option<f64>> { (0..n).map(|p| finite(g(p))).collect() };
    let columns = vec![
        Column::new(
            "recording_id".into(),
            (0..n).map(|p| a(p).recording_id).collect::<Vec<_>>(),
        ),
        Column::new(
            "track_id".into(),
            (0..n).map(|p| a(p).track_id).collect::<Vec<_>>(),
        ),
        Column::new(
            "frame".into(),
            (0..n).map(|p| a(p).frame).collect::<Vec<_>>(),
        ),
        Column::new("time_s".into(), f(&|p| a(p).time_s)),
        Column::new(
            "class".into(),
            (0..n)
                .map(|p| a(p).class.as_str().to_string())
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "zone".into(),
            (0..n).map(|p| u32::from(a(p).zone)).collect::<Vec<_>>(),
        ),
        Column::new(
            "route".into(),
            (0..n)
                .map(|p| format!("{} -> {}", a(p).entry_arm, a(p).exit_arm))
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "true_maneuver".into(),
            (0..n)
                .map(|p| maneuver_name(a(p).true_location, a(p).true_acceleration))
                .collect::<Vec<_>>(),
        ),
        Column::new("a_model".into(), vec![report.names[0].clone(); n]),
        Column::new("b_model".into(), vec![report.names[1].clone(); n]),
        Column::new("a_metric".into(), f(&|p| report.values(p, options).0)),
        Column::new("b_metric".into(), f(&|p| report.values(p, options).1)),
        Column::new("a_minus_b".into(), f(&|p| report.values(p, options).2)),
        Column::new("a_ade_m".into(), f(&|p| a(p).errors.ade_m)),
        Column::new("b_ade_m".into(), f(&|p| b(p).errors.ade_m)),
        Column::new("a_fde_m".into(), f(&|p| a(p).errors.fde_m)),
        Column::new("b_fde_m".into(), f(&|p| b(p).errors.fde_m)),
    ];
    DataFrame::new(n, columns)
}

fn markdown(report: &CompareReport, options: &TriageOptions, diffs: &[f64]) -> String {
    let [na, nb] = &report.names;
    let metric = options.metric.name();
    let mut md = format!("# {na} (A) against {nb} (B)\n\n");
    let finite: Vec<usize> = (0..diffs.len()).filter(|&p| diffs[p].is_finite()).collect();
    let mean = |g: &dyn Fn(usize) -> f64, among: &[usize]| {
        if among.is_empty() {
            f64::NAN
        } else {
            among.iter().map(|&p| g(p)).sum::<f64>() / among.len() as f64
        }
    };
    let _ = writeln!(
        md,
        "- cases both predicted: {} (filter: {}); {} compared on {metric}\n- mean {metric}: A {}, B {}\n- A worse on {} cases ({:.0}%), B worse on {} ({:.0}%)\n",
        report.pairs.len(),
        options.filter.describe(),
        finite.len(),
        cell(mean(&|p| report.values(p, options).0, &finite)),
        cell(mean(&|p| report.values(p, options).1, &finite)),
        report.a_worse.len(),
        100.0 * report.a_worse.len() as f64 / finite.len().max(1) as f64,
        report.b_worse.len(),
        100.0 * report.b_worse.len() as f64 / finite.len().max(1) as f64,
    );
    for (title, list) in [
        ("Where A is worse than B", &report.a_worse),
        ("Where B is worse than A", &report.b_worse),
    ] {
        let _ = writeln!(
            md,
            "## {title} (top {}, at most {} per track)\n\n| recording | track | frame | time (s) | zone | route | true maneuver | A | B | A - B |\n|---|---|---|---|---|---|---|---|---|---|",
            options.top.min(list.len()),
            options.per_track.max(1)
        );
        let mut per_track: HashMap<(u32, u32), usize> = HashMap::new();
        let shown = list
            .iter()
            .copied()
            .filter(|&p| {
                let c = &report.cases[0][report.pairs[p].0];
                let n = per_track.entry((c.recording_id, c.track_id)).or_default();
                *n += 1;
                *n <= options.per_track.max(1)
            })
            .take(options.top);
        for p in shown {
            let c = &report.cases[0][report.pairs[p].0];
            let (va, vb, d) = report.values(p, options);
            let _ = writeln!(
                md,
                "| {:02} | {} | {} | {:.2} | {} | {} -> {} | {} | {} | {} | {} |",
                c.recording_id,
                c.track_id,
                c.frame,
                c.time_s,
                c.zone,
                c.entry_arm,
                c.exit_arm,
                maneuver_name(c.true_location, c.true_acceleration),
                cell(va),
                cell(vb),
                cell(d)
            );
        }
        md.push('\n');
    }
    let _ = writeln!(md, "## Groups\n");
    let a_cases: Vec<usize> = finite.iter().map(|&p| report.pairs[p].0).collect();
    let bins = DifficultyBins::of(&report.cases[0], &a_cases);
    for grouping in Grouping::ALL {
        if grouping == Grouping::VersusBaseline || grouping == Grouping::Maneuver {
            continue;
        }
        let mut groups: std::collections::BTreeMap<(u32, String), Vec<usize>> = Default::default();
        for &p in &finite {
            groups
                .entry(grouping.key(&report.cases[0][report.pairs[p].0], &bins))
                .or_default()
                .push(p);
        }
        let _ = writeln!(
            md,
            "### {}\n\n| group | cases | A worse | mean A | mean B | mean A - B |\n|---|---|---|---|---|---|",
            grouping.title()
        );
        for ((_, name), members) in groups {
            let worse = members.iter().filter(|&&p| diffs[p] > 0.0).count();
            let _ = writeln!(
                md,
                "| {name} | {} | {:.0}% | {} | {} | {} |",
                members.len(),
                100.0 * worse as f64 / members.len().max(1) as f64,
                cell(mean(&|p| report.values(p, options).0, &members)),
                cell(mean(&|p| report.values(p, options).1, &members)),
                cell(mean(&|p| diffs[p], &members)),
            );
        }
        md.push('\n');
    }
    md
}
