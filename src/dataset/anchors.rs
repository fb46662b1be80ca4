//! The 24 anchor trajectories (METHOD.md), one per (location, acceleration) pair, from the
//! training split: the mean future of the pair's samples with a complete 4 s future, after
//! dropping those whose endpoint lies outside the middle 80 % of the endpoint distances to the
//! set's medoid. A pair with too few samples falls back to its location's set; a location
//! with too few to all samples.

use serde::{Deserialize, Serialize};

use super::samples::SampleSet;

/// Errors of computing or loading anchors.
#[derive(Debug, thiserror::Error)]
pub enum AnchorError {
    /// No training sample has a complete future.
    #[error("no training sample with a complete future: cannot compute anchors")]
    NoSamples,
    /// An anchors file has the wrong shape.
    #[error("anchors have the wrong shape: expected {expected}, found {found}")]
    Shape {
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
}

/// The anchors: index k = acceleration * num_locations + location.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Anchors {
    /// Number of location classes (8).
    pub num_locations: usize,
    /// Number of acceleration classes (3).
    pub num_accelerations: usize,
    /// Future points per anchor (25).
    pub future_steps: usize,
    /// k x future_steps x (x, y, heading) relative to the pose at t.
    pub trajectories: Vec<Vec<[f32; 3]>>,
    /// Samples averaged for each anchor.
    pub samples: Vec<usize>,
    /// What each anchor was computed from: "pair", "location" or "all".
    pub source: Vec<String>,
}

impl Anchors {
    /// Number of anchors.
    pub fn len(&self) -> usize {
        self.trajectories.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.trajectories.is_empty()
    }

    /// All anchors flat, k x future_steps x 3.
    pub fn flat(&self) -> Vec<f32> {
        self.trajectories
            .iter()
            .flatten()
            .flatten()
            .copied()
            .collect()
    }

    /// Checks the shape against the model's.
    pub fn check(
        &self,
        num_locations: usize,
        num_accelerations: usize,
        future_steps: usize,
    ) -> Result<(), AnchorError> {
        let k = num_locations * num_accelerations;
        let ok = self.num_locations == num_locations
            && self.num_accelerations == num_accelerations
            && self.future_steps == future_steps
            && self.trajectories.len() == k
            && self.trajectories.iter().all(|t| t.len() == future_steps);
        if ok {
            Ok(())
        } else {
            Err(AnchorError::Shape {
                expected: format!("{k} anchors of {future_steps} points"),
                found: format!(
                    "{} anchors of {} points ({}x{} classes)",
                    self.trajectories.len(),
                    self.trajectories.first().map_or(0, Vec::len),
                    self.num_locations,
                    self.num_accelerations
                ),
            })
        }
    }
}

/// The index of the medoid of 2-D points (the point with the least summed distance to the
/// others), searched among at most `cap` evenly spaced candidates.
fn medoid(points: &[[f32; 2]], cap: usize) -> usize {
    let stride = points.len().div_ceil(cap.max(1)).max(1);
    let candidates: Vec<usize> = (0..points.len()).step_by(stride).collect();
    let mut best = (0, f64::INFINITY);
    for &c in &candidates {
        let total: f64 = candidates
            .iter()
            .map(|&o| f64::from((points[c][0] - points[o][0]).hypot(points[c][1] - points[o][1])))
            .sum();
        if total < best.1 {
            best = (c, total);
        }
    }
    best.0
}

/// The trimmed mean future of a set of samples (see the module doc).
fn trimmed_mean(set: &SampleSet, members: &[usize], keep_fraction: f64) -> Vec<[f32; 3]> {
    let f = set.future_steps;
    let endpoint = |i: usize| {
        let p = &set.future[(i * f + f - 1) * 3..(i * f + f) * 3];
        [p[0], p[1]]
    };
    let points: Vec<[f32; 2]> = members.iter().map(|&i| endpoint(i)).collect();
    let m = points[medoid(&points, 2000)];
    let mut distances: Vec<(f32, usize)> = members
        .iter()
        .zip(&points)
        .map(|(&i, p)| ((p[0] - m[0]).hypot(p[1] - m[1]), i))
        .collect();
    distances.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let n = distances.len();
    let drop = ((1.0 - keep_fraction) / 2.0 * n as f64).floor() as usize;
    let kept = if n - 2 * drop > 0 {
        &distances[drop..n - drop]
    } else {
        &distances[..]
    };
    let mut mean = vec![[0.0f64; 3]; f];
    for &(_, i) in kept {
        for (s, slot) in mean.iter_mut().enumerate() {
            for (d, value) in slot.iter_mut().enumerate() {
                *value += f64::from(set.future[(i * f + s) * 3 + d]);
            }
        }
    }
    mean.iter()
        .map(|p| p.map(|v| (v / kept.len() as f64) as f32))
        .collect()
}

/// Computes the anchors from the samples `train` of `set`.
pub fn compute_anchors(
    set: &SampleSet,
    train: &[usize],
    num_locations: usize,
    num_accelerations: usize,
    min_samples: usize,
    keep_fraction: f64,
) -> Result<Anchors, AnchorError> {
    let complete: Vec<usize> = train
        .iter()
        .copied()
        .filter(|&i| set.complete_future(i))
        .collect();
    if complete.is_empty() {
        return Err(AnchorError::NoSamples);
    }
    let mut trajectories = Vec::new();
    let mut samples = Vec::new();
    let mut source = Vec::new();
    for acc in 0..num_accelerations {
        for loc in 0..num_locations {
            let pair: Vec<usize> = complete
                .iter()
                .copied()
                .filter(|&i| {
                    usize::from(set.location[i]) == loc && usize::from(set.acceleration[i]) == acc
                })
                .collect();
            let location: Vec<usize> = complete
                .iter()
                .copied()
                .filter(|&i| usize::from(set.location[i]) == loc)
                .collect();
            let (members, from) = if pair.len() >= min_samples {
                (pair, "pair")
            } else if location.len() >= min_samples {
                (location, "location")
            } else {
                (complete.clone(), "all")
            };
            trajectories.push(trimmed_mean(set, &members, keep_fraction));
            samples.push(members.len());
            source.push(from.to_string());
        }
    }
    Ok(Anchors {
        num_locations,
        num_accelerations,
        future_steps: set.future_steps,
        trajectories,
        samples,
        source,
    })
}

