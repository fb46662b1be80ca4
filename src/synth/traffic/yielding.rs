//! Yielding: gap acceptance at the entries, pedestrians at the zebra crossings, merges.

use super::*;

impl<'a> Simulation<'a> {
    /// Whether a vehicle waiting at its entry may enter now.
    pub(super) fn gap_acceptable(&self, me: &Agent, route: usize) -> bool {
        let r = &self.net.routes[route];
        let ring = &self.site.ring;
        let spread = &self.cfg.drivers;
        let impatience = (me.waiting_s - me.driver.patience_s).max(0.0);
        let critical = me.driver.critical_gap_s
            * (1.0 - spread.impatience_per_s * impatience).max(spread.min_gap_share);
        // How long this driver needs to reach the lane it joins, accelerating from now.
        let to_conflict_m = (r.conflict_s_m - me.s_m).max(0.0);
        let a = me.driver.a_max;
        let my_time_s = ((me.v_mps.powi(2) + 2.0 * a * to_conflict_m).sqrt() - me.v_mps) / a;
        for other in &self.agents {
            let Kind::Vehicle { route: other_route } = other.kind else {
                continue;
            };
            let o = &self.net.routes[other_route];
            if o.yield_s_m.is_none() {
                continue;
            }
            // Drivers still waiting (this one among them) are no circulating traffic.
            if !other.committed || other.s_m > o.ring_exit_s_m {
                continue;
            }
            let pose = o.path.pose_at(other.s_m);
            let (radius, angle) = ring.polar(pose.x_m, pose.y_m);
            let radius = radius.max(1.0);
            let half_lengths_m = (other.length_m + me.length_m) / 2.0;
            let past_m = wrap_deg(angle - r.conflict_angle_deg).to_radians() * radius;
            if past_m < 40.0 {
                // Ahead of the point of entry: it must be clear of it when this driver gets
                // there, and leave room to join behind it.
                if past_m - half_lengths_m + other.v_mps * my_time_s < 4.0 {
                    return false;
                }
                let same_lane = (radius < ring.inner_radius_m + ring.lane_width_m) == r.inner_lane;
                if same_lane && other.v_mps < 2.0 && past_m < half_lengths_m + 8.0 {
                    return false;
                }
                continue;
            }
            let upstream_deg = wrap_deg(r.conflict_angle_deg - angle);
            let remaining_deg = wrap_deg(o.exit_angle_deg - angle);
            if upstream_deg < remaining_deg && upstream_deg < 120.0 {
                let distance_m = upstream_deg.to_radians() * radius - half_lengths_m;
                let time_s = distance_m.max(0.0) / other.v_mps.max(0.5);
                if distance_m < 4.0 || time_s < critical.max(my_time_s + 1.5) {
                    return false;
                }
            }
        }
        true
    }

    /// A pedestrian at the kerb crosses when no vehicle's box, going on along its path at
    /// its speed for the pedestrian's critical gap, touches the corridor the pedestrian
    /// walks in (its box along the crossing): none stands on it, none arrives on it soon.
    pub(super) fn pedestrian_may_cross(&self, me: &Agent, crossing: usize) -> bool {
        let c = &self.net.crossings[crossing];
        let margin_m = self.cfg.crossing_margin_m;
        let walk_m = c.far_kerb_s_m - c.kerb_s_m;
        let samples = (walk_m / CORRIDOR_STEP_M).ceil() as usize;
        let corridor: Vec<Outline> = (0..=samples)
            .map(|k| {
                let s = (c.kerb_s_m + k as f64 * CORRIDOR_STEP_M).min(c.far_kerb_s_m);
                self.outline_on(&c.path, me, s).inflated(margin_m)
            })
            .collect();
        let [cx, cy] = c.center_m;
        let corridor_reach_m = walk_m / 2.0 + me.length_m + margin_m + 2.0;
        let steps = (me.driver.critical_gap_s / CONFLICT_STEP_S).ceil() as usize;
        for other in &self.agents {
            if matches!(other.kind, Kind::Pedestrian { .. }) || other.done {
                continue;
            }
            let path = self.path(other.kind);
            for k in 0..=steps {
                let t = k as f64 * CONFLICT_STEP_S;
                let s = (other.s_m + other.v_mps * t).min(path.length_m());
                let outline = self.outline_on(path, other, s);
                if (outline.x_m - cx).hypot(outline.y_m - cy) > corridor_reach_m + outline.reach_m()
                {
                    if other.v_mps < 0.1 {
                        break;
                    }
                    continue;
                }
                if corridor.iter().any(|o| o.overlaps(&outline)) {
                    return false;
                }
                if other.v_mps < 0.1 {
                    break;
                }
            }
        }
        true
    }

