//! A minute of video: 60 s of the embedded recording (frames 2500..=4000, 25 fps) replayed
//! into a 1280x720 H.264 MP4, against the same replay into a .rrd, in the same run. Floor
//! (issue "compare and share"): under 60 s, and the MP4 under 20 MB.
//!
//! `cargo bench --bench video`

use std::time::Instant;

use roundview::bag::{Bag, write_mcap};
use roundview::model::Predictor;
use roundview::replay::{ReplayModel, ReplayOptions, ReplayOutputs, replay};
use roundview::round::{DatasetFolder, read_recording};
use roundview::site::Site;

fn main() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let folder = roundview::shipped::embedded_recording().expect("the embedded recording");
    let files = DatasetFolder::open(&folder)
        .and_then(|d| d.recording(2))
        .expect("recording 02");
    let recording = read_recording(&files).expect("a readable recording");
    let mcap = dir.path().join("02.mcap");
    write_mcap(
        &recording,
        Some(&Site::neuweiler()),
        None,
        &mcap,
        &mut |_, _| {},
    )
    .expect("the MCAP");
    let bag = Bag::open(&mcap).expect("the MCAP opens");
    let predictor =
        Predictor::load(&roundview::shipped::default_model().expect("the model")).expect("a model");
    let models = [ReplayModel {
        name: "3d-a",
        predictor: &predictor,
    }];
    let options = ReplayOptions {
        frames: Some((2500, 4000)),
        ..ReplayOptions::default()
    };
    let site = Site::neuweiler();
    let run = |outputs: &ReplayOutputs| {
        let started = Instant::now();
        replay(&bag, &site, &models, &options, outputs, &mut |_, _| {}).expect("a replay");
        started.elapsed().as_secs_f64()
    };
    let video = dir.path().join("minute.mp4");
    let (mut with_video, mut rrd_only) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..2 {
        rrd_only = rrd_only.min(run(&ReplayOutputs {
            rrd: Some(dir.path().join("minute.rrd")),
            ..ReplayOutputs::default()
        }));
        with_video = with_video.min(run(&ReplayOutputs {
            video: Some(video.clone()),
            ..ReplayOutputs::default()
        }));
    }
    let mb = std::fs::metadata(&video).expect("the video").len() as f64 / 1e6;
    println!("60 s of the embedded recording (1501 frames at 25 fps, 1280x720)");
    println!("replay into a .rrd           {rrd_only:7.2} s");
    println!(
        "replay into an MP4           {with_video:7.2} s  ({:.1} frames/s, {mb:.1} MB; floor: under 60 s and 20 MB)",
        1501.0 / with_video
    );
    println!(
        "video / rrd                  {:7.2}x",
        with_video / rrd_only
    );
}
