//! Training (METHOD.md): Adam, gradient-norm clipping, a few epochs of masked MSE then masked
//! NLL plus the maneuver cross-entropy, teacher-forced on the true maneuvers; the epoch with
//! the best validation loss of the last phase is kept; a checkpoint after every epoch (the
//! weights, the optimizer's moments and the epochs so far) lets a run resume exactly.

use std::path::Path;
use std::time::Instant;

use rand::{SeedableRng, rngs::ChaCha8Rng, seq::SliceRandom};
use serde::{Deserialize, Serialize};

use super::ModelError;
use super::config::KeepBy;
use super::optim::Adam;
use super::predictor::{LossParts, Phase, Predictor};
use crate::dataset::{SampleSet, Split, make_batch};

/// File of the latest checkpoint's weights.
pub const CHECKPOINT_WEIGHTS: &str = "checkpoint.safetensors";
/// File of the latest checkpoint's state.
pub const CHECKPOINT_STATE: &str = "checkpoint.json";
/// File of the latest checkpoint's optimizer moments.
pub const CHECKPOINT_OPTIMIZER: &str = "checkpoint_optimizer.safetensors";

/// What one epoch did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochReport {
    /// Epoch number from 1.
    pub epoch: usize,
    /// Its loss.
    pub phase: Phase,
    /// Mean training loss.
    pub train_loss: f64,
    /// Mean validation loss.
    pub validation_loss: f64,
    /// Training samples per second.
    pub samples_per_s: f64,
    /// RMSE of the mixture mean at the last future step on the validation split, in m
    /// (absent in checkpoints written before it was measured).
    #[serde(default)]
    pub validation_rmse_m: Option<f64>,
}

impl EpochReport {
    /// The figure that decides whether this epoch is kept (lower is better).
    fn score(&self, keep_by: KeepBy) -> Option<f64> {
        match keep_by {
            KeepBy::ValidationLoss => Some(self.validation_loss),
            KeepBy::ValidationRmse => self.validation_rmse_m,
        }
    }
}

/// The state saved with a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs done.
    pub epochs: Vec<EpochReport>,
    /// The kept epoch and its validation loss.
    pub best: Option<(usize, f64)>,
    /// Optimizer steps taken (0 in checkpoints written before the optimizer's moments were).
    #[serde(default)]
    pub optimizer_steps: usize,
}

/// Progress of a training run, reported by the library and shown by the CLI.
pub trait TrainProgress {
    /// A batch is done.
    fn batch(
        &mut self,
        epoch: usize,
        phase: Phase,
        done: usize,
        total: usize,
        loss: f64,
        samples_per_s: f64,
    );
    /// An epoch is done.
    fn epoch(&mut self, report: &EpochReport, kept: bool);
    /// Something the user should know about the run.
    fn note(&mut self, _message: &str) {}
}

/// A progress sink that ignores everything.
pub struct Silent;

impl TrainProgress for Silent {
    fn batch(&mut self, _: usize, _: Phase, _: usize, _: usize, _: f64, _: f64) {}
    fn epoch(&mut self, _: &EpochReport, _: bool) {}
}

/// The phase of epoch `e` (0-based).
fn phase_of(predictor: &Predictor, e: usize) -> Phase {
    if e < predictor.config.training.mse_epochs {
        Phase::Mse
    } else {
        Phase::Nll
    }
}

/// Mean loss over `indices` in evaluation mode.
pub fn evaluate_loss(
    predictor: &Predictor,
    set: &SampleSet,
    indices: &[usize],
    phase: Phase,
) -> Result<(f64, LossParts), ModelError> {
    let batch_size = predictor.config.training.batch_size.max(1);
    let (mut total, mut parts, mut count) = (0.0, LossParts::default(), 0usize);
    for chunk in indices.chunks(batch_size) {
        let batch = make_batch(set, chunk, predictor.device())?;
        let (loss, p) = predictor.loss(&batch, phase, false)?;
        let n = chunk.len() as f64;
        total += f64::from(loss.to_scalar::<f32>()?) * n;
        parts.trajectory += p.trajectory * n;
        parts.maneuver += p.maneuver * n;
        count += chunk.len();
    }
    let n = count.max(1) as f64;
    Ok((
        total / n,
        LossParts {
            trajectory: parts.trajectory / n,
            maneuver: parts.maneuver / n,
        },
    ))
}

