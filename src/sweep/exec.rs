//! Running the cases: one rayon task per case, each case's failures (a world that does not load,
//! a panic, a timeout) recorded as rows, the sweep going on.

use super::{aggregate, folder, Case, Shard, SweepDef, SweepError, SweepRow};
use crate::report::compare::Row;
use crate::report::{summarize, write_run};
use crate::study::Study;
use crate::world::{ControllerKind, Scenario};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// How a sweep runs.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Cases run at once (default: the machine's cores).
    pub jobs: Option<usize>,
    /// Run only this slice of the cases.
    pub shard: Option<Shard>,
    /// A case still running after this long is recorded as `timeout` and the sweep goes on
    /// (its thread is left to finish on its own; its results are discarded).
    pub case_timeout: Option<Duration>,
    /// Write the sweep folder here (none: rows in memory only).
    pub out: Option<PathBuf>,
    /// Keep the cases already in `out` and run only the missing ones.
    pub resume: bool,
}

/// What a sweep (or one shard of it) gave.
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// Every row of the cases of this run (those resumed included), in case then controller
    /// order.
    pub rows: Vec<SweepRow>,
    /// Cases in this run's slice.
    pub cases: usize,
    /// Cases run now (the rest were already in the folder).
    pub ran: usize,
    /// Wall time of the cases run now (s).
    pub wall_time_s: f64,
    /// Why the sweep stopped before its last case (SIGINT / SIGTERM), if it did: the cases
    /// finished are kept, the rest left for `--resume`.
    pub interrupted: Option<String>,
}

impl SweepResult {
    /// Rows that did not end `ok`.
    pub fn failed(&self) -> usize {
        self.rows.iter().filter(|r| !r.ok()).count()
    }
}

/// The number of worker threads: `--jobs`, or one per core.
fn job_count(opts: &Options) -> Result<usize, SweepError> {
    let jobs = opts.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        return Err(SweepError::Arg {
            arg: "--jobs".into(),
            message: "0 jobs: give at least 1".into(),
        });
    }
    Ok(jobs)
}

/// Runs the sweep `def` (see the module docs of [`super`]).
pub fn run(def: &SweepDef, opts: &Options) -> Result<SweepResult, SweepError> {
    def.check()?;
    job_count(opts)?;
    let base = Scenario::load(&def.world, &def.set)?;
    let kinds: Vec<ControllerKind> = def
        .controllers
        .iter()
        .map(|c| c.parse().expect("checked by def.check"))
        .collect();
    for &k in &kinds {
        base.controller(k)?;
    }
    let cases: Vec<Case> = def
        .cases()
        .into_iter()
        .filter(|c| opts.shard.is_none_or(|s| s.contains(c.index)))
        .collect();
    let mut done = match &opts.out {
        Some(dir) => folder::prepare(dir, def, opts.shard, opts.resume)?,
        None => BTreeMap::new(),
    };
    let todo: Vec<Case> = cases
        .iter()
        .filter(|c| !done.contains_key(&c.index))
        .cloned()
        .collect();
    let start = Instant::now();
    let shared = Arc::new((def.clone(), kinds));
    let fresh = run_cases(&todo, &def.controllers, opts, move |case, dir| {
        run_case(&shared.0, &shared.1, case, dir)
    })?;
    let wall_time_s = start.elapsed().as_secs_f64();
    let ran = fresh.iter().filter(|r| r.is_some()).count();
    for (case, rows) in todo.iter().zip(fresh) {
        if let Some(rows) = rows {
            done.insert(case.index, rows);
        }
    }
    let finished = done.len();
    let rows: Vec<SweepRow> = cases
        .iter()
        .filter_map(|c| done.remove(&c.index))
        .flatten()
        .collect();
    let interrupted = (ran < todo.len()).then(|| {
        format!(
            "{}: {finished} of {} cases finished; --resume runs the rest",
            crate::interrupt::requested().unwrap_or("a stop request"),
            cases.len()
        )
    });
    if let Some(dir) = &opts.out {
        folder::remove_temporaries(dir);
        let note = interrupted.as_ref().map(|w| format!("interrupted: {w}"));
        aggregate::write(dir, def, &rows, note.as_deref())?;
    }
    Ok(SweepResult {
        rows,
        cases: cases.len(),
        ran,
        wall_time_s,
        interrupted,
    })
}

