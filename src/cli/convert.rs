//! `roundview convert`: RounD recordings -> MCAP, one file per recording, the recordings of
//! a folder in parallel.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use super::inputs;
use roundview::bag::{ConvertStats, write_family_mcap, write_mcap};
use roundview::levelx::{Dataset, detect_all};
use roundview::round::{ReadOptions, RecordingFiles, RecordingIds, location_label};
use roundview::site::Site;

/// Arguments of `roundview convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Recordings: dataset folders, data/ folders or a recording's files (a shell glob
    /// works).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output: a .mcap file for one recording, a folder for several (written as XX.mcap).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Only these recordings: ids and ranges, e.g. `2-23` or `0,1,5-9`.
    #[arg(long)]
    pub recordings: Option<RecordingIds>,
    /// Site file for the recordings at its location (default: the embedded site of each
    /// recording's location; recordings at a location without one are converted without
    /// zones).
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Refuse a recording whose derived meta fields (counts, duration, numFrames) disagree
    /// with its tracks, instead of converting it with a warning.
    #[arg(long)]
    pub strict: bool,
    /// Recordings converted at once (default: one per processor).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The levelX dataset of the recordings (highD, inD, rounD, exiD, uniD); by default told
    /// from the tracks header and the folder's name (`inD-dataset-v1.0`), else rounD.
    #[arg(long, value_parser = inputs::parse_dataset)]
    pub dataset: Option<Dataset>,
}

fn output_path(args: &ConvertArgs, recording_id: u32, several: bool) -> PathBuf {
    if several || args.output.is_dir() {
        args.output.join(format!("{recording_id:02}.mcap"))
    } else {
        args.output.clone()
    }
}

/// One recording converted: what `convert` prints about it.
struct Converted {
    output: PathBuf,
    stats: ConvertStats,
    minutes: f64,
    seconds: f64,
    notes: Vec<String>,
}

/// The site of each location, loaded once for a folder.
#[derive(Default)]
struct Sites {
    chosen: Option<Site>,
    loaded: Mutex<Vec<(u32, Option<Site>)>>,
}

impl Sites {
    fn of(&self, location_id: u32) -> Option<Site> {
        let mut loaded = self.loaded.lock().ok()?;
        if let Some((_, site)) = loaded.iter().find(|(l, _)| *l == location_id) {
            return site.clone();
        }
        let site = Site::for_location(location_id, self.chosen.as_ref());
        loaded.push((location_id, site.clone()));
        site
    }
}

fn convert_one(
    files: &RecordingFiles,
    sites: &Sites,
    output: &Path,
    strict: bool,
) -> anyhow::Result<Converted> {
    let started = Instant::now();
    let options = ReadOptions {
        strict,
        keep_spelling: true,
    };
    let reading = inputs::read(files, options)?;
    let recording = &reading.recording;
    let site = sites.of(recording.meta.location_id);
    let mut notes: Vec<String> = reading
        .warnings
        .iter()
        .map(|w| format!("warning: {w}"))
        .collect();
    if site.is_none() {
        notes.push(format!(
            "no site for {}: written without zones",
            location_label(recording.meta.location_id)
        ));
    }
    if !recording.spelling.is_default() {
        notes.push("kept the input's own spelling (numbers, line endings) for export".into());
    }
    let lanelet2 = inputs::lanelet2_map(
        files,
        recording.meta.location_id,
        Some(recording.meta.georeference()),
        &mut notes,
    );
    let stats = write_mcap(
        recording,
        site.as_ref(),
        lanelet2.as_ref(),
        output,
        &mut |_, _| {},
    )
    .with_context(|| format!("failed to write {}", output.display()))?;
    Ok(Converted {
        output: output.to_path_buf(),
        stats,
        minutes: recording.meta.duration_s / 60.0,
        seconds: started.elapsed().as_secs_f64(),
        notes,
    })
}

