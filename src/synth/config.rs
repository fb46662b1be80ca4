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

/// How drivers differ from one another: each arriving driver draws its own parameters around
/// the configured means with these spreads (coefficients of variation are shares of the
/// mean). Inter-driver spreads of car-following parameters of 20 to 30 % are what fits of the
/// IDM to individual trajectories find (Kesting & Treiber, "Calibrating car-following models
/// by using trajectory data", TRR 2088, 2008); the defaults stay at the low end of that, so
/// that no seed of the training set gridlocks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriverSpread {
    /// Coefficient of variation of the maximum acceleration.
    pub max_acceleration_cv: f64,
    /// Coefficient of variation of the comfortable deceleration.
    pub comfortable_deceleration_cv: f64,
    /// Coefficient of variation of the desired time headway.
    pub time_headway_cv: f64,
    /// Coefficient of variation of the response time (the lag between a driver's command
    /// and the vehicle's acceleration: reaction and actuation).
    pub response_time_cv: f64,
    /// Standard deviation of the desired ring speed between drivers in m/s.
    pub ring_speed_sd_mps: f64,
    /// Standard deviation of the accepted lateral acceleration in m/s^2.
    pub lateral_acceleration_sd_mps2: f64,
    /// Standard deviation of the patience (waiting time before accepting shorter gaps) in s.
    pub patience_sd_s: f64,
    /// How fast an impatient driver's critical gap shrinks: share of it per second waited
    /// beyond its patience.
    pub impatience_per_s: f64,
    /// The shortest critical gap an impatient driver accepts, as a share of its own.
    pub min_gap_share: f64,
}

impl Default for DriverSpread {
    fn default() -> Self {
        DriverSpread {
            max_acceleration_cv: 0.2,
            comfortable_deceleration_cv: 0.18,
            time_headway_cv: 0.25,
            response_time_cv: 0.3,
            ring_speed_sd_mps: 0.9,
            lateral_acceleration_sd_mps2: 0.35,
            patience_sd_s: 5.0,
            impatience_per_s: 0.03,
            min_gap_share: 0.55,
        }
    }
}

/// How recordings differ from one another: once per recording, from its seed, the flows,
/// the turn shares, the speeds, the gaps and the lane habits are drawn around the configured
/// values (a different day, hour and population of drivers at the same roundabout). Zero
/// everywhere gives the configured values themselves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordingVariation {
    /// Each arm's flow is multiplied by exp(-|z| flow_sigma), z standard normal: the
    /// configured flows are the peak hour the site is calibrated to (near the entries'
    /// capacity), other hours and days are quieter.
    pub flow_sigma: f64,
    /// Log-normal sigma of each turn share (renormalised).
    pub turn_share_sigma: f64,
    /// Standard deviation of the recording's mean desired approach speed in m/s.
    pub approach_speed_sd_mps: f64,
    /// Standard deviation of the recording's mean desired ring speed in m/s.
    pub ring_speed_sd_mps: f64,
    /// The recording's median critical gap is multiplied by exp(|z| critical_gap_sigma):
    /// the configured 2.8 s is short against the 4.1 s of the German guidelines (HBS 2015,
    /// after Brilon) and the 4.1 to 5.2 s of HCM 2010, so recordings vary towards them.
    pub critical_gap_sigma: f64,
    /// Standard deviation of the lane-choice shares (absolute, clamped to [0, 1]).
    pub lane_share_sd: f64,
}

impl Default for RecordingVariation {
    fn default() -> Self {
        RecordingVariation {
            flow_sigma: 0.15,
            turn_share_sigma: 0.15,
            approach_speed_sd_mps: 0.8,
            ring_speed_sd_mps: 0.5,
            critical_gap_sigma: 0.1,
            lane_share_sd: 0.08,
        }
    }
}

impl RecordingVariation {
    /// No variation: every recording uses the configured values.
    pub fn none() -> Self {
        RecordingVariation {
            flow_sigma: 0.0,
            turn_share_sigma: 0.0,
            approach_speed_sd_mps: 0.0,
            ring_speed_sd_mps: 0.0,
            critical_gap_sigma: 0.0,
            lane_share_sd: 0.0,
        }
    }
}

