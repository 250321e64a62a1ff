//! The pipeline as one value: a [`Study`] is a world loaded and checked, its rig built and its
//! `[plan]` planned; it runs controllers and hands back their logs. The CLI and the tests use it.
//!
//! ```
//! use mpc_testbed::report;
//! use mpc_testbed::study::Study;
//! use mpc_testbed::world::{ControllerKind, Scenario, WorldError, NO_OVERRIDES};
//! use std::path::Path;
//!
//! # fn main() -> Result<(), WorldError> {
//! let path = Path::new("worlds/cart_pendulum_pid.toml");
//! // A world file with overrides, each checked like the file itself.
//! let study = Study::load(path, &["sim.duration=1", "model.mismatch.mass=1.2"])?;
//! let log = study.run(ControllerKind::Pid)?;
//! let summary = report::summarize(&study, &log);
//! assert_eq!(summary.status, "ok");
//!
//! // The same world edited in code: a small grid of plant mass mismatch.
//! let base = Scenario::load(path, &["sim.duration=1"])?;
//! for mass in [0.9, 1.1] {
//!     let mut world = base.world.clone();
//!     world.plant.mismatch.all.mass = mass;
//!     let study = Study::from_world(&world, &base.file, NO_OVERRIDES)?;
//!     let summary = report::summarize(&study, &study.run(ControllerKind::Lqr)?);
//!     assert_eq!(summary.status, "ok", "plant mass x{mass}");
//! }
//! # Ok(())
//! # }
//! ```
//!
//! A world can also be given as TOML text ([`Study::from_text`]); a controller spec built in
//! code runs with [`Study::run_spec`].

use crate::plan::{self, PlannedManoeuvre};
use crate::rig::Rig;
use crate::sim::{self, factory, RunLog};
use crate::tune;
use crate::world::{ControllerKind, ControllerSpec, PidTable, Scenario, WorldError, WorldFile};
use mpc_controllers::Profile;
use std::path::Path;

/// A world ready to run: resolved, its rig built, its plan made. See the module docs.
#[derive(Debug, Clone)]
pub struct Study {
    scenario: Scenario,
    rig: Rig,
    plan: Option<PlannedManoeuvre>,
    reference: Vec<(String, Profile)>,
}

impl Study {
    /// Loads a world file with `key.path=value` overrides, builds its rig and plans its `[plan]`.
    pub fn load<S: AsRef<str>>(path: &Path, overrides: &[S]) -> Result<Study, WorldError> {
        Study::new(Scenario::load(path, overrides)?)
    }

    /// A world given as TOML text, as if read from `file` (see [`Scenario::from_text`]).
    pub fn from_text<S: AsRef<str>>(
        text: &str,
        file: &Path,
        overrides: &[S],
    ) -> Result<Study, WorldError> {
        Study::new(Scenario::from_text(text, file, overrides)?)
    }

    /// A world built in code, as if read from `file` (see [`Scenario::from_world`]).
    pub fn from_world<S: AsRef<str>>(
        world: &WorldFile,
        file: &Path,
        overrides: &[S],
    ) -> Result<Study, WorldError> {
        Study::new(Scenario::from_world(world, file, overrides)?)
    }

    /// Builds the rig of a resolved world and plans its `[plan]` (its channels join the world's
    /// reference).
    pub fn new(scenario: Scenario) -> Result<Study, WorldError> {
        let rig = Rig::new(&scenario)?;
        let plan = plan::plan(&scenario, &rig)?;
        let mut reference = scenario.reference.clone();
        for (name, profile) in plan.iter().flat_map(|p| p.channels.iter()) {
            if reference.iter().any(|(n, _)| n == name) {
                return Err(scenario.error(
                    &format!("reference.{name}"),
                    "this channel also comes from [plan]; give it in one place",
                ));
            }
            reference.push((name.clone(), profile.clone()));
        }
        reference.sort_by(|a, b| a.0.cmp(&b.0));
        check_classic_tables(&scenario, &rig, &reference)?;
        Ok(Study {
            scenario,
            rig,
            plan,
            reference,
        })
    }

    /// The resolved world.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The rig every run of this study uses.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The planned (or read) `[plan]` manoeuvre.
    pub fn plan(&self) -> Option<&PlannedManoeuvre> {
        self.plan.as_ref()
    }

    /// The reference of every run: the world's channels and the plan's, in name order.
    pub fn reference(&self) -> &[(String, Profile)] {
        &self.reference
    }

    /// The world's name (output folders).
    pub fn name(&self) -> &str {
        &self.scenario.name
    }

    /// The controller `[controller] kind` names.
    pub fn default_controller(&self) -> ControllerKind {
        self.scenario.default_controller()
    }

    /// Runs controller `kind` from its `[controller.<kind>]` table.
    pub fn run(&self, kind: ControllerKind) -> Result<RunLog, WorldError> {
        self.run_spec(&self.scenario.controller(kind)?)
    }

    /// Runs the controller of `spec`. A PID with a `tune` table is tuned first (a relay
    /// experiment on a plant of the rig) and runs with the tuned gains; the log's `spec` records
    /// them.
    pub fn run_spec(&self, spec: &ControllerSpec) -> Result<RunLog, WorldError> {
        let names: Vec<String> = self.reference.iter().map(|(n, _)| n.clone()).collect();
        let signals = self.rig.signals(&names);
        let (spec, report) = match spec {
            ControllerSpec::Pid(PidTable {
                loops,
                tune: Some(t),
            }) => {
                let gains =
                    tune::tune(&self.scenario, &self.rig, loops, t, &signals).map_err(|e| {
                        self.scenario.error(
                            "controller.pid.tune",
                            format!("Ziegler-Nichols tuning: {e}"),
                        )
                    })?;
                let report = gains.report();
                let tuned = ControllerSpec::Pid(PidTable {
                    loops: gains.loops,
                    tune: None,
                });
                (tuned, report)
            }
            other => (other.clone(), Vec::new()),
        };
        let built = factory::build(&self.scenario, &self.rig, &spec, &signals, report)?;
        sim::run(&self.scenario, &self.rig, &self.reference, spec, built)
    }
}

/// Builds every classic controller table the world has (cheap: their laws are set up from the
/// table alone), so a bad one is an input error at load, naming its key, whichever kind runs.
fn check_classic_tables(
    scenario: &Scenario,
    rig: &Rig,
    reference: &[(String, Profile)],
) -> Result<(), WorldError> {
    let names: Vec<String> = reference.iter().map(|(n, _)| n.clone()).collect();
    let signals = rig.signals(&names);
    for kind in ControllerKind::CLASSIC {
        if let Some(spec) = scenario.world.controller.spec(kind) {
            let spec = scenario.cascaded(spec)?;
            factory::build(scenario, rig, &spec, &signals, Vec::new())?;
        }
    }
    Ok(())
}
