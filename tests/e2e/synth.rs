//! `roundview synth`: the files, their format, determinism.

use roundview::round::{AgentClass, DatasetFolder, read_recording, recording_to_csv};

use crate::util::{run_err, run_ok, short_dataset};

#[test]
fn synth_writes_the_four_files_of_a_recording() {
    let data = short_dataset().join("data");
    for name in [
        "02_recordingMeta.csv",
        "02_tracksMeta.csv",
        "02_tracks.csv",
        "02_background.png",
    ] {
        assert!(data.join(name).is_file(), "{name} missing");
    }
    let header = std::fs::read_to_string(data.join("02_tracks.csv")).unwrap();
    assert!(header.starts_with(
        "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration\n"
    ));
}

#[test]
fn a_synthetic_recording_reads_back_and_writes_byte_for_byte() {
    let folder = DatasetFolder::open(short_dataset()).unwrap();
    let files = folder.recording(2).unwrap();
    let recording = read_recording(&files).unwrap();
    let (meta, tracks_meta, tracks) = recording_to_csv(&recording);
    assert_eq!(meta, std::fs::read(&files.recording_meta).unwrap());
    assert_eq!(tracks_meta, std::fs::read(&files.tracks_meta).unwrap());
    assert_eq!(tracks, std::fs::read(&files.tracks).unwrap());
}

#[test]
fn the_background_is_an_rgb_png_at_rounds_scale() {
    let bytes = std::fs::read(short_dataset().join("data/02_background.png")).unwrap();
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let reader = decoder.read_info().unwrap();
    let info = reader.info();
    assert_eq!((info.width, info.height), (1544, 936));
    assert_eq!(info.color_type, png::ColorType::Rgb);
}

#[test]
fn the_same_seed_gives_the_same_recording_and_another_seed_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str, seed: &str| {
        let path = dir.path().join(name);
        run_ok(&[
            "synth",
            "--minutes",
            "0.5",
            "--seed",
            seed,
            "--out",
            path.to_str().unwrap(),
        ]);
        std::fs::read(path.join("data/02_tracks.csv")).unwrap()
    };
    let a = out("a", "3");
    assert_eq!(a, out("b", "3"));
    assert_ne!(a, out("c", "4"));
}

#[test]
fn the_simulator_writes_vehicles_and_vulnerable_road_users() {
    let recording = read_recording(
        &DatasetFolder::open(short_dataset())
            .unwrap()
            .recording(2)
            .unwrap(),
    )
    .unwrap();
    let classes: Vec<AgentClass> = recording.tracks_meta.iter().map(|t| t.class).collect();
    assert!(classes.contains(&AgentClass::Car));
    assert!(classes.iter().any(|c| c.is_vru()), "{classes:?}");
    assert_eq!(recording.meta.last_frame(), 3000);
}

#[test]
fn bad_synth_arguments_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let stderr = run_err(&["synth", "--minutes", "0", "--output", out]);
    assert!(stderr.contains("--minutes"), "{stderr}");
    let stderr = run_err(&["synth", "--site", "/no/such/site.toml", "--out", out]);
    assert!(stderr.contains("/no/such/site.toml"), "{stderr}");
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "ring_speed_mps = -1\n").unwrap();
    let stderr = run_err(&[
        "synth",
        "--config",
        config.to_str().unwrap(),
        "--minutes",
        "0.1",
        "--out",
        out,
    ]);
    // The error names the field and the file it came from.
    assert!(
        stderr.contains("ring_speed_mps") && stderr.contains("bad.toml"),
        "{stderr}"
    );
}

#[test]
fn a_gridlocked_simulation_exits_with_an_error_and_writes_nothing() {
    // Seed 1002 locks up when drivers stop at the yield line even where a long body turning
    // in stands in the ring, and leave a long vehicle turning out of an exit no room to
    // spare.
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tight.toml");
    std::fs::write(
        &config,
        "long_vehicle_margin_m = 0.0\nyield_setback_max_m = 0.0\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let stderr = run_err(&[
        "synth",
        "--config",
        config.to_str().unwrap(),
        "--seed",
        "1002",
        "--minutes",
        "7",
        "--recording-id",
        "23",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        stderr.contains("gridlocked") && stderr.contains("seed 1002"),
        "{stderr}"
    );
    assert!(!out.join("data").join("23_tracks.csv").exists());
}
