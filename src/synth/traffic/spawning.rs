//! Spawning: arrivals by arm, the road user's class, size, driver and route, and its entry
//! into the scene once there is room.

use super::*;

impl<'a> Simulation<'a> {
    pub(super) fn pick_turn(&mut self) -> Turn {
        let shares = self.cfg.turn_shares;
        let total: f64 = shares.iter().sum();
        let mut x = self.rng.random::<f64>() * total;
        for (turn, share) in Turn::ALL.iter().zip(shares) {
            if x < share {
                return *turn;
            }
            x -= share;
        }
        Turn::Straight
    }

    pub(super) fn pick_class(&mut self) -> AgentClass {
        let c = &self.cfg.classes;
        let table = [
            (AgentClass::Car, c.car),
            (AgentClass::Van, c.van),
            (AgentClass::Truck, c.truck),
            (AgentClass::Bus, c.bus),
            (AgentClass::Trailer, c.trailer),
            (AgentClass::Motorcycle, c.motorcycle),
        ];
        let total: f64 = table.iter().map(|(_, s)| s).sum();
        let mut x = self.rng.random::<f64>() * total;
        for (class, share) in table {
            if x < share {
                return class;
            }
            x -= share;
        }
        AgentClass::Car
    }

    pub(super) fn size_of(&mut self, class: AgentClass) -> (f64, f64) {
        let rng = &mut self.rng;
        let (w, l) = match class {
            AgentClass::Car => (normal(rng, 1.84, 0.07), normal(rng, 4.55, 0.3)),
            AgentClass::Van => (normal(rng, 2.0, 0.06), normal(rng, 5.3, 0.35)),
            AgentClass::Truck => (normal(rng, 2.5, 0.04), normal(rng, 9.0, 1.4)),
            AgentClass::Bus => (normal(rng, 2.55, 0.02), normal(rng, 12.0, 0.4)),
            AgentClass::Trailer => (normal(rng, 2.5, 0.04), normal(rng, 15.5, 1.5)),
            AgentClass::Motorcycle => (normal(rng, 0.85, 0.06), normal(rng, 2.15, 0.1)),
            AgentClass::Bicycle => (normal(rng, 0.7, 0.05), normal(rng, 1.8, 0.08)),
            AgentClass::Pedestrian => (normal(rng, 0.68, 0.06), normal(rng, 0.72, 0.06)),
        };
        let (w_min, l_min) = if class.is_vru() {
            (0.5, 0.5)
        } else {
            (1.5, 3.2)
        };
        (w.max(w_min), l.max(l_min))
    }

    /// A road user's slow lateral wander within its lane: two sines of the distance driven
    /// (amplitude in m, wavenumber per m, phase), with periods of 7 to 14 s and 2.5 to 5 s at
    /// the user's typical speed.
    pub(super) fn wander(&mut self, amplitude: f64, typical_mps: f64) -> [(f64, f64, f64); 2] {
        let one = |rng: &mut ChaCha8Rng, share: f64, period_lo: f64, period_hi: f64| {
            let period = period_lo + (period_hi - period_lo) * rng.random::<f64>();
            (
                amplitude * share * (0.5 + rng.random::<f64>()),
                std::f64::consts::TAU / (period * typical_mps.max(0.5)),
                std::f64::consts::TAU * rng.random::<f64>(),
            )
        };
        [
            one(&mut self.rng, 0.7, 7.0, 14.0),
            one(&mut self.rng, 0.3, 2.5, 5.0),
        ]
    }

