//! Several models in one replay: what a two-model replay costs against the parts it is made
//! of, measured in the same run. Floor (issue "compare and share"): two models in one .rrd
//! cost at most 1.3x the two models' inference plus one replay's drawing, that is
//! 1.3 x (measure A + measure B + (replay A - measure A)) = 1.3 x (replay A + measure B),
//! where `measure` predicts and scores every sample without drawing.
//!
//! `cargo bench --bench replay_models [-- RECORDING.mcap [MODEL_A MODEL_B]]`: without a
//! recording it simulates and converts a 15-minute Neuweiler recording first; the models
//! default to the shipped 3D-A and 2D.

use std::path::{Path, PathBuf};
use std::time::Instant;

use roundview::bag::{Bag, write_mcap};
use roundview::model::Predictor;
use roundview::replay::{ReplayModel, ReplayOptions, ReplayOutputs, measure, replay};
use roundview::site::Site;
use roundview::synth::{SynthConfig, simulate};

fn seconds(f: impl FnOnce()) -> f64 {
    let started = Instant::now();
    f();
    started.elapsed().as_secs_f64()
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let mcap = match args.first() {
        Some(path) => PathBuf::from(path),
        None => {
            // The default configuration: 15 minutes of traffic.
            let recording =
                simulate(&Site::neuweiler(), &SynthConfig::default()).expect("a simulation");
            let path = dir.path().join("02.mcap");
            write_mcap(
                &recording,
                Some(&Site::neuweiler()),
                None,
                &path,
                &mut |_, _| {},
            )
            .expect("the MCAP");
            path
        }
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models");
    let dirs = [
        args.get(1).map_or(root.join("3d-a"), PathBuf::from),
        args.get(2).map_or(root.join("2d"), PathBuf::from),
    ];
    let predictors: Vec<Predictor> = dirs
        .iter()
        .map(|d| Predictor::load(d).expect("a model"))
        .collect();
    let names = ["a", "b"];
    let models: Vec<ReplayModel> = names
        .iter()
        .zip(&predictors)
        .map(|(name, predictor)| ReplayModel { name, predictor })
        .collect();
    let bag = Bag::open(&mcap).expect("the recording");
    let site = Site::neuweiler();
    let options = ReplayOptions::default();
    let out = |name: &str| ReplayOutputs {
        rrd: Some(dir.path().join(name)),
        ..ReplayOutputs::default()
    };
    let mut quiet = |_: u64, _: u64| {};
    // Alternated twice so that the machine's drift hits every part alike; the best of each.
    let mut best = [f64::INFINITY; 4];
    for _ in 0..2 {
        let runs = [
            seconds(|| {
                measure(&bag, &site, &predictors[0], &options, &mut quiet).expect("measure A");
            }),
            seconds(|| {
                measure(&bag, &site, &predictors[1], &options, &mut quiet).expect("measure B");
            }),
            seconds(|| {
                replay(
                    &bag,
                    &site,
                    &models[..1],
                    &options,
                    &out("a.rrd"),
                    &mut quiet,
                )
                .expect("replay A");
            }),
            seconds(|| {
                replay(&bag, &site, &models, &options, &out("ab.rrd"), &mut quiet)
                    .expect("replay A and B");
            }),
        ];
        for (b, r) in best.iter_mut().zip(runs) {
            *b = b.min(r);
        }
    }
    let [measure_a, measure_b, replay_a, replay_ab] = best;
    let bound = replay_a + measure_b;
    println!("recording: {}", mcap.display());
    println!(
        "models: A {} and B {}",
        dirs[0].display(),
        dirs[1].display()
    );
    println!("measure A (predict and score, no drawing)   {measure_a:7.2} s");
    println!("measure B                                   {measure_b:7.2} s");
    println!(
        "replay A into a .rrd                        {replay_a:7.2} s  (drawing: {:.2} s)",
        replay_a - measure_a
    );
    println!("replay A and B into one .rrd                {replay_ab:7.2} s");
    println!(
        "two models / (inference A + inference B + one replay's drawing) = {:.2}x (floor: at most 1.30x)",
        replay_ab / bound
    );
}
