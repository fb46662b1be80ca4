//! The drone tracker's measurement and the dataset's post-processing: detection noise on the
//! true positions, headings and sizes, then a Rauch-Tung-Striebel smoother per track, whose
//! velocities and accelerations replace the simulator's true ones (see
//! [`MeasurementNoise`](super::MeasurementNoise)).

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::config::MeasurementNoise;
use super::traffic::TrackLog;

/// Columns of a recorded row (RounD's tracks columns after trackLifetime).
const X: usize = 0;
const Y: usize = 1;
const HEADING: usize = 2;

type Mat3 = [[f64; 3]; 3];

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn transpose(a: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[j][i];
        }
    }
    out
}

fn mat_vec(a: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

/// The inverse of a symmetric positive definite 3x3 matrix (the adjugate over the
/// determinant).
fn inverse(m: &Mat3) -> Mat3 {
    let c = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            // The cofactor of (j, i): the adjugate is the cofactors' transpose.
            *cell = c(j, i) / det;
        }
    }
    out
}

/// The smoothed value, rate and rate of change of a signal sampled every `dt` seconds and
/// measured with variance `r`: a constant-acceleration model driven by white jerk of
/// spectral density `q`, filtered forwards (Kalman) and smoothed backwards (Rauch, Tung and
/// Striebel, AIAA Journal 3(8), 1965).
pub(crate) fn smooth(z: &[f64], dt: f64, r: f64, q: f64) -> Vec<[f64; 3]> {
    let n = z.len();
    if n == 0 {
        return Vec::new();
    }
    let f: Mat3 = [[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]];
    let ft = transpose(&f);
    let (d2, d3, d4, d5) = (dt.powi(2), dt.powi(3), dt.powi(4), dt.powi(5));
    let noise: Mat3 = [
        [q * d5 / 20.0, q * d4 / 8.0, q * d3 / 6.0],
        [q * d4 / 8.0, q * d3 / 3.0, q * d2 / 2.0],
        [q * d3 / 6.0, q * d2 / 2.0, q * dt],
    ];
    let r = r.max(1e-12);
    // The first measurement fixes the value; its rates are unknown.
    let mut x = [z[0], 0.0, 0.0];
    let mut p: Mat3 = [[r, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 100.0]];
    let mut filtered = Vec::with_capacity(n);
    let mut predicted = Vec::with_capacity(n);
    for (t, &measured) in z.iter().enumerate() {
        let (x_pred, p_pred) = if t == 0 {
            (x, p)
        } else {
            let mut pp = mat_mul(&mat_mul(&f, &p), &ft);
            for (row, q_row) in pp.iter_mut().zip(noise) {
                for (cell, q_cell) in row.iter_mut().zip(q_row) {
                    *cell += q_cell;
                }
            }
            (mat_vec(&f, &x), pp)
        };
        let s = p_pred[0][0] + r;
        let gain = [p_pred[0][0] / s, p_pred[1][0] / s, p_pred[2][0] / s];
        let innovation = measured - x_pred[0];
        x = [0, 1, 2].map(|i| x_pred[i] + gain[i] * innovation);
        for i in 0..3 {
            for j in 0..3 {
                p[i][j] = p_pred[i][j] - gain[i] * p_pred[0][j];
            }
        }
        filtered.push((x, p));
        predicted.push((x_pred, p_pred));
    }
    let mut smoothed = vec![[0.0; 3]; n];
    smoothed[n - 1] = filtered[n - 1].0;
    for t in (0..n - 1).rev() {
        let (xf, pf) = &filtered[t];
        let (x_next_pred, p_next_pred) = &predicted[t + 1];
        let c = mat_mul(&mat_mul(pf, &ft), &inverse(p_next_pred));
        let diff = [0, 1, 2].map(|i| smoothed[t + 1][i] - x_next_pred[i]);
        let correction = mat_vec(&c, &diff);
        smoothed[t] = [0, 1, 2].map(|i| xf[i] + correction[i]);
    }
    smoothed
}

fn draw(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
    if sd > 0.0 {
        Normal::new(0.0, sd).map_or(0.0, |d| d.sample(rng))
    } else {
        0.0
    }
}

