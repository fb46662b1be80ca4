//! `roundview replay` and `demo`: the Rerun recording, its figures, real clients reading it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

use crate::clients::{python, script};
use crate::util::{run_err, run_ok, short_dataset, train_quick};

/// A quickly trained 3D-A model and the short recording as MCAP, made once.
fn fixtures() -> &'static (PathBuf, PathBuf, tempfile::TempDir) {
    static CELL: OnceLock<(PathBuf, PathBuf, tempfile::TempDir)> = OnceLock::new();
    CELL.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let data = short_dataset().to_str().unwrap().to_string();
        let model = dir.path().join("model");
        train_quick(&data, &model, "1", "256", &[]);
        let mcap = dir.path().join("02.mcap");
        run_ok(&["convert", &data, "-o", mcap.to_str().unwrap()]);
        (model, mcap, dir)
    })
}

/// The arguments of a replay of the fixture recording through the fixture model into `out`.
fn replay_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let (model, mcap, _) = fixtures();
    let mut args = vec![
        "replay",
        mcap.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    args
}

fn replay(out: &Path, extra: &[&str]) -> String {
    run_ok(&replay_args(out, extra))
}

#[test]
fn replay_writes_a_recording_and_its_figures() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("r.rrd");
    let stdout = replay(&rrd, &["--from-s", "20", "--to-s", "50"]);
    assert!(
        stdout.contains("replayed recording 02, frames 500..=1250"),
        "{stdout}"
    );
    assert!(
        stdout.contains("3D-A-W")
            && stdout.contains("CV")
            && stdout.contains("open it with: rerun"),
        "{stdout}"
    );
    assert!(rrd.is_file());
    let figures: Value =
        serde_json::from_str(&std::fs::read_to_string(rrd.with_extension("json")).unwrap())
            .unwrap();
    assert!(figures["predictions"].as_u64().unwrap() > 100);
    let names: Vec<&str> = figures["figures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["3D-A-P", "3D-A-W", "CV"]);

    let Some(python) = python() else { return };
    let rerun = python.parent().unwrap().join("rerun");
    let verify = Command::new(&rerun)
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&verify.stdout).to_string()
        + &String::from_utf8_lossy(&verify.stderr);
    assert!(
        verify.status.success() && report.contains("verified without error"),
        "{report}"
    );
    let output = Command::new(&python)
        .arg(script("rrd_read.py"))
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let seen: Value = serde_json::from_slice(&output.stdout).unwrap();
    for (k, figure) in figures["figures"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .skip(1)
    {
        let name = figure["name"].as_str().unwrap();
        for h in 0..4 {
            let expected = figure["rmse_m"][h].as_f64().unwrap();
            let key = format!("/metrics/rmse/{name}/running/{}s", h + 1);
            let got = seen["last"][&key]
                .as_f64()
                .unwrap_or_else(|| panic!("no series {key} ({k})"));
            assert!(
                (got - expected).abs() < 1e-9,
                "{key}: {got} in the .rrd, {expected} in the JSON"
            );
        }
    }
    let entities = &seen["entities"];
    for entity in [
        "/world/background",
        "/world/zones",
        "/world/agents",
        "/world/history",
        "/world/truth",
        "/world/prediction/mean",
        "/world/prediction/modes",
        "/world/prediction/anchors",
        "/world/prediction/ellipses",
        "/report",
        "/maneuvers",
        "/world/legend/anchors",
        "/world/worst/1",
    ] {
        assert!(entities[entity].as_u64().unwrap_or(0) > 0, "no {entity}");
    }
    // One row of agents per frame of the range.
    assert_eq!(entities["/world/agents"], 751);
}

#[test]
fn the_same_input_gives_recordings_that_rerun_finds_equal() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.rrd"), dir.path().join("b.rrd"));
    replay(&a, &["--to-s", "12"]);
    replay(&b, &["--to-s", "12"]);
    let Some(python) = python() else { return };
    let rerun = python.parent().unwrap().join("rerun");
    let compare = Command::new(&rerun)
        .args(["rrd", "compare", "--unordered"])
        .arg(&a)
        .arg(&b)
        .output()
        .unwrap();
    assert!(
        compare.status.success(),
        "{}{}",
        String::from_utf8_lossy(&compare.stdout),
        String::from_utf8_lossy(&compare.stderr)
    );
}

