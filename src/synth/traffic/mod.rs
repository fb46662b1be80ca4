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

mod conflicts;
mod following;
mod observation;
mod pose;
mod spawning;
mod stepping;
mod yielding;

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
    pub values: [f64; crate::round::TRACKS_FLOAT_COLUMNS],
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
    /// Lag between the driver's command and the vehicle's acceleration in s.
    response_time_s: f64,
    /// Waiting time after which the driver accepts shorter gaps in s.
    patience_s: f64,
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
    /// The lanes' sideways displacement field: (amplitude m, wavenumbers x and y per m,
    /// phase) per component.
    lane_field: [(f64, f64, f64, f64); 2],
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

/// Two plane waves of wavelengths 60 to 150 m in random directions whose amplitudes sum to
/// `amplitude_m`, from their own random stream of `seed` (the traffic's draws do not move).
fn lane_field(amplitude_m: f64, seed: u64) -> [(f64, f64, f64, f64); 2] {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6c61_6e65_7368_6966);
    [0.6, 0.4].map(|share| {
        let wavelength_m = 60.0 + 90.0 * rng.random::<f64>();
        let direction = std::f64::consts::TAU * rng.random::<f64>();
        let k = std::f64::consts::TAU / wavelength_m;
        (
            amplitude_m * share,
            k * direction.cos(),
            k * direction.sin(),
            std::f64::consts::TAU * rng.random::<f64>(),
        )
    })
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
        let lane_field = lane_field(cfg.lane_perturbation_m, cfg.seed);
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
            lane_field,
        }
    }

    /// The lanes' sideways displacement at (x, y), in m.
    fn lane_displacement_m(&self, x_m: f64, y_m: f64) -> f64 {
        self.lane_field
            .iter()
            .map(|(a, kx, ky, phase)| a * (kx * x_m + ky * y_m + phase).sin())
            .sum()
    }

    /// How fast that displacement changes for a road user at (x, y) moving at `v_mps` along
    /// `heading_rad`: its gradient along the motion, in m/s.
    fn lane_displacement_rate_mps(&self, x_m: f64, y_m: f64, heading_rad: f64, v_mps: f64) -> f64 {
        let (s, c) = heading_rad.sin_cos();
        self.lane_field
            .iter()
            .map(|(a, kx, ky, phase)| a * (kx * x_m + ky * y_m + phase).cos() * (kx * c + ky * s))
            .sum::<f64>()
            * v_mps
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
}
