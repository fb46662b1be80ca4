//! The traffic model: arrivals, car following (IDM) on smooth routes, gap acceptance at the
//! entries, zebra crossings, and the recording of every road user the drone would see.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Exp, LogNormal, Normal};

use super::config::SynthConfig;
use super::path::{Path, Pose, STEP_M};
use super::routes::{Merge, Network, Stream, Turn};
use crate::round::AgentClass;
use crate::site::{Outline, Site};

/// Time step of the conflict check between two boxes, in s.
const CONFLICT_STEP_S: f64 = 0.2;

/// Arc-length step of the corridors swept by boxes (a pedestrian's crossing, a long
/// vehicle's turn), in m.
const CORRIDOR_STEP_M: f64 = 0.5;

/// How often per time step the mutual waits are settled (each round a road user that
/// goes on may find one more that sees it ahead).
const MUTUAL_WAIT_ROUNDS: usize = 4;

/// How the two road users of a conflict check move on.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Projection {
    /// Both go on at their speeds, a standing `me` at the speed of moving off (who is in
    /// whose way).
    BothGoOn,
    /// `me` at its speed, the other where it is (who would run into whom).
    OtherStands,
    /// `me` moving off as in `BothGoOn`, the other where it is (how far one who goes on
    /// first may move past one who waits for it).
    PastStanding,
}

/// Step of the search for where a driver stops short of its yield line, in m.
const YIELD_SETBACK_STEP_M: f64 = 0.25;

/// One recorded row of a road user (RounD's tracks columns after trackLifetime).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Row {
    pub frame: u32,
    pub values: [f64; 13],
}

/// A finished or running track.
#[derive(Debug, Clone)]
pub(crate) struct TrackLog {
    pub class: AgentClass,
    pub width_m: f64,
    pub length_m: f64,
    pub rows: Vec<Row>,
}

#[derive(Debug, Clone)]
struct Driver {
    v_approach: f64,
    v_ring: f64,
    a_lat: f64,
    a_max: f64,
    b_comf: f64,
    headway_s: f64,
    jam_m: f64,
    critical_gap_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Vehicle { route: usize },
    Pedestrian { crossing: usize },
}

#[derive(Debug, Clone)]
struct Agent {
    kind: Kind,
    class: AgentClass,
    width_m: f64,
    length_m: f64,
    driver: Driver,
    /// Desired speed per path sample.
    desired_mps: Vec<f64>,
    s_m: f64,
    v_mps: f64,
    a_mps2: f64,
    committed: bool,
    /// Whether the driver has found a gap at the route's merge.
    merged: bool,
    waiting_s: f64,
    wander: [(f64, f64, f64); 2],
    lateral_offset_m: f64,
    /// Index into the simulation's track logs once the drone has seen the agent.
    track: Option<usize>,
    /// Whether the agent has been inside the view (it is retired when it leaves).
    seen: bool,
    done: bool,
}

struct Leader {
    gap_m: f64,
    v_mps: f64,
    other: Option<usize>,
}

/// The simulation state.
pub(crate) struct Simulation<'a> {
    site: &'a Site,
    net: &'a Network,
    cfg: &'a SynthConfig,
    rng: ChaCha8Rng,
    agents: Vec<Agent>,
    pending: Vec<Vec<Agent>>,
    next_vehicle_s: Vec<f64>,
    next_pedestrian_s: f64,
    next_bicycle_s: f64,
    pub(crate) tracks: Vec<TrackLog>,
    /// How long every vehicle in the ring has stood still, in s.
    ring_still_s: f64,
}

/// Every vehicle in the ring stood still for the configured time: the traffic gridlocked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Gridlock {
    /// Simulated time of the detection in s from the first recorded frame (negative in the
    /// warm-up).
    pub time_s: f64,
    /// Vehicles standing in the ring.
    pub vehicles: usize,
}

fn normal(rng: &mut ChaCha8Rng, mean: f64, sd: f64) -> f64 {
    Normal::new(mean, sd.max(1e-9)).map_or(mean, |d| d.sample(rng))
}

