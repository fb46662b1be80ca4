//! The traffic simulator: realistic synthetic recordings of a roundabout in exactly the RounD
//! format, since the real dataset cannot be shipped.
//!
//! Vehicles arrive on every arm (Poisson), follow smooth routes from the view's edge through
//! the ring to their exit (or over a right-turn bypass), follow each other with the
//! Intelligent Driver Model, slow for curves, yield at the entries with a per-driver critical
//! gap, queue, circulate counter-clockwise on the inner or outer lane and leave the view.
//! Pedestrians use zebra crossings when the traffic lets them; bicycles ride with the cars.
//! The same site, configuration and seed always give the same recording.

mod config;
mod measurement;
mod path;
mod routes;
mod traffic;

pub use config::{
    ClassShares, DriverSpread, IdmConfig, MeasurementNoise, RecordingVariation, SynthConfig,
};
pub use path::{Path, Pose};
pub use routes::{Network, Route, Turn};

use crate::round::{Recording, RecordingMeta, TrackMeta, Tracks};
use crate::site::{Site, SiteError, render_background_png};

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A configuration value is out of range.
    #[error("invalid simulator configuration: {0}")]
    Config(String),
    /// The site cannot be used (its background cannot be rendered, it has no routes).
    #[error(transparent)]
    Site(#[from] SiteError),
    /// The site offers nothing to drive on.
    #[error("site {0} has no drivable route (it needs arms with entry and exit lanes)")]
    NoRoutes(String),
    /// Every vehicle in the ring stood still for `gridlock_s`: the traffic model locked up.
    #[error(
        "the traffic gridlocked at {time_s:.1} s (seed {seed}): {vehicles} vehicles in the ring \
         stood still for {seconds} s; try another seed or lower flows (flow_veh_per_h)"
    )]
    Gridlock {
        /// Simulated time of the detection in s.
        time_s: f64,
        /// The seed of the simulation.
        seed: u64,
        /// Vehicles standing in the ring.
        vehicles: usize,
        /// The configured gridlock time in s.
        seconds: f64,
    },
}

fn round4(v: f64) -> f64 {
    let r = (v * 1e4).round() / 1e4;
    if r == 0.0 { 0.0 } else { r }
}

/// Simulates a recording of `config.duration_s` at `site`.
pub fn simulate(site: &Site, config: &SynthConfig) -> Result<Recording, SynthError> {
    config
        .validate(site.arms.len())
        .map_err(SynthError::Config)?;
    let varied = config.for_recording();
    let config = &varied;
    let network = Network::new(site, config.upstream_m);
    if network.routes.is_empty() {
        return Err(SynthError::NoRoutes(site.name.clone()));
    }
    let last_frame = (config.duration_s * config.frame_rate_hz).round() as u32;
    let mut simulation = traffic::Simulation::new(site, &network, config);
    simulation
        .run(last_frame)
        .map_err(|g| SynthError::Gridlock {
            time_s: g.time_s,
            seed: config.seed,
            vehicles: g.vehicles,
            seconds: config.gridlock_s,
        })?;
    measurement::measure(
        &mut simulation.tracks,
        &config.measurement,
        config.frame_rate_hz,
        config.seed,
    );

    let mut tracks = Tracks::default();
    let mut tracks_meta = Vec::new();
    for (id, log) in simulation
        .tracks
        .iter()
        .filter(|t| !t.rows.is_empty())
        .enumerate()
    {
        let (width_m, length_m) = (round4(log.width_m), round4(log.length_m));
        let initial_frame = log.rows[0].frame;
        for (lifetime, row) in log.rows.iter().enumerate() {
            tracks.track_id.push(id as u32);
            tracks.frame.push(row.frame);
            tracks.track_lifetime.push(lifetime as u32);
            for (column, value) in tracks.float_columns_mut().into_iter().zip(row.values) {
                column.push(round4(value));
            }
            // The heading lies in [0, 360) also after rounding.
            if let Some(h) = tracks.heading_deg.last_mut().filter(|h| **h >= 360.0) {
                *h -= 360.0;
            }
            if let (Some(w), Some(l)) = (tracks.width_m.last_mut(), tracks.length_m.last_mut()) {
                *w = width_m;
                *l = length_m;
            }
        }
        tracks_meta.push(TrackMeta {
            track_id: id as u32,
            initial_frame,
            final_frame: initial_frame + log.rows.len() as u32 - 1,
            num_frames: log.rows.len() as u32,
            width_m,
            length_m,
            class: log.class,
        });
    }
    let num_vrus = tracks_meta.iter().filter(|t| t.class.is_vru()).count() as u32;
    let meta = RecordingMeta {
        recording_id: config.recording_id,
        location_id: site.location_id,
        frame_rate_hz: config.frame_rate_hz,
        speed_limit_mps: round4(site.speed_limit_mps),
        weekday: config.weekday.clone(),
        start_time_h: config.start_time_h,
        duration_s: round4(f64::from(last_frame) / config.frame_rate_hz),
        num_tracks: tracks_meta.len() as u32,
        num_vehicles: tracks_meta.len() as u32 - num_vrus,
        num_vrus,
        lat_location_deg: site.lat_location_deg,
        lon_location_deg: site.lon_location_deg,
        x_utm_origin_m: site.x_utm_origin_m,
        y_utm_origin_m: site.y_utm_origin_m,
        ortho_px_to_meter: site.image.ortho_px_to_meter,
    };
    let background_png = render_background_png(site)?;
    Ok(Recording::from_parts(
        meta,
        tracks_meta,
        tracks,
        background_png,
    ))
}

