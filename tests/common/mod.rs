//! Helpers shared by the integration tests that run worlds: loading, running, reading logs, and
//! asserting a measured figure against its bound.
#![allow(dead_code)]

pub mod satellite;

use mpc_testbed::report::{summarize, Summary};
use mpc_testbed::sim::{RunLog, RunStatus};
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::path::{Path, PathBuf};

/// Every world file shipped in `worlds/`, sorted.
pub fn world_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// Root of the repository.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A file of `worlds/`.
pub fn world_path(name: &str) -> PathBuf {
    root().join("worlds").join(name)
}

/// The robot of `assets/<name>`, loaded with the default options.
pub fn asset_robot(name: &str) -> mpc_testbed::robot::RobotDescription {
    mpc_testbed::robot::load_urdf(
        &root().join("assets").join(name),
        &mpc_testbed::robot::LoadOptions::default(),
    )
    .unwrap()
}

/// Loads `worlds/<name>` with `key=value` overrides; panics with the load error.
pub fn load(name: &str, set: &[&str]) -> Study {
    Study::load(&world_path(name), set).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `kind` on the scenario, asserts the run ended ok, returns the log and its summary.
pub fn run_ok(scenario: &Study, kind: ControllerKind) -> (RunLog, Summary) {
    let log = scenario.run(kind).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        log.status,
        RunStatus::Ok,
        "{} {kind}: {:?}",
        scenario.name(),
        log.status
    );
    let summary = summarize(scenario, &log);
    (log, summary)
}

/// The true plant signal `name` over the log.
pub fn col(log: &RunLog, name: &str) -> Vec<f64> {
    let i = log
        .signals
        .iter()
        .position(|s| s == name)
        .unwrap_or_else(|| panic!("no signal {name} in {:?}", log.signals));
    log.records.iter().map(|r| r.truth[i]).collect()
}

/// The measured signal `name` over the log.
pub fn measured(log: &RunLog, name: &str) -> Vec<f64> {
    let i = log.signals.iter().position(|s| s == name).unwrap();
    log.records.iter().map(|r| r.measured[i]).collect()
}

/// The effort of actuated joint `joint` over the log.
pub fn effort(log: &RunLog, joint: &str) -> Vec<f64> {
    let j = log.joints.iter().position(|s| s == joint).unwrap();
    log.records.iter().map(|r| r.u[j]).collect()
}

/// Mean Euclidean tip error of a run.
pub fn tip_mean(s: &Summary) -> f64 {
    s.tracking_error.positions["tip_position"].mean_norm
}

/// Asserts a figure that must stay small: `value <= bound`, where `measured` is the value the
/// docs quote (the bound sits at about twice it, so a threefold regression fails). Printed.
pub fn at_most(what: &str, value: f64, measured: f64, bound: f64) {
    assert!(
        bound >= measured,
        "{what}: bound {bound:e} below the measured {measured:e}"
    );
    println!("{what}: {value:.4e} (measured {measured:.3e}, bound {bound:.1e})");
    assert!(
        value <= bound,
        "{what}: {value:e} above its bound {bound:e} (measured {measured:e})"
    );
}

/// Asserts a figure that must stay large: `value >= bound` (measured as for [`at_most`]).
pub fn at_least(what: &str, value: f64, measured: f64, bound: f64) {
    assert!(
        bound <= measured,
        "{what}: bound {bound:e} above the measured {measured:e}"
    );
    println!("{what}: {value:.4e} (measured {measured:.3e}, bound {bound:.1e})");
    assert!(
        value >= bound,
        "{what}: {value:e} below its bound {bound:e} (measured {measured:e})"
    );
}

/// Asserts `lo <= value <= hi` for a figure measured at `measured`.
pub fn within(what: &str, value: f64, measured: f64, lo: f64, hi: f64) {
    assert!(
        lo <= measured && measured <= hi,
        "{what}: band [{lo:e}, {hi:e}] leaves out the measured {measured:e}"
    );
    println!("{what}: {value:.4e} (measured {measured:.3e}, band [{lo:.3e}, {hi:.3e}])");
    assert!(
        lo <= value && value <= hi,
        "{what}: {value:e} outside [{lo:e}, {hi:e}] (measured {measured:e})"
    );
}