/// Runs `run` on each case, `opts.jobs` at a time, and gives each case's rows in the order of
/// `cases`. `run` gets the folder to write the case's run files into (with `opts.out`); a panic
/// in it, or a case over `opts.case_timeout`, gives one failed row per controller. With
/// `opts.out`, each case's folder is committed (case.json, then a rename) as it finishes.
/// After SIGINT / SIGTERM ([`crate::interrupt`]) no case starts, and a case with an
/// `interrupted` run is not committed: both give `None`.
pub fn run_cases<F>(
    cases: &[Case],
    controllers: &[String],
    opts: &Options,
    run: F,
) -> Result<Vec<Option<Vec<SweepRow>>>, SweepError>
where
    F: Fn(&Case, Option<&Path>) -> Vec<SweepRow> + Send + Sync + 'static,
{
    let jobs = job_count(opts)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SweepError::Arg {
            arg: "--jobs".into(),
            message: format!("cannot start {jobs} threads: {e}"),
        })?;
    let run = Arc::new(run);
    let task = crate::progress::Task::start("sweep", Some(cases.len() as u64));
    let (finished, failed) = (AtomicUsize::new(0), AtomicUsize::new(0));
    pool.install(|| {
        cases
            .par_iter()
            .map(|case| {
                if crate::interrupt::requested().is_some() {
                    return Ok(None);
                }
                let Some(rows) = one_case(case, controllers, opts, &run)? else {
                    return Ok(None);
                };
                let bad = rows.iter().filter(|r| !r.ok()).count();
                let f = failed.fetch_add(bad, Ordering::SeqCst) + bad;
                task.set(finished.fetch_add(1, Ordering::SeqCst) as u64 + 1);
                if f > 0 {
                    task.message(&format!("sweep ({f} runs failed)"));
                }
                Ok(Some(rows))
            })
            .collect()
    })
}

fn one_case<F>(
    case: &Case,
    controllers: &[String],
    opts: &Options,
    run: &Arc<F>,
) -> Result<Option<Vec<SweepRow>>, SweepError>
where
    F: Fn(&Case, Option<&Path>) -> Vec<SweepRow> + Send + Sync + 'static,
{
    let tmp = opts
        .out
        .as_deref()
        .map(|d| folder::temporary(d, &case.id, "run"));
    let failure = |status: &str, detail: String| failed_rows(case, controllers, status, &detail);
    let (rows, tmp) = match opts.case_timeout {
        None => {
            let rows = catch(|| run(case, tmp.as_deref()))
                .unwrap_or_else(|m| failure("panic", format!("the case panicked: {m}")));
            (rows, tmp)
        }
        Some(limit) => {
            let (tx, rx) = mpsc::channel();
            let (run, owned, dir) = (Arc::clone(run), case.clone(), tmp.clone());
            std::thread::spawn(move || {
                let _ = tx.send(catch(|| run(&owned, dir.as_deref())));
            });
            match rx.recv_timeout(limit) {
                Ok(Ok(rows)) => (rows, tmp),
                Ok(Err(m)) => (failure("panic", format!("the case panicked: {m}")), tmp),
                Err(_) => {
                    let rows = failure(
                        "timeout",
                        format!("over --case-timeout {} s", limit.as_secs_f64()),
                    );
                    let fresh = opts
                        .out
                        .as_deref()
                        .map(|d| folder::temporary(d, &case.id, "timeout"));
                    (rows, fresh)
                }
            }
        }
    };
    if rows.iter().any(|r| r.status == INTERRUPTED) {
        if let Some(tmp) = tmp {
            let _ = std::fs::remove_dir_all(tmp);
        }
        return Ok(None);
    }
    if let (Some(dir), Some(tmp)) = (opts.out.as_deref(), tmp) {
        folder::commit(dir, &tmp, case, &rows)?;
    }
    Ok(Some(rows))
}

/// The status of a run stopped by SIGINT / SIGTERM.
const INTERRUPTED: &str = "interrupted";

/// `f()`, or the panic's message.
fn catch<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
        p.downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".into())
    })
}

/// One row per controller, all with `status` and `detail`.
pub(super) fn failed_rows(
    case: &Case,
    controllers: &[String],
    status: &str,
    detail: &str,
) -> Vec<SweepRow> {
    controllers
        .iter()
        .map(|c| row(case, c, status, Some(detail.to_string()), None))
        .collect()
}