/// The measurement of a drone tracker and the dataset's post-processing: the true positions,
/// headings and sizes get detection noise, then every track is smoothed by a Rauch-Tung-
/// Striebel smoother (a constant-acceleration model per axis and for the heading), and its
/// velocities and accelerations are those of the smoothed track, as in a
/// real dataset. The levelX papers give positioning errors "typically below 10 cm" and tracks
/// smoothed in post-processing (highD: Krajewski et al., ITSC 2018; rounD: Krajewski et al.,
/// ITSC 2020); the defaults take a few centimetres and about a degree. All zero gives the
/// simulator's true values (no smoothing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasurementNoise {
    /// Standard deviation of each frame's position error per axis in m (white).
    pub position_sd_m: f64,
    /// Standard deviation of the slowly drifting part of the position error per axis in m (a
    /// first-order Gauss-Markov process: a box fitted to a changing view).
    pub position_drift_sd_m: f64,
    /// Time constant of that drift in s.
    pub drift_time_constant_s: f64,
    /// Standard deviation of each frame's heading error in degrees.
    pub heading_sd_deg: f64,
    /// Standard deviation of a track's estimated width in m (one size per track, as the
    /// dataset stores it).
    pub width_sd_m: f64,
    /// Standard deviation of a track's estimated length in m.
    pub length_sd_m: f64,
    /// Spectral density of the jerk in the smoother's motion model, m^2/s^5 (larger follows
    /// the measurements more closely).
    pub smoother_jerk_density: f64,
    /// Spectral density of the heading's third derivative in the smoother, rad^2/s^5.
    pub smoother_heading_jerk_density: f64,
}

impl Default for MeasurementNoise {
    fn default() -> Self {
        MeasurementNoise {
            position_sd_m: 0.04,
            position_drift_sd_m: 0.03,
            drift_time_constant_s: 1.0,
            heading_sd_deg: 1.0,
            width_sd_m: 0.05,
            length_sd_m: 0.1,
            smoother_jerk_density: 0.5,
            smoother_heading_jerk_density: 0.5,
        }
    }
}

impl MeasurementNoise {
    /// The simulator's true values, unsmoothed.
    pub fn none() -> Self {
        MeasurementNoise {
            position_sd_m: 0.0,
            position_drift_sd_m: 0.0,
            drift_time_constant_s: 1.0,
            heading_sd_deg: 0.0,
            width_sd_m: 0.0,
            length_sd_m: 0.0,
            smoother_jerk_density: 0.5,
            smoother_heading_jerk_density: 0.5,
        }
    }

