//! Robustness sweeps: one world run over a grid or a Monte Carlo sample of overrides, with
//! several controllers, in parallel, resumable and shardable across machines.
//!
//! A sweep is a [`SweepDef`] (world, controllers, fixed `--set` overrides, and what varies); it
//! expands to [`Case`]s, each a list of `key=value` overrides applied like `--set`. Each case
//! loads the world with its overrides and runs every controller; each (case, controller) is one
//! [`SweepRow`]. Cases run one per rayon task; a Monte Carlo case draws its values from its own
//! generator (seed, stream = case index), and a run's sensor noise comes from the world's
//! `sim.seed`, so rows do not depend on the number of jobs, on the order cases finish in, or on
//! sharding.
//!
//! With an output folder ([`Options::out`]) a sweep writes `sweep.json` (the definition) first,
//! then `cases/<case-id>/` as each case finishes (the run folder of each controller, as `run`
//! writes it, and `case.json` with the case's rows), each case written into a temporary folder
//! and renamed, so an interrupted sweep keeps every finished case and nothing half-written;
//! `--resume` skips the cases present. At the end it writes the aggregate of the cases it has:
//! `sweep.csv`, `sweep.md`, `sweep.png` / `sweep.svg` and `report.html` ([`aggregate`]).
//!
//! ```no_run
//! use mpc_testbed::sweep::{self, parse_grid, Options, SweepDef};
//!
//! # fn main() -> Result<(), sweep::SweepError> {
//! let def = SweepDef {
//!     world: "worlds/satellite_rendezvous.toml".into(),
//!     controllers: vec!["nmpc".into(), "ampc".into()],
//!     set: vec![],
//!     axes: vec![parse_grid("model.mismatch.link.base.mass=0.7:1.3:3")?],
//!     monte_carlo: None,
//!     metric: "error_mean".into(),
//! };
//! let result = sweep::run(&def, &Options::default())?;
//! for row in &result.rows {
//!     println!("{} {:?} {} {}", row.case, row.params, row.controller, row.status);
//! }
//! # Ok(())
//! # }
//! ```

pub mod aggregate;
mod exec;
pub mod folder;
pub mod spec;

pub use exec::{run, run_cases, Options, SweepResult};
pub use spec::{
    parse_dist, parse_grid, parse_shard, parse_values, Axis, Case, Dist, MonteCarlo, Shard,
    SweepDef, MAX_SWEEP_CASES, SHARD_VARIABLES,
};

use crate::report::compare::Row;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The metric columns a sweep ranks, plots and summarises (lower is better for each).
pub const METRICS: [&str; 5] = [
    "error_mean",
    "error_max",
    "effort_rms",
    "settling_time_s",
    "steady_state_error",
];

/// One controller in one case.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepRow {
    /// The case's folder name.
    pub case: String,
    pub index: usize,
    /// The case's varied keys and values (override text).
    pub params: Vec<(String, String)>,
    pub controller: String,
    /// `ok`, `failed` or `controller_error` (the run's status), `error` (the case's world or a
    /// file could not be built or written), `panic` or `timeout`.
    pub status: String,
    /// Why, for every status but `ok`.
    pub detail: Option<String>,
    /// The run's figures (absent when it did not run).
    pub metrics: Option<Row>,
}

impl SweepRow {
    /// True when the run ended `ok`.
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }

    /// The value of metric `name` (one of [`METRICS`]).
    pub fn metric(&self, name: &str) -> Option<f64> {
        let m = self.metrics.as_ref()?;
        match name {
            "error_mean" => m.error_mean,
            "error_max" => m.error_max,
            "effort_rms" => Some(m.effort_rms),
            "settling_time_s" => m.settling_time_s,
            "steady_state_error" => m.steady_state_error,
            _ => None,
        }
    }
}

/// Why a sweep (or a merge) could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A command-line argument or a definition field is wrong.
    #[error("{arg}: {message}")]
    Arg { arg: String, message: String },
    /// The base world (without the varied keys) does not load.
    #[error(transparent)]
    World(#[from] crate::world::WorldError),
    /// A sweep folder's file is missing, unreadable or not what it should be.
    #[error("{}: {message}", path.display())]
    Folder { path: PathBuf, message: String },
    /// A file could not be written.
    #[error(transparent)]
    Write(#[from] crate::report::WriteError),
}

impl SweepError {
    fn folder(path: impl Into<PathBuf>, message: impl Into<String>) -> SweepError {
        SweepError::Folder {
            path: path.into(),
            message: message.into(),
        }
    }
}
