//! Car following: the intelligent driver model against each road user's leader, and the
//! resolution of mutual waits.

use super::*;

impl<'a> Simulation<'a> {
    pub(super) fn idm(&self, me: &Agent, desired: f64, leader: Option<&Leader>) -> f64 {
        let idm = &self.cfg.idm;
        let d = &me.driver;
        let v = me.v_mps;
        let free = 1.0 - (v / desired.max(0.1)).powf(idm.exponent);
        let interaction = leader.map_or(0.0, |l| {
            let dv = v - l.v_mps;
            let s_star =
                d.jam_m + (v * d.headway_s + v * dv / (2.0 * (d.a_max * d.b_comf).sqrt())).max(0.0);
            (s_star / l.gap_m.max(0.1)).powi(2)
        });
        (d.a_max * (free - interaction)).clamp(-idm.max_braking_mps2, d.a_max)
    }

    /// Whether `agent` is a long vehicle (truck, bus, trailer), whose body sweeps wide when
    /// it turns.
    pub(super) fn is_long(&self, agent: &Agent) -> bool {
        agent.length_m >= self.cfg.long_vehicle_m
    }

    /// How far a pedestrian on the crossing stops from the road user ahead in its way.
    pub(super) fn pedestrian_berth_m(&self, leader: &Leader) -> f64 {
        if leader.other.is_some_and(|j| self.is_long(&self.agents[j])) {
            self.cfg.pedestrian_long_vehicle_berth_m
        } else {
            self.cfg.pedestrian_berth_m
        }
    }

    /// The nearest road user ahead of agent `i` within its look-ahead, not counting those
    /// in `ignore`.
    pub(super) fn leader_of(&self, i: usize, ignore: &[usize]) -> Option<Leader> {
        let me = &self.agents[i];
        let range_m = match me.kind {
            Kind::Vehicle { .. } => {
                (8.0 + me.v_mps * 3.5 + me.v_mps.powi(2) / (2.0 * me.driver.b_comf)).min(70.0)
            }
            Kind::Pedestrian { .. } => 4.0,
        };
        let skip: Vec<usize> = std::iter::once(i).chain(ignore.iter().copied()).collect();
        self.leader_on(self.path(me.kind), me.s_m, me, &skip, range_m)
    }

    /// Two road users that each see the other ahead (crossing paths): one of them goes on,
    /// minding whoever else is ahead of it (its leader found again without the other). Who
    /// is then ahead of it may see it ahead too (a driver between two pedestrians on a
    /// crossing): that pair is settled the same way, for a few rounds.
    pub(super) fn settle_mutual_waits(&self, leaders: &mut [Option<Leader>]) {
        let n = leaders.len();
        let mut ignored: Vec<Vec<usize>> = vec![Vec::new(); n];
        for _ in 0..MUTUAL_WAIT_ROUNDS {
            let mut settled = false;
            for i in 0..n {
                let Some(j) = leaders[i].as_ref().and_then(|l| l.other) else {
                    continue;
                };
                if leaders[j].as_ref().and_then(|l| l.other) == Some(i) && i < j {
                    let ahead = |a: usize, b: usize| {
                        let pa = self.path(self.agents[a].kind).pose_at(self.agents[a].s_m);
                        let pb = self.path(self.agents[b].kind).pose_at(self.agents[b].s_m);
                        let (s, c) = pb.heading_rad.sin_cos();
                        (pa.x_m - pb.x_m) * c + (pa.y_m - pb.y_m) * s
                    };
                    // Whoever would run into the other where it is now waits. When both would
                    // (or neither): whoever cannot move off past the other waits, then a
                    // pedestrian for a vehicle, a driver still to enter for one in the ring,
                    // else the one further ahead goes on.
                    let meets = |a: usize, b: usize, projection: Projection, with_margin: bool| {
                        let me = &self.agents[a];
                        let other = &self.agents[b];
                        let path = self.path(me.kind);
                        self.first_contact(path, me.s_m, me, other, projection, with_margin)
                            .is_some()
                    };
                    let runs_into = |a: usize, b: usize| meets(a, b, Projection::OtherStands, true);
                    let (i_hits, j_hits) = (runs_into(i, j), runs_into(j, i));
                    // Whether it can move off past the other standing where it is without
                    // touching it (a bus standing in the entry queue, whose tail swings out
                    // over the exit lane as it moves off, cannot pass a trailer that crept up
                    // beside it there).
                    let passes = |a: usize, b: usize| !meets(a, b, Projection::PastStanding, false);
                    let walks = |a: usize| self.agents[a].class == AgentClass::Pedestrian;
                    let entered = |a: usize| self.agents[a].committed;
                    let i_goes = if i_hits != j_hits {
                        j_hits
                    } else if passes(i, j) != passes(j, i) {
                        passes(i, j)
                    } else if walks(i) != walks(j) {
                        walks(j)
                    } else if entered(i) != entered(j) {
                        entered(i)
                    } else {
                        ahead(i, j) > ahead(j, i)
                    };
                    let (goes, yields) = if i_goes { (i, j) } else { (j, i) };
                    ignored[goes].push(yields);
                    leaders[goes] = self.leader_of(goes, &ignored[goes]);
                    settled = true;
                }
            }
            if !settled {
                break;
            }
        }
    }
}
