//! The route network a simulated road user can drive: from an arm's entry lane onto the ring
//! (inner or outer lane), round to an exit arm and out; the right-turn bypasses; and the
//! pedestrian crossings of each arm.

use super::path::Path;
use crate::site::{LaneKind, Site, ZoneId};

/// Where a route leaves relative to where it enters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Turn {
    /// The next arm counter-clockwise.
    Right,
    /// The arm opposite.
    Straight,
    /// The third arm.
    Left,
    /// Back to the arm of entry.
    UTurn,
}

impl Turn {
    /// Every turn, in order of the number of arms passed.
    pub const ALL: [Turn; 4] = [Turn::Right, Turn::Straight, Turn::Left, Turn::UTurn];

    /// How many arms counter-clockwise the exit lies from the entry (1..=4).
    pub fn arms_ahead(self) -> usize {
        match self {
            Turn::Right => 1,
            Turn::Straight => 2,
            Turn::Left => 3,
            Turn::UTurn => 4,
        }
    }
}

/// One drivable route with what the traffic model needs to know about it.
#[derive(Debug, Clone)]
pub struct Route {
    /// The path from the view's edge to beyond it.
    pub path: Path,
    /// Index of the entry arm in the site's arm list.
    pub entry_arm: usize,
    /// Index of the exit arm.
    pub exit_arm: usize,
    /// Where the route leaves.
    pub turn: Turn,
    /// The entry lane's zone.
    pub entry_lane: ZoneId,
    /// Whether the route circulates on the inner lane (before moving out to exit).
    pub inner_lane: bool,
    /// Whether the route is a bypass (it never enters the ring).
    pub bypass: bool,
    /// Arc length of the yield line (the entry's reference point), for ring routes.
    pub yield_s_m: Option<f64>,
    /// Arc length of the point where the route leaves the ring.
    pub ring_exit_s_m: f64,
    /// Ring angle (deg) where an entering vehicle joins its circulating lane.
    pub conflict_angle_deg: f64,
    /// Arc length of that point.
    pub conflict_s_m: f64,
    /// Ring angle (deg) where this route leaves the ring.
    pub exit_angle_deg: f64,
    /// Where the route merges into another stream (the inner lane moving out before the exit,
    /// a bypass joining the exit lane): the driver waits there for a gap.
    pub merge: Option<Merge>,
}

/// A merge of a route into another traffic stream.
#[derive(Debug, Clone, Copy)]
pub struct Merge {
    /// Arc length where the merge starts (where a driver waits if the gap is too short).
    pub s_m: f64,
    /// The point where the route has joined the other stream.
    pub point_m: [f64; 2],
    /// Arc length of that point.
    pub end_s_m: f64,
    /// Which stream it joins.
    pub stream: Stream,
}

/// The traffic a merging driver must find a gap in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stream {
    /// The outer circulating lane, between two ring angles (deg, counter-clockwise).
    OuterLane {
        /// Where the lane change starts.
        from_deg: f64,
        /// Where it ends.
        to_deg: f64,
    },
    /// The exit lane of an arm, used by vehicles that left the ring there.
    ExitLane {
        /// The arm's index.
        arm: usize,
    },
}

/// A pedestrian path over one arm: along a footway, over the crossing, along the other one.
#[derive(Debug, Clone)]
pub struct Crossing {
    /// The walking path.
    pub path: Path,
    /// Arc length where the crossing starts (the kerb).
    pub kerb_s_m: f64,
    /// Arc length where the crossing ends.
    pub far_kerb_s_m: f64,
    /// The crossing's midpoint in m.
    pub center_m: [f64; 2],
}

/// Every route and crossing of a site.
#[derive(Debug, Clone)]
pub struct Network {
    /// Ring and bypass routes.
    pub routes: Vec<Route>,
    /// Pedestrian paths, two (one each way) per arm.
    pub crossings: Vec<Crossing>,
}

fn ring_arc(
    site: &Site,
    from_deg: f64,
    to_deg: f64,
    inner_then_outer: bool,
    inner: bool,
) -> Vec<[f64; 2]> {
    let ring = &site.ring;
    let (r_inner, r_outer) = (ring.lane_radius_m(true), ring.lane_radius_m(false));
    let steps = ((to_deg - from_deg) / 3.0).ceil().max(1.0) as usize;
    // Lane change from inner to outer over 35 degrees, ending 6 degrees before leaving.
    let (change_start, change_end) = lane_change_deg(to_deg);
    (0..=steps)
        .map(|i| {
            let angle = from_deg + (to_deg - from_deg) * i as f64 / steps as f64;
            let radius = if !inner {
                r_outer
            } else if !inner_then_outer || angle <= change_start {
                r_inner
            } else if angle >= change_end {
                r_outer
            } else {
                let t = (angle - change_start) / (change_end - change_start);
                r_inner + (r_outer - r_inner) * (1.0 - (t * std::f64::consts::PI).cos()) / 2.0
            };
            ring.point_at(radius, angle)
        })
        .collect()
}

