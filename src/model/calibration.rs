//! A calibration of the predicted uncertainty: one scale per future step for every mode's
//! deviations, fitted on the validation split for an [`Objective`]
//! ([`crate::metrics::ScaleFit`]; issue
//! "generalisation": the NLL and the coverage with and without it are what `calibrate`
//! reports). Stored beside the model as `calibration.json` and applied by
//! [`super::Predictor::predict`]; the means and the mode probabilities are unchanged.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ModelError;

/// The file of a model directory that holds its calibration.
pub const CALIBRATION_FILE: &str = "calibration.json";

/// What a calibration's scales are chosen for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The lowest NLL of the mixture: the deviations the likelihood prefers, whatever the
    /// ellipses then hold.
    #[default]
    Likelihood,
    /// The most probable mode's 2-sigma ellipse holds a Gaussian's share of the truths
    /// (86.5 %) at every step: the ellipses a reviewer reads mean what they say.
    Coverage,
}

/// The deviation scale of every future step, with what it was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigmaScale {
    /// The factor on every mode's deviations at each step (1 = as predicted).
    pub per_step: Vec<f64>,
    /// What it was fitted on (the dataset and split).
    pub fitted_on: String,
    /// What the scales were chosen for (files from before the choice: the likelihood).
    #[serde(default)]
    pub objective: Objective,
    /// Samples of the fit.
    pub samples: usize,
    /// Mean NLL per valid step on the fit's samples, before and after.
    pub nll_before: f64,
    /// ... after.
    pub nll_after: f64,
}

impl SigmaScale {
    /// The calibration of the model directory `dir`, if it has one.
    pub fn load(dir: &Path) -> Result<Option<SigmaScale>, ModelError> {
        let path = dir.join(CALIBRATION_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|source| ModelError::Io {
            path: path.clone(),
            source,
        })?;
        let scale: SigmaScale = serde_json::from_str(&text).map_err(|e| ModelError::Invalid {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if scale.per_step.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(ModelError::Invalid {
                path,
                message: "per_step: expected positive finite scales".to_string(),
            });
        }
        Ok(Some(scale))
    }

    /// Writes it into the model directory `dir` (whole or not at all).
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        super::write_model_file(
            &dir.join(CALIBRATION_FILE),
            &super::pretty_json(self, "the calibration")?,
        )
    }
}
