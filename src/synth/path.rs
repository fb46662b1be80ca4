//! Smooth drivable paths: a polyline resampled at a constant arc-length step, smoothed, with
//! heading and curvature at every sample, and pose lookup by arc length.

/// Arc-length step of a path's samples in m.
pub const STEP_M: f64 = 0.5;

/// A smooth path sampled every [`STEP_M`].
#[derive(Debug, Clone)]
pub struct Path {
    /// x of each sample in m.
    pub x_m: Vec<f64>,
    /// y of each sample in m.
    pub y_m: Vec<f64>,
    /// Heading of each sample in rad (unwrapped, continuous).
    pub heading_rad: Vec<f64>,
    /// Signed curvature of each sample in 1/m (positive = turning left).
    pub curvature_per_m: Vec<f64>,
}

/// A pose on a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// x in m.
    pub x_m: f64,
    /// y in m.
    pub y_m: f64,
    /// Heading in rad.
    pub heading_rad: f64,
    /// Curvature in 1/m.
    pub curvature_per_m: f64,
}

fn resample(points: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out = vec![points[0]];
    let mut carried = 0.0;
    for pair in points.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        if length <= 1e-12 {
            continue;
        }
        let mut at = step - carried;
        while at <= length {
            let t = at / length;
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            at += step;
        }
        carried = length - (at - step);
    }
    let last = points[points.len() - 1];
    let tail = out[out.len() - 1];
    if (last[0] - tail[0]).hypot(last[1] - tail[1]) > 0.25 * step {
        out.push(last);
    }
    out
}

/// Moving average over `half_window` samples on each side; the ends stay in place.
fn smooth(points: &[[f64; 2]], half_window: usize) -> Vec<[f64; 2]> {
    let n = points.len();
    (0..n)
        .map(|i| {
            let h = half_window.min(i).min(n - 1 - i);
            let (mut sx, mut sy) = (0.0, 0.0);
            for p in &points[i - h..=i + h] {
                sx += p[0];
                sy += p[1];
            }
            let count = (2 * h + 1) as f64;
            [sx / count, sy / count]
        })
        .collect()
}