/// Draws the anchors as a PNG: ego frame (x right, y up), 8 px per m, one colour per location
/// class, line width by acceleration class (thin: slowing down, medium: constant, thick:
/// speeding up), a 10 m grid.
pub fn render_anchors_png(anchors: &Anchors) -> Result<Vec<u8>, String> {
    use tiny_skia::{Color, LineCap, Paint, PathBuilder, Pixmap, Stroke, Transform};
    let size = 900u32;
    let scale = 8.0f32;
    let mut pixmap = Pixmap::new(size, size).ok_or("cannot allocate the image")?;
    pixmap.fill(Color::from_rgba8(250, 250, 250, 255));
    let centre = size as f32 / 2.0;
    let to_px = Transform::from_row(scale, 0.0, 0.0, -scale, centre, centre);
    let mut grid = Paint::default();
    grid.set_color(Color::from_rgba8(215, 215, 215, 255));
    for k in -5..=5 {
        let v = k as f32 * 10.0;
        for (a, b) in [((v, -55.0), (v, 55.0)), ((-55.0, v), (55.0, v))] {
            let mut path = PathBuilder::new();
            path.move_to(a.0, a.1);
            path.line_to(b.0, b.1);
            if let Some(path) = path.finish() {
                let width = if k == 0 { 0.35 } else { 0.12 };
                pixmap.stroke_path(
                    &path,
                    &grid,
                    &Stroke {
                        width,
                        ..Stroke::default()
                    },
                    to_px,
                    None,
                );
            }
        }
    }
    for (k, trajectory) in anchors.trajectories.iter().enumerate() {
        let mode = crate::config::Mode::of(k, anchors.num_locations);
        let (location, acceleration) = (mode.location_class(), mode.acceleration);
        let rgb = crate::style::location_color(Some(location));
        let mut paint = Paint::default();
        paint.set_color(Color::from_rgba8(rgb[0], rgb[1], rgb[2], 230));
        paint.anti_alias = true;
        let mut path = PathBuilder::new();
        path.move_to(0.0, 0.0);
        for p in trajectory {
            path.line_to(p[0], p[1]);
        }
        let width = match acceleration {
            1 => 0.25,
            0 => 0.45,
            _ => 0.7,
        };
        if let Some(path) = path.finish() {
            pixmap.stroke_path(
                &path,
                &paint,
                &Stroke {
                    width,
                    line_cap: LineCap::Round,
                    ..Stroke::default()
                },
                to_px,
                None,
            );
        }
    }
    crate::site::encode_rgb_png(&pixmap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{SampleMeta, Split};

    /// A hand-made set: straight futures ending at x = 10 + i for location 0 / accel 0
    /// (i = 0..10, one outlier at x = 100), and few samples of location 1.
    fn hand_made() -> SampleSet {
        let f = 2;
        let mut set = SampleSet {
            history_steps: 1,
            future_steps: f,
            neighbour_offsets: vec![0],
            ..Default::default()
        };
        let mut add = |end_x: f32, loc: u8, acc: u8| {
            set.future
                .extend_from_slice(&[end_x / 2.0, 0.0, 0.0, end_x, 0.0, 0.0]);
            set.future_mask.extend_from_slice(&[1.0, 1.0]);
            set.ego_history.extend_from_slice(&[0.0; 3]);
            set.neighbour_offsets.push(0);
            set.location.push(loc);
            set.acceleration.push(acc);
            set.meta.push(SampleMeta {
                recording_id: 0,
                track_id: 0,
                frame: 0,
                zone: 1,
                pose: [0.0; 3],
                speed_mps: 0.0,
                split: Split::Train,
            });
        };
        for i in 0..10 {
            add(10.0 + i as f32, 0, 0);
        }
        add(100.0, 0, 0);
        add(4.0, 1, 2);
        set
    }

    #[test]
    fn anchors_average_the_middle_of_the_endpoint_distribution() {
        let set = hand_made();
        let all: Vec<usize> = (0..set.len()).collect();
        let anchors = compute_anchors(&set, &all, 2, 3, 5, 0.8).unwrap();
        assert_eq!(anchors.len(), 6);
        // Pair (loc 0, acc 0): 11 samples, the medoid is near x = 15; the nearest and the
        // farthest (the outlier at 100) are dropped: the mean of 10..19 without its extreme
        // distances from the medoid.
        let end = anchors.trajectories[0][1][0];
        assert!((13.0..17.0).contains(&end), "{end}");
        assert_eq!(anchors.source[0], "pair");
        // Pair (loc 1, acc 2) has one sample: its location has one too, so all samples.
        assert_eq!(anchors.source[2 * 2 + 1], "all");
        assert!(anchors.check(2, 3, 2).is_ok());
        assert!(anchors.check(8, 3, 25).is_err());
    }

    #[test]
    fn no_complete_future_is_an_error() {
        let mut set = hand_made();
        set.future_mask.iter_mut().for_each(|m| *m = 0.0);
        assert!(matches!(
            compute_anchors(&set, &[0, 1], 2, 3, 5, 0.8),
            Err(AnchorError::NoSamples)
        ));
    }
}
