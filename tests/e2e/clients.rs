//! Real clients read what roundview writes. The Python clients live in a virtual environment
//! that `.ci/run` prepares and names in `ROUNDVIEW_PYTHON`; under CI a missing client is a
//! failure, elsewhere the test says it was skipped.

use std::path::PathBuf;
use std::process::Command;

use roundview::round::{DatasetFolder, read_recording};
use serde_json::Value;

use crate::util::short_dataset;

/// The Python interpreter that has the clients installed, if there is one.
pub fn python() -> Option<PathBuf> {
    match std::env::var_os("ROUNDVIEW_PYTHON") {
        Some(path) => Some(PathBuf::from(path)),
        None if std::env::var_os("CI").is_some() => {
            panic!("CI is set but ROUNDVIEW_PYTHON is not: .ci/run must prepare the Python clients")
        }
        None => {
            eprintln!(
                "skipped: set ROUNDVIEW_PYTHON to a Python with lxd-io, mcap and rerun-sdk (as .ci/run does)"
            );
            None
        }
    }
}

/// A client script in tests/clients.
pub fn script(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/clients")
        .join(name)
}

/// Runs client `name` with `args` and parses the JSON it prints; a failing client fails the
/// test with its stderr.
pub fn client_json(python: &std::path::Path, name: &str, args: &[&std::ffi::OsStr]) -> Value {
    let output = Command::new(python)
        .arg(script(name))
        .args(args)
        .output()
        .expect("failed to start Python");
    assert!(
        output.status.success(),
        "{name} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap_or_else(|e| panic!("{name} prints JSON: {e}"))
}

#[test]
fn lxd_io_reads_a_synthetic_dataset_like_roundview() {
    let Some(python) = python() else { return };
    let dataset = short_dataset();
    let output = Command::new(python)
        .arg(script("lxd_io_read.py"))
        .arg(dataset)
        .arg("2")
        .output()
        .expect("failed to start Python");
    assert!(
        output.status.success(),
        "lxd-io failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let seen: Value = serde_json::from_slice(&output.stdout).expect("lxd-io script prints JSON");
    let recording =
        read_recording(&DatasetFolder::open(dataset).unwrap().recording(2).unwrap()).unwrap();

    assert_eq!(seen["dataset_id"], "round");
    assert_eq!(seen["version"], "1.0");
    assert_eq!(seen["recording_ids"], serde_json::json!([2]));
    assert_eq!(seen["location_ids"], serde_json::json!([0]));
    assert_eq!(seen["frame_rate"].as_f64(), Some(25.0));
    assert_eq!(
        seen["num_tracks"].as_u64(),
        Some(recording.num_tracks() as u64)
    );
    assert_eq!(
        seen["num_frames"].as_u64(),
        Some(u64::from(recording.meta.last_frame()) + 1)
    );
    assert_eq!(seen["background_shape"], serde_json::json!([936, 1544, 3]));
    let tracks = seen["tracks"].as_array().unwrap();
    assert_eq!(tracks.len(), recording.num_tracks());
    for (track, meta) in tracks.iter().zip(&recording.tracks_meta) {
        let rows = &recording.track_rows[meta.track_id as usize];
        assert_eq!(track["id"].as_u64(), Some(u64::from(meta.track_id)));
        assert_eq!(track["class"].as_str(), Some(meta.class.as_str()));
        assert_eq!(
            track["initial_frame"].as_u64(),
            Some(u64::from(meta.initial_frame))
        );
        assert_eq!(track["rows"].as_u64(), Some(rows.len() as u64));
        assert_eq!(
            track["first_x"].as_f64(),
            Some(recording.tracks.x_m[rows.start])
        );
        assert_eq!(
            track["last_heading"].as_f64(),
            Some(recording.tracks.heading_deg[rows.end - 1])
        );
        let mid = rows.start + rows.len() / 2;
        assert_eq!(
            track["mid_lon_acceleration"].as_f64(),
            Some(recording.tracks.lon_acceleration_mps2[mid])
        );
    }
}
