//! A run folder appears whole or not at all: its files are written into a hidden sibling
//! folder, which is then renamed into place. A failed write (a full disk, no permission)
//! removes the sibling; two runs into one folder leave one run's complete files, never a mix.

use super::WriteError;
use std::path::{Path, PathBuf};

/// Writes a folder at `dir` through `write` (given the folder to write into).
pub fn publish<F>(dir: &Path, write: F) -> Result<(), WriteError>
where
    F: FnOnce(&Path) -> Result<(), WriteError>,
{
    let io = |path: &Path, e: std::io::Error| WriteError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    if dir.exists() && !dir.is_dir() {
        return Err(WriteError::Encode {
            path: dir.to_path_buf(),
            message: "exists and is not a folder".into(),
        });
    }
    let (parent, name) = parts(dir);
    std::fs::create_dir_all(&parent).map_err(|e| io(&parent, e))?;
    let tmp = parent.join(format!(".{name}.partial-{}", unique()));
    std::fs::create_dir(&tmp).map_err(|e| io(&parent, e))?;
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    // Another run may put its folder in place between the steps: try again, a few times.
    let mut last = None;
    for _ in 0..16 {
        if dir.exists() {
            let old = parent.join(format!(".{name}.old-{}", unique()));
            match std::fs::rename(dir, &old) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    last = Some(e);
                    continue;
                }
            }
            let placed = std::fs::rename(&tmp, dir);
            let _ = std::fs::remove_dir_all(&old);
            match placed {
                Ok(()) => return Ok(()),
                Err(e) => last = Some(e),
            }
        } else {
            match std::fs::rename(&tmp, dir) {
                Ok(()) => return Ok(()),
                Err(e) => last = Some(e),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Err(io(
        dir,
        last.unwrap_or_else(|| std::io::Error::other("could not be put in place")),
    ))
}

/// The folder's parent (`.` for a bare name) and its name.
fn parts(dir: &Path) -> (PathBuf, String) {
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    (parent, name)
}

/// Process id and a per-process counter: distinct among concurrent writers.
fn unique() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}
