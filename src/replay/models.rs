//! The models of a replay: what a model is to a replay (its predictor and its name), which
//! models can be replayed together, and the recording id made from them.

use super::{ReplayError, ReplayOptions};
use crate::model::Predictor;

/// The recording id of a replay: made from the input recording, the models and the
/// options, so that two replays opened together never merge (`replay-02-3d-a-<hash>`), and
/// the same replay always gets the same one.
pub(super) fn recording_id(
    meta: &crate::round::RecordingMeta,
    models: &[ReplayModel],
    options: &ReplayOptions,
    frames: (u32, u32),
) -> Result<String, ReplayError> {
    let mut hash = crate::model::Fnv::default();
    let fields = crate::round::recording_meta_fields(meta);
    for (name, value) in &fields {
        hash.write(name.as_bytes());
        hash.write(value.as_bytes());
    }
    for model in models {
        hash.write(&model.predictor.fingerprint()?.to_le_bytes());
        if models.len() > 1 {
            hash.write(model.name.as_bytes());
        }
    }
    hash.write(
        format!(
            "{frames:?} {:?} {} {} {}",
            options.tracks,
            options.modes,
            options.rate_frames,
            options.baseline.name()
        )
        .as_bytes(),
    );
    let variants: Vec<String> = models
        .iter()
        .map(|m| m.predictor.config.variant.name().to_lowercase())
        .collect();
    Ok(format!(
        "replay-{:02}-{}-{:016x}",
        meta.recording_id,
        variants.join("+"),
        hash.0
    ))
}

/// The most models one replay draws side by side.
pub const MAX_MODELS: usize = 4;

/// A model a replay draws: its predictor and its name (its entity tree
/// `world/predictions/<name>`, its view, and beside other models its figure rows).
#[derive(Clone, Copy)]
pub struct ReplayModel<'a> {
    /// The name (the model directory's name, as the command line gives it).
    pub name: &'a str,
    /// The predictor.
    pub predictor: &'a Predictor,
}

/// Checks that `models` can be replayed together: one to [`MAX_MODELS`], distinct names,
/// one location and one sample convention (the samples are made once for all).
pub fn check_models(models: &[ReplayModel]) -> Result<(), ReplayError> {
    let Some(first) = models.first() else {
        return Err(ReplayError::Options("a replay needs a model".to_string()));
    };
    if models.len() > MAX_MODELS {
        return Err(ReplayError::Options(format!(
            "{} models given: a replay draws at most {MAX_MODELS} side by side",
            models.len()
        )));
    }
    for (k, model) in models.iter().enumerate().skip(1) {
        if models[..k].iter().any(|m| m.name == model.name) {
            return Err(ReplayError::Options(format!(
                "two models are named {}: give models with distinct directory names",
                model.name
            )));
        }
        let (a, b) = (&first.predictor.config, &model.predictor.config);
        if a.location_id != b.location_id {
            return Err(ReplayError::Options(format!(
                "the model {} is for {}, but {} is for {}: replay models of one location together",
                model.name,
                crate::round::location_label(b.location_id),
                first.name,
                crate::round::location_label(a.location_id)
            )));
        }
        if a.method != b.method {
            return Err(ReplayError::Options(format!(
                "the model {} makes its samples with other conventions than {} (method: {}): replay models of one method together",
                model.name,
                first.name,
                crate::config::differences(&a.method, &b.method).join(", ")
            )));
        }
    }
    Ok(())
}
