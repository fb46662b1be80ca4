//! The replay's report: each model's worst cases by FDE, kept as the replay goes, logged as
//! their own entities and listed with the figures and the parameters.

use super::{CaseRecord, ReplayError};
use crate::metrics::{Figures, table};
use crate::viz;

/// Worst cases listed in the replay's report.
pub(super) const REPORTED_WORST: usize = 10;

/// One of the worst cases by FDE, with its mixture mean and truth in the site frame.
pub(super) struct WorstCase {
    /// Its place among the replay's predictions (earlier first among equal FDEs).
    index: usize,
    case: CaseRecord,
    paths: [Vec<[f64; 2]>; 2],
}

/// The worst cases by FDE, at most a few times [`REPORTED_WORST`] kept as the replay goes
/// (every case would grow with the recording).
#[derive(Default)]
pub(super) struct WorstPaths {
    kept: Vec<WorstCase>,
    offered: usize,
}

impl WorstPaths {
    /// Offers the next case with its paths.
    pub(super) fn add(&mut self, case: &CaseRecord, paths: [Vec<[f64; 2]>; 2]) {
        let index = self.offered;
        self.offered += 1;
        if !case.errors.fde_m.is_finite() {
            return;
        }
        self.kept.push(WorstCase {
            index,
            case: case.clone(),
            paths,
        });
        if self.kept.len() >= 4 * REPORTED_WORST {
            self.trim();
        }
    }

    /// Keeps the worst: by FDE, the earlier case first among equal ones.
    fn trim(&mut self) {
        self.kept.sort_by(|a, b| {
            b.case
                .errors
                .fde_m
                .total_cmp(&a.case.errors.fde_m)
                .then(a.index.cmp(&b.index))
        });
        self.kept.truncate(REPORTED_WORST);
    }

    /// The worst, worst first.
    pub(super) fn into_sorted(mut self) -> Vec<WorstCase> {
        self.trim();
        self.kept
    }
}

/// The replay's report: the figures, the parameters and each model's ten worst cases, each
/// logged as its own entity at its time (its prediction and its truth) and linked from the
/// table.
pub(super) fn report_markdown(
    rec: &rerun::RecordingStream,
    meta: &crate::round::RecordingMeta,
    figures: &[Figures],
    parameters: &str,
    worst: &[(&str, Vec<WorstCase>)],
) -> Result<String, ReplayError> {
    let mut report_md = format!(
        "# Replay of recording {:02}\n\n```\n{}```\n\n## Parameters\n\n```\n{parameters}\n```\n",
        meta.recording_id,
        table(figures)
    );
    for (model, cases) in worst {
        let title = match worst.len() {
            1 => String::new(),
            _ => format!(", {model}"),
        };
        report_md.push_str(&format!(
            "\n## Worst cases (FDE{title})\n\n| track | frame | time (s) | FDE (m) | baseline FDE (m) |\n|---|---|---|---|---|\n"
        ));
        for (rank, WorstCase { case, paths, .. }) in cases.iter().enumerate() {
            let entity = viz::worst_entity(model, rank + 1);
            viz::set_frame(rec, case.frame, meta.frame_rate_hz);
            viz::log_paths(
                rec,
                &entity,
                paths,
                &[
                    viz::color([255, 64, 64], 255),
                    viz::color([20, 20, 20], 200),
                ],
                0.3,
                Some(vec![
                    format!("worst {}: track {} (prediction)", rank + 1, case.track_id),
                    "truth".to_string(),
                ]),
            )?;
            report_md.push_str(&format!(
                "| [{}](recording://{entity}) | {} | {:.2} | {:.2} | {:.2} |\n",
                case.track_id,
                case.frame,
                case.time_s,
                case.errors.fde_m,
                case.baseline_errors.fde_m
            ));
        }
    }
    Ok(report_md)
}
