//! The simulator's parameters: flows, route and class shares, driver behaviour. Every number
//! the traffic model uses lives here, with defaults that reproduce Neuweiler-like traffic.

use serde::{Deserialize, Serialize};

/// Intelligent Driver Model parameters (Treiber et al., 2000).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdmConfig {
    /// Maximum acceleration in m/s^2.
    pub max_acceleration_mps2: f64,
    /// Comfortable deceleration in m/s^2.
    pub comfortable_deceleration_mps2: f64,
    /// Desired time headway in s.
    pub time_headway_s: f64,
    /// Jam distance (bumper to bumper, standing) in m.
    pub jam_distance_m: f64,
    /// Acceleration exponent.
    pub exponent: f64,
    /// Hardest braking the model may apply in m/s^2.
    pub max_braking_mps2: f64,
    /// Time constant of the first-order lag between commanded and actual acceleration in s.
    pub response_time_s: f64,
}

impl Default for IdmConfig {
    fn default() -> Self {
        IdmConfig {
            max_acceleration_mps2: 1.7,
            comfortable_deceleration_mps2: 2.0,
            time_headway_s: 1.2,
            jam_distance_m: 2.0,
            exponent: 4.0,
            max_braking_mps2: 7.0,
            response_time_s: 0.25,
        }
    }
}

/// Shares of the road-user classes among arriving vehicles (normalised when drawn).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassShares {
    /// Cars.
    pub car: f64,
    /// Vans.
    pub van: f64,
    /// Trucks.
    pub truck: f64,
    /// Buses.
    pub bus: f64,
    /// Trucks or cars with trailers.
    pub trailer: f64,
    /// Motorcycles.
    pub motorcycle: f64,
}

impl Default for ClassShares {
    fn default() -> Self {
        ClassShares {
            car: 0.855,
            van: 0.075,
            truck: 0.03,
            bus: 0.015,
            trailer: 0.01,
            motorcycle: 0.015,
        }
    }
}

