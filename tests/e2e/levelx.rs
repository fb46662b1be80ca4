//! The rest of the levelX family: small recordings of highD, inD, exiD and uniD, written here
//! from the column lists of their public readers (never real data), through convert, export,
//! info and inspect, read by lxd-io, and their bad inputs.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

use crate::clients::{client_json, python, script};
use crate::util::{run, run_err, run_ok};

/// highD's columns (RobertKrajewski/highD-dataset, `read_csv.py`, in the order of its
/// constants).
const HIGHD_RECORDING_META: &str = "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,totalDrivenDistance,totalDrivenTime,numVehicles,numCars,numTrucks,upperLaneMarkings,lowerLaneMarkings";
const HIGHD_TRACKS_META: &str = "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,traveledDistance,minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,numLaneChanges";
const HIGHD_TRACKS: &str = "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,frontSightDistance,backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,rightPrecedingId,rightAlongsideId,rightFollowingId,laneId";
/// The drone datasets' layout (ROUND_FORMAT.md; inD and uniD), and exiD's lane columns
/// (lxd-io's `SEMICOLON_LIST_COLUMNS` and the lead/rear ids).
const DRONE_RECORDING_META: &str = "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter";
const DRONE_TRACKS_META: &str =
    "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class";
const DRONE_TRACKS: &str = "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration";
const EXID_LANE_COLUMNS: &str = "traveledDistance,latLaneCenterOffset,laneWidth,laneletId,laneChange,lonLaneletPos,laneletLength,leadDHW,leadDV,leadTHW,leadTTC,leadId,rearId,leftLeadId,leftRearId,leftAlongsideId,rightLeadId,rightRearId,rightAlongsideId";

/// A small PNG (what lxd-io's `plt.imread` reads).
fn png(width: u32, height: u32) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        let mut writer = encoder.write_header().unwrap();
        let pixels: Vec<u8> = (0..width * height * 3).map(|i| (i % 251) as u8).collect();
        writer.write_image_data(&pixels).unwrap();
    }
    out
}

/// Three road users of 40 frames each in `dataset`'s files, recording 01 at location 2, in
/// `root/<name>-dataset-v1.0/data/`; returns the dataset folder. `crlf` writes CRLF line
/// endings.
pub fn write_dataset(root: &Path, name: &str, crlf: bool) -> PathBuf {
    let folder = root.join(format!("{name}-dataset-v1.0"));
    let data = folder.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let highd = name == "highD";
    let exid = name == "exiD";
    let first = u32::from(highd);
    let classes: [&str; 3] = match name {
        "highD" => ["Car", "Truck", "Car"],
        "inD" => ["car", "truck_bus", "pedestrian"],
        _ => ["car", "bicycle", "pedestrian"],
    };
    let (mut meta, mut tracks_meta, mut tracks) = (String::new(), String::new(), String::new());
    if highd {
        meta.push_str(HIGHD_RECORDING_META);
        meta.push_str("\n1,25,2,-1.00,09.2017,Tue,08:38,4.80,312.55,11.37,3,2,1,8.51;12.59;16.64,21.00;24.96;28.80\n");
        tracks_meta.push_str(HIGHD_TRACKS_META);
        tracks.push_str(HIGHD_TRACKS);
    } else {
        meta.push_str(DRONE_RECORDING_META);
        meta.push_str("\n1,2,25.0000,13.8889,monday,9,4.8000,3,2,1,50.7823,6.0606,296000.1,5630000.2,0.0126999352667008\n");
        tracks_meta.push_str(DRONE_TRACKS_META);
        tracks.push_str(DRONE_TRACKS);
        if exid {
            tracks.push(',');
            tracks.push_str(EXID_LANE_COLUMNS);
        }
    }
    tracks_meta.push('\n');
    tracks.push('\n');
    for (t, class) in classes.iter().enumerate() {
        let t = t as u32;
        let (initial, last) = (first + t * 30, first + t * 30 + 39);
        let vru = *class == "pedestrian" || *class == "bicycle";
        let (length, width) = match (vru, name) {
            (true, "inD") => (0.0, 0.0),
            (true, _) => (0.8, 0.6),
            (false, _) => (4.5 + f64::from(t), 1.9),
        };
        if highd {
            tracks_meta.push_str(&format!(
                "{},{length:.2},{width:.2},{initial},{last},40,{class},{},62.40,30.12,33.10,31.50,-1.00,-1.00,-1.00,0\n",
                t + 1,
                1 + t % 2
            ));
        } else {
            tracks_meta.push_str(&format!(
                "1,{t},{initial},{last},40,{width:.4},{length:.4},{class}\n"
            ));
        }
        for k in 0..40u32 {
            let frame = initial + k;
            let x = 20.0 + f64::from(t) * 5.0 + 1.2 * f64::from(k);
            let y = -30.0 - 3.5 * f64::from(t);
            if highd {
                tracks.push_str(&format!(
                    "{frame},{},{x:.2},{:.2},{length:.2},{width:.2},30.00,0.00,0.10,0.00,200.00,120.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,{}\n",
                    t + 1,
                    -y,
                    2 + t
                ));
            } else {
                tracks.push_str(&format!(
                    "1,{t},{frame},{k},{x:.4},{y:.4},0.0000,{width:.4},{length:.4},1.2000,0.0000,0.0100,0.0000,1.2000,0.0000,0.0100,0.0000"
                ));
                if exid {
                    // Lists of lanelets where a vehicle lies on two, empty fields where none.
                    let lanelets = if k % 10 == 0 { "1302;1303" } else { "1302" };
                    let offsets = if k % 10 == 0 {
                        "0.1200;-3.4100"
                    } else {
                        "0.1200"
                    };
                    tracks.push_str(&format!(
                        ",{:.4},{offsets},3.5000,{lanelets},0,{:.4},120.0000,-1.0000,-1.0000,-1.0000,-1.0000,-1,-1,-1,-1,{},-1,-1,",
                        1.2 * f64::from(k),
                        1.2 * f64::from(k),
                        if t == 0 && k < 5 { "1;2" } else { "-1" }
                    ));
                }
                tracks.push('\n');
            }
        }
    }
    let spell = |text: String| match crlf {
        true => text.replace('\n', "\r\n"),
        false => text,
    };
    std::fs::write(data.join("01_recordingMeta.csv"), spell(meta)).unwrap();
    std::fs::write(data.join("01_tracksMeta.csv"), spell(tracks_meta)).unwrap();
    std::fs::write(data.join("01_tracks.csv"), spell(tracks)).unwrap();
    let background = match highd {
        true => "01_highway.png",
        false => "01_background.png",
    };
    std::fs::write(data.join(background), png(40, 24)).unwrap();
    folder
}

