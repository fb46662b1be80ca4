//! `roundview calibrate`: fits a model's deviation scale per future step on a dataset's
//! validation split, writes it into the model directory (`calibration.json`, applied by
//! every command that loads the model), and reports the NLL and the coverage of the
//! validation and test splits with and without it.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};

use super::inputs;
use roundview::dataset::Split;
use roundview::metrics::{Figures, ScaleFit, evaluate_model, mode_terms, radii_sq, truth_of};
use roundview::model::{CALIBRATION_FILE, COMMAND_FILE, Objective, Predictor, SigmaScale};
use roundview::round::RecordingIds;

/// Arguments of `roundview calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// The dataset.
    #[command(flatten)]
    pub data: super::DataArg,
    /// The model directory (its calibration.json is written there).
    #[arg(long, value_name = "DIR")]
    pub model: PathBuf,
    /// Only these recordings: ids and ranges, e.g. `2-23`.
    #[arg(long)]
    pub recordings: Option<RecordingIds>,
    /// Fit on at most this many validation samples, evenly spaced (0: all); the test
    /// figures use as many.
    #[arg(long, default_value_t = 20000)]
    pub max_samples: usize,
    /// What the scales are fitted for: the mixture's likelihood (lowest NLL), or the
    /// coverage of the most probable mode's 2-sigma ellipse (86.5 % of the truths inside at
    /// every step, as a Gaussian's).
    #[arg(long, value_enum, default_value_t = Fit::Likelihood)]
    pub fit: Fit,
    /// Report without writing calibration.json.
    #[arg(long)]
    pub dry_run: bool,
    /// Site file for the model's location (default: the embedded site of the location).
    #[arg(long)]
    pub site: Option<PathBuf>,
}

/// `--fit`: what the calibration's scales are chosen for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Fit {
    /// The lowest NLL of the mixture on the validation split.
    Likelihood,
    /// The most probable mode's 2-sigma ellipse holds 86.5 % of the validation truths at
    /// every step.
    Coverage,
}

impl From<Fit> for Objective {
    fn from(fit: Fit) -> Objective {
        match fit {
            Fit::Likelihood => Objective::Likelihood,
            Fit::Coverage => Objective::Coverage,
        }
    }
}

fn row(out: &mut String, split: &str, which: &str, f: &Figures) {
    let coverage = f.coverage.as_ref();
    let at4 = coverage.and_then(|c| c.horizons.last());
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.1}%", 100.0 * v));
    let _ = writeln!(
        out,
        "{split:<11} {which:<7} {:>7} {:>8} {:>8} {:>7}  {}",
        f.nll.map_or("-".to_string(), |v| format!("{v:.3}")),
        pct(at4.map(|h| h.inside_1_sigma)),
        pct(at4.map(|h| h.inside_2_sigma)),
        pct(coverage.map(|c| c.calibration_error)),
        coverage.map_or("-", |c| c.verdict.as_str())
    );
}

