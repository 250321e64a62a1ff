//! The sweep folder: `sweep.json` (definition, shard, case count), `cases/<case-id>/` (each
//! controller's run folder and `case.json`), written so that a folder only ever holds whole
//! cases; reading it back for `--resume` and for `merge`.

use super::{aggregate, Case, Shard, SweepDef, SweepError, SweepRow};
use crate::report::publish::{place, publish, sibling};
use crate::report::{write_file, WriteError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepFile {
    pub definition: SweepDef,
    /// The slice this folder runs (none: every case).
    pub shard: Option<Shard>,
    /// Cases of the whole sweep.
    pub cases: usize,
}

/// `cases/<case-id>/case.json`: the case and its rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseFile {
    pub case: Case,
    pub rows: Vec<SweepRow>,
}

const CASES: &str = "cases";
const CASE_FILE: &str = "case.json";
/// Names of temporary folders (a case being written, a replaced one) start with this.
const TEMPORARY: &str = ".";

/// The file every sweep folder holds.
pub const MARKER: &str = "sweep.json";

fn io(path: &Path, e: impl std::fmt::Display) -> SweepError {
    SweepError::folder(path, e.to_string())
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SweepError> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    serde_json::from_str(&text).map_err(|e| io(path, format!("not a sweep file: {e}")))
}

fn json<T: Serialize>(value: &T) -> Vec<u8> {
    // Plain data with string keys: serialising cannot fail.
    serde_json::to_vec_pretty(value).unwrap_or_default()
}

/// Readies `dir` for the sweep: a new folder gets `sweep.json`; a folder holding a sweep is an
/// error unless `resume`, and then must hold this same sweep and shard. Gives the rows of the
/// cases already complete there (leftover temporaries removed).
pub fn prepare(
    dir: &Path,
    def: &SweepDef,
    shard: Option<Shard>,
    resume: bool,
) -> Result<BTreeMap<usize, Vec<SweepRow>>, SweepError> {
    let file = SweepFile {
        definition: def.clone(),
        shard,
        cases: def.len(),
    };
    let path = dir.join("sweep.json");
    if !path.is_file() {
        if dir.join(CASES).exists() {
            return Err(io(
                dir,
                "has a cases/ folder but no sweep.json: not a sweep folder this can resume",
            ));
        }
        publish(dir, MARKER, |tmp| {
            write_file(&tmp.join(MARKER), &json(&file))
        })?;
        return Ok(BTreeMap::new());
    }
    if !resume {
        return Err(io(
            dir,
            "already holds a sweep: --resume completes it, or give another --out",
        ));
    }
    let old: SweepFile = read_json(&path)?;
    if old != file {
        return Err(io(
            &path,
            "a different sweep (definition or shard) than the one asked to resume",
        ));
    }
    remove_temporaries(dir);
    let expected = def.cases();
    let mut done = BTreeMap::new();
    for (index, c) in read_cases(dir)? {
        if expected.get(index) != Some(&c.case) {
            return Err(io(
                &dir.join(CASES).join(&c.case.id),
                "this case is not the sweep's case of that index",
            ));
        }
        done.insert(index, c.rows);
    }
    Ok(done)
}

/// A fresh temporary folder name for case `id` under `dir/cases`.
pub fn temporary(dir: &Path, id: &str, tag: &str) -> PathBuf {
    sibling(&dir.join(CASES).join(id), tag)
}

/// Writes `case.json` into `tmp` and puts it in place as `dir/cases/<id>`
/// ([`crate::report::publish::place`]).
pub fn commit(dir: &Path, tmp: &Path, case: &Case, rows: &[SweepRow]) -> Result<(), SweepError> {
    let file = CaseFile {
        case: case.clone(),
        rows: rows.to_vec(),
    };
    write_file(&tmp.join(CASE_FILE), &json(&file))?;
    place(tmp, &dir.join(CASES).join(&case.id)).map_err(SweepError::from)
}

