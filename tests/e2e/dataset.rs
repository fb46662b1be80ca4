//! A dataset folder shaped like the real rounD-dataset-v1.0 (recording 00 at location 1,
//! 01 at location 2, 02 at location 0, a v1.1 `maps/` folder) through every command, and
//! files in other writers' spellings through convert and export.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::util::{run, run_err, run_ok};

/// Runs the binary with progress on stderr visible (no `--quiet`: the lines that name the
/// recordings used go there) and requires success; returns (stdout, stderr).
fn run_with_notes(args: &[&str]) -> (String, String) {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_roundview"));
    command.env_clear();
    if let Some(path) = std::env::var_os("PATH") {
        command.env("PATH", path);
    }
    let output = command
        .args(args)
        .output()
        .expect("failed to start roundview");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(
        output.status.success(),
        "roundview {args:?} failed:\n{stderr}"
    );
    (String::from_utf8(output.stdout).unwrap(), stderr)
}

/// Sets the locationId of a recordingMeta file (its second field).
fn set_location(path: &Path, location_id: u32) {
    let text = std::fs::read_to_string(path).unwrap();
    let (header, row) = text.split_once('\n').unwrap();
    let mut fields: Vec<&str> = row.trim_end().split(',').collect();
    let location = location_id.to_string();
    fields[1] = &location;
    std::fs::write(path, format!("{header}\n{}\n", fields.join(","))).unwrap();
}

/// `rounD-dataset-v1.0` with data/00 (location 1), 01 (location 2), 02 (location 0), each a
/// minute of simulated traffic, and a `maps/` folder as in v1.1.
fn real_shaped_dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let dataset = dir.path().join("rounD-dataset-v1.0");
        for (id, location) in [(0u32, 1u32), (1, 2), (2, 0)] {
            run_ok(&[
                "synth",
                "--minutes",
                "1",
                "--seed",
                &(21 + id).to_string(),
                "--recording-id",
                &id.to_string(),
                "--out",
                dataset.to_str().unwrap(),
            ]);
            set_location(
                &dataset.join(format!("data/{id:02}_recordingMeta.csv")),
                location,
            );
        }
        let lanelets = dataset.join("maps/lanelets/01_kackertstrasse");
        std::fs::create_dir_all(&lanelets).unwrap();
        std::fs::write(
            lanelets.join("location1.osm"),
            "<?xml version=\"1.0\"?>\n<osm version=\"0.6\">\n  <node id=\"1\" lat=\"50.77\" lon=\"6.1\"/>\n</osm>\n",
        )
        .unwrap();
        (dir, dataset)
    })
    .1
}

#[test]
fn a_folder_with_three_locations_converts_exports_and_inspects() {
    let dataset = real_shaped_dataset();
    let dir = tempfile::tempdir().unwrap();
    let mcaps = dir.path().join("mcaps");
    let stdout = run_ok(&[
        "convert",
        dataset.to_str().unwrap(),
        "-o",
        mcaps.to_str().unwrap(),
    ]);
    assert!(
        stdout.contains("no site for location 1 (Kackertstrasse): written without zones"),
        "{stdout}"
    );
    assert!(stdout.contains("converted 3 recordings (00-02"), "{stdout}");
    for id in 0..3u32 {
        let mcap = mcaps.join(format!("{id:02}.mcap"));
        let back = dir.path().join(format!("back-{id}"));
        run_ok(&[
            "export",
            mcap.to_str().unwrap(),
            "-o",
            back.to_str().unwrap(),
        ]);
        for suffix in [
            "recordingMeta.csv",
            "tracksMeta.csv",
            "tracks.csv",
            "background.png",
        ] {
            let name = format!("data/{id:02}_{suffix}");
            assert!(
                std::fs::read(dataset.join(&name)).unwrap()
                    == std::fs::read(back.join(&name)).unwrap(),
                "{name} differs after convert -> export"
            );
        }
    }
    let info = run_ok(&["info", mcaps.join("01.mcap").to_str().unwrap()]);
    assert!(
        info.contains(
            "site: none for location 2 (Thiergarten): zones, labels and predictions do not apply"
        ),
        "{info}"
    );
    assert!(!info.contains("/scene/site"), "{info}");
    let info = run_ok(&["info", mcaps.join("02.mcap").to_str().unwrap()]);
    assert!(info.contains("site: Neuweiler"), "{info}");

    let inspect = run_ok(&["inspect", dataset.to_str().unwrap()]);
    assert!(inspect.contains("recording 00 (location 1)"), "{inspect}");
    assert!(
        inspect.contains(
            "zones, areas and routes: roundview has no site for location 1 (Kackertstrasse)"
        ),
        "{inspect}"
    );
    assert!(
        inspect.contains("entry -> exit"),
        "recording 02 keeps its zones"
    );
    let only = run_ok(&["inspect", dataset.to_str().unwrap(), "--recordings", "1-2"]);
    assert!(!only.contains("recording 00"), "{only}");
    assert!(only.contains("recording 01") && only.contains("recording 02"));
}

