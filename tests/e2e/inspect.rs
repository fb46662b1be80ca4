//! `roundview inspect`: the summary, realism of the simulator, errors on bad input.

use serde_json::Value;

use crate::util::{copy_of_short_dataset, full_dataset, run_err, run_ok, short_dataset};

#[test]
fn inspect_prints_the_summary_of_a_recording() {
    let stdout = run_ok(&["inspect", short_dataset().to_str().unwrap()]);
    assert!(
        stdout.starts_with("recording 02 (location 0): 120.0 s at 25 Hz"),
        "{stdout}"
    );
    for part in [
        "tracks by class: car",
        "median vehicle speed: on arrival",
        "acceleration class",
        "entry -> exit",
    ] {
        assert!(stdout.contains(part), "missing {part}:\n{stdout}");
    }
}

#[test]
fn inspect_lists_the_overlapping_pairs_on_request() {
    let data = short_dataset().to_str().unwrap().to_string();
    let stdout = run_ok(&["inspect", "--overlaps", &data]);
    let json: Value = serde_json::from_str(&run_ok(&["inspect", "--json", &data])).unwrap();
    let count = json[0]["overlapping_pairs"].as_u64().unwrap();
    assert_eq!(json[0]["overlaps"].as_array().unwrap().len() as u64, count);
    let line = format!("overlapping pairs (boxes that touch, one of them a vehicle): {count}");
    assert!(stdout.contains(&line), "{stdout}");
    assert!(!run_ok(&["inspect", &data]).contains(&line));
}

#[test]
fn inspect_takes_a_single_file_of_a_recording() {
    let file = short_dataset().join("data/02_tracks.csv");
    let stdout = run_ok(&["inspect", file.to_str().unwrap()]);
    assert!(stdout.starts_with("recording 02"), "{stdout}");
}

/// The realism floors, on a 15-minute recording.
#[test]
fn a_fifteen_minute_recording_is_realistic() {
    let stdout = run_ok(&["inspect", "--json", full_dataset().to_str().unwrap()]);
    let summaries: Value = serde_json::from_str(&stdout).unwrap();
    let s = &summaries[0];
    let rows = s["rows"].as_u64().unwrap();
    assert!((100_000..=300_000).contains(&rows), "{rows} rows");
    let tracks: u64 = s["tracks_by_class"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c[1].as_u64().unwrap())
        .sum();
    // Recordings differ in flow by design (quieter hours and days than the configured peak:
    // the 22 training recordings hold 355 to 440 tracks each).
    assert!((350..=650).contains(&tracks), "{tracks} tracks");
    let ring = s["median_speed_mps"]["ring"].as_f64().unwrap();
    assert!((6.0..=9.0).contains(&ring), "ring median speed {ring}");
    let arrival = s["median_speed_mps"]["arrival"].as_f64().unwrap();
    assert!(
        arrival > ring && arrival > 8.0,
        "arrival {arrival} vs ring {ring}"
    );
    let hard = s["hard_acceleration_share"].as_f64().unwrap();
    assert!(
        hard < 0.03,
        "{hard} of rows brake or accelerate harder than 3 m/s^2"
    );
    let overlaps = s["overlapping_pairs"].as_u64().unwrap();
    assert!(
        overlaps * 40 <= tracks,
        "{overlaps} pairs of boxes overlap among {tracks} tracks"
    );
    for share in s["acceleration_shares"].as_array().unwrap() {
        assert!(
            share[1].as_f64().unwrap() >= 0.10,
            "acceleration class {share}"
        );
    }
    for (from, row) in s["entry_exit"].as_array().unwrap().iter().enumerate() {
        for (to, n) in row.as_array().unwrap().iter().enumerate() {
            assert!(
                n.as_u64().unwrap() > 0,
                "no track from arm {from} to arm {to}"
            );
        }
    }
    for class in ["car", "van", "truck", "pedestrian", "bicycle"] {
        let n = s["tracks_by_class"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c[0] == class)
            .unwrap()[1]
            .as_u64()
            .unwrap();
        assert!(n > 0, "no {class}");
    }
}

#[test]
fn a_missing_path_is_a_clear_error() {
    let stderr = run_err(&["inspect", "/no/such/folder"]);
    assert!(stderr.contains("/no/such/folder"), "{stderr}");
}

#[test]
fn a_damaged_value_names_file_line_and_column() {
    let copy = copy_of_short_dataset();
    let tracks = copy.path().join("data/02_tracks.csv");
    let text = std::fs::read_to_string(&tracks).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut fields: Vec<String> = lines[9].split(',').map(str::to_string).collect();
    fields[4] = "twelve".into();
    lines[9] = fields.join(",");
    std::fs::write(&tracks, lines.join("\n") + "\n").unwrap();
    let stderr = run_err(&["inspect", copy.path().to_str().unwrap()]);
    assert!(
        stderr.contains("02_tracks.csv: line 10, column 5 (xCenter)"),
        "{stderr}"
    );
    assert!(stderr.contains("`twelve`"), "{stderr}");
}

#[test]
fn a_truncated_file_is_a_clear_error() {
    let copy = copy_of_short_dataset();
    let tracks = copy.path().join("data/02_tracks.csv");
    let text = std::fs::read(&tracks).unwrap();
    std::fs::write(&tracks, &text[..text.len() / 2]).unwrap();
    let stderr = run_err(&["inspect", copy.path().to_str().unwrap()]);
    assert!(stderr.contains("02_tracks.csv: line"), "{stderr}");
}

#[test]
fn an_unknown_class_is_a_clear_error() {
    let copy = copy_of_short_dataset();
    let meta = copy.path().join("data/02_tracksMeta.csv");
    let text = std::fs::read_to_string(&meta)
        .unwrap()
        .replacen(",car\n", ",spaceship\n", 1);
    std::fs::write(&meta, text).unwrap();
    let stderr = run_err(&["inspect", copy.path().to_str().unwrap()]);
    assert!(
        stderr.contains("unknown class") && stderr.contains("`spaceship`"),
        "{stderr}"
    );
}