/// Runs `roundview calibrate`.
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    let mut predictor = Predictor::load(&args.model)
        .with_context(|| format!("failed to load the model {}", args.model.display()))?;
    let chosen = inputs::chosen_site(args.site.as_deref())?;
    let location = predictor.config.location_id;
    let site = inputs::site_of_location(location, chosen.as_ref())?;
    let method = predictor.config.method.clone();
    let set = args.data.samples_at(
        args.recordings.as_ref(),
        location,
        "the model is for another location",
        &site,
        &method,
    )?;
    let validation = roundview::dataset::evenly(set.indices(Split::Validation), args.max_samples);
    let test = roundview::dataset::evenly(set.indices(Split::Test), args.max_samples);
    if validation.is_empty() {
        anyhow::bail!(
            "{}: no validation samples to fit the calibration on",
            args.data.path().display()
        );
    }
    // The fit is of the network's own deviations: any calibration already there is left
    // out.
    predictor.calibration = None;
    let mut fit = ScaleFit::new(method.future_steps, predictor.config.variant.dims());
    for chunk in validation.chunks(256) {
        let batch = roundview::dataset::make_batch(&set, chunk, predictor.device())?;
        let prediction = predictor.predict(&batch)?;
        for (b, &i) in chunk.iter().enumerate() {
            let (truth, mask) = truth_of(&set, i);
            let most_probable = prediction.map_mode(b, method.num_locations);
            fit.add(
                mode_terms(&prediction, b, &truth, &mask),
                &radii_sq(&prediction, b, most_probable, &truth, &mask),
            );
        }
    }
    let objective = Objective::from(args.fit);
    let (per_step, nll_before, nll_after) = fit.fit(objective);
    let main = roundview::metrics::main_row_name(&predictor);
    let main_row = |rows: Vec<Figures>| rows.into_iter().find(|f| f.name == main);
    let figures = |p: &Predictor, indices: &[usize]| -> anyhow::Result<Option<Figures>> {
        Ok(main_row(evaluate_model(p, &set, indices, false)?))
    };
    let before = [
        figures(&predictor, &validation)?,
        figures(&predictor, &test)?,
    ];
    predictor.calibration = Some(SigmaScale {
        per_step: per_step.clone(),
        fitted_on: format!(
            "{} validation samples of {}",
            validation.len(),
            args.data.path().display()
        ),
        objective,
        samples: validation.len(),
        nll_before,
        nll_after,
    });
    let after = [
        figures(&predictor, &validation)?,
        figures(&predictor, &test)?,
    ];
    let mut out = format!(
        "fitted on {} validation samples for {}: deviation scale per step (0.16 s each)\n",
        validation.len(),
        match objective {
            Objective::Likelihood => "the likelihood",
            Objective::Coverage => "the 2-sigma coverage",
        }
    );
    for (k, chunk) in per_step.chunks(13).enumerate() {
        let _ = writeln!(
            out,
            "  steps {:>2}-{:<2} {}",
            13 * k + 1,
            13 * k + chunk.len(),
            chunk
                .iter()
                .map(|s| format!("{s:.2}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    let _ = writeln!(
        out,
        "{:<11} {:<7} {:>7} {:>8} {:>8} {:>7}  verdict (the main row, {main}; inside the most probable mode's ellipses at 4 s; a Gaussian: 39.3 % / 86.5 %)",
        "split", "", "NLL", "in 1σ", "in 2σ", "error"
    );
    for (k, split) in ["validation", "test"].iter().enumerate() {
        for (which, f) in [("before", &before[k]), ("after", &after[k])] {
            if let Some(f) = f {
                row(&mut out, split, which, f);
            }
        }
    }
    if args.dry_run {
        let _ = writeln!(out, "(dry run: nothing written)");
    } else if let Some(calibration) = &predictor.calibration {
        calibration
            .save(&args.model)
            .context("failed to write the calibration")?;
        record_command(&args.model)?;
        let _ = writeln!(
            out,
            "wrote {}",
            super::shown(&args.model.join(CALIBRATION_FILE)).display()
        );
    }
    super::print(&out)
}

/// The line before a calibration's command in a model's `command.txt`.
const CALIBRATION_NOTE: &str = "# then the calibration of its deviations:";

/// Adds this command to the model directory's `command.txt` after the training commands, in
/// place of an earlier calibration's (the file then says how every file of the directory was
/// made).
fn record_command(model: &std::path::Path) -> anyhow::Result<()> {
    let path = model.join(COMMAND_FILE);
    let earlier = std::fs::read_to_string(&path).unwrap_or_default();
    let command: Vec<String> = std::env::args().collect();
    Ok(roundview::fsio::write_atomically(
        &path,
        with_calibration_command(&earlier, &command.join(" ")).as_bytes(),
    )?)
}

/// `commands` (a `command.txt`) with `command` as its calibration.
fn with_calibration_command(commands: &str, command: &str) -> String {
    without_calibration(commands) + CALIBRATION_NOTE + "\n" + command + "\n"
}

/// `commands` (a `command.txt`) without its calibration's command: training new weights into
/// a directory removes its calibration.
pub(super) fn without_calibration(commands: &str) -> String {
    let mut kept = String::new();
    let mut lines = commands.lines();
    while let Some(line) = lines.next() {
        if line.starts_with(CALIBRATION_NOTE.trim_end_matches(':')) {
            lines.next();
            continue;
        }
        kept.push_str(line);
        kept.push('\n');
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_calibration_replaces_the_last_in_the_commands() {
        let trained = "roundview train d -o m\n";
        let once = with_calibration_command(trained, "roundview calibrate d --model m");
        assert_eq!(
            once,
            "roundview train d -o m\n# then the calibration of its deviations:\n\
             roundview calibrate d --model m\n"
        );
        let resumed = once + "roundview train d --resume -o m\n";
        let again =
            with_calibration_command(&resumed, "roundview calibrate d --model m --fit coverage");
        assert_eq!(
            again,
            "roundview train d -o m\nroundview train d --resume -o m\n\
             # then the calibration of its deviations:\n\
             roundview calibrate d --model m --fit coverage\n"
        );
    }
}
