//! The predictor's configuration: the variant, the layer sizes, the training schedule; with
//! the method's sample conventions, one serde struct saved beside every model.

use serde::{Deserialize, Serialize};

use crate::config::MethodConfig;

/// The paper's trained variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Variant {
    /// x, y in; the decoder regresses a bivariate Gaussian future directly.
    #[serde(rename = "2d")]
    TwoD,
    /// x, y, heading in; a trivariate Gaussian future.
    #[serde(rename = "3d")]
    ThreeD,
    /// 3D with the decoder conditioned on the maneuvers.
    #[serde(rename = "3d-m")]
    ThreeDM,
    /// 3D-M predicting residuals to the 24 anchors.
    #[serde(rename = "3d-a")]
    ThreeDA,
}

impl Variant {
    /// Every variant, in the paper's order.
    pub const ALL: [Variant; 4] = [
        Variant::TwoD,
        Variant::ThreeD,
        Variant::ThreeDM,
        Variant::ThreeDA,
    ];

    /// How the command line and the model directories spell it (`2d`, `3d`, `3d-m`, `3d-a`).
    pub fn cli_name(self) -> &'static str {
        match self {
            Variant::TwoD => "2d",
            Variant::ThreeD => "3d",
            Variant::ThreeDM => "3d-m",
            Variant::ThreeDA => "3d-a",
        }
    }

    /// The paper's name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::TwoD => "2D",
            Variant::ThreeD => "3D",
            Variant::ThreeDM => "3D-M",
            Variant::ThreeDA => "3D-A",
        }
    }

    /// Input (and output) dimensions per point: 2 (x, y) or 3 (x, y, heading).
    pub fn dims(self) -> usize {
        if self == Variant::TwoD { 2 } else { 3 }
    }

    /// Whether the decoder is conditioned on maneuvers (and the heads are trained).
    pub fn uses_maneuvers(self) -> bool {
        matches!(self, Variant::ThreeDM | Variant::ThreeDA)
    }

    /// Whether the decoder predicts residuals to the anchors.
    pub fn uses_anchors(self) -> bool {
        self == Variant::ThreeDA
    }
}

/// Layer sizes (METHOD.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Input embedding width.
    pub input_embedding: usize,
    /// Encoder LSTM hidden size.
    pub encoder_hidden: usize,
    /// Ego encoding width.
    pub ego_embedding: usize,
    /// Neighbour pose embedding width.
    pub pose_embedding: usize,
    /// Pooling MLP width (the paper says 256, the published code 64).
    pub pooling: usize,
    /// Decoder LSTM hidden size.
    pub decoder_hidden: usize,
    /// Leaky ReLU slope.
    pub leaky_slope: f64,
    /// rho = bound * tanh(.).
    pub rho_bound: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            input_embedding: 16,
            encoder_hidden: 32,
            ego_embedding: 16,
            pose_embedding: 32,
            pooling: 64,
            decoder_hidden: 64,
            leaky_slope: 0.1,
            rho_bound: 0.4,
        }
    }
}

/// Which figure of the validation split picks the epoch a training run keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeepBy {
    /// The validation loss of the last phase (METHOD.md): the NLL plus the maneuver
    /// cross-entropy, so the variances count as much as the means.
    #[default]
    ValidationLoss,
    /// The RMSE of the mixture mean (the mean, for one mode) at the last future step: the
    /// figure the paper ranks the variants by.
    ValidationRmse,
}

impl KeepBy {
    /// Both rules.
    pub const ALL: [KeepBy; 2] = [KeepBy::ValidationLoss, KeepBy::ValidationRmse];

    /// How the command line spells it.
    pub fn cli_name(self) -> &'static str {
        match self {
            KeepBy::ValidationLoss => "validation-loss",
            KeepBy::ValidationRmse => "validation-rmse",
        }
    }
}

