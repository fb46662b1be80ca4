//! A dataset folder with a Lanelet2 map in its `maps/` folder (as RounD v1.1 ships them):
//! `convert` and `inspect` find it where lxd-io does, the MCAP draws it for Foxglove and
//! carries the file, `replay` draws it in the .rrd and the review MCAP, and a map that cannot
//! be read or placed is left out with a warning, never an error.

use std::fmt::Write as _;
use std::path::Path;

use roundview::site::Site;
use roundview::site::wgs84::Georeference;

use crate::clients::{client_json, python};
use crate::levelx::write_dataset;
use crate::triage::triage_args;
use crate::util::{copy_of_short_dataset, run_ok};

/// A line string of a test map: way id, type, subtype, points in the recording's frame.
type Way = (i64, &'static str, &'static str, Vec<[f64; 2]>);

/// A Lanelet2 map in JOSM's spelling (single quotes in the prolog, a CRLF after it) of
/// `ways` and the lanelets (id, left way, right way), its nodes geo-referenced like a levelX
/// map's.
fn osm_of(georeference: &Georeference, ways: &[Way], lanelets: &[(i64, i64, i64)]) -> String {
    let mut nodes = String::new();
    let mut body = String::new();
    let mut next = 1;
    for (id, kind, subtype, points) in ways {
        writeln!(body, "  <way id=\"{id}\" visible=\"true\" version=\"1\">").unwrap();
        for &point in points {
            let (lat, lon) = georeference.to_wgs84(point);
            writeln!(
                nodes,
                "  <node id=\"{next}\" visible=\"true\" version=\"1\" lat=\"{lat:.11}\" lon=\"{lon:.11}\" />"
            )
            .unwrap();
            writeln!(body, "    <nd ref=\"{next}\" />").unwrap();
            next += 1;
        }
        writeln!(
            body,
            "    <tag k=\"type\" v=\"{kind}\" />\n    <tag k=\"subtype\" v=\"{subtype}\" />\n  </way>"
        )
        .unwrap();
    }
    for (id, left, right) in lanelets {
        writeln!(
            body,
            "  <relation id=\"{id}\" visible=\"true\" version=\"1\">\n    \
             <member type=\"way\" ref=\"{left}\" role=\"left\" />\n    \
             <member type=\"way\" ref=\"{right}\" role=\"right\" />\n    \
             <tag k=\"type\" v=\"lanelet\" />\n    <tag k=\"subtype\" v=\"road\" />\n  </relation>"
        )
        .unwrap();
    }
    format!(
        "<?xml version='1.0' encoding='UTF-8'?>\r\n<osm version='0.6' generator='JOSM'>\n{nodes}{body}</osm>\n"
    )
}

/// Neuweiler's ring as a Lanelet2 map: the island's kerb, the dashed line between the two
/// circulating lanes and the outer kerb (72-gons), the two ring lanelets, and the south
/// arm's entry lane bounded by two solid lines.
fn ring_map() -> String {
    let georeference = Site::neuweiler().georeference();
    let [cx, cy] = [80.976, -46.94];
    let circle = |r: f64| -> Vec<[f64; 2]> {
        (0..=72)
            .map(|i| {
                let a = f64::from(i) * 5f64.to_radians();
                [cx + r * a.cos(), cy + r * a.sin()]
            })
            .collect()
    };
    let ways = [
        (101, "curbstone", "high", circle(15.0)),
        (102, "line_thin", "dashed", circle(19.65)),
        (103, "curbstone", "low", circle(24.3)),
        (
            104,
            "line_thin",
            "solid",
            vec![[cx - 9.0, cy - 60.0], [cx - 9.0, cy - 23.0]],
        ),
        (
            105,
            "line_thin",
            "solid",
            vec![[cx - 4.5, cy - 60.0], [cx - 4.5, cy - 23.4]],
        ),
    ];
    osm_of(
        &georeference,
        &ways,
        &[(201, 101, 102), (202, 102, 103), (203, 104, 105)],
    )
}

/// A copy of the short dataset with `maps/lanelets/0_neuweiler/location0.osm` holding `osm`.
fn dataset_with_map(osm: &str) -> tempfile::TempDir {
    let dataset = copy_of_short_dataset();
    let dir = dataset.path().join("maps/lanelets/0_neuweiler");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("location0.osm"), osm).unwrap();
    std::fs::create_dir_all(dataset.path().join("maps/opendrive/0_neuweiler")).unwrap();
    std::fs::write(
        dataset
            .path()
            .join("maps/opendrive/0_neuweiler/neuweiler.xodr"),
        "<OpenDRIVE/>",
    )
    .unwrap();
    dataset
}

