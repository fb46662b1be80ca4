//! Conflict checks: the first contact of two boxes along their paths, the gap to a road
//! user in conflict, the leader on a path, and where to stop before a conflict.

use super::*;

impl<'a> Simulation<'a> {
    /// When `me`, going on along `path` from `s_m`, first touches `other`: the time step of
    /// the first contact within the configured horizon (0: they touch now) and how far `me`
    /// can move before it, both moving on as `projection` says. Boxes are grown by the
    /// configured margin (a wider one around pedestrians) when `with_margin`.
    pub(super) fn first_contact(
        &self,
        path: &Path,
        s_m: f64,
        me: &Agent,
        other: &Agent,
        projection: Projection,
        with_margin: bool,
    ) -> Option<(usize, f64)> {
        let cfg = self.cfg;
        let v = if projection == Projection::OtherStands {
            me.v_mps
        } else {
            me.v_mps.max(cfg.conflict_min_speed_mps)
        };
        let margin_m = if !with_margin {
            0.0
        } else if other.class == AgentClass::Pedestrian {
            cfg.conflict_pedestrian_margin_m
        } else {
            cfg.conflict_margin_m
        };
        let other_path = self.path(other.kind);
        let steps = (cfg.conflict_horizon_s / CONFLICT_STEP_S).ceil() as usize;
        let mut free_m = 0.0;
        for k in 0..=steps {
            let t = k as f64 * CONFLICT_STEP_S;
            let d = (v * t).min(path.length_m() - s_m);
            let mine = self.outline_on(path, me, s_m + d).inflated(margin_m);
            let s_other = if projection == Projection::BothGoOn {
                (other.s_m + other.v_mps * t).min(other_path.length_m())
            } else {
                other.s_m
            };
            if mine.overlaps(&self.outline_on(other_path, other, s_other)) {
                return Some((k, free_m));
            }
            free_m = d;
        }
        None
    }

    /// How far `me` can move along `path` from `s_m` before it touches `other`, both going
    /// on (see [`Self::first_contact`]): the conflicts that a projection onto the path
    /// misses (a body met at an angle: entering across a ring lane, changing lanes, walking
    /// into a standing car). Already within the margin of each other, the bare boxes are
    /// checked, with the other going on and standing where it is. None when they do not
    /// meet, or when they already touch (side by side: braking changes nothing).
    pub(super) fn conflict_gap_m(
        &self,
        path: &Path,
        s_m: f64,
        me: &Agent,
        other: &Agent,
    ) -> Option<f64> {
        let contact = match self.first_contact(path, s_m, me, other, Projection::BothGoOn, true) {
            // Already within the margin: the bare boxes, with the other going on and with it
            // standing where it is, the sooner contact (a bus's tail swings out as it moves
            // off: a trailer beside it does not creep on while it does).
            Some((0, _)) => [Projection::BothGoOn, Projection::PastStanding]
                .into_iter()
                .filter_map(|p| self.first_contact(path, s_m, me, other, p, false))
                .min_by_key(|(k, _)| *k),
            contact => contact,
        };
        contact.filter(|(k, _)| *k > 0).map(|(_, free_m)| free_m)
    }

    /// The nearest road user ahead of `me` (at `s_m` on `path`) within `range_m`, not
    /// counting the agents in `skip`.
    pub(super) fn leader_on(
        &self,
        path: &Path,
        s_m: f64,
        me: &Agent,
        skip: &[usize],
        range_m: f64,
    ) -> Option<Leader> {
        let pose = path.pose_at(s_m);
        let (hs, hc) = pose.heading_rad.sin_cos();
        // A driver moving out into the outer lane also watches that lane ahead: a slower
        // vehicle there is followed, not cut in front of.
        let lookout_m = match me.kind {
            Kind::Vehicle { route } => self.net.routes[route]
                .merge
                .filter(|m| {
                    matches!(m.stream, Stream::OuterLane { .. })
                        && s_m > m.s_m - 10.0
                        && s_m < m.end_s_m
                })
                .map_or(0.0, |_| self.cfg.lane_change_lookout_m),
            Kind::Pedestrian { .. } => 0.0,
        };
        // A long vehicle also minds who is beside its body: turning, its front swings out
        // and its rear cuts in.
        let behind_m = if self.is_long(me) {
            me.length_m / 2.0
        } else {
            0.0
        };
        let mut best: Option<Leader> = None;
        for (j, other) in self.agents.iter().enumerate() {
            if skip.contains(&j) || other.done {
                continue;
            }
            let other_pose = self.body_pose(other);
            let (dx, dy) = (other_pose.x_m - pose.x_m, other_pose.y_m - pose.y_m);
            // The other's centre may lie behind me while its body reaches ahead: a long
            // vehicle standing at an entry beside an exit lane, its tail on the chord of the
            // turn, is in the way of a car leaving past it.
            let forward = dx * hc + dy * hs + other.length_m / 2.0;
            if forward <= -behind_m || dx.hypot(dy) > range_m + 10.0 {
                continue;
            }
            let pedestrian = other.class == AgentClass::Pedestrian;
            let i_walk = me.class == AgentClass::Pedestrian;
            if i_walk && pedestrian {
                continue;
            }
            // A pedestrian on the crossing is an obstacle with a wide berth; one who waits at
            // the kerb only when standing in my lane.
            let waiting = pedestrian && !other.committed;
            let (s_other, lateral) =
                path.project(other_pose.x_m, other_pose.y_m, s_m, s_m + range_m + 5.0);
            // The other's box seen from my path: its half extents across and along it.
            let relative = other_pose.heading_rad - path.pose_at(s_other).heading_rad;
            let (rs, rc) = relative.sin_cos();
            let across = (other.length_m / 2.0 * rs).abs() + (other.width_m / 2.0 * rc).abs();
            let along_extent = (other.length_m / 2.0 * rc).abs() + (other.width_m / 2.0 * rs).abs();
            let margin = if waiting {
                0.2
            } else if pedestrian {
                2.2
            } else if i_walk {
                0.8
            } else {
                0.45 + lookout_m
            };
            let (gap, v) = if s_other > s_m && lateral <= me.width_m / 2.0 + across + margin {
                // Along my path, or sooner where a body swings across it (a long one
                // turning).
                let along_m = s_other - s_m - me.length_m / 2.0 - along_extent;
                let contact_m = if waiting || i_walk {
                    None
                } else {
                    self.conflict_gap_m(path, s_m, me, other)
                };
                (
                    contact_m.map_or(along_m, |c| c.min(along_m)),
                    (other.v_mps * rc).max(0.0),
                )
            } else if waiting {
                continue;
            } else if i_walk && other.v_mps > 0.5 {
                // Moving vehicles yield to a pedestrian on the crossing, not the other way.
                continue;
            } else {
                // Not in my lane ahead, but maybe in my way (met at an angle).
                let reach_m = (me.length_m + other.length_m) / 2.0 + 2.0;
                let travel_m = (me.v_mps.max(self.cfg.conflict_min_speed_mps) + other.v_mps)
                    * self.cfg.conflict_horizon_s;
                if dx.hypot(dy) > reach_m + travel_m {
                    continue;
                }
                let Some(gap) = self.conflict_gap_m(path, s_m, me, other) else {
                    continue;
                };
                let relative = other_pose.heading_rad - path.pose_at(s_m + gap).heading_rad;
                (gap, (other.v_mps * relative.cos()).max(0.0))
            };
            if best.as_ref().is_none_or(|b| gap < b.gap_m) {
                best = Some(Leader {
                    gap_m: gap,
                    v_mps: v,
                    other: Some(j),
                });
            }
        }
        best
    }