/// A short simulated recording at Neuweiler for tests: `duration_s` recorded after `warm_up_s`
/// of warm-up, with `seed`.
#[cfg(test)]
pub(crate) fn test_recording(duration_s: f64, warm_up_s: f64, seed: u64) -> Recording {
    let config = SynthConfig {
        duration_s,
        warm_up_s,
        seed,
        ..SynthConfig::default()
    };
    simulate(&Site::neuweiler(), &config).expect("the default configuration simulates")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_simulation_is_deterministic_and_valid() {
        let site = Site::neuweiler();
        let config = SynthConfig {
            duration_s: 20.0,
            warm_up_s: 30.0,
            ..SynthConfig::default()
        };
        let a = simulate(&site, &config).unwrap();
        let b = simulate(&site, &config).unwrap();
        assert_eq!(a, b);
        assert!(a.num_tracks() > 5, "{} tracks", a.num_tracks());
        assert_eq!(a.meta.last_frame(), 500);
    }

    #[test]
    fn the_22_training_recordings_keep_moving_and_touch_only_where_known() {
        // The seeds of tools/make_training_set.sh, 15 minutes each, the true boxes (without
        // the tracker's noise). Seed 1023 once gridlocked when a bus waiting at the W entry
        // reached over the W exit lane (its rows doubled and the ring stood still); seed 1005
        // had four touching pairs before drivers checked the box they sweep against everyone
        // else's (an entry into the inner ring lane meeting a circulating car, lane changes,
        // a car cutting into an entry queue); a trailer leaving E crept up beside a bus
        // standing in the E entry queue, whose tail swung into it as it moved off. Every
        // change of the driving rules moved some other seed into a gridlock or a new pair.
        // With the drivers' spreads of domain randomisation three pairs remain, all where
        // the W entry's first places lie beside the W exit lane (x 40..60 m, y -45..-30 m):
        // a long vehicle moving off from the entry swings its tail over the exit lane as a
        // car leaves the ring there (seeds 1008, 1014), and a pedestrian on the W crossing
        // meets a car there (seed 1007). Anything else, or more, fails.
        use rayon::prelude::*;
        let site = Site::neuweiler();
        let in_the_w_corner = |o: &crate::summary::Overlap| {
            o.positions_m
                .iter()
                .all(|&[x, y]| (40.0..60.0).contains(&x) && (-45.0..-30.0).contains(&y))
        };
        let results: Vec<(u64, Result<usize, String>)> = (1002..=1023u64)
            .into_par_iter()
            .map(|seed| {
                let config = SynthConfig {
                    seed,
                    measurement: MeasurementNoise::none(),
                    ..SynthConfig::default()
                };
                let recording = match simulate(&site, &config) {
                    Ok(recording) => recording,
                    Err(e) => return (seed, Err(format!("{e}"))),
                };
                let overlaps = crate::summary::overlaps(&recording);
                let ring_mps = crate::summary::summarize(&recording, Some(&site), 0.2)
                    .median_speed_mps
                    .ring;
                let rows = recording.tracks.len();
                let known = overlaps.len() <= 1
                    && overlaps
                        .iter()
                        .all(|o| in_the_w_corner(o) && o.frames <= 60);
                if !known || ring_mps < 5.0 || rows > 400_000 {
                    return (
                        seed,
                        Err(format!(
                            "{overlaps:?}, ring median {ring_mps} m/s, {rows} rows"
                        )),
                    );
                }
                (seed, Ok(overlaps.len()))
            })
            .collect();
        let failures: Vec<String> = results
            .iter()
            .filter_map(|(seed, r)| r.as_ref().err().map(|e| format!("seed {seed}: {e}")))
            .collect();
        assert!(failures.is_empty(), "{failures:#?}");
        let touching: usize = results.iter().filter_map(|(_, r)| r.as_ref().ok()).sum();
        assert!(touching <= 3, "{touching} touching pairs: {results:?}");
    }

    #[test]
    fn a_gridlock_is_an_error_not_a_recording() {
        // Drivers who stop with their front at the yield line even where a long body turning
        // in then stands in the ring, and who leave a long vehicle swinging out of an exit no
        // room to spare: one waits for another all round (seed 1002 locks up after some
        // 396 s).
        let config = SynthConfig {
            duration_s: 420.0,
            seed: 1002,
            long_vehicle_margin_m: 0.0,
            yield_setback_max_m: 0.0,
            ..SynthConfig::default()
        };
        match simulate(&Site::neuweiler(), &config) {
            Err(SynthError::Gridlock { vehicles, .. }) => assert!(vehicles > 0),
            other => panic!(
                "expected a gridlock, got {:?}",
                other.map(|r| r.num_tracks())
            ),
        }
    }
}