fn exponential(rng: &mut ChaCha8Rng, rate_per_s: f64) -> f64 {
    if rate_per_s <= 0.0 {
        return f64::INFINITY;
    }
    Exp::new(rate_per_s).map_or(f64::INFINITY, |d| d.sample(rng))
}

fn wrap_deg(a: f64) -> f64 {
    a.rem_euclid(360.0)
}

impl<'a> Simulation<'a> {
    pub(crate) fn new(site: &'a Site, net: &'a Network, cfg: &'a SynthConfig) -> Simulation<'a> {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let start = -cfg.warm_up_s;
        let next_vehicle_s = cfg
            .flow_veh_per_h
            .iter()
            .map(|f| start + exponential(&mut rng, f / 3600.0))
            .collect();
        let next_pedestrian_s = start + exponential(&mut rng, cfg.pedestrians_per_h / 3600.0);
        let next_bicycle_s = start + exponential(&mut rng, cfg.bicycles_per_h / 3600.0);
        Simulation {
            site,
            net,
            cfg,
            rng,
            agents: Vec::new(),
            pending: vec![Vec::new(); site.arms.len()],
            next_vehicle_s,
            next_pedestrian_s,
            next_bicycle_s,
            tracks: Vec::new(),
            ring_still_s: 0.0,
        }
    }

    fn path(&self, kind: Kind) -> &'a Path {
        match kind {
            Kind::Vehicle { route } => &self.net.routes[route].path,
            Kind::Pedestrian { crossing } => &self.net.crossings[crossing].path,
        }
    }

    /// Runs the whole recording: warm-up, then one step per frame up to `last_frame`; stops
    /// early when the traffic gridlocks.
    pub(crate) fn run(&mut self, last_frame: u32) -> Result<(), Gridlock> {
        let dt = 1.0 / self.cfg.frame_rate_hz;
        let warm_up_steps = (self.cfg.warm_up_s * self.cfg.frame_rate_hz).round() as i64;
        for step in -warm_up_steps..=i64::from(last_frame) {
            let t = step as f64 * dt;
            self.arrivals(t);
            self.spawn_pending();
            self.advance(dt);
            self.observe(u32::try_from(step).ok());
            self.agents.retain(|a| !a.done);
            if let Some(vehicles) = self.ring_standing(dt) {
                return Err(Gridlock {
                    time_s: t,
                    vehicles,
                });
            }
        }
        Ok(())
    }

    /// Counts how long the ring has stood still; the number of vehicles standing in it once
    /// that is longer than the configured gridlock time.
    fn ring_standing(&mut self, dt: f64) -> Option<usize> {
        let mut standing = 0;
        for agent in &self.agents {
            let Kind::Vehicle { route } = agent.kind else {
                continue;
            };
            let r = &self.net.routes[route];
            if r.yield_s_m.is_none() || !agent.committed || agent.s_m > r.ring_exit_s_m {
                continue;
            }
            if agent.v_mps > 0.1 {
                self.ring_still_s = 0.0;
                return None;
            }
            standing += 1;
        }
        if standing == 0 {
            self.ring_still_s = 0.0;
            return None;
        }
        self.ring_still_s += dt;
        (self.ring_still_s > self.cfg.gridlock_s).then_some(standing)
    }

