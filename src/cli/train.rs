//! `roundview train`: train a variant on a dataset and write a model directory.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::inputs;
use roundview::dataset::{Split, compute_anchors, evenly};
use roundview::metrics::{evaluate_model, table};
use roundview::model::{
    CHECKPOINT_STATE, COMMAND_FILE, EpochReport, KeepBy, METRICS_FILE, Phase, Predictor,
    PredictorConfig, TrainProgress, Variant, WEIGHTS_FILE, train,
};
use roundview::round::RecordingIds;

/// Arguments of `roundview train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The dataset.
    #[command(flatten)]
    pub data: super::DataArg,
    /// Only these recordings: ids and ranges, e.g. `2-23` or `0,1,5-9`.
    #[arg(long)]
    pub recordings: Option<RecordingIds>,
    /// Train at this location: a folder run uses its recordings only and says which it
    /// skipped (default: the site's location, Neuweiler's 0 for the embedded site).
    #[arg(long)]
    pub location: Option<u32>,
    /// The variant to train.
    #[arg(long, value_parser = super::choice(&Variant::ALL, Variant::cli_name), default_value = "3d-a")]
    pub variant: Variant,
    /// The model directory to write.
    #[arg(long = "output", short, alias = "out")]
    pub out: PathBuf,
    /// A configuration (JSON, the fields of config.json) to start from.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Epochs of MSE (overrides the configuration).
    #[arg(long)]
    pub mse_epochs: Option<usize>,
    /// Epochs of NLL (overrides the configuration).
    #[arg(long)]
    pub nll_epochs: Option<usize>,
    /// Train on at most this many samples per epoch, drawn anew each epoch.
    #[arg(long)]
    pub max_samples_per_epoch: Option<usize>,
    /// Adam's learning rate (overrides the configuration).
    #[arg(long)]
    pub learning_rate: Option<f64>,
    /// Train the last this many epochs at the learning rate times `decay_factor` of the
    /// configuration, 0.1 unless set (overrides the configuration).
    #[arg(long)]
    pub decay_epochs: Option<usize>,
    /// Which validation figure picks the kept epoch (overrides the configuration; the
    /// method's is the validation loss).
    #[arg(long, value_parser = super::choice(&KeepBy::ALL, KeepBy::cli_name))]
    pub keep_by: Option<KeepBy>,
    /// Seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue from the directory's checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Start from the weights of this trained model directory instead of a random
    /// initialisation (a warm start, e.g. on a regenerated training set); the schedule counts
    /// from its first epoch. Its variant, sample conventions and layer sizes must match.
    #[arg(long, conflicts_with = "resume")]
    pub init_from: Option<PathBuf>,
    /// Evaluate the trained model on at most this many test samples, evenly spaced (0: all).
    #[arg(long, default_value_t = 20000)]
    pub eval_samples: usize,
    /// Site file for the location (default: the embedded site of the location).
    #[arg(long)]
    pub site: Option<PathBuf>,
}

struct Bar(Option<indicatif::ProgressBar>);

impl TrainProgress for Bar {
    fn batch(
        &mut self,
        epoch: usize,
        phase: Phase,
        done: usize,
        total: usize,
        loss: f64,
        samples_per_s: f64,
    ) {
        if let Some(bar) = &self.0 {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(format!(
                "epoch {epoch} ({phase:?}) loss {loss:.3}, {samples_per_s:.0} samples/s"
            ));
        }
    }

    fn note(&mut self, message: &str) {
        super::say(&self.0, message);
    }

    fn epoch(&mut self, report: &EpochReport, kept: bool) {
        let line = format!(
            "epoch {} ({:?}): train {:.4}, validation {:.4} (RMSE at the horizon {:.2} m), \
             {:.0} samples/s{}",
            report.epoch,
            report.phase,
            report.train_loss,
            report.validation_loss,
            report.validation_rmse_m.unwrap_or(f64::NAN),
            report.samples_per_s,
            if kept { "  (kept)" } else { "" }
        );
        super::say(&self.0, &line);
    }
}

