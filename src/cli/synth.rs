//! `roundview synth`: simulate a recording and write it in the RounD format.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use roundview::round::write_recording;
use roundview::synth::{SynthConfig, simulate};

/// Arguments of `roundview synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Site file (default: the embedded Neuweiler site, assets/sites/neuweiler.toml).
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Simulator configuration (TOML, any subset of the fields of `SynthConfig`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Recorded minutes.
    #[arg(long, default_value_t = 15.0)]
    pub minutes: f64,
    /// Seed of the random generator.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Recording id (the XX of the file names).
    #[arg(long, default_value_t = 2)]
    pub recording_id: u32,
    /// Multiplies every arm's vehicle flow.
    #[arg(long, default_value_t = 1.0)]
    pub flow_scale: f64,
    /// Output folder: the files go to OUT/data/XX_*.
    #[arg(long = "output", short, alias = "out")]
    pub out: PathBuf,
}

/// Runs `roundview synth`.
pub fn run(args: SynthArgs, progress: bool) -> anyhow::Result<()> {
    let site = super::load_site(args.site.as_deref())?;
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("failed to read {}", path.display()))?;
            let config = toml::from_str::<SynthConfig>(&text).with_context(|| {
                format!(
                    "failed to parse the simulator configuration {}",
                    path.display()
                )
            })?;
            if let Err(message) = config.validate(site.arms.len()) {
                anyhow::bail!("{}: {message}", path.display());
            }
            config
        }
        None => SynthConfig::default(),
    };
    if !(args.minutes.is_finite() && args.minutes > 0.0) {
        anyhow::bail!(
            "--minutes must be a positive number, found {}",
            args.minutes
        );
    }
    if !(args.flow_scale.is_finite() && args.flow_scale >= 0.0) {
        anyhow::bail!(
            "--flow-scale must be a non-negative number, found {}",
            args.flow_scale
        );
    }
    config.duration_s = args.minutes * 60.0;
    config.seed = args.seed;
    config.recording_id = args.recording_id;
    for flow in &mut config.flow_veh_per_h {
        *flow *= args.flow_scale;
    }
    let started = Instant::now();
    let spinner = progress.then(|| {
        let bar = indicatif::ProgressBar::new_spinner();
        bar.set_message(format!("simulating {} min at {}", args.minutes, site.name));
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
        bar
    });
    let recording = simulate(&site, &config).context("simulation failed")?;
    let data_dir = args.out.join("data");
    let files = write_recording(&recording, &data_dir).context("failed to write the recording")?;
    if let Some(bar) = spinner {
        bar.finish_and_clear();
    }
    let vrus = recording.meta.num_vrus;
    super::print(&format!(
        "wrote recording {:02}: {} tracks ({} vehicles, {} VRUs), {} rows, {:.0} s of traffic in {:.1} s\n  {}\n",
        recording.meta.recording_id,
        recording.num_tracks(),
        recording.meta.num_vehicles,
        vrus,
        recording.tracks.len(),
        recording.meta.duration_s,
        started.elapsed().as_secs_f64(),
        super::shown(&files.tracks).display(),
    ))
}