/// Everything `roundview synth` can be told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Recording id written into the files.
    pub recording_id: u32,
    /// Seed of the random generator; the same seed gives the same recording.
    pub seed: u64,
    /// Recorded duration in s.
    pub duration_s: f64,
    /// Simulated time before the first recorded frame, so that the scene starts busy, in s.
    pub warm_up_s: f64,
    /// Frame rate in Hz (RounD: 25).
    pub frame_rate_hz: f64,
    /// Weekday written into the recording's metadata.
    pub weekday: String,
    /// Hour of the day written into the recording's metadata.
    pub start_time_h: i64,
    /// Vehicle arrivals per hour on each arm, in the site's arm order.
    pub flow_veh_per_h: Vec<f64>,
    /// Shares of right, straight, left and U-turns.
    pub turn_shares: [f64; 4],
    /// Share of right-turners that take the bypass.
    pub bypass_share: f64,
    /// Share of straight-on drivers that use the left entry lane (and the inner ring lane).
    pub straight_left_lane_share: f64,
    /// Vehicle classes.
    pub classes: ClassShares,
    /// Pedestrians per hour over all arms.
    pub pedestrians_per_h: f64,
    /// Bicycles per hour over all arms.
    pub bicycles_per_h: f64,
    /// Mean desired speed on the approaches in m/s (spread per driver).
    pub approach_speed_mps: f64,
    /// Standard deviation of the desired approach speed between drivers in m/s.
    pub approach_speed_sd_mps: f64,
    /// Mean desired speed in the ring in m/s.
    pub ring_speed_mps: f64,
    /// Mean lateral acceleration a driver accepts in curves, m/s^2.
    pub lateral_acceleration_mps2: f64,
    /// Median critical gap of entering drivers in s (log-normal between drivers).
    pub critical_gap_s: f64,
    /// Log-normal sigma of the critical gap between drivers.
    pub critical_gap_sigma: f64,
    /// Waiting time after which a driver starts to accept shorter gaps, in s.
    pub patience_s: f64,
    /// Amplitude of a driver's slow lateral wander within the lane in m (a function of the
    /// distance driven: a standing vehicle does not drift).
    pub lateral_wander_m: f64,
    /// How much wider than its own lane a driver moving out to the outer ring lane looks for
    /// vehicles ahead, in m (those in the lane it moves into).
    pub lane_change_lookout_m: f64,
    /// A vehicle's wheelbase as a share of its length: its body is drawn between two axles
    /// that run on its path, so long vehicles follow curves instead of their tangent.
    pub wheelbase_share: f64,
    /// Length of road simulated before the view's edge on every arm, in m: drivers come into
    /// view at the speed they chose out of it, and queues can reach beyond the view.
    pub upstream_m: f64,
    /// Every road user also checks the box it will sweep along its path against every
    /// other's, both going on at their speeds (a body met at an angle: entering across a
    /// ring lane, changing lanes, walking into a standing car), this far ahead in s.
    pub conflict_horizon_s: f64,
    /// The speed a standing road user assumes for itself in that check (it is about to
    /// move off), in m/s.
    pub conflict_min_speed_mps: f64,
    /// The margin by which its box is grown for that check, in m.
    pub conflict_margin_m: f64,
    /// The same margin around a pedestrian, in m.
    pub conflict_pedestrian_margin_m: f64,
    /// Vehicles at least this long (m) sweep wide when they turn: a driver about to enter
    /// waits short of its yield line while one leaves the ring at its arm ...
    pub long_vehicle_m: f64,
    /// ... if they are within this distance of the line, in m (the queue too: a long
    /// vehicle's body sweeps over the first few places of the W entry's) ...
    pub long_vehicle_queue_m: f64,
    /// ... checking this much of the long vehicle's path ahead, in m ...
    pub long_vehicle_sweep_m: f64,
    /// ... with its own box grown by this margin, in m (more than the conflict margin, so
    /// that the long vehicle's own check finds the way clear).
    pub long_vehicle_margin_m: f64,
    /// A driver within this distance of its yield line (m) stops short of it where its
    /// body would stand within the conflict margin of the circulating carriageway (a long
    /// body turning in on its chord) ...
    pub yield_setback_lookout_m: f64,
    /// ... by at most this much, in m.
    pub yield_setback_max_m: f64,
    /// A pedestrian at the kerb waits while a vehicle's box stands or will be within this
    /// distance of the crossing it walks, in m (within its critical gap).
    pub crossing_margin_m: f64,
    /// A pedestrian on the crossing stops this far from a vehicle in its way, in m ...
    pub pedestrian_berth_m: f64,
    /// ... and this far from a long one, whose rear cuts in as it turns.
    pub pedestrian_long_vehicle_berth_m: f64,
    /// A simulation in which every vehicle in the ring has stood still this long, in s, has
    /// gridlocked: `synth` stops with an error instead of writing a recording of it.
    pub gridlock_s: f64,
    /// Car following.
    pub idm: IdmConfig,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            recording_id: 2,
            seed: 7,
            duration_s: 900.0,
            warm_up_s: 90.0,
            frame_rate_hz: 25.0,
            weekday: "tuesday".into(),
            start_time_h: 8,
            flow_veh_per_h: vec![450.0, 400.0, 370.0, 430.0],
            turn_shares: [0.27, 0.40, 0.26, 0.07],
            bypass_share: 0.45,
            straight_left_lane_share: 0.45,
            classes: ClassShares::default(),
            pedestrians_per_h: 70.0,
            bicycles_per_h: 36.0,
            approach_speed_mps: 13.8,
            approach_speed_sd_mps: 1.2,
            ring_speed_mps: 8.6,
            lateral_acceleration_mps2: 2.9,
            critical_gap_s: 2.8,
            critical_gap_sigma: 0.22,
            patience_s: 15.0,
            lateral_wander_m: 0.15,
            upstream_m: 80.0,
            wheelbase_share: 0.6,
            lane_change_lookout_m: 2.0,
            conflict_horizon_s: 2.0,
            conflict_min_speed_mps: 1.0,
            conflict_margin_m: 0.3,
            conflict_pedestrian_margin_m: 1.0,
            crossing_margin_m: 0.5,
            pedestrian_berth_m: 1.0,
            pedestrian_long_vehicle_berth_m: 2.5,
            long_vehicle_m: 7.0,
            long_vehicle_queue_m: 25.0,
            long_vehicle_sweep_m: 30.0,
            long_vehicle_margin_m: 1.0,
            yield_setback_lookout_m: 20.0,
            yield_setback_max_m: 6.0,
            gridlock_s: 60.0,
            idm: IdmConfig::default(),
        }
    }
}