/// Runs `roundview train`.
pub fn run(args: TrainArgs, progress: bool) -> anyhow::Result<()> {
    // The training step allocates and frees tensors of several MB: keep the freed pages.
    roundview::process::keep_freed_pages();
    let (location, site) = inputs::location_and_site(args.location, args.site.as_deref())?;
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("failed to read {}", path.display()))?;
            let mut c: PredictorConfig = serde_json::from_str(&text)
                .with_context(|| format!("failed to parse {}", path.display()))?;
            c.variant = args.variant;
            c
        }
        None => PredictorConfig::new(args.variant),
    };
    if let Some(n) = args.mse_epochs {
        config.training.mse_epochs = n;
    }
    if let Some(n) = args.nll_epochs {
        config.training.nll_epochs = n;
    }
    if let Some(n) = args.max_samples_per_epoch {
        config.training.max_samples_per_epoch = n;
    }
    if let Some(rate) = args.learning_rate {
        config.training.learning_rate = rate;
    }
    if let Some(n) = args.decay_epochs {
        config.training.decay_epochs = n;
    }
    if let Some(keep_by) = args.keep_by {
        config.training.keep_by = keep_by;
    }
    if let Some(seed) = args.seed {
        config.training.seed = seed;
    }
    config.location_id = location;
    let set = args.data.samples_at(
        args.recordings.as_ref(),
        location,
        "a model learns the maneuvers of one site (--location chooses it)",
        &site,
        &config.method,
    )?;
    let (train_n, validation_n, test_n) = (
        set.indices(Split::Train).len(),
        set.indices(Split::Validation).len(),
        set.indices(Split::Test).len(),
    );
    eprintln!(
        "{} samples: {train_n} train, {validation_n} validation, {test_n} test",
        set.len()
    );
    let anchors = if config.variant.uses_anchors() {
        Some(
            compute_anchors(
                &set,
                &set.indices(Split::Train),
                config.method.num_locations,
                config.method.num_acceleration_classes,
                config.training.anchor_min_samples,
                config.training.anchor_keep_fraction,
            )
            .context("failed to compute the anchors")?,
        )
    } else {
        None
    };
    let mut predictor = Predictor::new(config, anchors).context("failed to build the model")?;
    if let Some(dir) = &args.init_from {
        start_from(&mut predictor, dir)?;
    }
    let resumed = args.resume && args.out.join(CHECKPOINT_STATE).is_file();
    let bar = super::progress_bar(progress, "training");
    let state = train(
        &mut predictor,
        &set,
        &args.out,
        args.resume,
        &mut Bar(bar.clone()),
    )
    .context("training failed")?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    predictor
        .save(&args.out)
        .context("failed to save the model")?;
    let test = evenly(set.indices(Split::Test), args.eval_samples);
    let figures =
        evaluate_model(&predictor, &set, &test, false).context("failed to evaluate the model")?;
    let metrics = serde_json::json!({
        "test_samples": test_n,
        "evaluated_test_samples": test.len(),
        "train_samples": train_n,
        "validation_samples": validation_n,
        "best_epoch": state.best.map(|b| b.0),
        "epochs": state.epochs,
        "figures": figures,
    });
    roundview::fsio::write_atomically(
        &args.out.join(METRICS_FILE),
        (serde_json::to_string_pretty(&metrics)? + "\n").as_bytes(),
    )?;
    // A resumed or warm-started run adds its command to those that made the checkpoint it
    // continued or the model it started from.
    let command: Vec<String> = std::env::args().collect();
    let earlier = match &args.init_from {
        Some(dir) => Some(dir.as_path()),
        None => resumed.then_some(args.out.as_path()),
    };
    let mut commands = earlier
        .and_then(|dir| std::fs::read_to_string(dir.join(COMMAND_FILE)).ok())
        .map(|commands| super::calibrate::without_calibration(&commands))
        .unwrap_or_default();
    commands.push_str(&(command.join(" ") + "\n"));
    roundview::fsio::write_atomically(&args.out.join(COMMAND_FILE), commands.as_bytes())?;
    super::print(&format!(
        "trained {} ({} parameters), kept epoch {:?}\n{}",
        predictor.config.variant.name(),
        predictor.num_parameters(),
        state.best.map(|b| b.0),
        table(&figures)
    ))
}

/// Loads the weights of the trained model in `dir` into `predictor` (a warm start), after
/// checking that the two are the same network.
fn start_from(predictor: &mut Predictor, dir: &std::path::Path) -> anyhow::Result<()> {
    let source = Predictor::load(dir)
        .with_context(|| format!("failed to load the model to start from, {}", dir.display()))?;
    let (from, to) = (&source.config, &predictor.config);
    if from.variant != to.variant || from.model != to.model || from.method != to.method {
        anyhow::bail!(
            "{}: a {} model{} cannot start the training of a {} model",
            dir.display(),
            from.variant.name(),
            if from.variant == to.variant {
                " with other layer sizes or sample conventions"
            } else {
                ""
            },
            to.variant.name()
        );
    }
    predictor
        .load_weights(&dir.join(WEIGHTS_FILE))
        .with_context(|| format!("failed to load the weights of {}", dir.display()))
}
