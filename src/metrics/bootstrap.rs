//! Is one predictor's RMSE really lower than another's? A paired bootstrap of the difference
//! on the same samples, resampling whole tracks: the samples of one track, a frame apart,
//! are far from independent, so resampling samples would make the interval much too narrow.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

/// Share of the resampled differences left out at each end of the interval (95 %).
const TAIL: f64 = 0.025;

/// The RMSE of two predictors at one horizon and what the bootstrap says of their
/// difference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RmseDifference {
    /// Horizon in s.
    pub horizon_s: f64,
    /// Samples with a future that long.
    pub samples: usize,
    /// RMSE of the first predictor, m.
    pub rmse_a_m: f64,
    /// RMSE of the second predictor, m.
    pub rmse_b_m: f64,
    /// First minus second, m (negative: the first is better).
    pub difference_m: f64,
    /// 95 % percentile interval of the difference over the resamples, m.
    pub interval_m: [f64; 2],
    /// Share of the resamples in which the first has the lower RMSE.
    pub a_lower_share: f64,
}

/// Sums of squared errors and counts per horizon of one cluster (track).
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    a: [f64; 4],
    b: [f64; 4],
    n: [f64; 4],
}

/// The paired bootstrap of RMSE(a) - RMSE(b) at 1..4 s: `a` and `b` hold the two
/// predictors' position errors per sample (the same samples, in the same order), `clusters`
/// the track each sample belongs to; `resamples` draws of as many tracks as there are, with
/// replacement, from a generator seeded with `seed`. A sample counts at a horizon where both
/// errors are finite.
pub fn paired_bootstrap(
    a: &[[f64; 4]],
    b: &[[f64; 4]],
    clusters: &[u64],
    resamples: usize,
    seed: u64,
) -> [RmseDifference; 4] {
    let mut index = std::collections::HashMap::new();
    let mut sums: Vec<Sums> = Vec::new();
    for ((ea, eb), cluster) in a.iter().zip(b).zip(clusters) {
        let k = *index.entry(*cluster).or_insert_with(|| {
            sums.push(Sums::default());
            sums.len() - 1
        });
        for h in 0..4 {
            if ea[h].is_finite() && eb[h].is_finite() {
                sums[k].a[h] += ea[h] * ea[h];
                sums[k].b[h] += eb[h] * eb[h];
                sums[k].n[h] += 1.0;
            }
        }
    }
    let rmse = |total: &Sums, h: usize| {
        (
            (total.a[h] / total.n[h]).sqrt(),
            (total.b[h] / total.n[h]).sqrt(),
        )
    };
    let add = |total: &mut Sums, s: &Sums| {
        for h in 0..4 {
            total.a[h] += s.a[h];
            total.b[h] += s.b[h];
            total.n[h] += s.n[h];
        }
    };
    let mut all = Sums::default();
    for s in &sums {
        add(&mut all, s);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut differences: [Vec<f64>; 4] = Default::default();
    let mut a_lower = [0usize; 4];
    for _ in 0..resamples {
        if sums.is_empty() {
            break;
        }
        let mut total = Sums::default();
        for _ in 0..sums.len() {
            add(&mut total, &sums[rng.random_range(0..sums.len())]);
        }
        for h in 0..4 {
            if total.n[h] > 0.0 {
                let (ra, rb) = rmse(&total, h);
                differences[h].push(ra - rb);
                a_lower[h] += usize::from(ra < rb);
            }
        }
    }
    std::array::from_fn(|h| {
        let (ra, rb) = if all.n[h] > 0.0 {
            rmse(&all, h)
        } else {
            (f64::NAN, f64::NAN)
        };
        let d = &mut differences[h];
        d.sort_by(f64::total_cmp);
        let quantile = |q: f64| {
            if d.is_empty() {
                f64::NAN
            } else {
                d[((q * (d.len() - 1) as f64).round() as usize).min(d.len() - 1)]
            }
        };
        RmseDifference {
            horizon_s: (h + 1) as f64,
            samples: all.n[h] as usize,
            rmse_a_m: ra,
            rmse_b_m: rb,
            difference_m: ra - rb,
            interval_m: [quantile(TAIL), quantile(1.0 - TAIL)],
            a_lower_share: if d.is_empty() {
                f64::NAN
            } else {
                a_lower[h] as f64 / d.len() as f64
            },
        }
    })
}

/// The comparison of `a` against `b` as text, a line per horizon.
pub fn comparison_table(
    a: &str,
    b: &str,
    tracks: usize,
    resamples: usize,
    rows: &[RmseDifference; 4],
) -> String {
    use std::fmt::Write as _;
    let mut out = format!(
        "{a} - {b}, plain RMSE (m), paired bootstrap over {tracks} tracks, {resamples} resamples:\n"
    );
    let _ = writeln!(
        out,
        "{:>8} {:>8} {:>8} {:>11} {:>19} {:>9}",
        "horizon",
        a,
        b,
        "difference",
        "95% interval",
        format!("{a} lower")
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:>6} s {:>8.3} {:>8.3} {:>+11.3} {:>19} {:>8.0}%",
            r.horizon_s,
            r.rmse_a_m,
            r.rmse_b_m,
            r.difference_m,
            format!("[{:+.3}, {:+.3}]", r.interval_m[0], r.interval_m[1]),
            100.0 * r.a_lower_share
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_gap_between_two_predictors_is_found_with_a_tight_interval() {
        // 50 tracks of 20 samples; b's error is a's plus 0.5 m at every horizon.
        let a: Vec<[f64; 4]> = (0..1000)
            .map(|i| {
                let e = 1.0 + (i % 7) as f64 * 0.1;
                [e, 2.0 * e, 3.0 * e, 4.0 * e]
            })
            .collect();
        let b: Vec<[f64; 4]> = a.iter().map(|e| e.map(|v| v + 0.5)).collect();
        let clusters: Vec<u64> = (0..1000).map(|i| i / 20).collect();
        let rows = paired_bootstrap(&a, &b, &clusters, 200, 1);
        for r in &rows {
            assert_eq!(r.samples, 1000);
            assert!(r.difference_m < -0.45 && r.difference_m > -0.55, "{r:?}");
            assert!(r.interval_m[0] <= r.difference_m && r.difference_m <= r.interval_m[1]);
            assert!(r.interval_m[1] < 0.0, "{r:?}");
            assert_eq!(r.a_lower_share, 1.0);
        }
    }

    #[test]
    fn two_predictors_that_differ_by_noise_get_an_interval_around_zero() {
        // Errors that swap between a and b from track to track: no predictor is better.
        let clusters: Vec<u64> = (0..2000).map(|i| i / 10).collect();
        let (a, b): (Vec<[f64; 4]>, Vec<[f64; 4]>) = clusters
            .iter()
            .map(|c| {
                let (x, y) = if c % 2 == 0 { (1.0, 1.2) } else { (1.2, 1.0) };
                ([x; 4], [y; 4])
            })
            .unzip();
        let rows = paired_bootstrap(&a, &b, &clusters, 500, 2);
        for r in &rows {
            assert!(r.difference_m.abs() < 1e-9, "{r:?}");
            assert!(r.interval_m[0] < 0.0 && r.interval_m[1] > 0.0, "{r:?}");
            assert!(r.a_lower_share > 0.2 && r.a_lower_share < 0.8, "{r:?}");
        }
    }

    #[test]
    fn horizons_beyond_a_sample_future_are_left_out() {
        let a = vec![[1.0, 1.0, f64::NAN, f64::NAN], [1.0, 1.0, 1.0, 1.0]];
        let b = vec![[2.0, 2.0, 2.0, 2.0], [2.0, 2.0, 2.0, f64::NAN]];
        let rows = paired_bootstrap(&a, &b, &[0, 1], 10, 3);
        let counts: Vec<usize> = rows.iter().map(|r| r.samples).collect();
        assert_eq!(counts, vec![2, 2, 1, 0]);
        assert!(rows[3].rmse_a_m.is_nan() && rows[3].interval_m[0].is_nan());
    }
}