impl SynthConfig {
    /// Checks the parameters and says which one is wrong.
    pub fn validate(&self, num_arms: usize) -> Result<(), String> {
        let positive = [
            ("duration_s", self.duration_s),
            ("frame_rate_hz", self.frame_rate_hz),
            ("approach_speed_mps", self.approach_speed_mps),
            ("ring_speed_mps", self.ring_speed_mps),
            ("lateral_acceleration_mps2", self.lateral_acceleration_mps2),
            ("critical_gap_s", self.critical_gap_s),
            ("gridlock_s", self.gridlock_s),
            ("idm.max_acceleration_mps2", self.idm.max_acceleration_mps2),
            (
                "idm.comfortable_deceleration_mps2",
                self.idm.comfortable_deceleration_mps2,
            ),
            ("idm.response_time_s", self.idm.response_time_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(format!("{name} must be a positive number, found {value}"));
            }
        }
        if !(0.0..=1.0).contains(&self.wheelbase_share) {
            return Err(format!(
                "wheelbase_share must lie in [0, 1], found {}",
                self.wheelbase_share
            ));
        }
        for (name, value) in [
            ("upstream_m", self.upstream_m),
            ("lane_change_lookout_m", self.lane_change_lookout_m),
            ("conflict_horizon_s", self.conflict_horizon_s),
            ("conflict_min_speed_mps", self.conflict_min_speed_mps),
            ("conflict_margin_m", self.conflict_margin_m),
            (
                "conflict_pedestrian_margin_m",
                self.conflict_pedestrian_margin_m,
            ),
            ("crossing_margin_m", self.crossing_margin_m),
            ("pedestrian_berth_m", self.pedestrian_berth_m),
            (
                "pedestrian_long_vehicle_berth_m",
                self.pedestrian_long_vehicle_berth_m,
            ),
            ("long_vehicle_m", self.long_vehicle_m),
            ("long_vehicle_queue_m", self.long_vehicle_queue_m),
            ("long_vehicle_sweep_m", self.long_vehicle_sweep_m),
            ("long_vehicle_margin_m", self.long_vehicle_margin_m),
            ("yield_setback_lookout_m", self.yield_setback_lookout_m),
            ("yield_setback_max_m", self.yield_setback_max_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(format!(
                    "{name} must be a non-negative number, found {value}"
                ));
            }
        }
        if self.flow_veh_per_h.len() != num_arms {
            return Err(format!(
                "flow_veh_per_h needs one flow per arm ({num_arms}), found {}",
                self.flow_veh_per_h.len()
            ));
        }
        if self
            .flow_veh_per_h
            .iter()
            .any(|f| !(f.is_finite() && *f >= 0.0))
        {
            return Err("flow_veh_per_h: flows must be non-negative".into());
        }
        let shares = self.turn_shares.iter().sum::<f64>();
        if shares.is_nan() || shares <= 0.0 || self.turn_shares.iter().any(|s| *s < 0.0) {
            return Err("turn_shares must be non-negative and not all zero".into());
        }
        for (name, share) in [
            ("bypass_share", self.bypass_share),
            ("straight_left_lane_share", self.straight_left_lane_share),
        ] {
            if !(0.0..=1.0).contains(&share) {
                return Err(format!("{name} must lie in [0, 1], found {share}"));
            }
        }
        Ok(())
    }
}
