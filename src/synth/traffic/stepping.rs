//! One time step of every road user.

use super::*;

impl<'a> Simulation<'a> {
    pub(super) fn advance(&mut self, dt: f64) {
        let n = self.agents.len();
        let mut leaders: Vec<Option<Leader>> = (0..n).map(|i| self.leader_of(i, &[])).collect();
        self.settle_mutual_waits(&mut leaders);
        let mut accelerations = Vec::with_capacity(n);
        let mut commits = Vec::with_capacity(n);
        let mut merges = Vec::new();
        let mut switches = Vec::new();
        for (i, leader) in leaders.iter().enumerate() {
            let me = &self.agents[i];
            let index = ((me.s_m / STEP_M) as usize).min(me.desired_mps.len() - 1);
            let desired = me.desired_mps[index];
            let mut commit = me.committed;
            let mut command = match me.kind {
                Kind::Vehicle { route } => {
                    let r = &self.net.routes[route];
                    let mut stop_line = None;
                    if let (Some(yield_s), false) = (r.yield_s_m, me.committed) {
                        let to_line = yield_s
                            - self.yield_setback_m(me, &r.path, yield_s)
                            - (me.s_m + me.length_m / 2.0);
                        let stop = Leader {
                            gap_m: to_line + me.driver.jam_m,
                            v_mps: 0.0,
                            other: None,
                        };
                        let braking_m = me.v_mps.powi(2) / (2.0 * me.driver.b_comf) + 4.0;
                        let long_vehicle = (to_line < self.cfg.long_vehicle_queue_m)
                            .then(|| self.room_before_long_vehicle_m(me, route, to_line + 2.0))
                            .flatten()
                            .map(|room_m| Leader {
                                gap_m: room_m + me.driver.jam_m,
                                v_mps: 0.0,
                                other: None,
                            });
                        if long_vehicle.is_some() {
                            stop_line = long_vehicle;
                        } else if to_line < 2.0 + me.v_mps * 1.3 {
                            // At the line: enter now, or stop.
                            if self.gap_acceptable(me, route) {
                                commit = true;
                            } else {
                                stop_line = Some(stop);
                            }
                        } else if to_line < braking_m && !self.gap_acceptable(me, route) {
                            // Close enough that a closing gap means preparing to stop.
                            stop_line = Some(stop);
                        }
                    }
                    if let (Some(merge), false) = (r.merge, me.merged) {
                        let entered = r.yield_s_m.is_none() || commit;
                        let to_merge = merge.s_m - (me.s_m + me.length_m / 2.0);
                        let braking_m = me.v_mps.powi(2) / (2.0 * me.driver.b_comf) + 4.0;
                        let stop = Leader {
                            gap_m: to_merge + me.driver.jam_m,
                            v_mps: 0.0,
                            other: None,
                        };
                        // A driver who cannot move out in time goes round to the next exit.
                        let go_round = self.next_exit_route(route);
                        if entered && to_merge < 2.0 + me.v_mps * 1.3 {
                            if self.merge_clear(i, &merge) {
                                merges.push(i);
                            } else if let Some(longer) = go_round {
                                switches.push((i, longer));
                            } else if stop_line.as_ref().is_none_or(|l| stop.gap_m < l.gap_m) {
                                stop_line = Some(stop);
                            }
                        } else if entered
                            && matches!(merge.stream, Stream::ExitLane { .. })
                            && to_merge < braking_m
                            && !self.merge_clear(i, &merge)
                            && stop_line.as_ref().is_none_or(|l| stop.gap_m < l.gap_m)
                        {
                            stop_line = Some(stop);
                        }
                    }
                    let nearest = match (leader, &stop_line) {
                        (Some(l), Some(s)) => Some(if l.gap_m < s.gap_m { l } else { s }),
                        (Some(l), None) => Some(l),
                        (None, Some(s)) => Some(s),
                        (None, None) => None,
                    };
                    self.idm(me, desired, nearest)
                }
                Kind::Pedestrian { .. }
                    if leader
                        .as_ref()
                        .is_some_and(|l| l.gap_m < self.pedestrian_berth_m(l)) =>
                {
                    // A vehicle stands in the way: wait beside it.
                    f64::NEG_INFINITY
                }
                Kind::Pedestrian { crossing } => {
                    let c = &self.net.crossings[crossing];
                    let at_kerb = me.s_m + 0.4 >= c.kerb_s_m && me.s_m < c.far_kerb_s_m;
                    if !me.committed && at_kerb {
                        if self.pedestrian_may_cross(me, crossing) {
                            commit = true;
                            me.driver.a_max
                        } else {
                            f64::NEG_INFINITY
                        }
                    } else {
                        self.idm(me, desired, None)
                    }
                }
            };
            if me.class == AgentClass::Pedestrian && command == f64::NEG_INFINITY {
                command = -10.0;
            }
            accelerations.push(command);
            commits.push(commit);
        }
        for i in merges {
            self.agents[i].merged = true;
        }
        for (i, route) in switches {
            let desired = self.speed_profile(route, &self.agents[i].driver);
            let agent = &mut self.agents[i];
            agent.kind = Kind::Vehicle { route };
            agent.desired_mps = desired;
        }
        for (i, agent) in self.agents.iter_mut().enumerate() {
            let tau = agent.driver.response_time_s;
            let command = accelerations[i];
            agent.committed = commits[i];
            if agent.class == AgentClass::Pedestrian {
                if command <= -10.0 {
                    agent.v_mps = 0.0;
                    agent.a_mps2 = 0.0;
                    agent.waiting_s += dt;
                    continue;
                }
                agent.v_mps = agent.desired_mps[0];
                agent.a_mps2 = 0.0;
            } else {
                // Braking harder than the lag allows is never delayed (safety first).
                let lagged = agent.a_mps2 + (command - agent.a_mps2) * (dt / tau).min(1.0);
                agent.a_mps2 = if command < lagged { command } else { lagged };
                let v_next = agent.v_mps + agent.a_mps2 * dt;
                if v_next < 0.0 {
                    agent.a_mps2 = -agent.v_mps / dt;
                }
                agent.v_mps = v_next.max(0.0);
            }
            agent.s_m += agent.v_mps * dt;
            if agent.v_mps < 0.5 {
                agent.waiting_s += dt;
            } else if agent.committed {
                agent.waiting_s = 0.0;
            }
        }
    }
}
