//! `roundview info`: what is in an MCAP file, before opening it.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::bag::Bag;

/// Arguments of `roundview info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// An MCAP file written by `roundview convert`.
    pub input: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `roundview info`.
pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    let bag = Bag::open(&args.input).context("failed to open the MCAP file")?;
    let info = bag.info().context("failed to read the file's summary")?;
    if args.json {
        return super::print(&(serde_json::to_string_pretty(&info)? + "\n"));
    }
    let meta = bag.recording_meta();
    let mut out = String::new();
    let (start, end) = info.time_range_ns;
    writeln!(
        out,
        "{}: recording {:02} (location {}), {:.1} s at {} Hz, {} tracks, {:.1} MB",
        args.input.display(),
        meta.recording_id,
        meta.location_id,
        meta.duration_s,
        meta.frame_rate_hz,
        info.tracks,
        info.bytes as f64 / 1e6
    )?;
    writeln!(
        out,
        "  time range: {:.2} s .. {:.2} s",
        start as f64 / 1e9,
        end as f64 / 1e9
    )?;
    writeln!(out, "  chunks: {} ({})", info.chunks.0, info.chunks.1)?;
    match &info.site {
        Some(site) => writeln!(out, "  site: {site} (zones, labels and predictions apply)")?,
        None => writeln!(
            out,
            "  site: none for {}: zones, labels and predictions do not apply",
            crate::round::location_label(meta.location_id)
        )?,
    }
    writeln!(out, "  channels:")?;
    for c in &info.channels {
        writeln!(
            out,
            "    {:<22} {:>8} msgs  {} ({})",
            c.topic, c.messages, c.schema, c.encoding
        )?;
    }
    writeln!(out, "  attachments:")?;
    for (name, media_type, bytes) in &info.attachments {
        writeln!(out, "    {name} ({media_type}, {bytes} bytes)")?;
    }
    writeln!(out, "  metadata: {}", info.metadata.join(", "))?;
    let fields: Vec<String> = info
        .recording_meta
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    writeln!(out, "  recordingMeta: {}", fields.join(" "))?;
    super::print(&out)
}
