//! Writing files whole or not at all, for every module that writes: through a temporary
//! file beside the target, renamed into place when complete, so that a failure never
//! leaves a half-written file and never loses the file that was there.

use std::path::{Path, PathBuf};

/// A file that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}", path.display())]
pub struct FsError {
    /// The file.
    pub path: PathBuf,
    /// The operating system's error.
    #[source]
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` through a temporary file in the same folder, so that `path` is
/// either the old file or the complete new one.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FsError> {
    let tmp = temporary_path(path);
    let result = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    result.map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        FsError {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Runs `write` on the temporary file beside `path` and renames it into place when it
/// succeeds; when it fails, removes the temporary file and leaves an existing `path` as it was.
pub fn write_via_temporary<T, E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
    io_error: impl FnOnce(std::io::Error) -> E,
) -> Result<T, E> {
    let tmp = temporary_path(path);
    match write(&tmp) {
        Ok(value) => match std::fs::rename(&tmp, path) {
            Ok(()) => Ok(value),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(io_error(e))
            }
        },
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// [`write_via_temporary`] for several files written together: `write` gets their temporary
/// files (in the order of `paths`), and all are renamed into place only when it succeeds;
/// when it fails, every temporary file is removed and the files at `paths` stay as they were.
pub fn write_all_via_temporary<T, E>(
    paths: &[&Path],
    write: impl FnOnce(&[PathBuf]) -> Result<T, E>,
    io_error: impl Fn(&Path, std::io::Error) -> E,
) -> Result<T, E> {
    let tmps: Vec<PathBuf> = paths.iter().map(|p| temporary_path(p)).collect();
    let remove_all = |tmps: &[PathBuf]| {
        for tmp in tmps {
            let _ = std::fs::remove_file(tmp);
        }
    };
    let value = match write(&tmps) {
        Ok(value) => value,
        Err(e) => {
            remove_all(&tmps);
            return Err(e);
        }
    };
    for (k, (tmp, path)) in tmps.iter().zip(paths).enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            remove_all(&tmps[k..]);
            return Err(io_error(path, e));
        }
    }
    Ok(value)
}

/// The temporary file beside `path` that an atomic write goes through.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}
