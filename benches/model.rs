//! Predictor throughput on random inputs of the method's shapes, like
//! ../shared/bench/torchref/model.py: training steps at batch 128 (teacher-forced, NLL +
//! maneuver loss, backward, clipping, Adam), 24-mode inference at batch 128 and at batch 1.
//! Neighbour counts are Poisson(8) clipped to 30, as in the reference.
//!
//! `cargo bench --bench model [-- --reps 5]`; run the PyTorch reference in the same sitting
//! and compare the ratios.

use std::time::Instant;

use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};
use rand_distr::{Distribution, Poisson, StandardNormal};
use roundview::dataset::{Anchors, SampleMeta, SampleSet, Split, make_batch};
use roundview::model::{Adam, Phase, Predictor, PredictorConfig, Variant, train_step};

fn random_set(n: usize, rng: &mut ChaCha8Rng, fixed_neighbours: Option<usize>) -> SampleSet {
    let (h, f) = (13, 25);
    let mut set = SampleSet {
        history_steps: h,
        future_steps: f,
        neighbour_offsets: vec![0],
        ..Default::default()
    };
    let poisson = Poisson::new(8.0).expect("poisson");
    let normal = |count: usize, rng: &mut ChaCha8Rng| -> Vec<f32> {
        (0..count).map(|_| StandardNormal.sample(rng)).collect()
    };
    for _ in 0..n {
        let neighbours = fixed_neighbours.unwrap_or_else(|| (poisson.sample(rng) as usize).min(30));
        set.ego_history.extend(normal(h * 3, rng));
        set.future.extend(normal(f * 3, rng));
        let len = rng.random_range(10..=f);
        set.future_mask
            .extend((0..f).map(|s| if s < len { 1.0 } else { 0.0 }));
        set.neighbour_history
            .extend(normal(neighbours * h * 3, rng));
        set.neighbour_pose.extend(normal(neighbours * 3, rng));
        let last = set.neighbour_offsets[set.neighbour_offsets.len() - 1];
        set.neighbour_offsets.push(last + neighbours);
        set.location.push(rng.random_range(0..8));
        set.acceleration.push(rng.random_range(0..3));
        set.meta.push(SampleMeta {
            recording_id: 0,
            track_id: 0,
            frame: 0,
            zone: 101,
            pose: [0.0; 3],
            speed_mps: 0.0,
            split: Split::Train,
        });
    }
    set
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The binary's allocator, so that the bench measures what `roundview train` runs.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    // SAFETY: the first statement of main: no other thread exists yet.
    unsafe { roundview::process::pin_thread_count() };
    // As `roundview train` does.
    roundview::process::keep_freed_pages();
    let reps: usize = std::env::args()
        .skip_while(|a| a != "--reps")
        .nth(1)
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    // `--only training|inference|latency` runs one of the three (for profiling).
    let only: Option<String> = std::env::args().skip_while(|a| a != "--only").nth(1);
    let runs = |what: &str| only.as_deref().is_none_or(|o| o == what);
    let mut rng = ChaCha8Rng::seed_from_u64(123);
    let anchors = Anchors {
        num_locations: 8,
        num_accelerations: 3,
        future_steps: 25,
        trajectories: (0..24)
            .map(|_| {
                (0..25)
                    .map(|_| {
                        [
                            StandardNormal.sample(&mut rng),
                            StandardNormal.sample(&mut rng),
                            StandardNormal.sample(&mut rng),
                        ]
                    })
                    .collect()
            })
            .collect(),
        samples: vec![0; 24],
        source: vec!["random".into(); 24],
    };
    let predictor =
        Predictor::new(PredictorConfig::new(Variant::ThreeDA), Some(anchors)).expect("model");
    println!("parameters: {}", predictor.num_parameters());
    let b = 128;
    let pool = random_set(16 * b, &mut rng, None);
    let batches: Vec<_> = (0..16)
        .map(|i| {
            make_batch(
                &pool,
                &((i * b)..((i + 1) * b)).collect::<Vec<_>>(),
                predictor.device(),
            )
            .expect("batch")
        })
        .collect();
    let mut optimizer = Adam::new(predictor.named_variables(), 1e-3).expect("adam");
    for batch in batches.iter().take(5) {
        train_step(&predictor, &mut optimizer, batch, Phase::Nll).expect("step");
    }
    let steps = 30;
    let train: Vec<f64> = (0..if runs("training") { reps } else { 0 })
        .map(|_| {
            let started = Instant::now();
            for k in 0..steps {
                train_step(
                    &predictor,
                    &mut optimizer,
                    &batches[k % batches.len()],
                    Phase::Nll,
                )
                .expect("step");
            }
            (b * steps) as f64 / started.elapsed().as_secs_f64()
        })
        .collect();
    let calls = 20;
    let infer: Vec<f64> = (0..if runs("inference") { reps } else { 0 })
        .map(|_| {
            let started = Instant::now();
            for k in 0..calls {
                predictor
                    .predict(&batches[k % batches.len()])
                    .expect("predict");
            }
            (b * calls) as f64 / started.elapsed().as_secs_f64()
        })
        .collect();
    let single_pool = random_set(16, &mut rng, Some(8));
    let singles: Vec<_> = (0..16)
        .map(|i| make_batch(&single_pool, &[i], predictor.device()).expect("batch"))
        .collect();
    let ones = 300;
    let latency: Vec<f64> = (0..if runs("latency") { reps } else { 0 })
        .map(|_| {
            let started = Instant::now();
            for k in 0..ones {
                predictor
                    .predict(&singles[k % singles.len()])
                    .expect("predict");
            }
            started.elapsed().as_secs_f64() * 1e3 / ones as f64
        })
        .collect();
    println!(
        "training, batch 128:              {:.0} samples/s (median of {reps})",
        median(train)
    );
    println!(
        "inference, 24 modes, batch 128:   {:.0} samples/s",
        median(infer)
    );
    println!(
        "inference, 24 modes, batch 1:     {:.2} ms per sample",
        median(latency)
    );
}
