//! `roundview convert`, `export`, `info`: the MCAP files, their round trip, and real clients.

use std::path::{Path, PathBuf};
use std::process::Command;

use roundview::round::{AgentClass, DatasetFolder, read_recording};

use crate::clients::{client_json, python};
use crate::util::{run, run_err, run_ok};

/// The embedded default recording (it holds every class of road user).
fn embedded() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings/neuweiler-synth")
}

fn convert(dir: &Path, name: &str) -> PathBuf {
    let output = dir.join(name);
    run_ok(&[
        "convert",
        embedded().to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    output
}

/// The embedded recording as roundview reads it (what the MCAP checks compare against).
fn embedded_recording() -> roundview::round::Recording {
    read_recording(
        &DatasetFolder::open(&embedded())
            .unwrap()
            .recording(2)
            .unwrap(),
    )
    .unwrap()
}

#[test]
fn convert_then_export_reproduces_every_file_byte_for_byte() {
    let recording = embedded_recording();
    for class in AgentClass::ALL {
        assert!(
            recording.tracks_meta.iter().any(|t| t.class == class),
            "the embedded recording lacks {class}"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let mcap = convert(dir.path(), "02.mcap");
    let out = dir.path().join("back");
    let stdout = run_ok(&[
        "export",
        mcap.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("wrote recording 02"), "{stdout}");
    for name in [
        "02_recordingMeta.csv",
        "02_tracksMeta.csv",
        "02_tracks.csv",
        "02_background.png",
    ] {
        let original = std::fs::read(embedded().join("data").join(name)).unwrap();
        let back = std::fs::read(out.join("data").join(name)).unwrap();
        assert!(original == back, "{name} differs after convert -> export");
    }
}

#[test]
fn the_same_input_gives_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let a = std::fs::read(convert(dir.path(), "a.mcap")).unwrap();
    let b = std::fs::read(convert(dir.path(), "b.mcap")).unwrap();
    assert!(a == b, "two conversions of the same recording differ");
}

#[test]
fn a_folder_converts_to_one_file_per_recording() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mcaps");
    run_ok(&[
        "convert",
        embedded().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--recordings",
        "2",
    ]);
    assert!(out.join("02.mcap").is_file());
}

#[test]
fn info_lists_channels_counts_and_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = convert(dir.path(), "02.mcap");
    let stdout = run_ok(&["info", mcap.to_str().unwrap()]);
    let tracks = embedded_recording().tracks_meta.len();
    for part in [
        format!("recording 02 (location 0), 180.0 s at 25 Hz, {tracks} tracks").as_str(),
        "/round/tracks              4501 msgs  roundview.TrackFrame (protobuf)",
        "/scene/road_users          4501 msgs  foxglove.SceneUpdate (protobuf)",
        "/poses/vehicles            4501 msgs  foxglove.PosesInFrame (protobuf)",
        "02_background.png (image/png",
        "orthoPxToMeter=0.0101362",
    ] {
        assert!(stdout.contains(part), "missing `{part}` in:\n{stdout}");
    }
}

#[test]
fn python_mcap_reads_and_decodes_every_message() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mcap = convert(dir.path(), "02.mcap");
    let seen = client_json(&python, "mcap_read.py", &[mcap.as_os_str()]);
    assert_eq!(seen["profile"], "");
    assert!(seen["library"].as_str().unwrap().starts_with("roundview "));
    assert_eq!(seen["counts"]["/round/tracks"], 4501);
    assert_eq!(seen["counts"]["/scene/road_users"], 4501);
    assert_eq!(seen["counts"]["/poses/vehicles"], 4501);
    assert_eq!(seen["counts"]["/scene/site"], 1);
    assert_eq!(seen["counts"]["/round/tracks_meta"], 1);
    assert_eq!(seen["counts"]["/tf"], 1);
    assert_eq!(seen["counts"]["/map/background"], 1);
    assert_eq!(seen["counts"]["/map/location_fixes"], 4501);
    assert_eq!(seen["counts"]["/map/ground"], 1);
    assert_eq!(seen["counts"]["/round/speeds"], 4501);
    assert_eq!(seen["decoded"], 5 * 4501 + 5);
    // One road user's speed per object, as the velocity columns give it.
    assert_eq!(seen["speed_mismatches"], 0);
    // The Map panel shows the traffic where the recording says it is.
    assert_eq!(seen["location_fixes"], embedded_recording().tracks.len());
    let far = seen["farthest_fix_m"].as_f64().expect("fixes decoded");
    assert!(far < 200.0, "a fix {far:.0} m from latLocation/lonLocation");
    // Foxglove opens on the traffic: the frame tree's root is the road users' frame.
    assert_eq!(seen["tf_roots"], serde_json::json!(["map"]));
    assert_eq!(seen["entity_frames"], serde_json::json!(["map"]));
    assert_eq!(
        seen["unlabelled_entities"], 0,
        "every road user has its label and metadata"
    );
    assert_eq!(seen["image_format"], "png");
    assert_eq!(seen["image_is_png"], true);
    // The background lies on the ground at its metric scale, top-left corner at the origin.
    let recording = embedded_recording();
    let grid = &seen["grid"];
    assert_eq!(grid["frame_id"], "map");
    assert_eq!(grid["complete"], true);
    assert_eq!(
        grid["fields"],
        serde_json::json!(["alpha", "blue", "green", "red"])
    );
    let m_per_px = recording.meta.ortho_px_to_meter * roundview::round::ROUND_BACKGROUND_DOWNSCALE;
    let (width_px, height_px) = png_size(&recording.background_png);
    for (key, px) in [("width_m", width_px), ("height_m", height_px)] {
        let metres = grid[key].as_f64().unwrap();
        assert!(
            (metres - px as f64 * m_per_px).abs() <= 2.0 * m_per_px,
            "{key}: {metres} m for {px} px"
        );
    }
    assert!(
        (grid["origin"][1].as_f64().unwrap() + grid["height_m"].as_f64().unwrap()).abs() < 1e-6
    );
    assert_eq!(seen["rows"], recording.tracks.len());
    assert_eq!(seen["scene_entities"], recording.tracks.len());
    assert_eq!(seen["scene_mismatches"], 0);
    assert_eq!(seen["tracks_meta"]["tracks"], recording.tracks_meta.len());
    assert_eq!(
        seen["metadata"]["round.recording_meta"]["orthoPxToMeter"],
        "0.0101362"
    );
    assert_eq!(seen["chunk_compression"], serde_json::json!(["zstd"]));
    assert!(seen["message_index_chunks"].as_u64().unwrap() > 0);
    let names: Vec<&str> = seen["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a[0].as_str().unwrap())
        .collect();
    assert_eq!(names, ["02_background.png", "site.toml"]);
}

fn rerun_cli(python: &Path) -> PathBuf {
    python.parent().expect("venv bin folder").join("rerun")
}

#[test]
fn rerun_checks_the_file_and_turns_the_poses_into_rerun_data() {
    let Some(python) = python() else { return };
    let rerun = rerun_cli(&python);
    let dir = tempfile::tempdir().unwrap();
    let mcap = convert(dir.path(), "02.mcap");
    let check = Command::new(&rerun)
        .args(["mcap", "check"])
        .arg(&mcap)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "rerun mcap check failed:\n{report}\n{}",
        String::from_utf8_lossy(&check.stderr)
    );
    for topic in [
        "/round/tracks",
        "/scene/road_users",
        "/poses/vehicles",
        "/scene/site",
        "/tf",
    ] {
        assert!(
            report.lines().any(|l| l.starts_with("ok")
                && l.trim_end().ends_with(&format!("{topic}  —"))
                || l.starts_with("ok") && l.contains(&format!("{topic} "))),
            "{topic} not ok:\n{report}"
        );
    }
    let rrd = dir.path().join("poses.rrd");
    let convert = Command::new(&rerun)
        .args(["mcap", "convert"])
        .arg(&mcap)
        .arg("-o")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        convert.status.success(),
        "rerun mcap convert failed:\n{}",
        String::from_utf8_lossy(&convert.stderr)
    );
    let stats = Command::new(&rerun)
        .args(["rrd", "stats"])
        .arg(&rrd)
        .output()
        .unwrap();
    let stats = String::from_utf8_lossy(&stats.stdout);
    assert!(stats.contains("/poses/vehicles"), "{stats}");
    assert!(stats.contains("InstancePoses3D:translations"), "{stats}");
    // The location fixes arrive as geo positions (the Map view's), the ground as a grid.
    assert!(stats.contains("/map/location_fixes"), "{stats}");
    assert!(stats.contains("GeoPoints:positions"), "{stats}");
    assert!(stats.contains("/map/ground"), "{stats}");
}

