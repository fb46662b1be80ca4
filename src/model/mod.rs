//! The predictor in candle (Hasan et al., 2021, METHOD.md): the network and its variants
//! (2D, 3D, 3D-M, 3D-A), the losses, training, the physics baselines, and `Predictor`, which
//! loads a model directory and predicts the 24-mode Gaussian mixture.

mod calibration;
mod config;
mod loss;
mod lstm;
mod net;
mod optim;
mod physics;
mod pooling;
mod predictor;
mod recurrence;
mod scratch;
mod train;

#[cfg(test)]
mod tests;

/// The f32 values of a custom operation's operand `what` (named in errors with the
/// operation `op`), which must be contiguous.
pub(crate) fn contiguous_f32<'a>(
    storage: &'a candle_core::CpuStorage,
    layout: &candle_core::Layout,
    op: &str,
    what: &str,
) -> candle_core::Result<&'a [f32]> {
    let candle_core::CpuStorage::F32(data) = storage else {
        candle_core::bail!("{op}: {what} must be f32");
    };
    match layout.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("{op}: {what} must be contiguous"),
    }
}

use std::path::PathBuf;

pub use calibration::{CALIBRATION_FILE, Objective, SigmaScale};
pub use config::{KeepBy, ModelConfig, PredictorConfig, TrainingConfig, Variant};
pub use loss::{cross_entropy, gaussian_nll, masked_mse, masked_nll};
pub use lstm::Lstm;
pub use net::{Decoded, Encoded, Net};
pub use optim::Adam;
pub use physics::{Baseline, baseline_future};
pub use predictor::{
    ANCHORS_FILE, COMMAND_FILE, CONFIG_FILE, Fnv, LossParts, METRICS_FILE, Phase, Prediction,
    Predictor, WEIGHTS_FILE,
};
pub use train::{
    CHECKPOINT_OPTIMIZER, CHECKPOINT_STATE, CHECKPOINT_WEIGHTS, EpochReport, Silent, TrainProgress,
    TrainState, evaluate_loss, final_step_rmse, train, train_step,
};

/// Errors of building, loading, training and running a predictor.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// A file could not be read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A model file is malformed or does not match the configuration.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A model file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::fsio::FsError,
    },
    /// A value could not be serialised to JSON.
    #[error("cannot serialise {what} to JSON")]
    Serialize {
        /// What.
        what: String,
        /// serde_json's error.
        #[source]
        source: serde_json::Error,
    },
    /// A configuration value is out of range.
    #[error("invalid training configuration: {0}")]
    Config(String),
    /// Something the model needs is missing.
    #[error("missing {0}")]
    Missing(String),
    /// Anchors of the wrong shape.
    #[error(transparent)]
    Anchors(#[from] crate::dataset::AnchorError),
    /// Not enough samples.
    #[error("no usable samples: {0}")]
    NoSamples(String),
    /// The loss became NaN or infinite.
    #[error("training diverged (non-finite loss) in epoch {epoch}, batch {batch}")]
    Diverged {
        /// Epoch.
        epoch: usize,
        /// Batch.
        batch: usize,
    },
}

/// `value` as pretty JSON with a final line break, or the error naming `what`.
pub(crate) fn pretty_json<T: serde::Serialize>(
    value: &T,
    what: &str,
) -> Result<String, ModelError> {
    serde_json::to_string_pretty(value)
        .map(|text| text + "\n")
        .map_err(|source| serialize_error(what, source))
}

/// `value` as compact JSON, or the error naming `what`.
pub(crate) fn compact_json<T: serde::Serialize>(
    value: &T,
    what: &str,
) -> Result<String, ModelError> {
    serde_json::to_string(value).map_err(|source| serialize_error(what, source))
}

fn serialize_error(what: &str, source: serde_json::Error) -> ModelError {
    ModelError::Serialize {
        what: what.to_string(),
        source,
    }
}

/// Writes `text` to `path` through a temporary file.
pub(crate) fn write_model_file(path: &std::path::Path, text: &str) -> Result<(), ModelError> {
    crate::fsio::write_atomically(path, text.as_bytes()).map_err(|source| ModelError::Write {
        path: path.to_path_buf(),
        source,
    })
}
