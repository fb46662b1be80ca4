//! `roundview triage`: a vehicle made to drive against the model ranks first, the groups
//! add up, the metrics table reads back with its documented columns, the figures agree with
//! `roundview eval`, bad inputs are clear errors, and `--compare` lists both directions.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use polars::prelude::*;
use roundview::round::{AgentClass, DatasetFolder, read_recording, write_recording};
use roundview::site::{Site, ZoneKind};

use crate::util::{run_err, run_ok, short_dataset};

/// The short recording with one car made to drive against the model: at its fastest in the
/// ring it backs up along its own path at the speed it came. Its folder, its MCAP, the car's
/// track id. (A dead stop is not enough here: the anchor model's mixture mean hedges with its
/// slowing-down anchors, so a stop costs less at 4 s than the worst route confusions.)
fn reversing_car() -> &'static (tempfile::TempDir, PathBuf, u32) {
    static CELL: OnceLock<(tempfile::TempDir, PathBuf, u32)> = OnceLock::new();
    CELL.get_or_init(|| {
        let files = DatasetFolder::open(short_dataset())
            .unwrap()
            .recording(2)
            .unwrap();
        let mut recording = read_recording(&files).unwrap();
        let site = Site::neuweiler();
        let t = &recording.tracks;
        // The fastest ring row of a car seen 6 s before it and 6 s after it.
        let mut best: Option<(usize, f64)> = None;
        for (meta, rows) in recording.tracks_meta.iter().zip(&recording.track_rows) {
            if meta.class != AgentClass::Car {
                continue;
            }
            for row in rows.start + 150..rows.end.saturating_sub(150) {
                let in_ring = site
                    .zone_at(t.x_m[row], t.y_m[row])
                    .is_some_and(|z| site.zone_kind(z) == Some(ZoneKind::Ring));
                if in_ring && best.is_none_or(|(_, v)| t.speed_mps(row) > v) {
                    best = Some((row, t.speed_mps(row)));
                }
            }
        }
        let (turn, speed) = best.expect("a car in the ring");
        assert!(
            speed > 5.0,
            "the fastest car in the ring drives {speed} m/s"
        );
        let track = recording.tracks.track_id[turn];
        let rows = recording.track_rows[track as usize].clone();
        let t = &mut recording.tracks;
        for row in turn + 1..rows.end {
            // Back along the path: the pose of the mirrored row, the velocity reversed.
            let from = (2 * turn).saturating_sub(row).max(rows.start);
            t.x_m[row] = t.x_m[from];
            t.y_m[row] = t.y_m[from];
            t.heading_deg[row] = t.heading_deg[from];
            t.vx_mps[row] = -t.vx_mps[from];
            t.vy_mps[row] = -t.vy_mps[from];
            t.lon_velocity_mps[row] = -t.lon_velocity_mps[from];
            t.lat_velocity_mps[row] = -t.lat_velocity_mps[from];
        }
        let dir = tempfile::tempdir().unwrap();
        write_recording(&recording, &dir.path().join("data")).unwrap();
        let mcap = dir.path().join("02.mcap");
        run_ok(&[
            "convert",
            dir.path().to_str().unwrap(),
            "-o",
            mcap.to_str().unwrap(),
        ]);
        (dir, mcap, track)
    })
}

/// The arguments of `roundview triage INPUT -o OUT EXTRA...`.
pub fn triage_args<'a>(input: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "triage",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    args
}

/// Triage of the reversing-car recording with the shipped model, made once: its output folder
/// and stdout.
fn triaged() -> &'static (tempfile::TempDir, String) {
    static CELL: OnceLock<(tempfile::TempDir, String)> = OnceLock::new();
    CELL.get_or_init(|| {
        let (_, mcap, _) = reversing_car();
        let out = tempfile::tempdir().unwrap();
        let stdout = run_ok(&triage_args(mcap, out.path(), &[]));
        (out, stdout)
    })
}

fn report(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("report.md")).unwrap()
}