fn angle_of(site: &Site, p: [f64; 2]) -> f64 {
    site.ring.polar(p[0], p[1]).1
}

impl Network {
    /// Builds the routes and crossings of a site; every vehicle route starts `upstream_m`
    /// before the view's edge on the straight continuation of its lane, so that drivers
    /// come into view at the speed they chose out of it (and queues can grow out of view).
    pub fn new(site: &Site, upstream_m: f64) -> Network {
        let mut routes = Vec::new();
        let arms = site.arms.len();
        for (entry_arm, arm) in site.arms.iter().enumerate() {
            let lanes: Vec<_> = arm
                .entry_lanes
                .iter()
                .filter_map(|z| site.lane(*z, LaneKind::Entry))
                .collect();
            let (Some(left), Some(right)) = (lanes.first(), lanes.last()) else {
                continue;
            };
            for turn in Turn::ALL {
                let exit_arm = (entry_arm + turn.arms_ahead()) % arms;
                let choices: &[(bool, bool)] = match turn {
                    // (use the left entry lane, circulate on the inner lane)
                    Turn::Right => &[(false, false)],
                    Turn::Straight | Turn::Left | Turn::UTurn => &[(true, true), (false, false)],
                };
                for &(use_left, inner) in choices {
                    let entry = if use_left { left } else { right };
                    if let Some(route) = ring_route(
                        site, entry_arm, exit_arm, turn, entry.zone, inner, upstream_m,
                    ) {
                        routes.push(route);
                    }
                }
            }
        }
        for lane in site.lanes.iter().filter(|l| l.kind == LaneKind::Bypass) {
            let entry_arm = site.arms.iter().position(|a| a.name == lane.arm);
            let exit_arm = lane
                .to_arm
                .as_ref()
                .and_then(|to| site.arms.iter().position(|a| &a.name == to));
            if let (Some(entry_arm), Some(exit_arm)) = (entry_arm, exit_arm) {
                let path = Path::through(&upstream(&lane.centerline_m, upstream_m), 4.0);
                let length = path.length_m();
                // The bypass joins its exit lane where it stops curving, near its end.
                let exit_lane = site.lane(site.arms[exit_arm].exit_lane, LaneKind::Exit);
                let merge = exit_lane.and_then(|exit| {
                    let s_join = (0..path.x_m.len())
                        .map(|i| i as f64 * super::path::STEP_M)
                        .find(|&s| {
                            let p = path.pose_at(s);
                            exit.centerline_m
                                .iter()
                                .any(|q| (q[0] - p.x_m).hypot(q[1] - p.y_m) < 0.6)
                        })?;
                    let join = path.pose_at(s_join);
                    Some(Merge {
                        s_m: (s_join - 8.0).max(0.0),
                        point_m: [join.x_m, join.y_m],
                        end_s_m: s_join,
                        stream: Stream::ExitLane { arm: exit_arm },
                    })
                });
                routes.push(Route {
                    path,
                    entry_arm,
                    exit_arm,
                    turn: Turn::Right,
                    entry_lane: lane.zone,
                    inner_lane: false,
                    bypass: true,
                    yield_s_m: None,
                    ring_exit_s_m: length,
                    conflict_angle_deg: 0.0,
                    conflict_s_m: 0.0,
                    exit_angle_deg: 0.0,
                    merge,
                });
            }
        }
        let crossings = site
            .crossings
            .iter()
            .flat_map(|c| crossings_of(site, c))
            .collect();
        Network { routes, crossings }
    }

    /// Indices of the routes from an arm with a given turn (bypasses flagged in the route).
    pub fn routes_from(&self, entry_arm: usize, turn: Turn) -> Vec<usize> {
        (0..self.routes.len())
            .filter(|&i| self.routes[i].entry_arm == entry_arm && self.routes[i].turn == turn)
            .collect()
    }
}

/// `lane` with a straight road of `length_m` before its first point, in the direction of its
/// first segment, at 1 m spacing (the lane's own points follow unchanged).
fn upstream(lane: &[[f64; 2]], length_m: f64) -> Vec<[f64; 2]> {
    let (Some(a), Some(b)) = (lane.first(), lane.get(1)) else {
        return lane.to_vec();
    };
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let norm = dx.hypot(dy);
    if norm <= 0.0 || length_m <= 0.0 {
        return lane.to_vec();
    }
    let (ux, uy) = (dx / norm, dy / norm);
    let n = length_m.ceil() as usize;
    let mut points: Vec<[f64; 2]> = (1..=n)
        .rev()
        .map(|i| {
            let back = length_m * i as f64 / n as f64;
            [a[0] - ux * back, a[1] - uy * back]
        })
        .collect();
    points.extend_from_slice(lane);
    points
}