/// The plain RMSE of the mixture mean (the mean, for one mode) at the last future step over
/// the samples `indices` whose last step is known, in m.
pub fn final_step_rmse(
    predictor: &Predictor,
    set: &SampleSet,
    indices: &[usize],
) -> Result<f64, ModelError> {
    let f = set.future_steps;
    let last = f - 1;
    let (mut sum, mut count) = (0.0f64, 0usize);
    for chunk in indices.chunks(predictor.config.training.batch_size.max(1)) {
        let batch = make_batch(set, chunk, predictor.device())?;
        let prediction = predictor.predict(&batch)?;
        for (b, &i) in chunk.iter().enumerate() {
            if set.future_mask[i * f + last] == 0.0 {
                continue;
            }
            let mean = prediction.mixture_mean(b)[last];
            let truth = &set.future[(i * f + last) * 3..][..2];
            let (dx, dy) = (f64::from(mean[0] - truth[0]), f64::from(mean[1] - truth[1]));
            sum += dx * dx + dy * dy;
            count += 1;
        }
    }
    Ok((sum / count.max(1) as f64).sqrt())
}

/// One optimisation step on a batch; returns the loss.
pub fn train_step(
    predictor: &Predictor,
    optimizer: &mut Adam,
    batch: &crate::dataset::Batch,
    phase: Phase,
) -> Result<f64, ModelError> {
    let (loss, _) = predictor.loss(batch, phase, true)?;
    let mut grads = loss.backward()?;
    // Clip the global gradient norm.
    let variables = predictor.variables();
    let mut norm_sq = 0.0f64;
    for var in &variables {
        if let Some(g) = grads.get(var.as_tensor()) {
            norm_sq += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
        }
    }
    let clip = predictor.config.training.clip_norm;
    let norm = norm_sq.sqrt();
    if norm > clip && norm.is_finite() {
        let scale = clip / norm;
        for var in &variables {
            if let Some(g) = grads.get(var.as_tensor()) {
                let scaled = (g * scale)?;
                grads.insert(var.as_tensor(), scaled);
            }
        }
    }
    optimizer.step(&grads)?;
    Ok(f64::from(loss.to_scalar::<f32>()?))
}

