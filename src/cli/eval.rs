//! `roundview eval`: the paper's table for trained models and the physics baselines.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::inputs;
use roundview::dataset::{SampleSet, Split};
use roundview::metrics::{
    Figures, comparison_table, evaluate_baseline_per_sample, evaluate_model_per_sample,
    generalisation_table, paired_bootstrap, table,
};
use roundview::model::{Baseline, Predictor};
use roundview::round::RecordingIds;

/// Arguments of `roundview eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The dataset.
    #[command(flatten)]
    pub data: super::DataArg,
    /// Only these recordings: ids and ranges, e.g. `2-23` or `0,1,5-9`. A folder run uses
    /// the recordings at the models' location and says which it skipped.
    #[arg(long)]
    pub recordings: Option<RecordingIds>,
    /// Model directories (comma-separated), e.g. assets/models/2d,assets/models/3d-a.
    #[arg(long, value_delimiter = ',', required = true)]
    pub models: Vec<PathBuf>,
    /// Which split to evaluate on.
    #[arg(long, value_enum, default_value = "test")]
    pub split: SplitArg,
    /// Evaluate at most this many samples of the split, evenly spaced (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_samples: usize,
    /// The figures as JSON.
    #[command(flatten)]
    pub json: super::JsonArg,
    /// Two diagnostic rows per model with maneuvers: the mixture mean with the true
    /// acceleration class (name + `a`) and with the true location (name + `l`) in place of
    /// that head's probabilities.
    #[arg(long)]
    pub heads: bool,
    /// Compare two rows of the table (e.g. `3D-A-W,3D`; repeatable): their plain RMSE at
    /// 1..4 s, the difference and its 95 % interval from a paired bootstrap over tracks.
    #[arg(long, value_name = "A,B")]
    pub compare: Vec<String>,
    /// Resamples of that bootstrap.
    #[arg(long, default_value_t = 1000)]
    pub resamples: usize,
    /// Site file for the models' location (default: the embedded site of the location).
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Evaluate the models without their calibration (calibration.json, from `roundview
    /// calibrate`): the deviations as the networks give them.
    #[arg(long)]
    pub no_calibration: bool,
    /// An out-of-distribution dataset (e.g. from tools/make_ood_sets.sh): every sample of it
    /// is evaluated with the same models (at most --max-samples, evenly spaced), and its
    /// figures are reported beside those of DATA's split, with the gap between them. The
    /// JSON then holds both tables.
    #[arg(long, value_name = "DIR")]
    pub ood_data: Option<PathBuf>,
}

