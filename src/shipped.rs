//! What roundview ships inside its binary: the default 3D-A model and the embedded recording
//! of the demo, so that an installed `roundview` (`cargo install --path .`) finds them from
//! any directory, without the checkout it was built from.
//!
//! The files are embedded at build time and written out once, on first use, into a folder of
//! the user's cache named after their content (`$XDG_CACHE_HOME/roundview/shipped-<hash>`,
//! else `$HOME/.cache/...`, else the system's temporary folder); the loaders then read them
//! as they read any model or recording.

use std::path::{Path, PathBuf};

/// A shipped file: its path below the shipped folder, and its bytes.
type Shipped = (&'static str, &'static [u8]);

macro_rules! ship {
    ($path:literal) => {
        (
            $path,
            include_bytes!(concat!("../", $path)) as &'static [u8],
        )
    };
}

/// The files of the default model and of the embedded recording.
const FILES: &[Shipped] = &[
    ship!("assets/models/3d-a/config.json"),
    ship!("assets/models/3d-a/anchors.json"),
    ship!("assets/models/3d-a/model.safetensors"),
    ship!("assets/models/3d-a/calibration.json"),
    ship!("recordings/neuweiler-synth/data/02_recordingMeta.csv"),
    ship!("recordings/neuweiler-synth/data/02_tracksMeta.csv"),
    ship!("recordings/neuweiler-synth/data/02_tracks.csv"),
    ship!("recordings/neuweiler-synth/data/02_background.png"),
];

/// The folder of the default model (written out on first use).
pub fn default_model() -> std::io::Result<PathBuf> {
    Ok(folder()?.join("assets/models/3d-a"))
}

/// The folder of the embedded recording, a RounD dataset folder (written out on first use).
pub fn embedded_recording() -> std::io::Result<PathBuf> {
    Ok(folder()?.join("recordings/neuweiler-synth"))
}

/// The shipped folder, written once: into a temporary folder beside it, renamed into place,
/// so that a folder that exists is complete.
fn folder() -> std::io::Result<PathBuf> {
    let mut hash = crate::model::Fnv::default();
    for (path, bytes) in FILES {
        hash.write(path.as_bytes());
        hash.write(bytes);
    }
    let root = cache_root().join(format!("shipped-{:016x}", hash.0));
    if root.is_dir() {
        return Ok(root);
    }
    let parent = root.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)?;
    let tmp = parent.join(format!(
        ".shipped-{}-{:016x}.tmp",
        std::process::id(),
        hash.0
    ));
    let written = (|| {
        for (path, bytes) in FILES {
            let file = tmp.join(path);
            if let Some(dir) = file.parent() {
                std::fs::create_dir_all(dir)?;
            }
            std::fs::write(&file, bytes)?;
        }
        std::fs::rename(&tmp, &root)
    })();
    match written {
        Ok(()) => Ok(root),
        // Another process wrote it first.
        Err(_) if root.is_dir() => {
            let _ = std::fs::remove_dir_all(&tmp);
            Ok(root)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(std::io::Error::new(
                e.kind(),
                format!(
                    "cannot write the shipped files into {}: {e}",
                    root.display()
                ),
            ))
        }
    }
}

/// Where the shipped folder goes: the user's cache, else the temporary folder.
fn cache_root() -> PathBuf {
    let from_env = |name: &str| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    from_env("XDG_CACHE_HOME")
        .or_else(|| from_env("HOME").map(|home| home.join(".cache")))
        .unwrap_or_else(std::env::temp_dir)
        .join("roundview")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_files_are_the_checkouts() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        for (path, bytes) in FILES {
            assert_eq!(std::fs::read(root.join(path)).unwrap(), *bytes, "{path}");
        }
    }

    /// Every file of the default model that loading it reads is embedded, its calibration
    /// included: an installed binary predicts as the checkout's model does.
    #[test]
    fn the_default_model_is_embedded_whole() {
        let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/3d-a");
        for name in [
            "config.json",
            "anchors.json",
            "model.safetensors",
            crate::model::CALIBRATION_FILE,
        ] {
            if model.join(name).exists() {
                let path = format!("assets/models/3d-a/{name}");
                assert!(FILES.iter().any(|(p, _)| *p == path), "{path}");
            }
        }
    }
}