const DATASETS: [(&str, bool); 4] = [
    ("highD", false),
    ("inD", false),
    ("exiD", false),
    ("uniD", true),
];

#[test]
fn every_levelx_dataset_converts_exports_byte_for_byte_and_is_summarised() {
    let root = tempfile::tempdir().unwrap();
    for (name, crlf) in DATASETS {
        let folder = write_dataset(root.path(), name, crlf);
        let out = root.path().join(format!("{name}.mcap"));
        let stdout = run_ok(&[
            "convert",
            folder.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(
            stdout.contains(&format!("{name}: written without zones")),
            "{stdout}"
        );
        let back = root.path().join(format!("{name}-back"));
        let stdout = run_ok(&[
            "export",
            out.to_str().unwrap(),
            "-o",
            back.to_str().unwrap(),
        ]);
        assert!(
            stdout.contains(&format!("wrote {name} recording 01: 120 rows")),
            "{stdout}"
        );
        let background = if name == "highD" {
            "01_highway.png"
        } else {
            "01_background.png"
        };
        for file in [
            "01_recordingMeta.csv",
            "01_tracksMeta.csv",
            "01_tracks.csv",
            background,
        ] {
            assert!(
                std::fs::read(folder.join("data").join(file)).unwrap()
                    == std::fs::read(back.join("data").join(file)).unwrap(),
                "{name}: {file} differs after convert -> export"
            );
        }
        let info = run_ok(&["info", out.to_str().unwrap()]);
        assert!(
            info.contains(&format!("{name} recording 01, 120 rows")),
            "{info}"
        );
        let line = format!("    {:<22} {:>8} msgs", "/scene/road_users", 100);
        assert!(info.contains(&line), "{info}");
        let inspect = run_ok(&["inspect", folder.to_str().unwrap()]);
        assert!(
            inspect.starts_with(&format!(
                "recording 01 ({name}, location 2): 4.8 s at 25 Hz, 3 tracks, 120 rows"
            )),
            "{inspect}"
        );
        // The method's commands are rounD's, and say so.
        let stderr = run_err(&[
            "eval",
            "--data",
            folder.to_str().unwrap(),
            "--models",
            "assets/models/3d-a",
        ]);
        assert!(
            stderr.contains(&format!("is a {name} recording")),
            "{stderr}"
        );
        let stderr = run_err(&[
            "replay",
            out.to_str().unwrap(),
            "-o",
            root.path().join("x.rrd").to_str().unwrap(),
        ]);
        assert!(
            stderr.contains("a recording of another levelX dataset"),
            "{stderr}"
        );
    }
}

#[test]
fn python_mcap_decodes_every_levelx_message_with_every_column() {
    let Some(python) = python() else { return };
    let root = tempfile::tempdir().unwrap();
    for (name, crlf) in DATASETS {
        let folder = write_dataset(root.path(), name, crlf);
        let mcap = root.path().join(format!("{name}.mcap"));
        run_ok(&[
            "convert",
            folder.to_str().unwrap(),
            "-o",
            mcap.to_str().unwrap(),
        ]);
        let seen = client_json(&python, "mcap_read.py", &[mcap.as_os_str()]);
        assert_eq!(seen["levelx_rows"], 120, "{name}: {seen}");
        assert_eq!(seen["levelx_bad_lines"], 0, "{name}");
        assert_eq!(seen["scene_entities"], 120, "{name}");
        assert_eq!(seen["counts"]["/levelx/tracks"], 100, "{name}");
        let columns = seen["levelx_columns"].as_array().unwrap().len();
        assert_eq!(
            columns,
            match name {
                "highD" => 25,
                "exiD" => 36,
                _ => 17,
            },
            "{name}"
        );
        assert_eq!(seen["chunk_compression"], serde_json::json!(["zstd"]));
    }
}

#[test]
fn lxd_io_reads_every_test_recording() {
    let Some(python) = python() else { return };
    let root = tempfile::tempdir().unwrap();
    for (name, crlf) in DATASETS {
        let folder = write_dataset(root.path(), name, crlf);
        let output = Command::new(&python)
            .arg(script("lxd_io_levelx.py"))
            .arg(&folder)
            .output()
            .expect("failed to start Python");
        assert!(
            output.status.success(),
            "lxd-io failed on {name}:\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let seen: Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(seen["dataset_id"], name.to_lowercase(), "{seen}");
        assert_eq!(seen["recording_ids"], serde_json::json!([1]));
        assert_eq!(seen["location_ids"], serde_json::json!([2]));
        assert_eq!(seen["tracks"], 3, "{name}: {seen}");
        assert_eq!(seen["rows"], 120, "{name}: {seen}");
        assert_eq!(
            seen["background_shape"],
            serde_json::json!([24, 40, 3]),
            "{name}"
        );
    }
}

/// Writes `dataset`'s test recording, applies `damage` to its data folder, converts it and
/// returns stderr, checking that nothing was written.
fn convert_damaged(name: &str, damage: impl Fn(&Path)) -> String {
    let root = tempfile::tempdir().unwrap();
    let folder = write_dataset(root.path(), name, false);
    damage(&folder.join("data"));
    let out = root.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let target = out.join("x.mcap");
    let stderr = run_err(&[
        "convert",
        folder.to_str().unwrap(),
        "-o",
        target.to_str().unwrap(),
    ]);
    assert!(
        std::fs::read_dir(&out).unwrap().next().is_none(),
        "output left behind"
    );
    stderr
}

fn edit(path: &Path, edit: impl Fn(String) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    std::fs::write(path, edit(text)).unwrap();
}

#[test]
fn renamed_columns_missing_files_and_truncated_rows_are_clear_errors() {
    for (name, crlf) in DATASETS {
        let _ = crlf;
        let (tracks_column, renamed) = match name {
            "highD" => ("xVelocity", "xSpeed"),
            _ => ("yCenter", "y_center"),
        };
        let stderr = convert_damaged(name, |data| {
            edit(&data.join("01_tracks.csv"), |t| {
                t.replacen(tracks_column, renamed, 1)
            })
        });
        assert!(
            stderr.contains("01_tracks.csv: line 1: wrong header")
                && stderr.contains(&format!("expected a column `{tracks_column}`")),
            "{name}: {stderr}"
        );
        let stderr = convert_damaged(name, |data| {
            std::fs::remove_file(data.join("01_tracksMeta.csv")).unwrap()
        });
        assert!(stderr.contains("01_tracksMeta.csv"), "{name}: {stderr}");
        let stderr = convert_damaged(name, |data| {
            edit(&data.join("01_tracks.csv"), |t| {
                let mut lines: Vec<String> = t.lines().map(String::from).collect();
                let cut = lines[7].rfind(',').unwrap();
                lines[7].truncate(cut);
                lines.join("\n") + "\n"
            })
        });
        assert!(
            stderr.contains("01_tracks.csv: line 8, column") && stderr.contains("truncated row"),
            "{name}: {stderr}"
        );
    }
}

#[test]
fn a_folder_with_two_datasets_and_an_unknown_dataset_name_are_errors() {
    let root = tempfile::tempdir().unwrap();
    let folder = write_dataset(root.path(), "highD", false);
    let rounds = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings/neuweiler-synth/data");
    for entry in std::fs::read_dir(rounds).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), folder.join("data").join(entry.file_name())).unwrap();
    }
    let out = root.path().join("mcaps");
    let stderr = run_err(&[
        "convert",
        folder.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        stderr.contains("02_tracks.csv: is a rounD recording, but")
            && stderr.contains("01_tracks.csv in the same folder is highD"),
        "{stderr}"
    );
    assert!(!out.join("01.mcap").exists() && !out.join("02.mcap").exists());
    let output = run(&[
        "convert",
        folder.to_str().unwrap(),
        "-o",
        "x.mcap",
        "--dataset",
        "ngsim",
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("not a levelX dataset"));
}