/// The figures of both sets, as `--json` writes them with `--ood-data`.
#[derive(Debug, serde::Serialize)]
struct Generalisation<'a> {
    in_distribution: &'a [Figures],
    out_of_distribution: &'a [Figures],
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
    let chosen = inputs::chosen_site(args.site.as_deref())?;
    let predictors = args
        .models
        .iter()
        .map(|dir| {
            Predictor::load(dir)
                .with_context(|| format!("failed to load the model {}", dir.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let predictors: Vec<Predictor> = predictors
        .into_iter()
        .map(|mut p| {
            if args.no_calibration {
                p.calibration = None;
            }
            p
        })
        .collect();
    let method = &predictors[0].config.method;
    let location = predictors[0].config.location_id;
    if let Some((dir, other)) = args
        .models
        .iter()
        .zip(&predictors)
        .find(|(_, p)| p.config.location_id != location)
    {
        anyhow::bail!(
            "the model {} is for {}, but {} is for {}: evaluate models of one location together",
            dir.display(),
            roundview::round::location_label(other.config.location_id),
            args.models[0].display(),
            roundview::round::location_label(location)
        );
    }
    let site = inputs::site_of_location(location, chosen.as_ref())?;
    let set = args.data.samples_at(
        args.recordings.as_ref(),
        location,
        "the models are for another location",
        &site,
        method,
    )?;
    let split = match args.split {
        SplitArg::Train => Some(Split::Train),
        SplitArg::Validation => Some(Split::Validation),
        SplitArg::Test => Some(Split::Test),
        SplitArg::All => None,
    };
    let indices = roundview::dataset::evenly(
        split.map_or_else(|| (0..set.len()).collect(), |s| set.indices(s)),
        args.max_samples,
    );
    let split_name = split.map_or("all".to_string(), |s| format!("{s:?}").to_lowercase());
    if indices.is_empty() {
        anyhow::bail!("{}: no {split_name} samples", args.data.path().display());
    }
    let pairs = args
        .compare
        .iter()
        .map(|pair| match pair.split_once(',') {
            Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a.to_string(), b.to_string())),
            _ => Err(anyhow::anyhow!(
                "--compare {pair}: expected two row names separated by a comma, e.g. 3D-A-W,3D"
            )),
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    if !pairs.is_empty() && args.resamples == 0 {
        anyhow::bail!("--resamples 0: the bootstrap of --compare needs at least one resample");
    }
    // The out-of-distribution set is read before anything is evaluated, so that a bad folder
    // fails at once.
    let ood = match &args.ood_data {
        None => None,
        Some(ood_dir) => {
            let found = inputs::find(std::slice::from_ref(ood_dir), None)?;
            let recordings = inputs::at_location(
                found,
                location,
                "the models are for another location",
                false,
            )?;
            let ood_set = roundview::dataset::samples_of(&recordings, &site, method)
                .with_context(|| format!("failed to read samples from {}", ood_dir.display()))?;
            let ood_indices =
                roundview::dataset::evenly((0..ood_set.len()).collect(), args.max_samples);
            if ood_indices.is_empty() {
                anyhow::bail!("{}: no samples", ood_dir.display());
            }
            Some((ood_dir, ood_set, ood_indices))
        }
    };
    let options = Options {
        heads: args.heads,
        pairs: &pairs,
        resamples: args.resamples,
    };
    let (rows, comparisons) = evaluate_set(&predictors, &set, &indices, &options)?;
    let Some((ood_dir, ood_set, ood_indices)) = ood else {
        args.json.emit(&rows)?;
        if !args.json.text() {
            return Ok(());
        }
        return super::print(&format!(
            "{} {split_name} samples\n{}{comparisons}",
            indices.len(),
            table(&rows)
        ));
    };
    let (ood_rows, ood_comparisons) = evaluate_set(&predictors, &ood_set, &ood_indices, &options)?;
    args.json.emit(&Generalisation {
        in_distribution: &rows,
        out_of_distribution: &ood_rows,
    })?;
    if !args.json.text() {
        return Ok(());
    }
    super::print(&format!(
        "in distribution: {} {split_name} samples of {}\n{}{comparisons}\n\
         out of distribution: {} samples of {}\n{}{ood_comparisons}\n{}",
        indices.len(),
        args.data.path().display(),
        table(&rows),
        ood_indices.len(),
        ood_dir.display(),
        table(&ood_rows),
        generalisation_table(&rows, &ood_rows)
    ))
}

/// What every evaluated set shares: the diagnostic rows and the bootstrap comparisons.
struct Options<'a> {
    heads: bool,
    pairs: &'a [(String, String)],
    resamples: usize,
}

/// The table's rows for `indices` of `set` (the models, then CV and CTRV) and the text of the
/// paired bootstrap comparisons.
fn evaluate_set(
    predictors: &[Predictor],
    set: &SampleSet,
    indices: &[usize],
    options: &Options,
) -> anyhow::Result<(Vec<Figures>, String)> {
    let step_s = predictors[0].config.method.step_s();
    let mut evaluated = Vec::new();
    for predictor in predictors {
        evaluated.extend(evaluate_model_per_sample(
            predictor,
            set,
            indices,
            options.heads,
        )?);
    }
    for baseline in [Baseline::Cv, Baseline::Ctrv] {
        evaluated.push(evaluate_baseline_per_sample(set, indices, baseline, step_s));
    }
    let tracks: Vec<u64> = indices
        .iter()
        .map(|&i| {
            let meta = &set.meta[i];
            (u64::from(meta.recording_id) << 32) | u64::from(meta.track_id)
        })
        .collect();
    let distinct_tracks = tracks
        .iter()
        .collect::<std::collections::HashSet<_>>()
        .len();
    let mut comparisons = String::new();
    for (a, b) in options.pairs {
        let errors = |name: &str| {
            evaluated
                .iter()
                .find(|(figures, _)| figures.name == name)
                .map(|(_, errors)| errors)
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--compare: no row {name} in the table (rows: {})",
                        evaluated
                            .iter()
                            .map(|(f, _)| f.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })
        };
        let differences = paired_bootstrap(errors(a)?, errors(b)?, &tracks, options.resamples, 0);
        comparisons.push('\n');
        comparisons.push_str(&comparison_table(
            a,
            b,
            distinct_tracks,
            options.resamples,
            &differences,
        ));
    }
    Ok((
        evaluated.into_iter().map(|(figures, _)| figures).collect(),
        comparisons,
    ))
}