#[test]
fn the_methods_commands_use_the_models_location_and_say_what_they_skipped() {
    let dataset = real_shaped_dataset();
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/3d-a");
    let (stdout, stderr) = run_with_notes(&[
        "eval",
        "--data",
        dataset.to_str().unwrap(),
        "--models",
        model.to_str().unwrap(),
        "--split",
        "all",
        "--max-samples",
        "300",
    ]);
    assert!(
        stderr.contains(
            "using recordings 02 at location 0 (Neuweiler); skipped 00 (at location 1 (Kackertstrasse)), \
             01 (at location 2 (Thiergarten)): the models are for another location"
        ),
        "{stderr}"
    );
    assert!(stdout.contains("3D-A-W"), "{stdout}");

    let dir = tempfile::tempdir().unwrap();
    let mcaps = dir.path().join("mcaps");
    run_ok(&[
        "convert",
        dataset.to_str().unwrap(),
        "-o",
        mcaps.to_str().unwrap(),
    ]);
    let (stdout, stderr) = run_with_notes(&[
        "triage",
        mcaps.to_str().unwrap(),
        "-o",
        dir.path().join("triage").to_str().unwrap(),
        "--top",
        "3",
    ]);
    assert!(
        stderr.contains("using recordings 02 at location 0"),
        "{stderr}"
    );
    assert!(stdout.contains("triaged 1 recording(s)"), "{stdout}");

    // A recording of another location is a clear error for replay, naming both.
    let stderr = run_err(&[
        "replay",
        mcaps.join("00.mcap").to_str().unwrap(),
        "-o",
        dir.path().join("x.rrd").to_str().unwrap(),
    ]);
    assert!(
        stderr.contains(
            "is at location 1 (Kackertstrasse), but the model (3D-A) is for location 0 (Neuweiler)"
        ),
        "{stderr}"
    );
    assert!(!dir.path().join("x.rrd").exists());

    // Training at a location without a site says what to do.
    let stderr = run_err(&[
        "train",
        "--data",
        dataset.to_str().unwrap(),
        "--location",
        "1",
        "--out",
        dir.path().join("m").to_str().unwrap(),
    ]);
    assert!(
        stderr.contains("no site for location 1 (Kackertstrasse)")
            && stderr.contains("pass --site"),
        "{stderr}"
    );
    assert!(!dir.path().join("m").exists());
}

/// The embedded recording copied into a fresh folder, with `respell` applied to its three
/// CSV files (by file name).
fn respelled_embedded(respell: impl Fn(&str, String) -> String) -> tempfile::TempDir {
    let embedded =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings/neuweiler-synth/data");
    let copy = tempfile::tempdir().unwrap();
    let data = copy.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    for entry in std::fs::read_dir(&embedded).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name().to_str().unwrap().to_string();
        if name.ends_with(".csv") {
            let text = std::fs::read_to_string(entry.path()).unwrap();
            std::fs::write(data.join(&name), respell(&name, text)).unwrap();
        } else {
            std::fs::copy(entry.path(), data.join(&name)).unwrap();
        }
    }
    copy
}