/// Measures every track as the drone and the dataset's post-processing would (nothing when
/// `noise` adds none): noisy positions, headings and sizes, smoothed positions and headings,
/// and velocities and accelerations (global and longitudinal/lateral) of the smoothed track.
/// Its own random stream from `seed`, so the traffic does not change with the noise.
pub(crate) fn measure(
    tracks: &mut [TrackLog],
    noise: &MeasurementNoise,
    frame_rate_hz: f64,
    seed: u64,
) {
    if !noise.is_active() {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d65_6173_7572_6564);
    let dt = 1.0 / frame_rate_hz;
    let phi = (-dt / noise.drift_time_constant_s).exp();
    let drift_step_sd = noise.position_drift_sd_m * (1.0 - phi * phi).sqrt();
    let r_position = noise.position_sd_m.powi(2) + noise.position_drift_sd_m.powi(2);
    let heading_sd_rad = noise.heading_sd_deg.to_radians();
    for track in tracks.iter_mut() {
        track.width_m = (track.width_m + draw(&mut rng, noise.width_sd_m)).max(0.5 * track.width_m);
        track.length_m =
            (track.length_m + draw(&mut rng, noise.length_sd_m)).max(0.5 * track.length_m);
        let n = track.rows.len();
        if n == 0 {
            continue;
        }
        let mut drift = [
            draw(&mut rng, noise.position_drift_sd_m),
            draw(&mut rng, noise.position_drift_sd_m),
        ];
        let mut xs = Vec::with_capacity(n);
        let mut ys = Vec::with_capacity(n);
        let mut headings = Vec::with_capacity(n);
        let mut previous: Option<f64> = None;
        for row in &track.rows {
            for d in &mut drift {
                *d = phi * *d + draw(&mut rng, drift_step_sd);
            }
            xs.push(row.values[X] + drift[0] + draw(&mut rng, noise.position_sd_m));
            ys.push(row.values[Y] + drift[1] + draw(&mut rng, noise.position_sd_m));
            // Unwrapped, so that the smoother sees no jump at 0/360 degrees.
            let measured = row.values[HEADING].to_radians() + draw(&mut rng, heading_sd_rad);
            let unwrapped = match previous {
                Some(p) => {
                    p + (measured - p + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI
                }
                None => measured,
            };
            previous = Some(unwrapped);
            headings.push(unwrapped);
        }
        let q = noise.smoother_jerk_density;
        let x = smooth(&xs, dt, r_position, q);
        let y = smooth(&ys, dt, r_position, q);
        let heading = smooth(
            &headings,
            dt,
            heading_sd_rad.powi(2),
            noise.smoother_heading_jerk_density,
        );
        for (t, row) in track.rows.iter_mut().enumerate() {
            let h = heading[t][0];
            let (s, c) = h.sin_cos();
            let (vx, vy, ax, ay) = (x[t][1], y[t][1], x[t][2], y[t][2]);
            row.values = [
                x[t][0],
                y[t][0],
                h.to_degrees().rem_euclid(360.0),
                track.width_m,
                track.length_m,
                vx,
                vy,
                ax,
                ay,
                vx * c + vy * s,
                -vx * s + vy * c,
                ax * c + ay * s,
                -ax * s + ay * c,
            ];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_smoother_recovers_a_noisy_constant_acceleration() {
        // x = 2 t + 0.25 t^2 (v = 2 + 0.5 t, a = 0.5), 10 s at 25 Hz, 5 cm noise.
        let dt = 0.04;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let truth: Vec<f64> = (0..250)
            .map(|i| {
                let t = i as f64 * dt;
                2.0 * t + 0.25 * t * t
            })
            .collect();
        let noisy: Vec<f64> = truth.iter().map(|x| x + draw(&mut rng, 0.05)).collect();
        let smoothed = smooth(&noisy, dt, 0.05f64.powi(2), 2.0);
        let rms = |f: &dyn Fn(usize) -> f64| {
            ((50..200).map(|i| f(i).powi(2)).sum::<f64>() / 150.0).sqrt()
        };
        let position = rms(&|i| smoothed[i][0] - truth[i]);
        let noise = rms(&|i| noisy[i] - truth[i]);
        let velocity = rms(&|i| smoothed[i][1] - (2.0 + 0.5 * i as f64 * dt));
        let acceleration = rms(&|i| smoothed[i][2] - 0.5);
        assert!(
            position < 0.5 * noise,
            "position {position} vs noise {noise}"
        );
        assert!(velocity < 0.1, "velocity error {velocity} m/s");
        assert!(
            acceleration < 0.3,
            "acceleration error {acceleration} m/s^2"
        );
    }

    #[test]
    fn the_smoother_follows_exact_measurements() {
        let z: Vec<f64> = (0..100).map(|i| (i as f64 * 0.1).sin()).collect();
        let smoothed = smooth(&z, 0.04, 1e-10, 2.0);
        for (s, z) in smoothed.iter().zip(&z) {
            assert!((s[0] - z).abs() < 1e-4, "{} vs {z}", s[0]);
        }
    }

    #[test]
    fn the_inverse_inverts() {
        let m: Mat3 = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let product = mat_mul(&m, &inverse(&m));
        for (i, row) in product.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let expected = if i == j { 1.0 } else { 0.0 };
                assert!((v - expected).abs() < 1e-12);
            }
        }
    }
}