/// Converts `input` to `mcap`, checks that export gives recording `id`'s three files in
/// `data` and its map (`maps/...` beside `data`) back byte for byte, and returns what convert
/// printed.
fn convert_and_export(input: &Path, mcap: &Path, data: &Path, id: &str, map: &str) -> String {
    let stdout = run_ok(&[
        "convert",
        input.to_str().unwrap(),
        "-o",
        mcap.to_str().unwrap(),
    ]);
    let back = mcap.with_extension("back");
    run_ok(&[
        "export",
        mcap.to_str().unwrap(),
        "-o",
        back.to_str().unwrap(),
    ]);
    for suffix in ["tracks.csv", "tracksMeta.csv", "recordingMeta.csv"] {
        let name = format!("{id}_{suffix}");
        assert!(
            std::fs::read(data.join(&name)).unwrap()
                == std::fs::read(back.join("data").join(&name)).unwrap(),
            "{name} differs after convert -> export"
        );
    }
    let dataset = data.parent().unwrap();
    assert!(
        std::fs::read(dataset.join(map)).unwrap() == std::fs::read(back.join(map)).unwrap(),
        "{map} differs after convert -> export"
    );
    stdout
}

#[test]
fn a_lanelet2_map_in_the_dataset_is_drawn_in_both_viewers() {
    let osm = ring_map();
    let dataset = dataset_with_map(&osm);
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("02.mcap");
    let data = dataset.path().join("data");
    let stdout = convert_and_export(
        &data,
        &mcap,
        &data,
        "02",
        "maps/lanelets/0_neuweiler/location0.osm",
    );
    assert!(
        stdout.contains(
            "Lanelet2 map maps/lanelets/0_neuweiler/location0.osm: 3 lanelets, 5 line strings, read as geo-referenced"
        ),
        "{stdout}"
    );
    let info = run_ok(&["info", mcap.to_str().unwrap()]);
    assert!(
        info.contains("/map/lanelet2")
            && info.contains(
                "  Lanelet2 map: maps/lanelets/0_neuweiler/location0.osm, read as geo-referenced"
            ),
        "{info}"
    );
    let inspect = run_ok(&["inspect", dataset.path().to_str().unwrap()]);
    assert!(
        inspect.contains("  Lanelet2 map maps/lanelets/0_neuweiler/location0.osm: 3 lanelets"),
        "{inspect}"
    );

    let rrd = dir.path().join("replay.rrd");
    let review = dir.path().join("review.mcap");
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/3d-a");
    run_ok(&[
        "replay",
        mcap.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "-o",
        rrd.to_str().unwrap(),
        &format!("--mcap={}", review.display()),
        "--to-frame",
        "200",
    ]);

    let Some(python) = python() else { return };
    let seen = client_json(&python, "mcap_read.py", &[mcap.as_os_str()]);
    let lanelet2 = &seen["lanelet2"];
    assert_eq!(lanelet2["entities"], 5, "{lanelet2}");
    assert_eq!(lanelet2["without_way"], 0, "{lanelet2}");
    assert_eq!(lanelet2["frames"], serde_json::json!(["map"]), "{lanelet2}");
    // Every point within a centimetre of the ring or the arm it was written from.
    let extent = lanelet2["extent"].as_array().unwrap();
    let want = [80.976 - 24.3, 80.976 + 24.3, -46.94 - 60.0, -46.94 + 24.3];
    for (got, want) in extent.iter().zip(want) {
        assert!((got.as_f64().unwrap() - want).abs() < 0.01, "{lanelet2}");
    }
    let attached = seen["attachments"].as_array().unwrap();
    assert!(
        attached
            .iter()
            .any(|a| a[0] == "maps/lanelets/0_neuweiler/location0.osm"
                && a[1] == "application/vnd.openstreetmap.data+xml"
                && a[2] == osm.len()),
        "{attached:?}"
    );
    let review_seen = client_json(&python, "review_read.py", &[review.as_os_str()]);
    assert_eq!(review_seen["lanelet2_entities"], 5, "{review_seen}");
    let facts = client_json(&python, "rrd_facts.py", &[rrd.as_os_str()]);
    // The two kerbs and the two solid lines whole, the dashed circle as its 14 dashes
    // (123.5 m of line, one 3 m dash every 9 m).
    assert_eq!(facts["lanelet2_strips"], 18, "{facts}");
    // Triage's recording of the worst cases draws it too.
    let triage = dir.path().join("triage");
    run_ok(&triage_args(
        &mcap,
        &triage,
        &["--model", model.to_str().unwrap()],
    ));
    let rrd = std::fs::read_dir(&triage)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "rrd"))
        .expect("triage writes a .rrd");
    let facts = client_json(&python, "rrd_facts.py", &[rrd.as_os_str()]);
    assert_eq!(facts["lanelet2_strips"], 18, "{facts}");

    // lxd-io, which loads the maps of a levelX folder, finds the same file.
    let lxd = client_json(
        &python,
        "lxd_io_read.py",
        &[dataset.path().as_os_str(), "2".as_ref()],
    );
    assert_eq!(
        lxd["lanelet2_map_file"].as_str().map(Path::new),
        Some(
            dataset
                .path()
                .join("maps/lanelets/0_neuweiler/location0.osm")
                .as_path()
        ),
        "{lxd}"
    );
}