/// Converts `folder`'s recording 02 to `02.mcap` and exports it to `back/` in a scratch
/// folder; asserts the three CSVs come back byte for byte; returns convert's stdout and the
/// scratch folder.
fn assert_round_trip(folder: &Path) -> (String, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("02.mcap");
    let stdout = run_ok(&[
        "convert",
        folder.to_str().unwrap(),
        "-o",
        mcap.to_str().unwrap(),
    ]);
    let back = dir.path().join("back");
    run_ok(&[
        "export",
        mcap.to_str().unwrap(),
        "-o",
        back.to_str().unwrap(),
    ]);
    for name in ["02_recordingMeta.csv", "02_tracksMeta.csv", "02_tracks.csv"] {
        let original = std::fs::read(folder.join("data").join(name)).unwrap();
        let exported = std::fs::read(back.join("data").join(name)).unwrap();
        assert!(
            original == exported,
            "{name} differs after convert -> export"
        );
    }
    (stdout, dir)
}

/// Rewrites every number of a CSV text that has a decimal point with `spell`.
fn respell_decimals(text: &str, spell: impl Fn(f64) -> String) -> String {
    let mut out = String::with_capacity(text.len() + text.len() / 4);
    for (i, line) in text.lines().enumerate() {
        if i > 0 {
            let fields: Vec<String> = line
                .split(',')
                .map(|f| match f.contains('.') {
                    true => spell(f.parse().unwrap()),
                    false => f.to_string(),
                })
                .collect();
            out.push_str(&fields.join(","));
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    out
}

#[test]
fn files_in_other_writers_spellings_convert_and_export_byte_for_byte() {
    // Trailing zeros in the frame rate, and the motorcycles counted among the vehicles.
    let meta = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("recordings/neuweiler-synth/data/02_tracksMeta.csv"),
    )
    .unwrap();
    let motorcycles = meta.lines().filter(|l| l.ends_with(",motorcycle")).count() as u32;
    assert!(motorcycles > 0, "the embedded recording has no motorcycle");
    let folder = respelled_embedded(|name, text| match name {
        "02_recordingMeta.csv" => {
            let (header, row) = text.split_once('\n').unwrap();
            let mut fields: Vec<String> = row.trim_end().split(',').map(String::from).collect();
            fields[2] = "25.0000".into();
            let (vehicles, vrus): (u32, u32) =
                (fields[8].parse().unwrap(), fields[9].parse().unwrap());
            fields[8] = (vehicles + motorcycles).to_string();
            fields[9] = (vrus - motorcycles).to_string();
            format!("{header}\n{}\n", fields.join(","))
        }
        _ => text,
    });
    let (stdout, _) = assert_round_trip(folder.path());
    assert!(!stdout.contains("warning"), "accepted silently:\n{stdout}");
    assert!(stdout.contains("kept the input's own spelling"), "{stdout}");

    // pandas' spelling (Python's repr: 70.1, 0.0, 1e-05) with CRLF line endings.
    let python = |v: f64| {
        let mut out = Vec::new();
        roundview::round::NumberStyle::PythonRepr.write(&mut out, v);
        String::from_utf8(out).unwrap()
    };
    let folder =
        respelled_embedded(|_, text| respell_decimals(&text, python).replace('\n', "\r\n"));
    assert_round_trip(folder.path());

    // Six decimals with scientific notation in places.
    let folder = respelled_embedded(|name, text| match name {
        "02_tracks.csv" => respell_decimals(&text, |v| {
            if v != 0.0 && v.abs() < 0.01 {
                format!("{v:e}")
            } else {
                format!("{v:.6}")
            }
        }),
        _ => text,
    });
    assert_round_trip(folder.path());
}

#[test]
fn a_recording_without_its_background_converts_with_one_drawn_from_the_site() {
    let folder = respelled_embedded(|_, text| text);
    std::fs::remove_file(folder.path().join("data/02_background.png")).unwrap();
    let (stdout, dir) = assert_round_trip(folder.path());
    assert!(stdout.contains("missing file"), "{stdout}");
    let info = run_ok(&["info", dir.path().join("02.mcap").to_str().unwrap()]);
    assert!(
        info.contains("background_from_site.png (image/png"),
        "{info}"
    );
    assert!(
        !dir.path().join("back/data/02_background.png").exists(),
        "export makes up no background"
    );
    let inspect = run_ok(&["inspect", folder.path().to_str().unwrap()]);
    assert!(
        inspect.contains("warning:") && inspect.contains("02_background.png"),
        "{inspect}"
    );
}

#[test]
fn a_damaged_background_is_an_error_that_names_it_and_writes_nothing() {
    let folder = respelled_embedded(|_, text| text);
    let png = folder.path().join("data/02_background.png");
    let bytes = std::fs::read(&png).unwrap();
    // The PNG signature and header intact, the image data cut short.
    std::fs::write(&png, &bytes[..bytes.len() / 3]).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mcap = out.path().join("02.mcap");
    let stderr = run_err(&[
        "convert",
        folder.path().to_str().unwrap(),
        "-o",
        mcap.to_str().unwrap(),
    ]);
    assert!(
        stderr.contains("02_background.png") && stderr.contains("02.mcap"),
        "{stderr}"
    );
    assert!(!stderr.contains(".02.mcap.tmp"), "{stderr}");
    assert_eq!(
        std::fs::read_dir(out.path()).unwrap().count(),
        0,
        "nothing written"
    );
}

#[test]
fn derived_counts_that_disagree_are_warnings_and_strict_refuses_them() {
    let folder = respelled_embedded(|name, text| match name {
        "02_recordingMeta.csv" => {
            let (header, row) = text.split_once('\n').unwrap();
            let mut fields: Vec<String> = row.trim_end().split(',').map(String::from).collect();
            fields[7] = "999".into();
            format!("{header}\n{}\n", fields.join(","))
        }
        _ => text,
    });
    let data = folder.path().to_str().unwrap();
    let inspect = run_ok(&["inspect", data]);
    assert!(
        inspect.contains("warning:")
            && inspect.contains("column 8 (numTracks): inconsistent value"),
        "{inspect}"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("02.mcap");
    let stderr = run_err(&["convert", data, "-o", out.to_str().unwrap(), "--strict"]);
    assert!(
        stderr.contains("02_recordingMeta.csv: line 2, column 8 (numTracks)"),
        "{stderr}"
    );
    assert!(!out.exists());
    assert_round_trip(folder.path());
}

#[test]
fn bad_headers_and_tracks_that_disagree_with_their_meta_are_clear_errors() {
    for (respell, expected) in [
        (
            (|name: &str, text: String| match name {
                "02_tracks.csv" => text.replacen("xCenter", "x_center", 1),
                _ => text,
            }) as fn(&str, String) -> String,
            "02_tracks.csv: line 1, column 5 (xCenter): wrong header: expected header `xCenter`, found `x_center`",
        ),
        (
            |name: &str, text: String| match name {
                // Track 0 loses its last row: its frames no longer cover initialFrame..finalFrame.
                "02_tracks.csv" => {
                    let mut lines: Vec<&str> = text.lines().collect();
                    let last_of_0 = lines.iter().rposition(|l| l.starts_with("2,0,")).unwrap();
                    lines.remove(last_of_0);
                    lines.join("\n") + "\n"
                }
                _ => text,
            },
            "02_tracks.csv: line",
        ),
    ] {
        let folder = respelled_embedded(respell);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("02.mcap");
        let stderr = run_err(&[
            "convert",
            folder.path().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(stderr.contains(expected), "{stderr}");
        assert!(
            std::fs::read_dir(dir.path()).unwrap().next().is_none(),
            "output left behind"
        );
    }
}

#[test]
fn several_inputs_and_ranges_select_recordings() {
    let dataset = real_shaped_dataset();
    let data = dataset.join("data");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("two");
    let stdout = run_ok(&[
        "convert",
        data.join("00_tracks.csv").to_str().unwrap(),
        data.join("02_tracksMeta.csv").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        stdout.contains("converted 2 recordings (00, 02"),
        "{stdout}"
    );
    let out = dir.path().join("range");
    run_ok(&[
        "convert",
        dataset.to_str().unwrap(),
        "--recordings",
        "1-2",
        "-o",
        out.to_str().unwrap(),
    ]);
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_str().unwrap().to_string())
        .collect();
    names.sort();
    assert_eq!(names, ["01.mcap", "02.mcap"]);
    let output = run(&["inspect", dataset.to_str().unwrap(), "--recordings", "3-1"]);
    assert_eq!(output.status.code(), Some(2), "a usage error");
    assert!(String::from_utf8_lossy(&output.stderr).contains("runs backwards"));
}