    pub(super) fn new_vehicle(&mut self, arm: usize, class: AgentClass) -> Agent {
        let cfg = self.cfg;
        let turn = self.pick_turn();
        let candidates = self.net.routes_from(arm, turn);
        let routes = &self.net.routes;
        let bypass: Vec<usize> = candidates
            .iter()
            .copied()
            .filter(|&r| routes[r].bypass)
            .collect();
        let ring: Vec<usize> = candidates
            .iter()
            .copied()
            .filter(|&r| !routes[r].bypass)
            .collect();
        let bicycle = class == AgentClass::Bicycle;
        let route = if !bicycle && !bypass.is_empty() && self.rng.random::<f64>() < cfg.bypass_share
        {
            bypass[0]
        } else if ring.len() > 1 {
            let inner_share = match turn {
                Turn::Straight => cfg.straight_left_lane_share,
                _ => 1.0 - cfg.outer_lane_turn_share,
            };
            let left_lane = self.rng.random::<f64>() < inner_share && !bicycle;
            *ring
                .iter()
                .find(|&&r| routes[r].inner_lane == left_lane)
                .unwrap_or(&ring[0])
        } else {
            ring.first().copied().unwrap_or(candidates[0])
        };
        let heavy = matches!(
            class,
            AgentClass::Truck | AgentClass::Bus | AgentClass::Trailer
        );
        let (speed_factor, accel_factor, gap_factor) = match class {
            _ if heavy => (0.88, 0.6, 1.2),
            AgentClass::Motorcycle => (1.05, 1.4, 0.85),
            _ => (1.0, 1.0, 1.0),
        };
        let idm = &cfg.idm;
        let spread = &cfg.drivers;
        let critical = LogNormal::new(cfg.critical_gap_s.ln(), cfg.critical_gap_sigma)
            .map_or(cfg.critical_gap_s, |d| d.sample(&mut self.rng));
        let rng = &mut self.rng;
        let driver_without_speeds = Driver {
            v_approach: 0.0,
            v_ring: 0.0,
            a_lat: 0.0,
            a_max: (idm.max_acceleration_mps2
                * accel_factor
                * normal(rng, 1.0, spread.max_acceleration_cv))
            .max(0.4),
            b_comf: (idm.comfortable_deceleration_mps2
                * normal(rng, 1.0, spread.comfortable_deceleration_cv))
            .max(0.8),
            headway_s: (idm.time_headway_s * normal(rng, 1.0, spread.time_headway_cv)).max(0.6),
            jam_m: idm.jam_distance_m,
            critical_gap_s: critical * gap_factor,
            response_time_s: (idm.response_time_s * normal(rng, 1.0, spread.response_time_cv))
                .clamp(0.5 * idm.response_time_s, 2.5 * idm.response_time_s),
            patience_s: normal(rng, cfg.patience_s, spread.patience_sd_s).max(2.0),
        };
        let (v_approach, v_ring, a_lat) = if bicycle {
            let v = normal(rng, 5.0, 0.7).clamp(3.0, 7.0);
            (v, v, 2.0)
        } else {
            let v = normal(rng, cfg.approach_speed_mps, cfg.approach_speed_sd_mps) * speed_factor;
            let ring = normal(rng, cfg.ring_speed_mps, spread.ring_speed_sd_mps) * speed_factor;
            let lat = normal(
                rng,
                cfg.lateral_acceleration_mps2,
                spread.lateral_acceleration_sd_mps2,
            ) * if heavy { 0.75 } else { 1.0 };
            (v.max(8.0), ring.max(5.0), lat.clamp(1.2, 3.5))
        };
        let driver = Driver {
            v_approach,
            v_ring,
            a_lat,
            ..driver_without_speeds
        };
        let desired_mps = self.speed_profile(route, &driver);
        let (width_m, length_m) = self.size_of(class);
        let wander = self.wander(cfg.lateral_wander_m, 0.5 * (v_approach + v_ring));
        Agent {
            kind: Kind::Vehicle { route },
            class,
            width_m,
            length_m,
            driver,
            desired_mps,
            s_m: 0.0,
            v_mps: 0.0,
            a_mps2: 0.0,
            committed: false,
            merged: false,
            waiting_s: 0.0,
            wander,
            lateral_offset_m: 0.0,
            track: None,
            seen: false,
            done: false,
        }
    }

    /// Desired speed along a route: the driver's free speeds, capped by the lateral
    /// acceleration they accept in curves, and reached by braking comfortably in advance.
    pub(super) fn speed_profile(&self, route: usize, driver: &Driver) -> Vec<f64> {
        let (v_approach, v_ring, a_lat, b_comf) = (
            driver.v_approach,
            driver.v_ring,
            driver.a_lat,
            driver.b_comf,
        );
        let r = &self.net.routes[route];
        let n = r.path.x_m.len();
        let ring_start = r.yield_s_m.unwrap_or(f64::INFINITY);
        let mut v: Vec<f64> = (0..n)
            .map(|i| {
                let s = i as f64 * STEP_M;
                let free = if s >= ring_start && s <= r.ring_exit_s_m {
                    v_ring
                } else {
                    v_approach
                };
                let k = r.path.curvature_per_m[i].abs().max(1e-4);
                free.min((a_lat / k).sqrt())
            })
            .collect();
        let b = b_comf;
        for i in (0..n - 1).rev() {
            v[i] = v[i].min((v[i + 1].powi(2) + 2.0 * b * STEP_M).sqrt());
        }
        v
    }