#[test]
fn bad_replay_inputs_are_clear_errors_without_partial_output() {
    let (model, mcap, _) = fixtures();
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("x.rrd");
    let replay_err = |input: &Path, model: &Path, extra: &[&str]| {
        let mut args = vec![
            "replay",
            input.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "-o",
            rrd.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run_err(&args)
    };
    let stderr = replay_err(mcap, Path::new("/no/model"), &[]);
    assert!(stderr.contains("/no/model"), "{stderr}");
    let stderr = replay_err(mcap, model, &["--from-frame", "999999"]);
    assert!(stderr.contains("no frames in 999999"), "{stderr}");
    let stderr = replay_err(mcap, model, &["--rate", "3"]);
    assert!(stderr.contains("multiple of 4"), "{stderr}");
    let not_ours = dir.path().join("other.mcap");
    std::fs::write(&not_ours, b"not an mcap").unwrap();
    let stderr = replay_err(&not_ours, model, &[]);
    assert!(stderr.contains("other.mcap"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(left, ["other.mcap"], "partial output left behind");
}

#[test]
fn the_demo_replays_the_embedded_recording_through_the_shipped_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let stdout = run_ok(&["demo", "--out", out.to_str().unwrap()]);
    assert!(
        stdout.contains("replayed recording 02, frames 0..=4500"),
        "{stdout}"
    );
    assert!(stdout.contains("open it with: rerun"), "{stdout}");
    assert!(
        stdout.contains("triaged 1 recording(s) with 3D-A"),
        "{stdout}"
    );
    for file in [
        "demo.mcap",
        "demo.rrd",
        "demo.json",
        "triage/report.md",
        "triage/worst.rrd",
        "triage/metrics.parquet",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let figures: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).unwrap()).unwrap();
    let rows = figures["figures"].as_array().unwrap();
    let (model, baseline) = (&rows[1], &rows[2]);
    assert_eq!(model["name"], "3D-A-W");
    // The shipped model beats constant velocity at 4 s on the embedded recording.
    assert!(model["rmse_m"][3].as_f64().unwrap() < baseline["rmse_m"][3].as_f64().unwrap());
}

/// What rerun-sdk's RrdReader finds in a recording (tests/clients/rrd_facts.py).
fn rrd_facts(python: &Path, rrd: &Path) -> Value {
    try_rrd_facts(python, rrd).unwrap_or_else(|e| panic!("{e}"))
}

/// [`rrd_facts`], or why the client could not read the file.
fn try_rrd_facts(python: &Path, rrd: &Path) -> Result<Value, String> {
    let output = Command::new(python)
        .arg(script("rrd_facts.py"))
        .arg(rrd)
        .output()
        .map_err(|e| e.to_string())?;
    if !output.status.success() {
        return Err(String::from_utf8_lossy(&output.stderr).into_owned());
    }
    serde_json::from_slice(&output.stdout).map_err(|e| e.to_string())
}

#[test]
fn recordings_open_right_labels_shown_stale_predictions_cleared_ids_distinct() {
    let Some(python) = python() else { return };
    let (model, mcap, _) = fixtures();
    // An ego that leaves the view a good while before the end of the recording.
    let recording = roundview::round::read_recording(
        &roundview::round::DatasetFolder::open(short_dataset())
            .unwrap()
            .recording(2)
            .unwrap(),
    )
    .unwrap();
    let last = recording.meta.last_frame();
    let ego = recording
        .tracks_meta
        .iter()
        .find(|t| !t.class.is_vru() && t.num_frames > 300 && t.final_frame + 300 < last)
        .expect("a vehicle that leaves early");
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("ego.rrd");
    let ego_id = ego.track_id.to_string();
    replay(&rrd, &["--tracks", &ego_id]);
    let facts = rrd_facts(&python, &rrd);
    assert_eq!(facts["zone_labels_shown"], true, "{facts}");
    let means: Vec<u64> = serde_json::from_value(facts["mean_frames"].clone()).unwrap();
    let clears: Vec<u64> = serde_json::from_value(facts["clear_frames"].clone()).unwrap();
    let (last_mean, last_clear) = (means.last().copied(), clears.last().copied());
    assert!(
        last_mean.is_some() && last_clear > last_mean,
        "the ego's last prediction (frame {last_mean:?}) is cleared after it left: {facts}"
    );
    assert!(
        last_clear <= Some(u64::from(ego.final_frame) + 8),
        "{facts}"
    );
    assert_eq!(facts["stores"][0]["application_id"], "roundview-replay");

    // The same recording through another model: another recording id.
    let shipped = dir.path().join("shipped.rrd");
    run_ok(&[
        "replay",
        mcap.to_str().unwrap(),
        "--model",
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("assets/models/3d-a")
            .to_str()
            .unwrap(),
        "-o",
        shipped.to_str().unwrap(),
        "--tracks",
        &ego_id,
    ]);
    let other = rrd_facts(&python, &shipped);
    let ids = [
        facts["stores"][0]["recording_id"]
            .as_str()
            .unwrap()
            .to_string(),
        other["stores"][0]["recording_id"]
            .as_str()
            .unwrap()
            .to_string(),
    ];
    assert!(ids[0].starts_with("replay-02-3d-a-"), "{ids:?}");
    assert_ne!(ids[0], ids[1], "two models' replays would merge");

    // Triage's worst.rrd is its own application, so it keeps its own blueprint.
    let out = dir.path().join("triage");
    run_ok(&[
        "triage",
        mcap.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--top",
        "3",
    ]);
    let triage = rrd_facts(&python, &out.join("worst.rrd"));
    assert_eq!(triage["stores"][0]["application_id"], "roundview-triage");
    assert!(
        triage["stores"][0]["recording_id"]
            .as_str()
            .unwrap()
            .starts_with("triage-3d-a-")
    );
}

#[test]
fn connect_to_nothing_is_a_clear_error_within_seconds_with_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("live.rrd");
    let started = std::time::Instant::now();
    let stderr = run_err(&replay_args(
        &rrd,
        &["--connect", "rerun+http://127.0.0.1:9/proxy"],
    ));
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
    assert!(
        stderr.contains("no Rerun viewer answers at rerun+http://127.0.0.1:9/proxy"),
        "{stderr}"
    );
    assert!(
        std::fs::read_dir(dir.path()).unwrap().next().is_none(),
        "partial output"
    );
}