/// Trains `predictor` on the train split of `set`, validating on its validation split, and
/// writes the kept weights and checkpoints into `dir`.
pub fn train(
    predictor: &mut Predictor,
    set: &SampleSet,
    dir: &Path,
    resume: bool,
    progress: &mut dyn TrainProgress,
) -> Result<TrainState, ModelError> {
    let cfg = predictor.config.training.clone();
    if !(cfg.decay_factor.is_finite() && cfg.decay_factor > 0.0 && cfg.decay_factor <= 1.0) {
        return Err(ModelError::Config(format!(
            "decay_factor must lie in (0, 1], found {}",
            cfg.decay_factor
        )));
    }
    let train_indices = set.indices(Split::Train);
    let validation = set.indices(Split::Validation);
    if train_indices.is_empty() || validation.is_empty() {
        return Err(ModelError::NoSamples(format!(
            "{} training and {} validation samples: need both (more or longer recordings)",
            train_indices.len(),
            validation.len()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut state = TrainState {
        epochs: Vec::new(),
        best: None,
        optimizer_steps: 0,
    };
    let mut optimizer = Adam::new(predictor.named_variables(), cfg.learning_rate)?;
    if resume && dir.join(CHECKPOINT_STATE).is_file() {
        let text = std::fs::read_to_string(dir.join(CHECKPOINT_STATE)).map_err(|source| {
            ModelError::Io {
                path: dir.join(CHECKPOINT_STATE),
                source,
            }
        })?;
        state = serde_json::from_str(&text).map_err(|e| ModelError::Invalid {
            path: dir.join(CHECKPOINT_STATE),
            message: e.to_string(),
        })?;
        predictor.load_weights(&dir.join(CHECKPOINT_WEIGHTS))?;
        let moments = dir.join(CHECKPOINT_OPTIMIZER);
        if moments.is_file() && state.optimizer_steps > 0 {
            optimizer.load(&moments, state.optimizer_steps)?;
        } else if !state.epochs.is_empty() {
            progress.note(&format!(
                "{} holds no optimizer moments (an older checkpoint): Adam starts afresh \
                 from the checkpoint's weights",
                dir.display()
            ));
        }
    }
    let total_epochs = cfg.mse_epochs + cfg.nll_epochs;
    let final_phase = if cfg.nll_epochs > 0 {
        Phase::Nll
    } else {
        Phase::Mse
    };
    let weights = dir.join(super::predictor::WEIGHTS_FILE);
    let rmse_samples = crate::dataset::evenly(validation.clone(), cfg.validation_rmse_samples);
    for e in state.epochs.len()..total_epochs {
        let phase = phase_of(predictor, e);
        optimizer.set_learning_rate(cfg.learning_rate_of(e));
        let mut order = train_indices.clone();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            cfg.seed.wrapping_add(e as u64),
        ));
        if cfg.max_samples_per_epoch > 0 {
            order.truncate(cfg.max_samples_per_epoch);
        }
        let started = Instant::now();
        let (mut sum, mut seen) = (0.0, 0usize);
        let batches = order.len().div_ceil(cfg.batch_size.max(1));
        for (i, chunk) in order.chunks(cfg.batch_size.max(1)).enumerate() {
            let batch = make_batch(set, chunk, predictor.device())?;
            let loss = train_step(predictor, &mut optimizer, &batch, phase)?;
            if !loss.is_finite() {
                return Err(ModelError::Diverged {
                    epoch: e + 1,
                    batch: i + 1,
                });
            }
            sum += loss * chunk.len() as f64;
            seen += chunk.len();
            progress.batch(
                e + 1,
                phase,
                i + 1,
                batches,
                sum / seen as f64,
                seen as f64 / started.elapsed().as_secs_f64(),
            );
        }
        let samples_per_s = seen as f64 / started.elapsed().as_secs_f64();
        let (validation_loss, _) = evaluate_loss(predictor, set, &validation, phase)?;
        let report = EpochReport {
            epoch: e + 1,
            phase,
            train_loss: sum / seen.max(1) as f64,
            validation_loss,
            samples_per_s,
            validation_rmse_m: Some(final_step_rmse(predictor, set, &rmse_samples)?),
        };
        // The best earlier epoch of the last phase by the configured figure (an epoch of the
        // other phase, as when a resumed run lengthens the schedule, does not count).
        let best_so_far = state
            .epochs
            .iter()
            .filter(|r| r.phase == final_phase)
            .filter_map(|r| r.score(cfg.keep_by))
            .min_by(f64::total_cmp);
        let score = report.score(cfg.keep_by).unwrap_or(f64::INFINITY);
        let kept = phase == final_phase && best_so_far.is_none_or(|best| score < best);
        if kept {
            state.best = Some((e + 1, score));
            predictor.save_weights(&weights)?;
        }
        state.epochs.push(report.clone());
        state.optimizer_steps = optimizer.steps();
        predictor.save_weights(&dir.join(CHECKPOINT_WEIGHTS))?;
        optimizer.save(&dir.join(CHECKPOINT_OPTIMIZER))?;
        let text = super::pretty_json(&state, "the training state")?;
        super::write_model_file(&dir.join(CHECKPOINT_STATE), text.trim_end())?;
        progress.epoch(&report, kept);
    }
    if weights.is_file() {
        predictor.load_weights(&weights)?;
    }
    Ok(state)
}
