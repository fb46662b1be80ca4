//! Reading a Lanelet2 map: roundview's reader (parse, check, place every node, build the line
//! strings) against quick-xml alone walking the same bytes' events, in the same run.
//!
//! `cargo bench --bench lanelet2`: a generated map of 200 line strings of 401 nodes each
//! (80,200 nodes, about 9 MB, larger than a roundabout's map), geo-referenced at Neuweiler.

use std::fmt::Write as _;

use quick_xml::events::Event;
use quick_xml::reader::Reader;
use roundview::site::Site;
use roundview::site::lanelet2::Lanelet2Map;
use roundview::site::wgs84::Georeference;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod common;
use common::best_of;

/// Concentric rings about the roundabout's centre, every other one dashed, neighbours
/// paired into lanelets.
fn map(georeference: &Georeference) -> String {
    let (mut nodes, mut ways) = (String::new(), String::new());
    let mut id = 1;
    for ring in 0..200 {
        let radius = 10.0 + 0.3 * f64::from(ring);
        writeln!(ways, "  <way id=\"{}\" version=\"1\">", ring + 1).unwrap();
        for step in 0..=400 {
            let angle = (0.9 * f64::from(step)).to_radians();
            let point = [80.976 + radius * angle.cos(), -46.94 + radius * angle.sin()];
            let (lat, lon) = georeference.to_wgs84(point);
            writeln!(
                nodes,
                "  <node id=\"{id}\" version=\"1\" visible=\"true\" lat=\"{lat:.11}\" lon=\"{lon:.11}\"/>"
            )
            .unwrap();
            writeln!(ways, "    <nd ref=\"{id}\"/>").unwrap();
            id += 1;
        }
        let subtype = if ring % 2 == 1 { "dashed" } else { "solid" };
        writeln!(
            ways,
            "    <tag k=\"type\" v=\"line_thin\"/>\n    <tag k=\"subtype\" v=\"{subtype}\"/>\n  </way>"
        )
        .unwrap();
    }
    for ring in 1..200 {
        writeln!(
            ways,
            "  <relation id=\"{}\"><member type=\"way\" ref=\"{ring}\" role=\"left\"/>\
             <member type=\"way\" ref=\"{}\" role=\"right\"/><tag k=\"type\" v=\"lanelet\"/></relation>",
            1000 + ring,
            ring + 1
        )
        .unwrap();
    }
    format!("<?xml version=\"1.0\"?>\n<osm version=\"0.6\">\n{nodes}{ways}</osm>\n")
}

fn main() {
    let georeference = Site::neuweiler().georeference();
    let text = map(&georeference);
    let runs = 5;
    let (events_s, events) = best_of(runs, || {
        let mut reader = Reader::from_str(&text);
        let mut events = 0usize;
        loop {
            match reader.read_event().expect("well-formed") {
                Event::Eof => break events,
                Event::Start(e) | Event::Empty(e) => {
                    events += e.attributes().count();
                }
                _ => events += 1,
            }
        }
    });
    let (read_s, read) = best_of(runs, || {
        Lanelet2Map::from_osm("bench.osm".into(), text.clone().into_bytes(), &georeference)
            .expect("the map reads")
    });
    let mb = text.len() as f64 / 1e6;
    println!(
        "map: {mb:.1} MB, {} line strings, {} lanelets ({events} events and attributes)",
        read.boundaries.len(),
        read.lanelets
    );
    println!(
        "quick-xml events alone (baseline): {events_s:.3} s  ({:.0} MB/s)",
        mb / events_s
    );
    println!(
        "roundview's reader:                {read_s:.3} s  ({:.0} MB/s, {:.2}x baseline)",
        mb / read_s,
        read_s / events_s
    );
}