#[test]
fn a_map_that_cannot_be_read_or_placed_is_left_out_with_a_warning() {
    let far = ring_map().replace("lat=\"50.", "lat=\"52.");
    for (osm, expected) in [
        (
            "<osm>\n<node id='1' lat='50.7' lon='6.0'>\n</way>\n",
            "line 3: not well-formed XML",
        ),
        (
            far.as_str(),
            "km from the recording's origin read as geo-referenced",
        ),
    ] {
        let dataset = dataset_with_map(osm);
        let dir = tempfile::tempdir().unwrap();
        let mcap = dir.path().join("02.mcap");
        let stdout = run_ok(&[
            "convert",
            dataset.path().to_str().unwrap(),
            "-o",
            mcap.to_str().unwrap(),
        ]);
        assert!(
            stdout.contains("warning: left out the Lanelet2 map") && stdout.contains(expected),
            "{stdout}"
        );
        let info = run_ok(&["info", mcap.to_str().unwrap()]);
        assert!(
            !info.contains("/map/lanelet2") && !info.contains(".osm"),
            "{info}"
        );
        let inspect = run_ok(&["inspect", dataset.path().to_str().unwrap()]);
        assert!(
            inspect.contains("  warning: left out the Lanelet2 map"),
            "{inspect}"
        );
    }
}

#[test]
fn the_other_levelx_datasets_draw_their_maps_where_they_are_geo_referenced() {
    let root = tempfile::tempdir().unwrap();
    let exid = write_dataset(root.path(), "exiD", false);
    // The test recording's meta (exiD's columns): location 2 at 50.7823 N, 6.0606 E.
    let georeference = Georeference {
        lat_deg: 50.7823,
        lon_deg: 6.0606,
        x_utm_origin_m: 296000.1,
        y_utm_origin_m: 5630000.2,
    };
    let lane = [
        (1, "line_thin", "solid", vec![[15.0, -28.0], [80.0, -28.0]]),
        (2, "road_border", "", vec![[15.0, -40.0], [80.0, -40.0]]),
    ];
    let maps = exid.join("maps/lanelet2");
    std::fs::create_dir_all(&maps).unwrap();
    std::fs::write(
        maps.join("2_aachen.osm"),
        osm_of(&georeference, &lane, &[(3, 1, 2)]),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("01.mcap");
    let stdout = convert_and_export(
        &exid,
        &mcap,
        &exid.join("data"),
        "01",
        "maps/lanelet2/2_aachen.osm",
    );
    assert!(
        stdout.contains(
            "Lanelet2 map maps/lanelet2/2_aachen.osm: 1 lanelet, 2 line strings, read as geo-referenced"
        ),
        "{stdout}"
    );
    let inspect = run_ok(&["inspect", exid.to_str().unwrap()]);
    assert!(
        inspect.contains("  Lanelet2 map maps/lanelet2/2_aachen.osm: 1 lanelet"),
        "{inspect}"
    );
    if let Some(python) = python() {
        let seen = client_json(&python, "mcap_read.py", &[mcap.as_os_str()]);
        assert_eq!(seen["lanelet2"]["entities"], 2, "{seen}");
        let extent = seen["lanelet2"]["extent"].as_array().unwrap();
        for (got, want) in extent.iter().zip([15.0, 80.0, -40.0, -28.0]) {
            assert!((got.as_f64().unwrap() - want).abs() < 0.01, "{extent:?}");
        }
    }

    // highD's recordingMeta has no georeference: the map is left out, with the reason.
    let highd = write_dataset(root.path(), "highD", false);
    let maps = highd.join("maps/lanelet2");
    std::fs::create_dir_all(&maps).unwrap();
    std::fs::write(
        maps.join("location2.osm"),
        osm_of(&georeference, &lane, &[]),
    )
    .unwrap();
    let stdout = run_ok(&[
        "convert",
        highd.to_str().unwrap(),
        "-o",
        dir.path().join("highd.mcap").to_str().unwrap(),
    ]);
    assert!(
        stdout.contains("warning: left out the Lanelet2 map")
            && stdout.contains("has no latLocation, lonLocation, xUtmOrigin and yUtmOrigin"),
        "{stdout}"
    );
}
