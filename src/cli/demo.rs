//! `roundview demo`: the embedded recording, converted to MCAP, replayed through the shipped
//! model into a Rerun recording, and its failure cases triaged.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use roundview::bag::{Bag, write_mcap};
use roundview::model::Predictor;
use roundview::replay::ReplayOptions;
use roundview::round::{read_recording, resolve_recordings};

/// Arguments of `roundview demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder for demo.mcap, demo.rrd, demo.json and the triage (triage/).
    #[arg(long = "output", short, alias = "out", default_value = "out/demo")]
    pub out: PathBuf,
    /// A model directory (default: the shipped 3D-A model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Live viewing of the replay.
    #[command(flatten)]
    pub live: super::LiveArgs,
}

/// Runs `roundview demo`.
pub fn run(args: DemoArgs, progress: bool) -> anyhow::Result<()> {
    let input = roundview::shipped::embedded_recording()
        .context("failed to provide the embedded recording")?;
    let model = super::models::model_or_default(&args.model)?;
    let predictor = Predictor::load(&model)
        .with_context(|| format!("failed to load the model {}", model.display()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("failed to create {}", args.out.display()))?;
    let files =
        resolve_recordings(&input, None).context("failed to find the embedded recording")?;
    let recording = read_recording(&files[0]).context("failed to read the embedded recording")?;
    let mcap = args.out.join("demo.mcap");
    write_mcap(
        &recording,
        Some(&roundview::site::Site::neuweiler()),
        None,
        &mcap,
        &mut |_, _| {},
    )
    .context("failed to convert it to MCAP")?;
    let bag = Bag::open(&mcap).context("failed to open the converted MCAP")?;
    let name = super::models::model_names(std::slice::from_ref(&model)).remove(0);
    super::replay::run_replay(
        &bag,
        &[roundview::replay::ReplayModel {
            name: &name,
            predictor: &predictor,
        }],
        &ReplayOptions {
            live: args.live.live(),
            ..ReplayOptions::default()
        },
        &roundview::replay::ReplayOutputs {
            rrd: Some(args.out.join("demo.rrd")),
            mcap: Some(args.out.join("review.mcap")),
            ..roundview::replay::ReplayOutputs::default()
        },
        progress,
    )?;
    super::triage::run_triage(
        &[super::triage::open_input(&mcap)?],
        &predictor,
        &roundview::triage::TriageOptions::default(),
        &args.out.join("triage"),
        progress,
        false,
    )
}
