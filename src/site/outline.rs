//! A road user's footprint seen from above: the oriented box that RounD records (centre,
//! heading, length and width), and the separating-axis test of two such boxes.

/// An oriented rectangle in the site's metric frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outline {
    /// Centre x in m.
    pub x_m: f64,
    /// Centre y in m.
    pub y_m: f64,
    /// Heading of the long side in radians (counter-clockwise from +x).
    pub heading_rad: f64,
    /// Half the length (along the heading) in m.
    pub half_length_m: f64,
    /// Half the width (across the heading) in m.
    pub half_width_m: f64,
}

impl Outline {
    /// The box of a road user of `length_m` x `width_m` centred at (`x_m`, `y_m`).
    pub fn new(x_m: f64, y_m: f64, heading_rad: f64, length_m: f64, width_m: f64) -> Outline {
        Outline {
            x_m,
            y_m,
            heading_rad,
            half_length_m: length_m / 2.0,
            half_width_m: width_m / 2.0,
        }
    }

    /// The same box grown by `margin_m` on every side.
    pub fn inflated(self, margin_m: f64) -> Outline {
        Outline {
            half_length_m: self.half_length_m + margin_m,
            half_width_m: self.half_width_m + margin_m,
            ..self
        }
    }

    /// The four corners, counter-clockwise from front left.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.heading_rad.sin_cos();
        let (hl, hw) = (self.half_length_m, self.half_width_m);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
            .map(|(a, b)| [self.x_m + a * c - b * s, self.y_m + a * s + b * c])
    }

    /// Distance from the point (`x_m`, `y_m`) to the nearest point of the box (0 inside).
    pub fn distance_to(&self, x_m: f64, y_m: f64) -> f64 {
        let (s, c) = self.heading_rad.sin_cos();
        let (dx, dy) = (x_m - self.x_m, y_m - self.y_m);
        let along = (dx * c + dy * s).abs() - self.half_length_m;
        let across = (-dx * s + dy * c).abs() - self.half_width_m;
        along.max(0.0).hypot(across.max(0.0))
    }

    /// Radius of the smallest circle around the centre that holds the box.
    pub fn reach_m(&self) -> f64 {
        self.half_length_m.hypot(self.half_width_m)
    }

    /// Whether the two boxes share any point (touching counts), by the separating axis
    /// theorem on the four edge directions.
    pub fn overlaps(&self, other: &Outline) -> bool {
        let (dx, dy) = (other.x_m - self.x_m, other.y_m - self.y_m);
        if dx.hypot(dy) > self.reach_m() + other.reach_m() {
            return false;
        }
        let (sa, ca) = self.heading_rad.sin_cos();
        let (sb, cb) = other.heading_rad.sin_cos();
        let axes = [[ca, sa], [-sa, ca], [cb, sb], [-sb, cb]];
        axes.iter().all(|&[ux, uy]| {
            let radius = |o: &Outline, s: f64, c: f64| {
                o.half_length_m * (ux * c + uy * s).abs() + o.half_width_m * (uy * c - ux * s).abs()
            };
            (dx * ux + dy * uy).abs() <= radius(self, sa, ca) + radius(other, sb, cb)
        })
    }

    /// How far `other` lies ahead of this box's front along its heading (negative when some
    /// of it is level with or behind the front).
    pub fn clearance_ahead_m(&self, other: &Outline) -> f64 {
        let (s, c) = self.heading_rad.sin_cos();
        other
            .corners()
            .iter()
            .map(|p| (p[0] - self.x_m) * c + (p[1] - self.y_m) * s)
            .fold(f64::INFINITY, f64::min)
            - self.half_length_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn distance_to_a_point_is_to_the_nearest_edge_or_corner() {
        let a = Outline::new(1.0, 1.0, FRAC_PI_4 * 2.0, 4.0, 2.0);
        // Turned a quarter: 2 m half extent along y, 1 m along x.
        assert!((a.distance_to(1.0, 5.0) - 2.0).abs() < 1e-9);
        assert!((a.distance_to(4.0, 1.0) - 2.0).abs() < 1e-9);
        assert!((a.distance_to(5.0, 6.0) - 3f64.hypot(3.0)).abs() < 1e-9);
        assert_eq!(a.distance_to(1.5, 0.0), 0.0);
    }

    #[test]
    fn boxes_side_by_side_overlap_only_when_they_touch() {
        let a = Outline::new(0.0, 0.0, 0.0, 4.0, 2.0);
        assert!(a.overlaps(&Outline::new(0.0, 1.9, 0.0, 4.0, 2.0)));
        assert!(!a.overlaps(&Outline::new(0.0, 2.1, 0.0, 4.0, 2.0)));
        assert!(a.overlaps(&Outline::new(3.9, 0.0, 0.0, 4.0, 2.0)));
        assert!(!a.overlaps(&Outline::new(4.1, 0.0, 0.0, 4.0, 2.0)));
    }

    #[test]
    fn rotated_box_is_separated_along_its_own_axes() {
        // A diamond off the square's corner: the square's own axes do not separate them,
        // the diamond's diagonal axis does.
        let a = Outline::new(0.0, 0.0, 0.0, 2.0, 2.0);
        assert!(!a.overlaps(&Outline::new(2.2, 2.2, FRAC_PI_4, 2.0, 2.0)));
        assert!(a.overlaps(&Outline::new(1.6, 1.6, FRAC_PI_4, 2.0, 2.0)));
    }

    #[test]
    fn clearance_ahead_measures_from_the_front() {
        let a = Outline::new(0.0, 0.0, 0.0, 4.0, 2.0);
        let b = Outline::new(10.0, 0.5, 0.0, 4.0, 2.0);
        assert!((a.clearance_ahead_m(&b) - 6.0).abs() < 1e-9);
        assert!((a.inflated(0.5).half_width_m - 1.5).abs() < 1e-12);
    }
}
