//! Which models a command runs: `--model` or the shipped default, their names in the
//! recordings, and loading several to be replayed together.

use std::path::PathBuf;

use anyhow::Context;

use roundview::model::Predictor;
use roundview::replay::{MAX_MODELS, ReplayModel};

/// The shipped default model (embedded in the binary, written out on first use).
pub fn default_model() -> anyhow::Result<PathBuf> {
    roundview::shipped::default_model().context("failed to provide the shipped model")
}

/// `--model`, or the shipped default model.
pub fn model_or_default(model: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    match model {
        Some(dir) => Ok(dir.clone()),
        None => default_model(),
    }
}

/// The name of each model directory among `dirs`: its last component, or as many of its
/// last components as tell it from the others (`runs/a/3d-a`, `runs/b/3d-a`: `a/3d-a`,
/// `b/3d-a`), `/` written `_` for an entity path.
pub fn model_names(dirs: &[PathBuf]) -> Vec<String> {
    let parts: Vec<Vec<String>> = dirs
        .iter()
        .map(|d| {
            d.components()
                .rev()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .filter(|c| c != "." && c != "/")
                .collect()
        })
        .collect();
    let name = |p: &Vec<String>, depth: usize| {
        let mut taken: Vec<&str> = p.iter().take(depth).map(String::as_str).collect();
        taken.reverse();
        taken.join("_")
    };
    let deepest = parts.iter().map(Vec::len).max().unwrap_or(1).max(1);
    for depth in 1..=deepest {
        let names: Vec<String> = parts.iter().map(|p| name(p, depth)).collect();
        let distinct: std::collections::HashSet<&String> = names.iter().collect();
        if distinct.len() == names.len() {
            return names;
        }
    }
    // The same directory twice: numbered.
    parts
        .iter()
        .enumerate()
        .map(|(k, p)| format!("{}-{}", name(p, 1), k + 1))
        .collect()
}

/// Loads the models `dirs` (the shipped default when none is given) and checks that they
/// can be replayed together: one location and one sample convention, naming the directory
/// that differs.
pub fn load_models(dirs: &[PathBuf]) -> anyhow::Result<(Vec<PathBuf>, Vec<Predictor>)> {
    let dirs = match dirs {
        [] => vec![default_model()?],
        _ => dirs.to_vec(),
    };
    if dirs.len() > MAX_MODELS {
        anyhow::bail!(
            "{} models given: a replay draws at most {MAX_MODELS} side by side",
            dirs.len()
        );
    }
    let predictors = dirs
        .iter()
        .map(|dir| {
            Predictor::load(dir)
                .with_context(|| format!("failed to load the model {}", dir.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    // The checks of the replay itself, naming each model by its directory.
    let shown: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    let named: Vec<ReplayModel> = shown
        .iter()
        .zip(&predictors)
        .map(|(name, predictor)| ReplayModel { name, predictor })
        .collect();
    roundview::replay::check_models(&named)?;
    Ok((dirs, predictors))
}