#[test]
fn the_car_that_backs_up_in_the_ring_ranks_first() {
    let (_, _, track) = reversing_car();
    let (out, stdout) = triaged();
    // stdout: "  rank  rec  track  frame ..." then the worst case.
    let first = stdout
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("rank"))
        .nth(1)
        .expect("a ranked case");
    let fields: Vec<&str> = first.split_whitespace().collect();
    assert_eq!(fields[0], "1");
    assert_eq!(fields[2], track.to_string(), "{stdout}");
    // The report's first worst case is the same car.
    let md = report(out.path());
    let row = md
        .lines()
        .find(|l| l.starts_with("| [1](worst.rrd)"))
        .expect("the first worst case in the report");
    assert!(
        row.starts_with(&format!("| [1](worst.rrd) | 02 | {track} |")),
        "{row}"
    );
    // The worst-case recording, the plots and the table are there.
    for file in [
        "worst.rrd",
        "metrics.parquet",
        "plots/error_by_horizon.svg",
        "plots/error_by_zone.svg",
        "plots/error_by_maneuver.svg",
        "plots/confusion_location.svg",
        "plots/confusion_acceleration.svg",
        "plots/reliability.svg",
    ] {
        let path = out.path().join(file);
        assert!(
            std::fs::metadata(&path).unwrap().len() > 1000,
            "{}",
            path.display()
        );
        if file.ends_with(".svg") {
            assert!(
                md.contains(&format!("]({file})")),
                "the report shows {file}"
            );
        }
    }
    // The calibration section: every horizon's shares against a Gaussian's, per group.
    let calibration = md
        .split("## Calibration of the uncertainty")
        .nth(1)
        .expect("a calibration section");
    assert!(calibration.contains("39.3%") && calibration.contains("86.5%"));
    assert!(calibration.contains("| all |") && calibration.contains("| slowing down |"));
}

#[test]
fn every_grouping_adds_up_to_the_selected_cases() {
    let (out, stdout) = triaged();
    let md = report(out.path());
    let predictions: usize = stdout
        .split(": ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("the number of predictions");
    let mut sections = 0;
    for section in md
        .split("\n### by ")
        .skip(1)
        .chain(md.split("\n### predictor").skip(1))
    {
        let total: usize = section
            .lines()
            .take_while(|l| !l.starts_with("##"))
            .filter(|l| l.starts_with("| ") && !l.starts_with("| group"))
            .map(|l| {
                l.split('|')
                    .nth(2)
                    .unwrap()
                    .trim()
                    .parse::<usize>()
                    .unwrap()
            })
            .sum();
        assert_eq!(total, predictions, "{}", section.lines().next().unwrap());
        sections += 1;
    }
    assert_eq!(sections, 10);
}

#[test]
fn the_metrics_table_reads_back_with_its_documented_columns() {
    let (out, stdout) = triaged();
    let file = std::fs::File::open(out.path().join("metrics.parquet")).unwrap();
    let df = ParquetReader::new(file).finish().unwrap();
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|n| n.to_string())
        .collect();
    let documented: Vec<String> = roundview::triage::COLUMNS
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    assert_eq!(names, documented);
    assert!(
        stdout.contains(&format!("{} predictions", df.height())),
        "{stdout}"
    );
    // The documented columns are in the report too.
    let md = report(out.path());
    for name in &documented {
        assert!(md.contains(&format!("- `{name}`:")), "{name}");
    }
    // Values make sense: errors are non-negative, the worst FDE belongs to the reversing car.
    let fde = df.column("fde_m").unwrap().f64().unwrap();
    assert!(
        (0..df.height())
            .filter_map(|i| fde.get(i))
            .all(|v| v >= 0.0)
    );
    let (_, _, track) = reversing_car();
    let tracks = df.column("track_id").unwrap().u32().unwrap();
    let e4 = df.column("rmse_4s_m").unwrap().f64().unwrap();
    let worst = (0..df.height())
        .filter(|&i| e4.get(i).is_some())
        .max_by(|&a, &b| e4.get(a).unwrap().total_cmp(&e4.get(b).unwrap()))
        .unwrap();
    assert_eq!(tracks.get(worst), Some(*track));
}

/// The lines of a figures table that name a predictor, without the samples count column.
fn figure_lines(text: &str, names: &[&str]) -> Vec<String> {
    text.lines()
        .filter(|l| names.iter().any(|n| l.starts_with(&format!("{n} "))))
        .map(str::to_string)
        .collect()
}

#[test]
fn the_figures_agree_with_eval_on_the_same_recording() {
    let (dir, _, _) = reversing_car();
    let (_, stdout) = triaged();
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/3d-a");
    let eval = run_ok(&[
        "eval",
        "--data",
        dir.path().to_str().unwrap(),
        "--models",
        model.to_str().unwrap(),
        "--split",
        "all",
    ]);
    let names = ["3D-A-P", "3D-A-W", "CV"];
    let ours = figure_lines(stdout, &names);
    // The location head by time before the decision is eval's own (it needs the samples'
    // lead times): the shared figures are those before it.
    let eval = eval
        .split("Location head right in the ring sectors")
        .next()
        .unwrap()
        .to_string();
    // Three tables of three rows, and the coverage of the two rows with uncertainty.
    assert_eq!(ours.len(), 11, "{stdout}");
    assert_eq!(
        ours,
        figure_lines(&eval, &names),
        "triage:\n{stdout}\neval:\n{eval}"
    );
}