/// The training schedule (METHOD.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingConfig {
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Batch size.
    pub batch_size: usize,
    /// Gradient-norm clip.
    pub clip_norm: f64,
    /// Epochs of masked MSE.
    pub mse_epochs: usize,
    /// Epochs of masked NLL + maneuver cross-entropy.
    pub nll_epochs: usize,
    /// Seed of initialisation and shuffling.
    pub seed: u64,
    /// Anchors: minimum samples of a (location, acceleration) pair before falling back.
    pub anchor_min_samples: usize,
    /// Anchors: share of the endpoint-distance distribution kept (the middle).
    pub anchor_keep_fraction: f64,
    /// Train on at most this many samples per epoch (0 = all), drawn anew each epoch.
    pub max_samples_per_epoch: usize,
    /// The last this many epochs train at `learning_rate * decay_factor` (a step decay; 0, the
    /// method's schedule, keeps one rate throughout).
    pub decay_epochs: usize,
    /// The factor of the learning rate in the last `decay_epochs` epochs.
    pub decay_factor: f64,
    /// Which validation figure picks the kept epoch.
    pub keep_by: KeepBy,
    /// Validation samples (evenly spaced; 0 = all) of the RMSE reported with every epoch.
    pub validation_rmse_samples: usize,
}

impl TrainingConfig {
    /// The learning rate of epoch `e` (0-based).
    pub fn learning_rate_of(&self, e: usize) -> f64 {
        let total = self.mse_epochs + self.nll_epochs;
        if e + self.decay_epochs >= total {
            self.learning_rate * self.decay_factor
        } else {
            self.learning_rate
        }
    }
}

impl Default for TrainingConfig {
    fn default() -> Self {
        TrainingConfig {
            learning_rate: 1e-3,
            batch_size: 128,
            clip_norm: 10.0,
            mse_epochs: 5,
            nll_epochs: 3,
            seed: 1,
            anchor_min_samples: 20,
            anchor_keep_fraction: 0.8,
            max_samples_per_epoch: 0,
            decay_epochs: 0,
            decay_factor: 0.1,
            keep_by: KeepBy::ValidationLoss,
            validation_rmse_samples: 10_000,
        }
    }
}

/// Everything a model directory's config.json holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictorConfig {
    /// The variant.
    pub variant: Variant,
    /// The RounD location the model was trained at: its site's zones define the maneuvers,
    /// so it predicts recordings of that location only. Models from before this field were
    /// all trained at Neuweiler (0).
    #[serde(default)]
    pub location_id: u32,
    /// The method's sample conventions.
    #[serde(default)]
    pub method: MethodConfig,
    /// Layer sizes.
    #[serde(default)]
    pub model: ModelConfig,
    /// Training schedule.
    #[serde(default)]
    pub training: TrainingConfig,
}

impl PredictorConfig {
    /// The default configuration of a variant.
    pub fn new(variant: Variant) -> PredictorConfig {
        PredictorConfig {
            variant,
            location_id: 0,
            method: MethodConfig::default(),
            model: ModelConfig::default(),
            training: TrainingConfig::default(),
        }
    }

    /// Number of modes: 24 with maneuvers, 1 without.
    pub fn num_modes(&self) -> usize {
        if self.variant.uses_maneuvers() {
            self.method.num_locations * self.method.num_acceleration_classes
        } else {
            1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_decay_epochs_train_at_the_lower_rate() {
        let training = TrainingConfig {
            mse_epochs: 2,
            nll_epochs: 3,
            decay_epochs: 2,
            decay_factor: 0.1,
            ..TrainingConfig::default()
        };
        let rates: Vec<f64> = (0..5).map(|e| training.learning_rate_of(e)).collect();
        assert_eq!(rates, [1e-3, 1e-3, 1e-3, 1e-3 * 0.1, 1e-3 * 0.1]);
        let method = TrainingConfig::default();
        assert!((0..8).all(|e| method.learning_rate_of(e) == method.learning_rate));
    }
}