fn ring_route(
    site: &Site,
    entry_arm: usize,
    exit_arm: usize,
    turn: Turn,
    entry_lane: ZoneId,
    inner: bool,
    upstream_m: f64,
) -> Option<Route> {
    let entry = site.lane(entry_lane, LaneKind::Entry)?;
    let exit_zone = site.arms[exit_arm].exit_lane;
    let exit = site.lane(exit_zone, LaneKind::Exit)?;
    let entry_ref = site.reference_point(entry_lane)?;
    let exit_ref = site.reference_point(exit_zone)?;
    let entry_angle = angle_of(site, entry_ref);
    let mut exit_angle = angle_of(site, exit_ref);
    while exit_angle <= entry_angle + 20.0 {
        exit_angle += 360.0;
    }
    let join_deg = if inner { 16.0 } else { 9.0 };
    let arc = ring_arc(
        site,
        entry_angle + join_deg,
        exit_angle - 11.0,
        turn != Turn::Right,
        inner,
    );
    let mut points = upstream(&entry.centerline_m, upstream_m);
    points.extend(arc);
    points.extend(exit.centerline_m.iter().copied());
    let path = Path::through(&points, 7.0);
    let yield_s = path.nearest_s(entry_ref[0], entry_ref[1]) - 0.5;
    let ring_exit_s = path.nearest_s(exit_ref[0], exit_ref[1]);
    // Where the path is well inside its circulating lane.
    let ring = &site.ring;
    let lane_edge_m = if inner {
        ring.inner_radius_m + ring.lane_width_m - 0.8
    } else {
        ring.outer_radius_m() - 0.8
    };
    let conflict_s = (0..path.x_m.len())
        .map(|i| i as f64 * super::path::STEP_M)
        .filter(|&s| s > yield_s)
        .find(|&s| {
            let p = path.pose_at(s);
            ring.polar(p.x_m, p.y_m).0 < lane_edge_m
        })
        .unwrap_or(yield_s);
    let conflict_point = path.pose_at(conflict_s);
    let conflict_angle = ring.polar(conflict_point.x_m, conflict_point.y_m).1;
    let merge = (inner && turn != Turn::Right).then(|| {
        let (start, end) = lane_change_deg(exit_angle - 11.0);
        let ring = &site.ring;
        let from = ring.point_at(ring.lane_radius_m(true), start);
        let to = ring.point_at(ring.lane_radius_m(false), end);
        Merge {
            s_m: path.nearest_s(from[0], from[1]),
            point_m: to,
            end_s_m: path.nearest_s(to[0], to[1]),
            stream: Stream::OuterLane {
                from_deg: start.rem_euclid(360.0),
                to_deg: end.rem_euclid(360.0),
            },
        }
    });
    Some(Route {
        path,
        entry_arm,
        exit_arm,
        turn,
        entry_lane,
        inner_lane: inner,
        bypass: false,
        yield_s_m: Some(yield_s),
        ring_exit_s_m: ring_exit_s,
        conflict_angle_deg: conflict_angle,
        conflict_s_m: conflict_s,
        exit_angle_deg: exit_angle.rem_euclid(360.0),
        merge,
    })
}

/// Start and end angle of the move from the inner to the outer lane before leaving the ring
/// at `leave_deg`: 35 degrees long, ending 6 degrees before.
fn lane_change_deg(leave_deg: f64) -> (f64, f64) {
    let end = leave_deg - 6.0;
    (end - 35.0, end)
}

fn crossings_of(site: &Site, crossing: &crate::site::Crossing) -> Vec<Crossing> {
    let Some(arm) = site.arms.iter().find(|a| a.name == crossing.arm) else {
        return Vec::new();
    };
    let axis = arm.axis_deg.to_radians();
    let d = [axis.cos(), axis.sin()];
    let (a, b) = (crossing.from_m, crossing.to_m);
    let out = |p: [f64; 2], u: f64| [p[0] + u * d[0], p[1] + u * d[1]];
    // Footways run outwards along the arm from each kerb to beyond the view.
    let mut reach = 0.0;
    while (site.image.contains(out(a, reach)[0], out(a, reach)[1])
        || site.image.contains(out(b, reach)[0], out(b, reach)[1]))
        && reach < 200.0
    {
        reach += 1.0;
    }
    reach += 4.0;
    let one_way = [out(a, reach), a, b, out(b, reach)];
    let mut other_way = one_way;
    other_way.reverse();
    [one_way, other_way]
        .into_iter()
        .map(|points| {
            let path = Path::through(&points, 2.0);
            let kerb = path.nearest_s(points[1][0], points[1][1]);
            let far_kerb = path.nearest_s(points[2][0], points[2][1]);
            Crossing {
                path,
                kerb_s_m: kerb,
                far_kerb_s_m: far_kerb,
                center_m: [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0],
            }
        })
        .collect()
}