impl Path {
    /// Builds a smooth path through control points (smoothing over about `smoothing_m`).
    pub fn through(points: &[[f64; 2]], smoothing_m: f64) -> Path {
        let dense = resample(points, STEP_M);
        let half = ((smoothing_m / STEP_M) / 2.0).round() as usize;
        let mut smooth_points = dense;
        for _ in 0..3 {
            smooth_points = smooth(&smooth_points, half);
        }
        let samples = resample(&smooth_points, STEP_M);
        let n = samples.len();
        let mut heading_rad = Vec::with_capacity(n);
        for i in 0..n {
            let (a, b) = (samples[i.saturating_sub(1)], samples[(i + 1).min(n - 1)]);
            heading_rad.push((b[1] - a[1]).atan2(b[0] - a[0]));
        }
        for i in 1..n {
            let mut delta = heading_rad[i] - heading_rad[i - 1];
            delta = (delta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            heading_rad[i] = heading_rad[i - 1] + delta;
        }
        let raw_curvature: Vec<f64> = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                if b == a {
                    0.0
                } else {
                    (heading_rad[b] - heading_rad[a]) / ((b - a) as f64 * STEP_M)
                }
            })
            .collect();
        let curvature_per_m = smooth(
            &raw_curvature.iter().map(|&k| [k, 0.0]).collect::<Vec<_>>(),
            4,
        )
        .into_iter()
        .map(|p| p[0])
        .collect();
        Path {
            x_m: samples.iter().map(|p| p[0]).collect(),
            y_m: samples.iter().map(|p| p[1]).collect(),
            heading_rad,
            curvature_per_m,
        }
    }

    /// Length in m.
    pub fn length_m(&self) -> f64 {
        (self.x_m.len().saturating_sub(1)) as f64 * STEP_M
    }

    /// The pose at arc length `s_m` (clamped to the path).
    pub fn pose_at(&self, s_m: f64) -> Pose {
        let last = self.x_m.len() - 1;
        let at = (s_m / STEP_M).clamp(0.0, last as f64);
        let i = (at.floor() as usize).min(last.saturating_sub(1));
        let t = at - i as f64;
        let j = (i + 1).min(last);
        let lerp = |v: &[f64]| v[i] + t * (v[j] - v[i]);
        Pose {
            x_m: lerp(&self.x_m),
            y_m: lerp(&self.y_m),
            heading_rad: lerp(&self.heading_rad),
            curvature_per_m: lerp(&self.curvature_per_m),
        }
    }

    /// The pose of a rigid body whose axles run on the path `half_wheelbase_m` before and
    /// behind arc length `s_m`: centred between them and along their chord, so that a long
    /// vehicle in a curve stays over its lane instead of sticking out along the tangent.
    pub fn body_pose(&self, s_m: f64, half_wheelbase_m: f64) -> Pose {
        let centre = self.pose_at(s_m);
        if half_wheelbase_m <= 0.0 {
            return centre;
        }
        let front = self.pose_at(s_m + half_wheelbase_m);
        let rear = self.pose_at(s_m - half_wheelbase_m);
        let (dx, dy) = (front.x_m - rear.x_m, front.y_m - rear.y_m);
        if dx.hypot(dy) < 1e-6 {
            return centre;
        }
        Pose {
            x_m: 0.5 * (front.x_m + rear.x_m),
            y_m: 0.5 * (front.y_m + rear.y_m),
            // Unwrapped like the path's own headings: the chord's direction nearest to the
            // centre's tangent.
            heading_rad: centre.heading_rad
                + (dy.atan2(dx) - centre.heading_rad + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI,
            curvature_per_m: centre.curvature_per_m,
        }
    }

    /// Arc length of the sample nearest to a point, searched in `[from_m, to_m]`, and the
    /// distance to it.
    pub fn project(&self, x_m: f64, y_m: f64, from_m: f64, to_m: f64) -> (f64, f64) {
        let last = self.x_m.len() - 1;
        let first = ((from_m / STEP_M).max(0.0) as usize).min(last);
        let end = ((to_m / STEP_M).max(0.0) as usize).min(last);
        let mut best = (first, f64::INFINITY);
        for i in first..=end {
            let d2 = (self.x_m[i] - x_m).powi(2) + (self.y_m[i] - y_m).powi(2);
            if d2 < best.1 {
                best = (i, d2);
            }
        }
        (best.0 as f64 * STEP_M, best.1.sqrt())
    }

    /// Arc length of the sample nearest to a point over the whole path.
    pub fn nearest_s(&self, x_m: f64, y_m: f64) -> f64 {
        self.project(x_m, y_m, 0.0, self.length_m()).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smoothed half circle of `radius` around the origin, counter-clockwise from (r, 0).
    fn half_circle(radius: f64) -> Path {
        let points: Vec<[f64; 2]> = (0..=180)
            .map(|d| {
                let a = (d as f64).to_radians();
                [radius * a.cos(), radius * a.sin()]
            })
            .collect();
        Path::through(&points, 3.0)
    }

    #[test]
    fn a_circle_has_the_curvature_of_its_radius() {
        let radius = 20.0;
        let path = half_circle(radius);
        let mid = path.pose_at(path.length_m() / 2.0);
        assert!(
            (mid.curvature_per_m - 1.0 / radius).abs() < 0.005,
            "{mid:?}"
        );
        assert!((path.length_m() - std::f64::consts::PI * radius).abs() < 1.0);
    }

    #[test]
    fn a_body_on_a_circle_lies_on_the_chord_between_its_axles() {
        let path = half_circle(20.0);
        let s = path.length_m() / 2.0;
        let centre = path.pose_at(s);
        let body = path.body_pose(s, 5.0);
        // The chord's midpoint lies inside the circle, at sqrt(r^2 - (chord / 2)^2), and the
        // chord is parallel to the tangent at the centre (the circle's symmetry).
        // (The smoothed circle is slightly smaller than the points' one.)
        let r = centre.x_m.hypot(centre.y_m);
        let inside = r * (5.0 / r).cos();
        assert!((body.x_m.hypot(body.y_m) - inside).abs() < 0.05, "{body:?}");
        assert!(
            (body.heading_rad - centre.heading_rad).abs() < 0.01,
            "{body:?}"
        );
        assert_eq!(path.body_pose(s, 0.0), centre);
    }
}
