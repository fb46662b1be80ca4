//! Observation: the rows of every road user the drone would see at a frame.

use super::*;

impl<'a> Simulation<'a> {
    /// Retires road users that reached their path's end or left the view, and records a row
    /// of every road user in view when `frame` is a recorded frame.
    pub(super) fn observe(&mut self, frame: Option<u32>) {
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
                * v
                + self.lane_displacement_rate_mps(x, y, heading, v);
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
