//! `roundview info`: what is in an MCAP file, before opening it.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use roundview::bag::Bag;

/// Arguments of `roundview info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// An MCAP file written by `roundview convert`.
    pub input: PathBuf,
    /// The summary as JSON.
    #[command(flatten)]
    pub json: super::JsonArg,
}

/// Runs `roundview info`.
pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    if roundview::bag::is_family(&args.input).context("failed to open the MCAP file")? {
        return family(&args);
    }
    let bag = Bag::open(&args.input).context("failed to open the MCAP file")?;
    let info = bag.info().context("failed to read the file's summary")?;
    args.json.emit(&info)?;
    if !args.json.text() {
        return Ok(());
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
            roundview::round::location_label(meta.location_id)
        )?,
    }
    if let Some(map) = &info.lanelet2 {
        writeln!(out, "  Lanelet2 map: {map}")?;
    }
    write_contents(&mut out, &info.channels, &info.attachments)?;
    writeln!(out, "  metadata: {}", info.metadata.join(", "))?;
    write_recording_meta(&mut out, &info.recording_meta)?;
    super::print(&out)
}

/// The recordingMeta row, `column=value` on one line.
fn write_recording_meta(
    out: &mut String,
    fields: &std::collections::BTreeMap<String, String>,
) -> std::fmt::Result {
    let fields: Vec<String> = fields.iter().map(|(k, v)| format!("{k}={v}")).collect();
    writeln!(out, "  recordingMeta: {}", fields.join(" "))
}

/// The channels with their counts and schemas, and the attachments, a line each.
fn write_contents(
    out: &mut String,
    channels: &[roundview::bag::ChannelInfo],
    attachments: &[(String, String, u64)],
) -> std::fmt::Result {
    writeln!(out, "  channels:")?;
    for c in channels {
        writeln!(
            out,
            "    {:<22} {:>8} msgs  {} ({})",
            c.topic, c.messages, c.schema, c.encoding
        )?;
    }
    writeln!(out, "  attachments:")?;
    for (name, media_type, bytes) in attachments {
        writeln!(out, "    {name} ({media_type}, {bytes} bytes)")?;
    }
    Ok(())
}

/// `info` of an MCAP of highD, inD, exiD or uniD.
fn family(args: &InfoArgs) -> anyhow::Result<()> {
    let info =
        roundview::bag::family_info(&args.input).context("failed to read the file's summary")?;
    args.json.emit(&info)?;
    if !args.json.text() {
        return Ok(());
    }
    let mut out = String::new();
    writeln!(
        out,
        "{}: {} recording {:02}, {} rows, {:.1} MB",
        args.input.display(),
        info.dataset,
        info.recording_id,
        info.rows,
        info.bytes as f64 / 1e6
    )?;
    writeln!(
        out,
        "  site: none ({}): zones, labels and predictions do not apply",
        info.dataset
    )?;
    write_contents(&mut out, &info.channels, &info.attachments)?;
    write_recording_meta(&mut out, &info.recording_meta)?;
    super::print(&out)
}