    pub(super) fn new_pedestrian(&mut self) -> Agent {
        let crossing = self.rng.random_range(0..self.net.crossings.len());
        let (width_m, length_m) = self.size_of(AgentClass::Pedestrian);
        let speed = normal(&mut self.rng, 1.35, 0.18).clamp(0.8, 2.0);
        let n = self.net.crossings[crossing].path.x_m.len();
        let wander = self.wander(0.1, speed);
        // People keep to the right of the footway, so that those walking the other way pass.
        let lateral_offset_m = normal(&mut self.rng, -0.7, 0.2).clamp(-1.2, -0.2);
        Agent {
            kind: Kind::Pedestrian { crossing },
            class: AgentClass::Pedestrian,
            width_m,
            length_m,
            driver: Driver {
                v_approach: speed,
                v_ring: speed,
                a_lat: 1.0,
                a_max: 0.8,
                b_comf: 1.5,
                headway_s: 0.8,
                jam_m: 0.4,
                critical_gap_s: normal(&mut self.rng, 4.0, 0.6).max(2.5),
                response_time_s: self.cfg.idm.response_time_s,
                patience_s: self.cfg.patience_s,
            },
            desired_mps: vec![speed; n],
            s_m: 0.0,
            v_mps: speed,
            a_mps2: 0.0,
            committed: false,
            merged: false,
            waiting_s: 0.0,
            wander,
            lateral_offset_m,
            track: None,
            seen: false,
            done: false,
        }
    }

    pub(super) fn arrivals(&mut self, t: f64) {
        for arm in 0..self.next_vehicle_s.len() {
            while self.next_vehicle_s[arm] <= t {
                let class = self.pick_class();
                let vehicle = self.new_vehicle(arm, class);
                self.pending[arm].push(vehicle);
                let rate = self.cfg.flow_veh_per_h[arm] / 3600.0;
                self.next_vehicle_s[arm] += exponential(&mut self.rng, rate);
            }
        }
        while self.next_bicycle_s <= t {
            let arm = self.rng.random_range(0..self.pending.len());
            let bicycle = self.new_vehicle(arm, AgentClass::Bicycle);
            self.pending[arm].push(bicycle);
            self.next_bicycle_s += exponential(&mut self.rng, self.cfg.bicycles_per_h / 3600.0);
        }
        while self.next_pedestrian_s <= t {
            let pedestrian = self.new_pedestrian();
            self.agents.push(pedestrian);
            self.next_pedestrian_s +=
                exponential(&mut self.rng, self.cfg.pedestrians_per_h / 3600.0);
        }
    }

    /// Puts waiting vehicles onto their route's start once it is clear, at a speed that
    /// lets them follow whoever is ahead.
    pub(super) fn spawn_pending(&mut self) {
        for arm in 0..self.pending.len() {
            let mut kept = Vec::new();
            // One vehicle per arm and step: two spawned together would stand on one spot.
            let mut spawned = false;
            for mut vehicle in std::mem::take(&mut self.pending[arm]) {
                let path = self.path(vehicle.kind);
                let leader = self.leader_on(path, 0.0, &vehicle, &[], 60.0);
                let needed = vehicle.driver.jam_m + 1.0;
                let clear = leader.as_ref().is_none_or(|l| l.gap_m > needed);
                let pending_ahead = !kept.is_empty();
                if clear && !pending_ahead && !spawned {
                    spawned = true;
                    let free = vehicle.desired_mps[0];
                    // Enter the view at a speed that keeps the desired headway to the leader.
                    vehicle.v_mps = match leader {
                        Some(l) => free
                            .min(
                                ((l.gap_m - vehicle.driver.jam_m) / vehicle.driver.headway_s)
                                    .max(0.0),
                            )
                            .min(l.v_mps + 1.0),
                        None => free,
                    };
                    self.agents.push(vehicle);
                } else {
                    kept.push(vehicle);
                }
            }
            self.pending[arm] = kept;
        }
    }
}