#[test]
fn a_replay_streams_live_to_a_running_viewer_and_writes_its_file() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    // A free port, then rerun's own gRPC server on it, saving what it receives.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let received = dir.path().join("received.rrd");
    // The viewer binary itself (the `rerun` script starts it as a child of its own, which
    // killing the script would leave running).
    let binary = Command::new(&python)
        .args([
            "-c",
            "import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun'))",
        ])
        .output()
        .unwrap();
    let binary = PathBuf::from(String::from_utf8_lossy(&binary.stdout).trim());
    let mut server = Command::new(&binary)
        .args(["--port", &port.to_string(), "--save"])
        .arg(&received)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("the rerun binary starts");
    let stop = |server: &mut std::process::Child| {
        let _ = server.kill();
        let _ = server.wait();
    };
    let ready = (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(100));
        std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
    });
    if !ready {
        stop(&mut server);
        panic!("rerun's server did not listen on {port}");
    }
    let rrd = dir.path().join("file.rrd");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    replay(&rrd, &["--to-frame", "800", "--connect", &url]);
    // The server saves the stream as it arrives: wait until it holds what the file holds.
    let file = rrd_facts(&python, &rrd);
    let mut live = Value::Null;
    for _ in 0..40 {
        std::thread::sleep(std::time::Duration::from_millis(250));
        if let Ok(facts) = try_rrd_facts(&python, &received) {
            live = facts;
            if live["mean_frames"] == file["mean_frames"] {
                break;
            }
        }
    }
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(
        live["stores"], file["stores"],
        "the same recording on both sinks"
    );
    assert_eq!(
        live["mean_frames"], file["mean_frames"],
        "every prediction reached the viewer"
    );
    assert!(!file["mean_frames"].as_array().unwrap().is_empty());
}