/// Removes the temporary folders of unfinished cases.
pub fn remove_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir.join(CASES)) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(TEMPORARY) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The complete cases of a sweep folder, by index.
pub fn read_cases(dir: &Path) -> Result<BTreeMap<usize, CaseFile>, SweepError> {
    let mut out = BTreeMap::new();
    let cases = dir.join(CASES);
    let Ok(entries) = std::fs::read_dir(&cases) else {
        return Ok(out);
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(TEMPORARY) || !e.path().is_dir() {
            continue;
        }
        let c: CaseFile = read_json(&e.path().join(CASE_FILE))?;
        out.insert(c.case.index, c);
    }
    Ok(out)
}

/// `mpc-testbed merge`: the shard folders `dirs` of one sweep into `out` (their cases copied,
/// the aggregate written). Every case must be in exactly one folder.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Vec<SweepRow>, SweepError> {
    crate::report::publish::check(out, MARKER)?;
    let Some(first) = dirs.first() else {
        return Err(SweepError::Arg {
            arg: "merge".into(),
            message: "no folder given".into(),
        });
    };
    let head: SweepFile = read_json(&first.join("sweep.json"))?;
    head.definition
        .check()
        .map_err(|e| io(&first.join("sweep.json"), e.to_string()))?;
    if head.cases != head.definition.len() {
        return Err(io(
            &first.join("sweep.json"),
            format!(
                "cases = {} but the definition has {}",
                head.cases,
                head.definition.len()
            ),
        ));
    }
    let mut cases: BTreeMap<usize, (CaseFile, PathBuf)> = BTreeMap::new();
    for d in dirs {
        if d == out {
            return Err(io(
                out,
                "the merged folder cannot be one of the shard folders",
            ));
        }
        let f: SweepFile = read_json(&d.join("sweep.json"))?;
        if f.definition != head.definition {
            return Err(io(
                &d.join("sweep.json"),
                format!("a different sweep than {}", first.display()),
            ));
        }
        for (i, c) in read_cases(d)? {
            if let Some((_, other)) = cases.get(&i) {
                return Err(io(
                    &d.join(CASES).join(&c.case.id),
                    format!("case {i} is also in {}", other.display()),
                ));
            }
            cases.insert(i, (c, d.clone()));
        }
    }
    let missing: Vec<usize> = (0..head.cases).filter(|i| !cases.contains_key(i)).collect();
    if !missing.is_empty() {
        let ids: Vec<String> = missing.iter().take(8).map(|i| i.to_string()).collect();
        return Err(SweepError::Arg {
            arg: "merge".into(),
            message: format!(
                "{} of {} cases are in none of the folders (indices {}{}): run or resume their shards",
                missing.len(),
                head.cases,
                ids.join(", "),
                if missing.len() > 8 { ", ..." } else { "" }
            ),
        });
    }
    let merged = SweepFile {
        definition: head.definition.clone(),
        shard: None,
        cases: head.cases,
    };
    let rows: Vec<SweepRow> = cases
        .values()
        .flat_map(|(c, _)| c.rows.iter().cloned())
        .collect();
    publish(out, MARKER, |tmp| {
        write_file(&tmp.join(MARKER), &json(&merged))?;
        for (c, from) in cases.values() {
            let src = from.join(CASES).join(&c.case.id);
            copy_dir(&src, &tmp.join(CASES).join(&c.case.id))?;
        }
        aggregate::write(tmp, &head.definition, &rows, None)
    })?;
    Ok(rows)
}

fn copy_dir(from: &Path, to: &Path) -> Result<(), WriteError> {
    let io = |path: &Path, source: std::io::Error| WriteError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(to).map_err(|e| io(to, e))?;
    for e in std::fs::read_dir(from).map_err(|e| io(from, e))?.flatten() {
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target)?;
        } else {
            std::fs::copy(e.path(), &target).map_err(|err| io(&target, err))?;
        }
    }
    Ok(())
}