    fn pick_turn(&mut self) -> Turn {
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

    fn pick_class(&mut self) -> AgentClass {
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

    fn size_of(&mut self, class: AgentClass) -> (f64, f64) {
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
    fn wander(&mut self, amplitude: f64, typical_mps: f64) -> [(f64, f64, f64); 2] {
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

    fn new_vehicle(&mut self, arm: usize, class: AgentClass) -> Agent {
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
            let left_lane = self.rng.random::<f64>() < cfg.straight_left_lane_share && !bicycle;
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
        let critical = LogNormal::new(cfg.critical_gap_s.ln(), cfg.critical_gap_sigma)
            .map_or(cfg.critical_gap_s, |d| d.sample(&mut self.rng));
        let driver_without_speeds = Driver {
            v_approach: 0.0,
            v_ring: 0.0,
            a_lat: 0.0,
            a_max: (idm.max_acceleration_mps2 * accel_factor * normal(&mut self.rng, 1.0, 0.12))
                .max(0.4),
            b_comf: (idm.comfortable_deceleration_mps2 * normal(&mut self.rng, 1.0, 0.1)).max(0.8),
            headway_s: (idm.time_headway_s * normal(&mut self.rng, 1.0, 0.15)).max(0.6),
            jam_m: idm.jam_distance_m,
            critical_gap_s: critical * gap_factor,
        };
        let (v_approach, v_ring, a_lat) = if bicycle {
            let v = normal(&mut self.rng, 5.0, 0.7).clamp(3.0, 7.0);
            (v, v, 2.0)
        } else {
            let v = normal(
                &mut self.rng,
                cfg.approach_speed_mps,
                cfg.approach_speed_sd_mps,
            ) * speed_factor;
            let ring = normal(&mut self.rng, cfg.ring_speed_mps, 0.6) * speed_factor;
            let lat = normal(&mut self.rng, cfg.lateral_acceleration_mps2, 0.3)
                * if heavy { 0.75 } else { 1.0 };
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
    fn speed_profile(&self, route: usize, driver: &Driver) -> Vec<f64> {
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

    fn new_pedestrian(&mut self) -> Agent {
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

    fn arrivals(&mut self, t: f64) {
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
    fn spawn_pending(&mut self) {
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

    /// Half the distance between an agent's axles (0 for pedestrians and bicycles).
    fn half_wheelbase_m(&self, agent: &Agent) -> f64 {
        if agent.class.is_vru() {
            0.0
        } else {
            self.cfg.wheelbase_share * agent.length_m / 2.0
        }
    }

    /// Where an agent's body is: between its axles on its path (see [`Path::body_pose`]).
    fn body_pose(&self, agent: &Agent) -> Pose {
        self.path(agent.kind)
            .body_pose(agent.s_m, self.half_wheelbase_m(agent))
    }

    /// The recorded pose (centre and heading) of `agent` were it at `s_m` on `path`: its body
    /// between the axles, moved sideways by its lane offset and wander there.
    fn position_on(&self, path: &Path, agent: &Agent, s_m: f64) -> (f64, f64, f64) {
        let pose = path.body_pose(s_m, self.half_wheelbase_m(agent));
        let offset = agent.lateral_offset_m
            + agent
                .wander
                .iter()
                .map(|(a, k, p)| a * (k * s_m + p).sin())
                .sum::<f64>();
        let (s, c) = pose.heading_rad.sin_cos();
        (
            pose.x_m - offset * s,
            pose.y_m + offset * c,
            pose.heading_rad,
        )
    }

    fn position(&self, agent: &Agent) -> (f64, f64, f64) {
        self.position_on(self.path(agent.kind), agent, agent.s_m)
    }

    /// The box of `agent` were it at `s_m` on `path`.
    fn outline_on(&self, path: &Path, agent: &Agent, s_m: f64) -> Outline {
        let (x, y, heading) = self.position_on(path, agent, s_m);
        Outline::new(x, y, heading, agent.length_m, agent.width_m)
    }

    /// When `me`, going on along `path` from `s_m`, first touches `other`: the time step of
    /// the first contact within the configured horizon (0: they touch now) and how far `me`
    /// can move before it, both moving on as `projection` says. Boxes are grown by the
    /// configured margin (a wider one around pedestrians) when `with_margin`.
    fn first_contact(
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
    fn conflict_gap_m(&self, path: &Path, s_m: f64, me: &Agent, other: &Agent) -> Option<f64> {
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
    fn leader_on(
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
            let forward = dx * hc + dy * hs;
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
    fn yield_setback_m(&self, me: &Agent, path: &Path, yield_s_m: f64) -> f64 {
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
    fn room_before_long_vehicle_m(&self, me: &Agent, route: usize, up_to_m: f64) -> Option<f64> {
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

    /// Whether a vehicle waiting at its entry may enter now.
    fn gap_acceptable(&self, me: &Agent, route: usize) -> bool {
        let r = &self.net.routes[route];
        let ring = &self.site.ring;
        let impatience = (me.waiting_s - self.cfg.patience_s).max(0.0);
        let critical = me.driver.critical_gap_s * (1.0 - 0.03 * impatience).max(0.55);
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
    fn pedestrian_may_cross(&self, me: &Agent, crossing: usize) -> bool {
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
    fn next_exit_route(&self, route: usize) -> Option<usize> {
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
    fn merge_clear(&self, me_index: usize, merge: &Merge) -> bool {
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

    fn idm(&self, me: &Agent, desired: f64, leader: Option<&Leader>) -> f64 {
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
    fn is_long(&self, agent: &Agent) -> bool {
        agent.length_m >= self.cfg.long_vehicle_m
    }

    /// How far a pedestrian on the crossing stops from the road user ahead in its way.
    fn pedestrian_berth_m(&self, leader: &Leader) -> f64 {
        if leader.other.is_some_and(|j| self.is_long(&self.agents[j])) {
            self.cfg.pedestrian_long_vehicle_berth_m
        } else {
            self.cfg.pedestrian_berth_m
        }
    }

    /// The nearest road user ahead of agent `i` within its look-ahead, not counting those
    /// in `ignore`.
    fn leader_of(&self, i: usize, ignore: &[usize]) -> Option<Leader> {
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
    fn settle_mutual_waits(&self, leaders: &mut [Option<Leader>]) {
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

    fn advance(&mut self, dt: f64) {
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
        let tau = self.cfg.idm.response_time_s;
        for (i, agent) in self.agents.iter_mut().enumerate() {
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

    /// Retires road users that reached their path's end or left the view, and records a row
    /// of every road user in view when `frame` is a recorded frame.
    fn observe(&mut self, frame: Option<u32>) {
        let image = self.site.image;
        for i in 0..self.agents.len() {
            let agent = &self.agents[i];
            let path = self.path(agent.kind);
            let (x, y, heading) = self.position(agent);
            let inside = image.contains(x, y);
            let at_end = agent.s_m >= path.length_m() - 0.25;
            if at_end || (agent.seen && !inside) {
                self.agents[i].done = true;
                continue;
            }
            if !inside {
                continue;
            }
            self.agents[i].seen = true;
            let Some(frame) = frame else { continue };
            let agent = &self.agents[i];
            let pose = path.pose_at(agent.s_m);
            let v = agent.v_mps;
            // d/dt of the wander at s(t): its slope along the path times the speed.
            let v_lat: f64 = agent
                .wander
                .iter()
                .map(|(a, k, p)| a * k * (k * agent.s_m + p).cos())
                .sum::<f64>()
                * v;
            let a_lon = agent.a_mps2;
            let a_lat = v * v * pose.curvature_per_m;
            let (s, c) = heading.sin_cos();
            let values = [
                x,
                y,
                heading.to_degrees().rem_euclid(360.0),
                agent.width_m,
                agent.length_m,
                v * c - v_lat * s,
                v * s + v_lat * c,
                a_lon * c - a_lat * s,
                a_lon * s + a_lat * c,
                v,
                v_lat,
                a_lon,
                a_lat,
            ];
            let track = match agent.track {
                Some(track) => track,
                None => {
                    self.tracks.push(TrackLog {
                        class: agent.class,
                        width_m: agent.width_m,
                        length_m: agent.length_m,
                        rows: Vec::new(),
                    });
                    self.agents[i].track = Some(self.tracks.len() - 1);
                    self.tracks.len() - 1
                }
            };
            self.tracks[track].rows.push(Row { frame, values });
        }
    }
}