#[test]
fn bad_inputs_are_clear_errors_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    let stderr = run_err(&[
        "convert",
        "/no/such/02_tracks.csv",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(stderr.contains("/no/such/02_recordingMeta.csv"), "{stderr}");
    assert!(!out.exists());
    let stderr = run_err(&[
        "convert",
        embedded().to_str().unwrap(),
        "-o",
        "/no/such/folder/x.mcap",
    ]);
    assert!(stderr.contains("/no/such/folder"), "{stderr}");

    // A failed conversion keeps the file that was there.
    std::fs::write(&out, b"keep me").unwrap();
    let broken = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(broken.path().join("data")).unwrap();
    for entry in std::fs::read_dir(embedded().join("data")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(
            entry.path(),
            broken.path().join("data").join(entry.file_name()),
        )
        .unwrap();
    }
    let tracks = broken.path().join("data/02_tracks.csv");
    let text = std::fs::read_to_string(&tracks).unwrap();
    std::fs::write(&tracks, text.replacen("\n2,0,", "\n2,0,x", 1)).unwrap();
    let stderr = run_err(&[
        "convert",
        broken.path().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(stderr.contains("02_tracks.csv: line 2"), "{stderr}");
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
}

#[test]
fn a_truncated_or_corrupt_mcap_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = convert(dir.path(), "02.mcap");
    let bytes = std::fs::read(&mcap).unwrap();
    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("out");
    let stderr = run_err(&[
        "export",
        truncated.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(stderr.contains("truncated.mcap"), "{stderr}");
    assert!(!out.exists(), "export left output behind");
    let mut damaged = bytes.clone();
    let middle = damaged.len() / 3;
    for b in &mut damaged[middle..middle + 64] {
        *b ^= 0x5a;
    }
    let corrupt = dir.path().join("corrupt.mcap");
    std::fs::write(&corrupt, &damaged).unwrap();
    let stderr = run_err(&[
        "export",
        corrupt.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(stderr.contains("corrupt.mcap"), "{stderr}");
    assert!(
        !out.join("data/02_tracks.csv").exists(),
        "export wrote a file from a corrupt input"
    );
}

#[test]
fn damage_anywhere_in_an_mcap_is_an_error_or_changes_nothing() {
    // 64 damaged bytes at 24 places from the header to the footer: each export either
    // fails with exit code 1 and names the file, or (damage where nothing is read, such as
    // the summary's statistics) reproduces the recording exactly. Never a crash: mcap's own
    // chunk reader aborted on a damaged chunk's record lengths.
    let dir = tempfile::tempdir().unwrap();
    let mcap = convert(dir.path(), "02.mcap");
    let bytes = std::fs::read(&mcap).unwrap();
    let original = std::fs::read(embedded().join("data/02_tracks.csv")).unwrap();
    for place in 0..24 {
        let at = (bytes.len() - 64) * place / 23;
        let mut damaged = bytes.clone();
        for b in &mut damaged[at..at + 64] {
            *b ^= 0x5a;
        }
        let path = dir.path().join(format!("damaged-{place}.mcap"));
        std::fs::write(&path, &damaged).unwrap();
        let out = dir.path().join(format!("out-{place}"));
        let output = run(&[
            "export",
            path.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        match output.status.code() {
            Some(1) => {
                assert!(
                    stderr.contains(&format!("damaged-{place}.mcap")),
                    "{stderr}"
                );
                assert!(!out.join("data/02_tracks.csv").exists(), "byte {at}");
            }
            Some(0) => assert!(
                std::fs::read(out.join("data/02_tracks.csv")).unwrap() == original,
                "damage at byte {at} exported a different recording"
            ),
            other => panic!("damage at byte {at}: exit {other:?}\n{stderr}"),
        }
    }
}

#[test]
fn an_mcap_without_roundviews_channels_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("other.mcap");
    let mut writer = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let channel = writer
        .add_channel(0, "/camera", "raw", &Default::default())
        .unwrap();
    writer
        .write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 1,
                log_time: 0,
                publish_time: 0,
            },
            b"x",
        )
        .unwrap();
    writer.finish().unwrap();
    drop(writer);
    let stderr = run_err(&["info", path.to_str().unwrap()]);
    assert!(stderr.contains("no channel /round/tracks"), "{stderr}");
    let stderr = run_err(&[
        "export",
        path.to_str().unwrap(),
        "-o",
        dir.path().join("o").to_str().unwrap(),
    ]);
    assert!(stderr.contains("other.mcap"), "{stderr}");
}

/// Width and height of a PNG, from its IHDR chunk.
fn png_size(png: &[u8]) -> (u32, u32) {
    let be = |at: usize| u32::from_be_bytes(png[at..at + 4].try_into().unwrap());
    (be(16), be(20))
}
