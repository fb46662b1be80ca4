//! Helpers: run the binary, make synthetic recordings once per test run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The `roundview` binary with a clean environment.
pub fn roundview() -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_roundview"));
    command.env_clear();
    if let Some(path) = std::env::var_os("PATH") {
        command.env("PATH", path);
    }
    command.arg("--quiet");
    command
}

/// Runs the binary and returns its output, failing the test if it could not start.
pub fn run(args: &[&str]) -> Output {
    roundview()
        .args(args)
        .output()
        .expect("failed to start roundview")
}

/// Runs the binary and requires success; returns stdout.
pub fn run_ok(args: &[&str]) -> String {
    let output = run(args);
    assert!(
        output.status.success(),
        "roundview {args:?} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).expect("stdout is UTF-8")
}

/// Runs the binary and requires failure with exit code 1; returns stderr.
pub fn run_err(args: &[&str]) -> String {
    let output = run(args);
    assert_eq!(
        output.status.code(),
        Some(1),
        "roundview {args:?} should fail with code 1; stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stderr).expect("stderr is UTF-8")
}

/// A folder that lives as long as the test binary.
fn scratch() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("temporary folder"))
        .path()
}

fn synth_once(
    cell: &'static OnceLock<PathBuf>,
    name: &str,
    minutes: &str,
    seed: &str,
) -> &'static Path {
    cell.get_or_init(|| {
        let dataset = scratch().join(name).join("rounD-dataset-v1.0");
        run_ok(&[
            "synth",
            "--minutes",
            minutes,
            "--seed",
            seed,
            "--recording-id",
            "2",
            "--out",
            dataset.to_str().unwrap(),
        ]);
        dataset
    })
}

/// A 2-minute synthetic dataset folder (`.../rounD-dataset-v1.0`, recording 02).
pub fn short_dataset() -> &'static Path {
    static CELL: OnceLock<PathBuf> = OnceLock::new();
    synth_once(&CELL, "short", "2", "11")
}

/// A 15-minute synthetic dataset folder, like one recording of the paper's training set.
pub fn full_dataset() -> &'static Path {
    static CELL: OnceLock<PathBuf> = OnceLock::new();
    synth_once(&CELL, "full", "15", "7")
}

/// Copies a dataset's recording 02 into a fresh folder so that a test can damage it.
pub fn copy_of_short_dataset() -> tempfile::TempDir {
    let copy = tempfile::tempdir().unwrap();
    let data = copy.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    for entry in std::fs::read_dir(short_dataset().join("data")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), data.join(entry.file_name())).unwrap();
    }
    copy
}

/// Trains a quick 3D-A model on `data` into `out`: 1 MSE epoch and `nll` NLL epochs of
/// `samples` samples each, then the `extra` arguments; returns stdout.
pub fn train_quick(data: &str, out: &Path, nll: &str, samples: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "train",
        "--data",
        data,
        "--variant",
        "3d-a",
        "--mse-epochs",
        "1",
        "--nll-epochs",
        nll,
        "--max-samples-per-epoch",
        samples,
        "--out",
        out.to_str().expect("UTF-8 path"),
    ];
    args.extend_from_slice(extra);
    run_ok(&args)
}
