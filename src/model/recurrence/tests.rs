//! The fused recurrence against candle's own operations.

use super::kernels::{exp, sigmoid, tanh};
use super::*;

#[test]
fn the_fast_exp_is_accurate_over_the_range_the_gates_use() {
    for k in -2000..=2000 {
        let x = k as f32 * 0.02;
        let (a, b) = (exp(x), x.exp());
        // f32 range reduction costs up to about 1e-7 |x| of relative error.
        let bound = 3e-7 + 1.2e-7 * x.abs();
        assert!(((a - b) / b).abs() < bound, "exp({x}) = {a}, expected {b}");
        assert!((sigmoid(x) - 1.0 / (1.0 + (-x).exp())).abs() < 1e-6);
        assert!((tanh(x) - x.tanh()).abs() < 1e-6, "tanh({x})");
    }
    assert_eq!(tanh(100.0), 1.0);
    assert_eq!(tanh(-100.0), -1.0);
}

#[test]
fn the_processor_specific_recurrence_equals_the_baseline_build() {
    // `forward_block` runs the variant for this processor (AVX-512 or AVX2 where there
    // is one); `forward_block_generic` called from here is compiled for the baseline.
    let (rows, steps, hidden, width) = (70, 6, 16, 5);
    let d = Dims {
        rows,
        steps,
        hidden,
        constant: false,
    };
    let wave = |n: usize, scale: f32| -> Vec<f32> {
        (0..n).map(|i| scale * ((i as f32) * 0.37).sin()).collect()
    };
    let input = wave(rows * steps * 4 * hidden, 1.3);
    let raw = wave(rows * steps * width, 1.0);
    let weight = wave(hidden * 4 * hidden, 0.3);
    let input_weight = wave((width + 1) * 4 * hidden, 0.4);
    let embed_weight = wave(4 * width, 0.6);
    let output = wave((hidden + 1) * 7, 0.5);
    let plans = [
        Plan::default(),
        Plan {
            output: Some(&output),
            ..Plan::default()
        },
        Plan {
            input_weight: Some(&input_weight),
            last_only: true,
            ..Plan::default()
        },
        Plan {
            embed: Some(Embed {
                weight: &embed_weight,
                width,
                slope: 0.1,
            }),
            input_weight: Some(&input_weight),
            last_only: true,
            ..Plan::default()
        },
    ];
    for plan in plans {
        let x = match (plan.embed, plan.input_weight) {
            (Some(_), _) => &raw[..rows * steps * 3],
            (None, Some(_)) => &raw,
            (None, None) => &input,
        };
        let mut here = vec![0.0; rows * d.out_row(plan)];
        let mut baseline = vec![0.0; rows * d.out_row(plan)];
        forward_block(d, x, &weight, plan, &mut here, None);
        forward_block_generic(d, x, &weight, plan, &mut baseline, None);
        let diff = here
            .iter()
            .zip(&baseline)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(diff < 1e-5, "{plan:?}: the builds differ by {diff}");
    }
}

#[test]
fn blocks_cover_every_row_once() {
    for rows in [0, 1, 95, 96, 97, 500, 3072] {
        let b = blocks(rows);
        assert_eq!(b.iter().map(|r| r.len()).sum::<usize>(), rows);
        assert!(b.windows(2).all(|w| w[0].end == w[1].start));
    }
}