    /// How far short of its yield line (at `yield_s_m` on `path`) a driver stops so that
    /// its body stays clear of the circulating carriageway by the conflict margin: nothing
    /// for most, a little for a long vehicle whose body turns in on its chord, whose front
    /// corner would otherwise stand in the ring and stop a truck coming round, which the
    /// waiting one in turn waits for (a deadlock). 0 while still far from the line.
    pub(super) fn yield_setback_m(&self, me: &Agent, path: &Path, yield_s_m: f64) -> f64 {
        let ring = &self.site.ring;
        let front_s_m = me.s_m + me.length_m / 2.0;
        if yield_s_m - front_s_m > self.cfg.yield_setback_lookout_m {
            return 0.0;
        }
        let clear_m = ring.outer_radius_m() + self.cfg.conflict_margin_m;
        let [cx, cy] = ring.center_m;
        let mut back_m = 0.0;
        while back_m < self.cfg.yield_setback_max_m
            && self
                .outline_on(path, me, yield_s_m - me.length_m / 2.0 - back_m)
                .distance_to(cx, cy)
                < clear_m
        {
            back_m += YIELD_SETBACK_STEP_M;
        }
        back_m
    }

    /// How far a driver approaching its yield line may still move up before its box would
    /// stand in the way of a long vehicle leaving the ring at this arm: the vehicle's body
    /// sweeps wide through the exit's turn (the chord between its axles), and drivers
    /// wait short of the line until it is through. None when no such vehicle comes, or when
    /// the driver already stands in that way (moving up less changes nothing).
    pub(super) fn room_before_long_vehicle_m(
        &self,
        me: &Agent,
        route: usize,
        up_to_m: f64,
    ) -> Option<f64> {
        let cfg = self.cfg;
        let r = &self.net.routes[route];
        let path = &r.path;
        let mut swept = Vec::new();
        for other in &self.agents {
            let Kind::Vehicle { route: other_route } = other.kind else {
                continue;
            };
            let o = &self.net.routes[other_route];
            if !self.is_long(other)
                || o.exit_arm != r.entry_arm
                || (other.s_m - o.ring_exit_s_m).abs() > cfg.long_vehicle_sweep_m
                || !other.committed
            {
                continue;
            }
            let samples = (cfg.long_vehicle_sweep_m / CORRIDOR_STEP_M).ceil() as usize;
            swept.extend((0..=samples).map(|k| {
                let s = (other.s_m + k as f64 * CORRIDOR_STEP_M).min(o.path.length_m());
                self.outline_on(&o.path, other, s)
            }));
        }
        if swept.is_empty() {
            return None;
        }
        let in_way = |d: f64| {
            let mine = self
                .outline_on(path, me, me.s_m + d)
                .inflated(cfg.long_vehicle_margin_m);
            swept.iter().any(|o| mine.overlaps(o))
        };
        if in_way(0.0) {
            return None;
        }
        let steps = (up_to_m.max(0.0) / CORRIDOR_STEP_M).ceil() as usize;
        (1..=steps)
            .map(|k| k as f64 * CORRIDOR_STEP_M)
            .find(|&d| in_way(d))
            .map(|d| d - CORRIDOR_STEP_M)
    }
}
