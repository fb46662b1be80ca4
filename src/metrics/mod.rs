//! Evaluation figures (METHOD.md): RMSE per step and per horizon in the paper's convention
//! (mean of the per-step RMSEs of step groups 1-6, 7-12, 13-18, 19-25; heading term included
//! for 3-D models) and the plain one (position-only RMSE at exactly 1, 2, 3, 4 s,
//! interpolated between steps), ADE, FDE, minADE, minFDE, brier-minFDE, miss rate at 2 m,
//! mixture NLL, maneuver accuracy, and the calibration of the predicted uncertainty.
//!
//! - [`accumulator`]: one row's figures over samples;
//! - [`mixture`]: what a predicted mixture scores on one sample (NLL, brier-minFDE, where
//!   the truth falls in its most probable mode);
//! - [`calibration`]: coverage against a Gaussian's, per horizon and maneuver group;
//! - [`ScaleFit`]: the fit of the deviation scales that calibrate a model;
//! - [`evaluate`]: the one evaluator of a trained model, and the baselines';
//! - [`bootstrap`]: paired comparisons; [`table`]: the text table.

pub mod accumulator;
mod bootstrap;
pub mod calibration;
pub mod evaluate;
pub mod legibility;
pub mod mixture;
mod scale_fit;
mod table;

pub use accumulator::{Accumulator, Figures, PerSample, SampleErrors};
pub use bootstrap::{RmseDifference, comparison_table, paired_bootstrap};
pub use calibration::{Coverage, SampleCalibration, Verdict};
pub use evaluate::{
    Diagnostics, ModelEvaluator, ModelSample, evaluate_baseline, evaluate_baseline_per_sample,
    evaluate_model, evaluate_model_per_sample, main_row_name, maneuver_of, truth_of,
};
pub use mixture::{
    brier_min_fde, gaussian_terms, mixture_nll, mode_terms, radii_sq, sample_calibration,
    scaled_step_nll,
};
pub use scale_fit::ScaleFit;
pub use table::{generalisation_table, table};

/// Step groups of the paper's 1/2/3/4 s figures (1-based, inclusive).
pub const PAPER_GROUPS: [(usize, usize); 4] = [(1, 6), (7, 12), (13, 18), (19, 25)];
/// Distance of a miss, m.
pub const MISS_DISTANCE_M: f64 = 2.0;
