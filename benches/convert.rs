//! Conversion throughput: RounD CSV -> MCAP and back, against polars parsing the same tracks
//! CSV, measured in the same run (the ratios are what to compare across machines). The floor
//! (convert within 1.3x of a bare polars parse plus a bare zstd level 1 of the same message
//! bytes) is measured in interleaved rounds: parse, zstd, convert, again and again.
//!
//! `cargo bench --bench convert [-- DATASET_DIR]`: without a folder it simulates a 15-minute
//! Neuweiler recording first.

use std::path::PathBuf;
use std::sync::Arc;

use polars::prelude::{CsvReadOptions, DataType, Field, PlSmallStr, Schema, SerReader};
use roundview::bag::{Bag, write_mcap};
use roundview::round::{
    ColumnKind, DatasetFolder, ReadOptions, TRACKS_COLUMNS, read_recording, read_recording_with,
    write_recording,
};
use roundview::site::Site;
use roundview::synth::{SynthConfig, simulate};

/// The allocator of the `roundview` binary, so that the bench measures what `convert` runs.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod common;
use common::best_of;

fn polars_parse(path: &std::path::Path) -> usize {
    let schema: Schema = TRACKS_COLUMNS
        .iter()
        .map(|c| {
            let dtype = if c.kind == ColumnKind::Int {
                DataType::Int64
            } else {
                DataType::Float64
            };
            Field::new(PlSmallStr::from_static(c.name), dtype)
        })
        .collect();
    CsvReadOptions::default()
        .with_has_header(true)
        .with_schema(Some(Arc::new(schema)))
        .try_into_reader_with_file_path(Some(path.to_path_buf()))
        .expect("reader")
        .finish()
        .expect("polars parses the tracks file")
        .height()
}

/// The uncompressed bytes of every message in `mcap`, concatenated (what the writer's zstd
/// compresses, less the records' few framing bytes).
fn message_bytes(mcap: &std::path::Path) -> Vec<u8> {
    let file = std::fs::read(mcap).expect("the MCAP");
    let mut bytes = Vec::new();
    for message in mcap::MessageStream::new(&file).expect("a readable MCAP") {
        bytes.extend_from_slice(&message.expect("a message").data);
    }
    bytes
}

