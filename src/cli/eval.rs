//! `roundview eval`: the paper's table for trained models and the physics baselines.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::dataset::{Split, samples_of};
use crate::metrics::{evaluate_baseline, evaluate_model, table};
use crate::model::{Baseline, Predictor};

/// Arguments of `roundview eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A dataset folder (or one recording).
    #[arg(long)]
    pub data: PathBuf,
    /// Only these recordings (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub recordings: Option<Vec<u32>>,
    /// Model directories (comma-separated), e.g. assets/models/2d,assets/models/3d-a.
    #[arg(long, value_delimiter = ',', required = true)]
    pub models: Vec<PathBuf>,
    /// Which split to evaluate on.
    #[arg(long, value_enum, default_value = "test")]
    pub split: SplitArg,
    /// Evaluate at most this many samples of the split, evenly spaced (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_samples: usize,
    /// Also write the figures as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Two diagnostic rows per model with maneuvers: the mixture mean with the true
    /// acceleration class (name + `a`) and with the true location (name + `l`) in place of
    /// that head's probabilities.
    #[arg(long)]
    pub heads: bool,
    /// Site file (default: the embedded Neuweiler site).
    #[arg(long)]
    pub site: Option<PathBuf>,
}

/// A split on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum SplitArg {
    /// Training split.
    Train,
    /// Validation split.
    Validation,
    /// Test split.
    Test,
    /// Every sample (the figures `roundview triage` reports for the same recordings).
    All,
}

/// Runs `roundview eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let site = super::load_site(args.site.as_deref())?;
    let predictors = args
        .models
        .iter()
        .map(|dir| {
            Predictor::load(dir)
                .with_context(|| format!("failed to load the model {}", dir.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let method = &predictors[0].config.method;
    let set = samples_of(&args.data, args.recordings.as_deref(), &site, method)
        .with_context(|| format!("failed to read samples from {}", args.data.display()))?;
    let split = match args.split {
        SplitArg::Train => Some(Split::Train),
        SplitArg::Validation => Some(Split::Validation),
        SplitArg::Test => Some(Split::Test),
        SplitArg::All => None,
    };
    let indices = crate::dataset::evenly(
        split.map_or_else(|| (0..set.len()).collect(), |s| set.indices(s)),
        args.max_samples,
    );
    let split_name = split.map_or("all".to_string(), |s| format!("{s:?}"));
    if indices.is_empty() {
        anyhow::bail!("{}: no {split_name} samples", args.data.display());
    }
    let step_s = method.downsample as f64 / 25.0;
    let mut rows = Vec::new();
    for predictor in &predictors {
        rows.extend(evaluate_model(
            predictor, &set, &indices, step_s, args.heads,
        )?);
    }
    for baseline in [Baseline::Cv, Baseline::Ctrv] {
        rows.push(evaluate_baseline(&set, &indices, baseline, step_s));
    }
    if let Some(path) = &args.json {
        let json = serde_json::to_string_pretty(&rows)? + "\n";
        crate::round::write_atomically(path, json.as_bytes())
            .context("failed to write the JSON figures")?;
    }
    super::print(&format!(
        "{} {split_name} samples\n{}",
        indices.len(),
        table(&rows)
    ))
}
