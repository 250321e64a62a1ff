//! An output folder appears whole or not at all: its files are written into a hidden sibling
//! folder, which is then renamed into place. A failed write (a full disk, no permission)
//! removes the sibling; two writers into one folder leave one writer's complete files, never a
//! mix. Every command that writes a folder (`run`, `compare`, `plan`, `identify`, `merge`, a
//! sweep's folder and each of its cases) goes through here.
//!
//! An existing folder is replaced only when it is empty or holds the command's `marker` file
//! (one it always writes, e.g. `summary.json` for a run): `--out ~/Documents` is refused, not
//! emptied.

use super::WriteError;
use std::path::{Path, PathBuf};

fn io(path: &Path, e: std::io::Error) -> WriteError {
    WriteError::Io {
        path: path.to_path_buf(),
        source: e,
    }
}

fn refused(path: &Path, message: impl Into<String>) -> WriteError {
    WriteError::Encode {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Checks, creating nothing, that `dir` can become an output folder: absent, or a folder that
/// is empty or holds `marker`; its nearest existing ancestor a folder this process can write
/// in. Commands call it before their work, so a bad `--out` is an error at once.
pub fn check(dir: &Path, marker: &str) -> Result<(), WriteError> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(refused(dir, "exists and is not a folder"));
        }
        let mut entries = std::fs::read_dir(dir).map_err(|e| io(dir, e))?;
        if entries.next().is_some() && !dir.join(marker).is_file() {
            return Err(refused(
                dir,
                format!(
                    "is a folder of other files (no {marker}): it is not replaced; give another \
                     --out or empty it"
                ),
            ));
        }
    }
    let (parent, name) = parts(dir);
    let mut ancestor = parent.as_path();
    while !ancestor.exists() {
        match ancestor.parent() {
            Some(p) if !p.as_os_str().is_empty() => ancestor = p,
            _ => {
                ancestor = Path::new(".");
                break;
            }
        }
    }
    if !ancestor.is_dir() {
        return Err(refused(ancestor, "is not a folder"));
    }
    let probe = ancestor.join(format!(".{name}.probe-{}", unique()));
    std::fs::create_dir(&probe).map_err(|e| io(ancestor, e))?;
    let _ = std::fs::remove_dir(&probe);
    Ok(())
}

/// Writes a folder at `dir` through `write` (given the folder to write into), after
/// [`check`]ing `dir` against `marker`.
pub fn publish<F>(dir: &Path, marker: &str, write: F) -> Result<(), WriteError>
where
    F: FnOnce(&Path) -> Result<(), WriteError>,
{
    check(dir, marker)?;
    let (parent, _) = parts(dir);
    std::fs::create_dir_all(&parent).map_err(|e| io(&parent, e))?;
    let tmp = sibling(dir, "partial");
    std::fs::create_dir(&tmp).map_err(|e| io(&parent, e))?;
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    place(&tmp, dir).inspect_err(|_| {
        let _ = std::fs::remove_dir_all(&tmp);
    })
}

/// A fresh hidden name beside `dir`: `.<name>.<tag>-<pid>-<n>`.
pub fn sibling(dir: &Path, tag: &str) -> PathBuf {
    let (parent, name) = parts(dir);
    parent.join(format!(".{name}.{tag}-{}", unique()))
}

/// Renames the finished folder `tmp` (a [`sibling`] of `dir`) to `dir`, replacing what is
/// there (moved aside first, then removed).
pub fn place(tmp: &Path, dir: &Path) -> Result<(), WriteError> {
    // Another writer may put its folder in place between the steps: try again, a few times.
    let mut last = None;
    for _ in 0..16 {
        if dir.exists() {
            let old = sibling(dir, "old");
            match std::fs::rename(dir, &old) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    last = Some(e);
                    continue;
                }
            }
            let placed = std::fs::rename(tmp, dir);
            let _ = std::fs::remove_dir_all(&old);
            match placed {
                Ok(()) => return Ok(()),
                Err(e) => last = Some(e),
            }
        } else {
            match std::fs::rename(tmp, dir) {
                Ok(()) => return Ok(()),
                Err(e) => last = Some(e),
            }
        }
    }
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
