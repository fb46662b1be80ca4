//! `roundview replay` and `demo`: the Rerun recording, its figures, real clients reading it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

use crate::clients::{client_json, python, script};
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
    rrd_verify(&python, &rrd);
    let seen = client_json(&python, "rrd_read.py", &[rrd.as_os_str()]);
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
    let entities = seen["entities"].as_object().unwrap();
    for entity in [
        "/world/background",
        "/world/zones",
        "/report",
        "/maneuvers/model",
        "/world/legend/anchors",
        "/world/worst/model/1",
    ] {
        assert!(entities[entity].as_u64().unwrap_or(0) > 0, "no {entity}");
    }
    // One entity per road user: a row per frame it is on screen in 500..=1250, and a clear
    // the frame after its track ends there; its predictions in the model's tree.
    let recording = roundview::round::read_recording(
        &roundview::round::DatasetFolder::open(short_dataset())
            .unwrap()
            .recording(2)
            .unwrap(),
    )
    .unwrap();
    let shown = (500..=1250u32)
        .map(|f| recording.tracks.frame.iter().filter(|&&g| g == f).count() as u64)
        .sum::<u64>();
    let ended = recording
        .tracks_meta
        .iter()
        .filter(|t| (500..1250).contains(&t.final_frame))
        .count() as u64;
    let is_agent = |path: &str| {
        path.strip_prefix("/world/agents/")
            .is_some_and(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
    };
    let agent_rows: u64 = entities
        .iter()
        .filter(|(path, _)| is_agent(path))
        .map(|(_, rows)| rows.as_u64().unwrap())
        .sum();
    assert_eq!(agent_rows, shown + ended, "rows of /world/agents/<id>");
    let predicted = entities
        .keys()
        .filter(|path| {
            path.strip_prefix("/world/predictions/model/")
                .is_some_and(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
        })
        .count();
    assert!(predicted > 10, "{predicted} egos with a prediction entity");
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
    // As an installed binary runs it: copied out of the build, started in another folder,
    // with a home of its own; the model and the recording come from inside the binary.
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin/roundview");
    std::fs::create_dir_all(bin.parent().unwrap()).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_roundview"), &bin).unwrap();
    let (home, elsewhere) = (dir.path().join("home"), dir.path().join("elsewhere"));
    std::fs::create_dir_all(&elsewhere).unwrap();
    let output = Command::new(&bin)
        .env_clear()
        .env("HOME", &home)
        .current_dir(&elsewhere)
        .args(["--quiet", "demo", "-o", "demo"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let out = elsewhere.join("demo");
    let shipped: Vec<_> = std::fs::read_dir(home.join(".cache/roundview"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(
        shipped.len() == 1 && shipped[0].starts_with("shipped-"),
        "{shipped:?}"
    );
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
        "review.mcap",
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

/// `rerun rrd verify` of rerun-sdk accepts `rrd`, which ends in a footer (the chunk manifest
/// that roundview appends after the stream): a stream footer (`RRF2FOOT`, one entry) that
/// points at a footer message right after an `End` message header.
fn rrd_verify(python: &Path, rrd: &Path) {
    let bytes = std::fs::read(rrd).unwrap();
    let tail = &bytes[bytes.len() - 32..];
    assert_eq!(
        &tail[20..],
        b"RRF2FOOT\x01\0\0\0",
        "{}: no stream footer",
        rrd.display()
    );
    let start = u64::from_le_bytes(tail[..8].try_into().unwrap()) as usize;
    let len = u64::from_le_bytes(tail[8..16].try_into().unwrap()) as usize;
    assert_eq!(start + len, bytes.len() - 32, "{}", rrd.display());
    let end_header = &bytes[start - 16..start];
    assert_eq!(end_header[..8], 0u64.to_le_bytes(), "an End message header");
    assert_eq!(end_header[8..], (len as u64).to_le_bytes());
    assert!(len > 1000, "a footer of {len} bytes");
    let rerun = python.parent().unwrap().join("rerun");
    let verify = Command::new(&rerun)
        .args(["rrd", "verify"])
        .arg(rrd)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&verify.stdout).to_string()
        + &String::from_utf8_lossy(&verify.stderr);
    assert!(
        verify.status.success() && report.contains("verified without error"),
        "{report}"
    );
}

/// What rerun-sdk's RrdReader finds in a recording (tests/clients/rrd_facts.py), with
/// TRACK's predictions by the fixture model (its directory is `model`).
fn rrd_facts(python: &Path, rrd: &Path, track: Option<&str>) -> Value {
    try_rrd_facts(python, rrd, track).unwrap_or_else(|e| panic!("{e}"))
}

/// [`rrd_facts`], or why the client could not read the file.
fn try_rrd_facts(python: &Path, rrd: &Path, track: Option<&str>) -> Result<Value, String> {
    let output = Command::new(python)
        .arg(script("rrd_facts.py"))
        .arg(rrd)
        .args(track)
        .args(track.map(|_| "model"))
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
    let facts = rrd_facts(&python, &rrd, Some(&ego_id));
    assert_eq!(facts["zone_labels_shown"], true, "{facts}");
    // Every road user's box and history is drawn in its colours with its label, although
    // only its first frames log them (the rest log the outline and the history alone).
    let drawn = facts["agents_drawn"].as_u64().unwrap();
    assert!(drawn > 1000, "{facts}");
    assert_eq!(facts["agents_unstyled"], 0, "{facts}");
    assert!(
        facts["agents_styled"].as_u64().unwrap() * 10 < drawn,
        "{facts}"
    );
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
    let other = rrd_facts(&python, &shipped, None);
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
    run_ok(&crate::triage::triage_args(
        mcap,
        &out,
        &["--model", model.to_str().unwrap(), "--top", "3"],
    ));
    let triage = rrd_facts(&python, &out.join("worst.rrd"), None);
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
    let file = rrd_facts(&python, &rrd, Some("all"));
    let mut live = Value::Null;
    for _ in 0..40 {
        std::thread::sleep(std::time::Duration::from_millis(250));
        if let Ok(facts) = try_rrd_facts(&python, &received, Some("all")) {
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

#[test]
fn replay_writes_a_review_mcap_that_foxglove_reads() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("review.mcap");
    let stdout = replay(&review, &["--from-s", "20", "--to-s", "40"]);
    assert!(stdout.contains("review.mcap"), "{stdout}");
    // The MCAP instead of the .rrd: no .rrd, the figures beside it.
    let mut written: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    written.sort();
    assert_eq!(written, ["review.json", "review.mcap"]);
    let figures: Value =
        serde_json::from_str(&std::fs::read_to_string(review.with_extension("json")).unwrap())
            .unwrap();
    let Some(python) = python() else { return };
    let seen = client_json(&python, "review_read.py", &[review.as_os_str()]);
    assert_eq!(seen["tf_roots"], serde_json::json!(["map"]), "{seen}");
    assert_eq!(seen["entity_frames"], serde_json::json!(["map"]));
    assert_eq!(seen["unlabelled_road_users"], 0);
    assert_eq!(seen["image_is_png"], true);
    assert_eq!(seen["grid"]["complete"], true);
    // Every prediction is an entity with its ellipses as loops, a label per mode, a
    // lifetime and its track id; the modes come with their probabilities.
    assert_eq!(seen["prediction_entities"], figures["predictions"]);
    for (what, n) in seen["prediction_entities_without"].as_object().unwrap() {
        assert_eq!(n, 0, "prediction entities without {what}");
    }
    // 3 modes drawn, 1- and 2-sigma at 4 horizons.
    assert_eq!(
        seen["loops"].as_u64().unwrap(),
        figures["predictions"].as_u64().unwrap() * 3 * 8
    );
    assert_eq!(
        seen["counts"]["/prediction/modes"],
        seen["counts"]["/metrics/rmse"]
    );
    assert_eq!(seen["bad_probabilities"], 0);
    assert_eq!(seen["unsorted_modes"], 0);
    assert_eq!(seen["schemas"]["/metrics/rmse"][2], "json");
    assert_eq!(seen["schemas"]["/metrics/rmse"][1], "jsonschema");
    // The running RMSE's last value is the replay's figure.
    for figure in figures["figures"].as_array().unwrap().iter().skip(1) {
        let name = figure["name"].as_str().unwrap();
        for h in 0..4 {
            let got = seen["last_running_rmse"][name][h].as_f64().unwrap();
            let expected = figure["rmse_m"][h].as_f64().unwrap();
            assert!(
                (got - expected).abs() < 1e-9,
                "{name} {h}: {got} against {expected}"
            );
        }
    }
    let replay_record = &seen["metadata"]["roundview.replay"];
    assert_eq!(replay_record["recording_id"], "02");
    assert!(
        replay_record["replay_id"]
            .as_str()
            .unwrap()
            .starts_with("replay-02-3d-a-")
    );
}

#[test]
fn replay_writes_the_review_mcap_beside_the_rrd_and_refuses_unknown_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("r.rrd");
    replay(&rrd, &["--to-s", "8", "--mcap"]);
    assert!(rrd.is_file() && rrd.with_extension("mcap").is_file());
    let named = dir.path().join("named.mcap");
    let rrd2 = dir.path().join("r2.rrd");
    let named_arg = format!("--mcap={}", named.display());
    replay(&rrd2, &["--to-s", "8", &named_arg]);
    assert!(rrd2.is_file() && named.is_file());

    let png = dir.path().join("x.png");
    let stderr = run_err(&replay_args(&png, &[]));
    assert!(
        stderr.contains("x.png") && stderr.contains("unknown output extension .png"),
        "{stderr}"
    );
    assert!(!png.exists());
}

/// The topics of an MCAP file with their schemas' bytes, read with the mcap crate.
fn topics_of(path: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().map_or(Vec::new(), |s| s.data.to_vec());
            (c.topic.clone(), schema)
        })
        .collect()
}

#[test]
fn the_shipped_foxglove_layout_shows_what_the_files_hold() {
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/foxglove/roundview-layout.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let panels = layout["configById"].as_object().unwrap();
    // Every panel of the tree is configured, and the four the README names are there.
    fn leaves(node: &Value, out: &mut Vec<String>) {
        match node {
            Value::String(id) => out.push(id.clone()),
            Value::Object(split) => {
                leaves(&split["first"], out);
                leaves(&split["second"], out);
            }
            _ => panic!("a layout node is a panel id or a split: {node}"),
        }
    }
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    for id in &ids {
        assert!(panels.contains_key(id), "{id} has no configuration");
    }
    for kind in ["3D!", "Image!", "Plot!", "RawMessages!"] {
        assert!(ids.iter().any(|id| id.starts_with(kind)), "no {kind} panel");
    }
    let scene = &panels["3D!roundview-scene"];
    assert_eq!(scene["followTf"], "map");
    // Every topic a panel names is in the converted MCAP or the replay's review MCAP, and
    // every field a message path names is in the topic's schema.
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("review.mcap");
    replay(&review, &["--to-s", "4"]);
    let (_, mcap, _) = fixtures();
    let mut topics = topics_of(mcap);
    topics.extend(topics_of(&review));
    let mut paths: Vec<String> = scene["topics"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    paths.push(
        panels["Image!roundview-background"]["imageMode"]["imageTopic"]
            .as_str()
            .unwrap()
            .to_string(),
    );
    paths.push(
        panels["RawMessages!roundview-raw"]["topicPath"]
            .as_str()
            .unwrap()
            .to_string(),
    );
    for (id, panel) in panels {
        if id.starts_with("Plot!") {
            for path in panel["paths"].as_array().unwrap() {
                paths.push(path["value"].as_str().unwrap().to_string());
            }
        }
    }
    for path in &paths {
        let (topic, fields) = path.split_once('.').unwrap_or((path, ""));
        // Only files of a dataset with a Lanelet2 map have it (tests/e2e/lanelet2.rs).
        if topic == roundview::bag::LANELET2_TOPIC {
            continue;
        }
        let schema = topics
            .get(topic)
            .unwrap_or_else(|| panic!("{path}: no topic {topic} in either file"));
        for field in fields.split('.').filter(|f| !f.is_empty()) {
            let name: String = field
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            assert!(
                schema.windows(name.len()).any(|w| w == name.as_bytes()),
                "{path}: no field {name} in the schema of {topic}"
            );
        }
    }
}

/// A copy of the shipped 2D model in `dir/name` with `edit` applied to its config.json.
fn edited_model(dir: &Path, name: &str, edit: &dyn Fn(&mut Value)) -> PathBuf {
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/2d");
    let out = dir.join(name);
    std::fs::create_dir_all(&out).unwrap();
    for file in ["config.json", "model.safetensors"] {
        std::fs::copy(shipped.join(file), out.join(file)).unwrap();
    }
    let path = out.join("config.json");
    let mut config: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut config);
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    out
}

#[test]
fn two_models_replay_into_one_recording_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("two.rrd");
    let second = edited_model(dir.path(), "2d", &|_| {});
    let stdout = replay(
        &rrd,
        &[
            "--model",
            second.to_str().unwrap(),
            "--from-s",
            "20",
            "--to-s",
            "40",
        ],
    );
    let figures: Value =
        serde_json::from_str(&std::fs::read_to_string(rrd.with_extension("json")).unwrap())
            .unwrap();
    let names: Vec<&str> = figures["figures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    // Each model's rows, named by its directory, then the baseline once.
    assert_eq!(
        names,
        ["model 3D-A-P", "model 3D-A-W", "2d 2D", "CV"],
        "{stdout}"
    );
    assert_eq!(figures["models"][1]["name"], "2d");
    let Some(python) = python() else { return };
    rrd_verify(&python, &rrd);
    let seen = client_json(&python, "rrd_read.py", &[rrd.as_os_str()]);
    let entities = seen["entities"].as_object().unwrap();
    for model in ["model", "2d"] {
        let tree = format!("/world/predictions/{model}/");
        let egos = entities.keys().filter(|p| p.starts_with(&tree)).count();
        assert!(egos > 10, "{egos} egos in {tree}");
        assert!(entities.contains_key(&format!("/maneuvers/{model}")) || model == "2d");
    }
    // Both models' running RMSE series, equal to their figures.
    for (name, key) in [("model 3D-A-W", "model_3D-A-W"), ("2d 2D", "2d_2D")] {
        let figure = figures["figures"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["name"] == name)
            .unwrap();
        let series = format!("/metrics/rmse/{key}/running/4s");
        let got = seen["last"][&series].as_f64().unwrap_or(f64::NAN);
        assert!(
            (got - figure["rmse_m"][3].as_f64().unwrap()).abs() < 1e-9,
            "{series}: {got}"
        );
    }
    // Every model's predictions match its own replay alone.
    let alone = dir.path().join("alone.rrd");
    run_ok(&[
        "replay",
        fixtures().1.to_str().unwrap(),
        "--model",
        second.to_str().unwrap(),
        "--from-s",
        "20",
        "--to-s",
        "40",
        "-o",
        alone.to_str().unwrap(),
    ]);
    let alone: Value =
        serde_json::from_str(&std::fs::read_to_string(alone.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(
        alone["figures"][0]["rmse_m"],
        figures["figures"][2]["rmse_m"]
    );
}

#[test]
fn models_that_cannot_be_replayed_together_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("x.rrd");
    let elsewhere = edited_model(dir.path(), "kackert", &|c| c["location_id"] = 1.into());
    let stderr = run_err(&replay_args(
        &rrd,
        &["--model", elsewhere.to_str().unwrap()],
    ));
    assert!(
        stderr.contains(elsewhere.to_str().unwrap()) && stderr.contains("Kackertstrasse"),
        "{stderr}"
    );
    let other = edited_model(dir.path(), "history", &|c| {
        c["method"]["history_steps"] = 10.into()
    });
    let stderr = run_err(&replay_args(&rrd, &["--model", other.to_str().unwrap()]));
    assert!(
        stderr.contains(other.to_str().unwrap()) && stderr.contains("history_steps: 13 against 10"),
        "{stderr}"
    );
    let same = fixtures().0.to_str().unwrap();
    let stderr = run_err(&replay_args(
        &dir.path().join("x.mcap"),
        &[
            "--model",
            &edited_model(dir.path(), "2d", &|_| {}).to_string_lossy(),
        ],
    ));
    assert!(
        stderr.contains("the review MCAP holds one model"),
        "{stderr}"
    );
    let five: Vec<&str> = (0..4).flat_map(|_| ["--model", same]).collect();
    let stderr = run_err(&replay_args(&rrd, &five));
    assert!(stderr.contains("at most 4"), "{stderr}");
    assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| {
        let name = e.unwrap().file_name();
        !name.to_string_lossy().ends_with(".rrd") && !name.to_string_lossy().ends_with(".mcap")
    }));
}

/// An MP4's video track read back with the muxer's own reader: (width, height, frames,
/// duration in s).
fn mp4_facts(path: &Path) -> (u16, u16, u32, f64) {
    let bytes = std::fs::read(path).unwrap();
    let reader =
        mp4::Mp4Reader::read_header(std::io::Cursor::new(&bytes), bytes.len() as u64).unwrap();
    let (&id, track) = reader.tracks().iter().next().expect("a track");
    assert_eq!(track.media_type().unwrap(), mp4::MediaType::H264);
    (
        track.width(),
        track.height(),
        reader.sample_count(id).unwrap(),
        reader.duration().as_secs_f64(),
    )
}

#[test]
fn a_replay_writes_a_video_that_players_read() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("clip.mp4");
    let stdout = replay(&video, &["--from-frame", "500", "--to-frame", "600"]);
    assert!(stdout.contains("clip.mp4"), "{stdout}");
    // Every frame of the range, 1280x720 at 25 Hz.
    let (w, h, frames, duration) = mp4_facts(&video);
    assert_eq!((w, h, frames), (1280, 720, 101));
    assert!((duration - 101.0 / 25.0).abs() < 0.05, "{duration}");
    // ffprobe, where the distribution's ffmpeg is installed, reads the same.
    if let Ok(probe) = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,nb_read_frames",
            "-of",
            "json",
        ])
        .arg(&video)
        .output()
    {
        let facts: Value = serde_json::from_slice(&probe.stdout).unwrap();
        let stream = &facts["streams"][0];
        assert_eq!(stream["codec_name"], "h264", "{facts}");
        assert_eq!(stream["nb_read_frames"], "101", "{facts}");
    }
    // Beside a .rrd, following one road user, two models side by side.
    let rrd = dir.path().join("two.rrd");
    let second = edited_model(dir.path(), "2d", &|_| {});
    replay(
        &rrd,
        &[
            "--model",
            second.to_str().unwrap(),
            "--from-frame",
            "500",
            "--to-frame",
            "540",
            "--video",
            "--follow",
            "20",
        ],
    );
    assert!(rrd.is_file());
    assert_eq!(mp4_facts(&rrd.with_extension("mp4")).2, 41);
}

#[test]
fn an_unwritable_video_path_is_a_clear_error_with_nothing_left() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("no/such/folder/clip.mp4");
    let stderr = run_err(&replay_args(&video, &["--to-frame", "100"]));
    assert!(
        stderr.contains(video.parent().unwrap().to_str().unwrap()),
        "{stderr}"
    );
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}