#[test]
fn filters_narrow_the_cases() {
    let (_, mcap, _) = reversing_car();
    let out = tempfile::tempdir().unwrap();
    let stdout = run_ok(&triage_args(
        mcap,
        out.path(),
        &[
            "--class",
            "car",
            "--maneuver",
            "1,2:slowing_down",
            "--min-fde",
            "3",
            "--top",
            "5",
            "--from-frame",
            "0",
            "--to-frame",
            "1500",
            "--csv",
        ],
    ));
    let csv = std::fs::read_to_string(out.path().join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert!(!rows.is_empty(), "{stdout}");
    for row in &rows {
        assert_eq!(row[column("class")], "car");
        let location = row[column("true_location")];
        let acceleration = row[column("true_acceleration")];
        assert!(location == "1" || (location == "2" && acceleration == "slowing down"));
        assert!(row[column("fde_m")].parse::<f64>().unwrap() >= 3.0);
        assert!(row[column("frame")].parse::<u32>().unwrap() <= 1500);
    }
    assert!(
        stdout.contains(&format!("{} pass the filter", rows.len())),
        "{stdout}"
    );
    // The worst cases list at most one case per track.
    let tracks: std::collections::HashSet<&str> =
        rows.iter().map(|row| row[column("track_id")]).collect();
    let md = report(out.path());
    assert_eq!(
        md.matches("](worst.rrd) |").count(),
        5.min(tracks.len()),
        "{md}"
    );
}

#[test]
fn bad_triage_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let missing = dir.path().join("missing.mcap");
    let stderr = run_err(&triage_args(&missing, &out, &[]));
    assert!(stderr.contains("missing.mcap"), "{stderr}");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let stderr = run_err(&triage_args(&empty, &out, &[]));
    assert!(stderr.contains("holds no .mcap files"), "{stderr}");
    let (_, mcap, _) = reversing_car();
    let output = crate::util::run(&triage_args(mcap, &out, &["--maneuver", "9"]));
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("location class 1..8"));
    assert!(!out.exists(), "nothing is written on bad arguments");
}

#[test]
fn compare_lists_where_each_model_is_worse() {
    let (_, mcap, _) = reversing_car();
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models");
    let out = tempfile::tempdir().unwrap();
    let stdout = run_ok(&triage_args(
        mcap,
        out.path(),
        &[
            "--compare",
            models.join("3d-a").to_str().unwrap(),
            models.join("2d").to_str().unwrap(),
            "--to-frame",
            "1000",
        ],
    ));
    assert!(stdout.contains("A worse on"), "{stdout}");
    assert!(
        std::fs::metadata(out.path().join("a_worse.rrd"))
            .unwrap()
            .len()
            > 1000
    );
    let md = std::fs::read_to_string(out.path().join("compare.md")).unwrap();
    assert!(md.contains("## Where A is worse than B") && md.contains("## Where B is worse than A"));
    let file = std::fs::File::open(out.path().join("compare.parquet")).unwrap();
    let df = ParquetReader::new(file).finish().unwrap();
    let diff = df.column("a_minus_b").unwrap().f64().unwrap();
    let a_worse = (0..df.height())
        .filter_map(|i| diff.get(i))
        .filter(|d| *d > 0.0)
        .count();
    assert!(
        stdout.contains(&format!("A worse on {a_worse},")),
        "{stdout}"
    );
}

#[test]
fn clips_of_the_worst_cases_play_and_the_report_shows_them() {
    let (_, mcap, _) = reversing_car();
    let out = tempfile::tempdir().unwrap();
    run_ok(&triage_args(
        mcap,
        out.path(),
        &[
            "--top",
            "2",
            "--clips",
            "--context-s",
            "1",
            "--to-frame",
            "1500",
        ],
    ));
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    for rank in 1..=2 {
        let (gif, mp4) = (
            format!("clips/case_{rank:02}.gif"),
            format!("clips/case_{rank:02}.mp4"),
        );
        assert!(
            md.contains(&format!("]({gif})")) && md.contains(&format!("]({mp4})")),
            "{md}"
        );
        // 2 s of frames (1 s either side of t) in the MP4, every other one in the GIF.
        let bytes = std::fs::read(out.path().join(&mp4)).unwrap();
        let reader =
            mp4::Mp4Reader::read_header(std::io::Cursor::new(&bytes), bytes.len() as u64).unwrap();
        let (&id, track) = reader.tracks().iter().next().unwrap();
        assert_eq!((track.width(), track.height()), (1280, 720));
        assert_eq!(reader.sample_count(id).unwrap(), 51);
        let file = std::fs::File::open(out.path().join(&gif)).unwrap();
        let mut decoder = gif::DecodeOptions::new().read_info(file).unwrap();
        let mut frames = 0;
        while decoder.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        assert_eq!((decoder.width(), decoder.height(), frames), (320, 180, 26));
    }
}