/// Converts a recording of highD, inD, exiD or uniD: every row kept as written.
fn convert_family(
    files: &RecordingFiles,
    dataset: Dataset,
    output: &Path,
    strict: bool,
) -> anyhow::Result<Converted> {
    let started = Instant::now();
    let (recording, warnings) = inputs::read_family(files, dataset, strict)?;
    let mut notes: Vec<String> = warnings.iter().map(|w| format!("warning: {w}")).collect();
    notes.push(format!(
        "{dataset}: written without zones (the method's site and models are rounD's)"
    ));
    let lanelet2 = inputs::lanelet2_map(
        files,
        recording.location_id,
        recording.georeference(),
        &mut notes,
    );
    let stats = write_family_mcap(&recording, lanelet2.as_ref(), output)
        .with_context(|| format!("failed to write {}", output.display()))?;
    Ok(Converted {
        output: output.to_path_buf(),
        stats,
        minutes: recording.duration_s / 60.0,
        seconds: started.elapsed().as_secs_f64(),
        notes,
    })
}

fn report(converted: &Converted) -> String {
    let mut text = format!(
        "wrote {}: {} frames, {} messages, {:.1} MB ({:.2} MB per recording-minute) in {:.2} s\n",
        super::shown(&converted.output).display(),
        converted.stats.frames,
        converted.stats.messages,
        converted.stats.bytes as f64 / 1e6,
        converted.stats.bytes as f64 / 1e6 / converted.minutes.max(1e-9),
        converted.seconds
    );
    for note in &converted.notes {
        text.push_str(&format!("  {note}\n"));
    }
    text
}

/// Runs `roundview convert`.
pub fn run(args: ConvertArgs, progress: bool) -> anyhow::Result<()> {
    // Every recording allocates and frees tens of MB (the parsed table, the blocks written back
    // for the round-trip check, the MCAP chunks): with the freed pages kept, the next
    // recording of a folder reuses them instead of having the kernel zero fresh ones.
    roundview::process::keep_freed_pages();
    let sites = Sites {
        chosen: inputs::chosen_site(args.site.as_deref())?,
        ..Sites::default()
    };
    let recordings = inputs::find(&args.inputs, args.recordings.as_ref())?;
    let datasets = detect_all(&recordings, args.dataset)?;
    let several = recordings.len() > 1
        || args.inputs.iter().any(|p| p.is_dir()) && args.output.extension().is_none();
    if several {
        std::fs::create_dir_all(&args.output).with_context(|| {
            format!(
                "failed to create the output folder {}",
                args.output.display()
            )
        })?;
    } else if let Some(parent) = args
        .output
        .parent()
        .filter(|p| !p.as_os_str().is_empty() && !p.is_dir())
    {
        anyhow::bail!("the output folder {} does not exist", parent.display());
    }
    let started = Instant::now();
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, recordings.len());
    let bar = super::progress_bar(progress && several, "converting").inspect(|bar| {
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} recordings ({eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_length(recordings.len() as u64);
    });
    // Workers take the next recording until none is left or one has failed; each output is
    // written through a temporary file, so a failure leaves no partial MCAP.
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let results: Mutex<Vec<(usize, anyhow::Result<Converted>)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                while !failed.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(files) = recordings.get(i) else {
                        break;
                    };
                    let output = output_path(&args, files.recording_id, several);
                    let result = match datasets[i] {
                        Dataset::RounD => convert_one(files, &sites, &output, args.strict),
                        other => convert_family(files, other, &output, args.strict),
                    };
                    if result.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    if let Some(bar) = &bar {
                        bar.inc(1);
                    }
                    if let Ok(mut results) = results.lock() {
                        results.push((i, result));
                    }
                }
            });
        }
    });
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|(i, _)| *i);
    let mut converted = Vec::new();
    for (_, result) in results {
        converted.push(result?);
    }
    for c in &converted {
        super::print(&report(c))?;
    }
    if several {
        let minutes: f64 = converted.iter().map(|c| c.minutes).sum();
        super::print(&format!(
            "converted {} recordings ({}; {:.0} minutes of traffic) in {:.1} s with {jobs} at a time\n",
            converted.len(),
            inputs::id_ranges(
                &recordings
                    .iter()
                    .map(|f| f.recording_id)
                    .collect::<Vec<_>>()
            ),
            minutes,
            started.elapsed().as_secs_f64()
        ))?;
    }
    Ok(())
}