fn row(
    case: &Case,
    controller: &str,
    status: &str,
    detail: Option<String>,
    metrics: Option<Row>,
) -> SweepRow {
    SweepRow {
        case: case.id.clone(),
        index: case.index,
        params: case.params.clone(),
        controller: controller.to_string(),
        status: status.to_string(),
        detail,
        metrics,
    }
}

/// Loads the case's world and runs each controller; with `dir`, writes each run folder there.
fn run_case(
    def: &SweepDef,
    kinds: &[ControllerKind],
    case: &Case,
    dir: Option<&Path>,
) -> Vec<SweepRow> {
    let names: Vec<String> = kinds.iter().map(|k| k.name().to_string()).collect();
    let mut overrides = def.set.clone();
    overrides.extend(case.overrides());
    let study = match catch(|| Study::load(&def.world, &overrides)) {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => return failed_rows(case, &names, "error", &e.to_string()),
        Err(m) => return failed_rows(case, &names, "panic", &format!("loading panicked: {m}")),
    };
    kinds
        .iter()
        .map(|&kind| {
            catch(|| run_one(&study, kind, case, dir)).unwrap_or_else(|m| {
                row(
                    case,
                    kind.name(),
                    "panic",
                    Some(format!("the run panicked: {m}")),
                    None,
                )
            })
        })
        .collect()
}

fn run_one(study: &Study, kind: ControllerKind, case: &Case, dir: Option<&Path>) -> SweepRow {
    let log = match study.run(kind) {
        Ok(l) => l,
        Err(e) => return row(case, kind.name(), "error", Some(e.to_string()), None),
    };
    let summary = summarize(study, &log);
    if let Some(d) = dir {
        if let Err(e) = write_run(&d.join(kind.name()), study, &log, &summary) {
            return row(case, kind.name(), "error", Some(e.to_string()), None);
        }
    }
    // "ok", or "failed: why" / "controller_error: why".
    let (status, detail) = match summary.status.split_once(": ") {
        Some((s, d)) => (s.to_string(), Some(d.to_string())),
        None => (summary.status.clone(), None),
    };
    row(
        case,
        kind.name(),
        &status,
        detail,
        Some(Row::of(&summary, None)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::parse_values;

    fn cases() -> Vec<Case> {
        SweepDef {
            world: "w.toml".into(),
            controllers: vec!["pid".into()],
            set: vec![],
            axes: vec![parse_values("k=0,1,2,3").unwrap()],
            monte_carlo: None,
            metric: "error_mean".into(),
        }
        .cases()
    }

    #[test]
    fn a_panic_and_a_timeout_are_failed_rows_and_the_rest_run() {
        let tmp = tempfile::tempdir().unwrap();
        let opts = Options {
            jobs: Some(2),
            // Long enough for a panic's backtrace to be printed on a loaded machine.
            case_timeout: Some(Duration::from_millis(2000)),
            out: Some(tmp.path().to_path_buf()),
            ..Options::default()
        };
        let controllers = ["pid".to_string()];
        let rows = run_cases(&cases(), &controllers, &opts, |case, dir| {
            match case.index {
                1 => panic!("case one breaks"),
                2 => std::thread::sleep(Duration::from_secs(8)),
                _ => {}
            }
            let dir = dir.expect("a folder with opts.out");
            std::fs::create_dir_all(dir.join("pid")).unwrap();
            vec![row(case, "pid", "ok", None, None)]
        })
        .unwrap();
        let rows: Vec<Vec<SweepRow>> = rows.into_iter().map(|r| r.unwrap()).collect();
        let status: Vec<&str> = rows.iter().map(|r| r[0].status.as_str()).collect();
        assert_eq!(status, ["ok", "panic", "timeout", "ok"]);
        assert!(rows[1][0]
            .detail
            .as_ref()
            .unwrap()
            .contains("case one breaks"));
        let on_disk = folder::read_cases(tmp.path()).unwrap();
        assert_eq!(on_disk.len(), 4);
        assert_eq!(on_disk[&2].rows[0].status, "timeout");
        assert!(tmp.path().join("cases/c0000/pid").is_dir());
        assert!(!tmp.path().join("cases/c0002/pid").exists());
    }
}