    /// Whether any noise is added (and the tracks smoothed).
    pub fn is_active(&self) -> bool {
        [
            self.position_sd_m,
            self.position_drift_sd_m,
            self.heading_sd_deg,
            self.width_sd_m,
            self.length_sd_m,
        ]
        .iter()
        .any(|v| *v > 0.0)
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
    /// Share of left- and U-turners who keep to the right entry lane and circulate in the
    /// outer ring lane past the exits they do not take (German rules allow either lane at a
    /// two-lane roundabout; outer-lane circulation is a common habit there, and it makes the
    /// exit a late decision).
    pub outer_lane_turn_share: f64,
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
    /// Largest sideways displacement of the lanes from the site's centrelines in m: a smooth
    /// field over the site (wavelengths of 60 to 150 m, phases from the seed) moves every
    /// road user sideways by the same amount where it is, so the lanes keep their widths
    /// and order but not their exact course (a roundabout built slightly differently).
    pub lane_perturbation_m: f64,
    /// Car following.
    pub idm: IdmConfig,
    /// How drivers differ from one another.
    pub drivers: DriverSpread,
    /// How recordings differ from one another.
    pub variation: RecordingVariation,
    /// The drone tracker's noise and the dataset's smoothing.
    pub measurement: MeasurementNoise,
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
            outer_lane_turn_share: 0.2,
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
            lane_perturbation_m: 0.0,
            idm: IdmConfig::default(),
            drivers: DriverSpread::default(),
            variation: RecordingVariation::default(),
            measurement: MeasurementNoise::default(),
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
            (
                "measurement.drift_time_constant_s",
                self.measurement.drift_time_constant_s,
            ),
            (
                "measurement.smoother_jerk_density",
                self.measurement.smoother_jerk_density,
            ),
            (
                "measurement.smoother_heading_jerk_density",
                self.measurement.smoother_heading_jerk_density,
            ),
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
            (
                "drivers.max_acceleration_cv",
                self.drivers.max_acceleration_cv,
            ),
            (
                "drivers.comfortable_deceleration_cv",
                self.drivers.comfortable_deceleration_cv,
            ),
            ("drivers.time_headway_cv", self.drivers.time_headway_cv),
            ("drivers.response_time_cv", self.drivers.response_time_cv),
            ("drivers.ring_speed_sd_mps", self.drivers.ring_speed_sd_mps),
            (
                "drivers.lateral_acceleration_sd_mps2",
                self.drivers.lateral_acceleration_sd_mps2,
            ),
            ("drivers.patience_sd_s", self.drivers.patience_sd_s),
            ("drivers.impatience_per_s", self.drivers.impatience_per_s),
            ("variation.flow_sigma", self.variation.flow_sigma),
            (
                "variation.turn_share_sigma",
                self.variation.turn_share_sigma,
            ),
            (
                "variation.approach_speed_sd_mps",
                self.variation.approach_speed_sd_mps,
            ),
            (
                "variation.ring_speed_sd_mps",
                self.variation.ring_speed_sd_mps,
            ),
            (
                "variation.critical_gap_sigma",
                self.variation.critical_gap_sigma,
            ),
            ("variation.lane_share_sd", self.variation.lane_share_sd),
            ("measurement.position_sd_m", self.measurement.position_sd_m),
            (
                "measurement.position_drift_sd_m",
                self.measurement.position_drift_sd_m,
            ),
            (
                "measurement.heading_sd_deg",
                self.measurement.heading_sd_deg,
            ),
            ("measurement.width_sd_m", self.measurement.width_sd_m),
            ("measurement.length_sd_m", self.measurement.length_sd_m),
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
            ("outer_lane_turn_share", self.outer_lane_turn_share),
            ("drivers.min_gap_share", self.drivers.min_gap_share),
        ] {
            if !(0.0..=1.0).contains(&share) {
                return Err(format!("{name} must lie in [0, 1], found {share}"));
            }
        }
        Ok(())
    }
}

impl SynthConfig {
    /// The configuration of one recording: [`SynthConfig::variation`] drawn once from the
    /// seed (its own stream, so the traffic's draws do not move) and applied, the variation
    /// then zeroed. Without variation the configuration itself.
    pub fn for_recording(&self) -> SynthConfig {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let v = &self.variation;
        let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(self.seed ^ 0x7265_636f_7264_696e);
        let mut normal = |sd: f64| {
            if sd > 0.0 {
                Normal::new(0.0, sd).map_or(0.0, |d| d.sample(&mut rng))
            } else {
                0.0
            }
        };
        let mut out = self.clone();
        for flow in &mut out.flow_veh_per_h {
            *flow *= (-normal(v.flow_sigma).abs()).exp();
        }
        for share in &mut out.turn_shares {
            *share *= normal(v.turn_share_sigma).exp();
        }
        out.approach_speed_mps += normal(v.approach_speed_sd_mps);
        out.ring_speed_mps += normal(v.ring_speed_sd_mps);
        out.critical_gap_s *= normal(v.critical_gap_sigma).abs().exp();
        let lane = |share: f64, delta: f64| (share + delta).clamp(0.0, 1.0);
        out.bypass_share = lane(out.bypass_share, normal(v.lane_share_sd));
        out.straight_left_lane_share = lane(out.straight_left_lane_share, normal(v.lane_share_sd));
        out.outer_lane_turn_share = lane(out.outer_lane_turn_share, normal(v.lane_share_sd));
        out.variation = RecordingVariation::none();
        out
    }
}