    /// The route that shares this one's entry and inner lane but leaves one exit later.
    pub(super) fn next_exit_route(&self, route: usize) -> Option<usize> {
        let r = &self.net.routes[route];
        (0..self.net.routes.len()).find(|&k| {
            let o = &self.net.routes[k];
            !o.bypass
                && o.inner_lane
                && o.entry_lane == r.entry_lane
                && o.turn.arms_ahead() == r.turn.arms_ahead() + 1
        })
    }

    /// Whether a driver may merge now: no vehicle of the stream it joins is beside the merge
    /// or arrives there within a short gap (shorter the longer the driver has waited).
    pub(super) fn merge_clear(&self, me_index: usize, merge: &Merge) -> bool {
        let me = &self.agents[me_index];
        let gap_s = match merge.stream {
            Stream::OuterLane { .. } if me.waiting_s > 5.0 => 0.6,
            Stream::OuterLane { .. } => 1.2,
            Stream::ExitLane { .. } => 1.5,
        };
        let ring = &self.site.ring;
        let boundary_m = ring.inner_radius_m + ring.lane_width_m;
        // When the driver reaches the merge point, accelerating from its speed.
        let my_arrival_s = {
            let Kind::Vehicle { route } = me.kind else {
                return true;
            };
            let here = self.net.routes[route].path.pose_at(me.s_m);
            let d = (merge.point_m[0] - here.x_m).hypot(merge.point_m[1] - here.y_m);
            let (v, a) = (me.v_mps, me.driver.a_max.max(0.1));
            ((v * v + 2.0 * a * d).sqrt() - v) / a
        };
        for (j, other) in self.agents.iter().enumerate() {
            let Kind::Vehicle { route } = other.kind else {
                continue;
            };
            if j == me_index {
                continue;
            }
            let o = &self.net.routes[route];
            let pose = o.path.pose_at(other.s_m);
            match merge.stream {
                Stream::OuterLane { from_deg, .. } => {
                    let (radius, angle) = ring.polar(pose.x_m, pose.y_m);
                    let in_ring = other.committed && other.s_m < o.ring_exit_s_m;
                    if !in_ring || radius < boundary_m || o.bypass {
                        continue;
                    }
                    let behind_m = other.v_mps * gap_s + other.length_m / 2.0 + 4.0;
                    let behind_deg = (behind_m / radius).to_degrees();
                    let ahead_deg = ((other.length_m / 2.0 + 3.0) / radius).to_degrees();
                    // Who would be beside the driver while it moves out: from a time gap
                    // behind the start of the lane change to just ahead of it.
                    let offset = wrap_deg(angle - (from_deg - behind_deg));
                    if offset < behind_deg + ahead_deg {
                        return false;
                    }
                }
                Stream::ExitLane { arm } => {
                    // Everyone who leaves the ring by this arm soon, not only those already
                    // out: a circulating vehicle can reach the merge point before the driver.
                    if o.bypass || o.exit_arm != arm || other.s_m < o.ring_exit_s_m - 30.0 {
                        continue;
                    }
                    let (dx, dy) = (merge.point_m[0] - pose.x_m, merge.point_m[1] - pose.y_m);
                    let distance = dx.hypot(dy);
                    let (hs, hc) = pose.heading_rad.sin_cos();
                    let upstream = dx * hc + dy * hs > 0.0;
                    // The other must reach the merge point a gap after the driver does.
                    if distance < other.length_m / 2.0 + 5.0
                        || (upstream && distance / other.v_mps.max(0.1) < my_arrival_s + gap_s)
                    {
                        return false;
                    }
                }
            }
        }
        true
    }
}