/// Bare zstd at level 1 over `bytes` in chunks of the writer's size (4 MB), one thread.
fn zstd_level_1(bytes: &[u8]) -> usize {
    let mut compressor = zstd::bulk::Compressor::new(1).expect("zstd");
    bytes
        .chunks(4 * 1024 * 1024)
        .map(|chunk| compressor.compress(chunk).expect("compress").len())
        .sum()
}

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(str::to_string)
        })
        .and_then(|l| {
            l.split_whitespace()
                .nth(1)
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    // As `roundview convert` does at its start: the pages one run frees serve the next.
    roundview::process::keep_freed_pages();
    let site = Site::neuweiler();
    let scratch = tempfile::tempdir().expect("temporary folder");
    let dataset: PathBuf = match std::env::args().nth(1).filter(|a| !a.starts_with("--")) {
        Some(dir) => PathBuf::from(dir),
        None => {
            let recording = simulate(&site, &SynthConfig::default()).expect("simulation");
            write_recording(&recording, &scratch.path().join("data")).expect("write");
            scratch.path().to_path_buf()
        }
    };
    let files = DatasetFolder::open(&dataset)
        .expect("dataset")
        .select(None)
        .expect("recordings")[0]
        .clone();
    let runs = 5;
    let mcap = scratch.path().join("bench.mcap");
    // As `roundview convert` reads: keeping the spelling, which writes the files back in
    // memory and compares them with the input.
    let keep_spelling = ReadOptions {
        strict: false,
        keep_spelling: true,
    };
    let convert = || {
        let recording = read_recording_with(&files, keep_spelling)
            .expect("read")
            .recording;
        write_mcap(&recording, Some(&site), None, &mcap, &mut |_, _| {}).expect("convert")
    };
    let stats = convert();
    let messages = message_bytes(&mcap);
    // The floor's three measurements interleaved, round by round, so that the machine's
    // noise falls on the baseline and on the conversion alike: the floor is judged on the
    // best of each and on the median of the rounds' own ratios.
    let rounds = 9;
    let (mut parse, mut zstd, mut converts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut rows, mut compressed) = (0, 0);
    for _ in 0..rounds {
        let (s, r) = best_of(1, || polars_parse(&files.tracks));
        parse.push(s);
        rows = r;
        let (s, c) = best_of(1, || zstd_level_1(&messages));
        zstd.push(s);
        compressed = c;
        converts.push(best_of(1, convert).0);
    }
    let best = |times: &[f64]| times.iter().copied().fold(f64::INFINITY, f64::min);
    let (parse_s, zstd_s, convert_s) = (best(&parse), best(&zstd), best(&converts));
    let mut ratios: Vec<f64> = (0..rounds)
        .map(|i| converts[i] / (parse[i] + zstd[i]))
        .collect();
    ratios.sort_by(f64::total_cmp);
    // The same conversion five times back to back, as the bench measured it before: each run
    // reuses the pages the one before freed.
    let (back_to_back_s, _) = best_of(runs, convert);
    let (read_s, recording) = best_of(runs, || read_recording(&files).expect("read"));
    let (spelled_s, _) = best_of(runs, || {
        read_recording_with(&files, keep_spelling).expect("read")
    });
    let (write_s, _) = best_of(runs, || {
        write_mcap(&recording, Some(&site), None, &mcap, &mut |_, _| {}).expect("write")
    });
    let out = scratch.path().join("export");
    let (export_s, _) = best_of(runs, || {
        let bag = Bag::open(&mcap).expect("open");
        let back = bag.to_recording().expect("read back");
        write_recording(&back, &out.join("data")).expect("export")
    });
    let minutes = recording.meta.duration_s / 60.0;
    println!(
        "tracks file: {rows} rows, {} tracks, {:.0} s",
        recording.num_tracks(),
        recording.meta.duration_s
    );
    println!(
        "polars parse of the tracks CSV (baseline): {:.3} s",
        parse_s
    );
    println!(
        "read + validate the recording:             {:.3} s  ({:.2}x baseline)",
        read_s,
        read_s / parse_s
    );
    println!(
        "read keeping the spelling (round trip):    {:.3} s  ({:.2}x baseline)",
        spelled_s,
        spelled_s / parse_s
    );
    println!(
        "write MCAP from memory:                    {:.3} s  ({:.2}x baseline)",
        write_s,
        write_s / parse_s
    );
    println!(
        "convert (read CSV + write MCAP):           {:.3} s  ({:.2}x baseline, {:.0} rows/s)",
        convert_s,
        convert_s / parse_s,
        rows as f64 / convert_s
    );
    println!(
        "bare zstd level 1 of the message bytes:    {:.3} s  ({:.1} MB -> {:.1} MB)",
        zstd_s,
        messages.len() as f64 / 1e6,
        compressed as f64 / 1e6
    );
    let floor = parse_s + zstd_s;
    println!(
        "convert against polars parse + bare zstd:  {:.2}x ({:.3} s against {:.3} s, the best of {rounds} interleaved rounds; floor 1.3x)",
        convert_s / floor,
        convert_s,
        floor
    );
    println!(
        "  the rounds' own ratios: median {:.2}x, {:.2}x to {:.2}x",
        ratios[rounds / 2],
        ratios[0],
        ratios[rounds - 1]
    );
    println!(
        "  five conversions back to back:          {:.2}x ({:.3} s)",
        back_to_back_s / floor,
        back_to_back_s
    );
    println!(
        "export (read MCAP + write CSV):            {:.3} s  ({:.2}x baseline, {:.2}x convert)",
        export_s,
        export_s / parse_s,
        export_s / convert_s
    );
    println!(
        "MCAP size: {:.1} MB, {:.2} MB per recording-minute, {} messages",
        stats.bytes as f64 / 1e6,
        stats.bytes as f64 / 1e6 / minutes,
        stats.messages
    );
    println!("peak memory (VmHWM): {:.0} MB", peak_rss_mb());
}
