//! Where a road user is: its pose and outline on its path.

use super::*;

impl<'a> Simulation<'a> {
    /// Half the distance between an agent's axles (0 for pedestrians and bicycles).
    pub(super) fn half_wheelbase_m(&self, agent: &Agent) -> f64 {
        if agent.class.is_vru() {
            0.0
        } else {
            self.cfg.wheelbase_share * agent.length_m / 2.0
        }
    }

    /// Where an agent's body is: between its axles on its path (see [`Path::body_pose`]).
    pub(super) fn body_pose(&self, agent: &Agent) -> Pose {
        self.path(agent.kind)
            .body_pose(agent.s_m, self.half_wheelbase_m(agent))
    }

    /// The recorded pose (centre and heading) of `agent` were it at `s_m` on `path`: its body
    /// between the axles, moved sideways by its lane offset and wander there.
    pub(super) fn position_on(&self, path: &Path, agent: &Agent, s_m: f64) -> (f64, f64, f64) {
        let pose = path.body_pose(s_m, self.half_wheelbase_m(agent));
        let offset = agent.lateral_offset_m
            + self.lane_displacement_m(pose.x_m, pose.y_m)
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

    pub(super) fn position(&self, agent: &Agent) -> (f64, f64, f64) {
        self.position_on(self.path(agent.kind), agent, agent.s_m)
    }

    /// The box of `agent` were it at `s_m` on `path`.
    pub(super) fn outline_on(&self, path: &Path, agent: &Agent, s_m: f64) -> Outline {
        let (x, y, heading) = self.position_on(path, agent, s_m);
        Outline::new(x, y, heading, agent.length_m, agent.width_m)
    }
}
