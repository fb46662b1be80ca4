//! Physics baselines a reviewer always asks for: constant velocity (CV) and constant turn
//! rate and velocity (CTRV), extrapolated from the last history points.

use serde::{Deserialize, Serialize};

use crate::dataset::{SampleSet, wrap_angle};

/// A physics baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Baseline {
    /// Constant velocity.
    Cv,
    /// Constant turn rate and velocity.
    Ctrv,
}

impl Baseline {
    /// Both baselines.
    pub const ALL: [Baseline; 2] = [Baseline::Cv, Baseline::Ctrv];

    /// How the command line spells it (`cv`, `ctrv`).
    pub fn cli_name(self) -> &'static str {
        match self {
            Baseline::Cv => "cv",
            Baseline::Ctrv => "ctrv",
        }
    }

    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Baseline::Cv => "CV",
            Baseline::Ctrv => "CTRV",
        }
    }
}

/// The baseline's future of sample `i` (relative to the pose at t), one point per step.
pub fn baseline_future(set: &SampleSet, i: usize, baseline: Baseline) -> Vec<[f32; 3]> {
    let h = set.history_steps;
    let point = |k: usize| {
        let p = &set.ego_history[(i * h + k) * 3..(i * h + k + 1) * 3];
        [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
    };
    // Velocity over the last two history intervals (per sample step).
    let (last, before) = (point(h - 1), point(h.saturating_sub(3)));
    let intervals = (h - 1).clamp(1, 2) as f64;
    let (vx, vy) = (
        (last[0] - before[0]) / intervals,
        (last[1] - before[1]) / intervals,
    );
    let speed = vx.hypot(vy);
    let turn = wrap_angle(last[2] - before[2]) / intervals;
    let heading = if speed > 1e-3 { vy.atan2(vx) } else { last[2] };
    let mut out = Vec::with_capacity(set.future_steps);
    let (mut x, mut y, mut psi, mut theta) = (last[0], last[1], heading, last[2]);
    for _ in 0..set.future_steps {
        match baseline {
            Baseline::Cv => {
                x += vx;
                y += vy;
            }
            Baseline::Ctrv => {
                psi += turn;
                theta += turn;
                x += speed * psi.cos();
                y += speed * psi.sin();
            }
        }
        out.push([x as f32, y as f32, wrap_angle(theta) as f32]);
    }
    out
}
