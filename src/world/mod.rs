//! World files: TOML scenarios -> [`Scenario`]: parsed, checked and resolved, nothing built.
//!
//! Every name a world uses (sensor, failure and reference signals, `[plan]` keys and terminal
//! names, disturbance links, controller tables and loops, effort-limit and initial-state joints)
//! is checked here, against the signal names that follow from the robot description
//! ([`SignalLayout`], the function the plant reads them with). Errors name the file, the line
//! and the key path.
//!
//! Overrides (`--set key.path=value`) edit the TOML document before it is parsed, so an override
//! is checked exactly like the file itself.

mod check;
pub mod controller;
mod drive;
pub mod faults;
pub mod identify;
pub mod limits;
pub mod model_file;
mod profile;
mod resolve;
pub mod schema;
mod source;

pub use controller::*;
pub use profile::{read_csv_column, ProfileError};
pub use schema::*;
pub use source::{apply_overrides, OverrideError};

use crate::plant::{InitialState, PlantConfig, SignalLayout};
use crate::robot::RobotDescription;
use mpc_controllers::Profile;
use std::path::{Path, PathBuf};

/// No `--set` overrides, for [`Scenario::load`] and `Study::load`.
pub const NO_OVERRIDES: &[&str] = &[];

/// A bad world file (or override): names the file, the line where known, the key and the problem.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}{}: {key}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct WorldError {
    pub file: PathBuf,
    pub line: Option<usize>,
    /// Dotted key path, e.g. `sim.control_period`.
    pub key: String,
    pub message: String,
}

/// A `[failure] max_abs` bound on a signal.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureBound {
    /// Index in [`Scenario::signals`].
    pub signal: usize,
    pub name: String,
    pub max_abs: f64,
}

/// A `[[disturbance]]` with its link resolved.
#[derive(Debug, Clone)]
pub struct Disturbance {
    /// Link index in the robot description.
    pub link: usize,
    pub spec: DisturbanceSpec,
}

/// A world file loaded, checked and resolved: everything a rig and a run need, as plain data.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name used for output folders.
    pub name: String,
    /// The world file.
    pub file: PathBuf,
    /// The parsed file (after overrides), for controller tables and echoing.
    pub world: WorldFile,
    /// The robot as the URDF describes it (before any mismatch).
    pub robot: RobotDescription,
    /// The robot as the plant has it (after `[plant.mismatch]`).
    pub plant_robot: RobotDescription,
    /// The robot as the controller's model has it (after `[model.mismatch]`).
    pub model_robot: RobotDescription,
    pub plant: PlantConfig,
    pub initial: InitialState,
    /// Bound of each input: the effort of each actuated joint (URDF, or `[plant.effort_limit]`),
    /// or with a drive its `v_max`, `omega_max`.
    pub effort_limits: Vec<f64>,
    /// The DC motor of each actuated joint that has one (`[plant.motor]`).
    pub motors: Vec<Option<crate::plant::motor::DcMotor>>,
    /// The differential drive of `[plant.drive]`: the inputs are then `(v, omega)`
    /// ([`crate::plant::DRIVE_INPUTS`]).
    pub drive: Option<crate::plant::WheelDrive>,
    /// The plant's signals (measured channels and the logged true state).
    pub signals: SignalLayout,
    /// Standard deviation of the measurement noise per signal.
    pub noise: Vec<f64>,
    /// Delay in control samples per signal.
    pub delay: Vec<usize>,
    pub failure: Vec<FailureBound>,
    pub disturbances: Vec<Disturbance>,
    /// `[faults]` resolved.
    pub faults: faults::Faults,
    /// Control period (s) and physics steps per period.
    pub period: f64,
    pub substeps: usize,
    /// Number of control steps in the run.
    pub steps: usize,
    /// The world's own reference channels, in name order (a `[plan]` adds its channels to these
    /// when it is planned: [`crate::study::Study::reference`]).
    pub reference: Vec<(String, Profile)>,
    text: String,
}

impl Scenario {
    /// Loads a world file with `key.path=value` overrides applied.
    pub fn load<S: AsRef<str>>(path: &Path, overrides: &[S]) -> Result<Scenario, WorldError> {
        let text =
            crate::bounded::read_to_string(path, crate::bounded::MAX_TEXT_BYTES).map_err(|e| {
                WorldError {
                    file: path.to_path_buf(),
                    line: None,
                    key: "(file)".into(),
                    message: format!("cannot read: {e}"),
                }
            })?;
        Scenario::from_text(&text, path, overrides)
    }

    /// A world given as TOML text, as if read from `file` (relative paths in it resolve against
    /// `file`'s folder; errors name `file`), with overrides applied.
    pub fn from_text<S: AsRef<str>>(
        text: &str,
        file: &Path,
        overrides: &[S],
    ) -> Result<Scenario, WorldError> {
        let text = apply_overrides(text, overrides).map_err(|e| WorldError {
            file: file.to_path_buf(),
            line: None,
            key: e.key,
            message: e.problem,
        })?;
        let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut kinds = ControllerKind::CLASSIC.map(ControllerKind::name).to_vec();
        kinds.push(ControllerKind::TiltMpc.name());
        let text = model_file::inline_model_files(&text, &dir, &kinds).map_err(|e| WorldError {
            file: file.to_path_buf(),
            line: source::locate(&text, &e.key),
            key: e.key,
            message: e.message,
        })?;
        let world = source::parse_world(&text, file)?;
        let checker = resolve::Checker { file, text: &text };
        let mut scenario = checker.resolve(world)?;
        scenario.text = text;
        Ok(scenario)
    }

    /// A world built in code, as if read from `file` (see [`Scenario::from_text`]); its TOML text
    /// is what `world.toml` of a run records.
    pub fn from_world<S: AsRef<str>>(
        world: &WorldFile,
        file: &Path,
        overrides: &[S],
    ) -> Result<Scenario, WorldError> {
        let text = toml::to_string(world).map_err(|e| WorldError {
            file: file.to_path_buf(),
            line: None,
            key: "(document)".into(),
            message: format!("cannot write the world as TOML: {e}"),
        })?;
        Scenario::from_text(&text, file, overrides)
    }

    /// An error about `key`, with the key's line in the file.
    pub fn error(&self, key: &str, message: impl Into<String>) -> WorldError {
        resolve::Checker {
            file: &self.file,
            text: &self.text,
        }
        .err(key, message)
    }

    /// Folder of the world file (relative paths inside it resolve against this).
    pub fn dir(&self) -> PathBuf {
        self.file
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    /// The effective world (after overrides) as TOML text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The controller `[controller] kind` names.
    pub fn default_controller(&self) -> ControllerKind {
        self.world.controller.kind
    }

    /// The spec of controller `kind` from its `[controller.<kind>]` table.
    /// With `faults.solver_iterations`, the controller's QP solver is capped at that many
    /// iterations (a controller without one is an error).
    pub fn controller(&self, kind: ControllerKind) -> Result<ControllerSpec, WorldError> {
        let mut spec = self.world.controller.spec(kind).ok_or_else(|| {
            let key = format!("controller.{kind}");
            self.error(&key, format!("the world has no [{key}] table"))
        })?;
        if let Some(n) = self.faults.solver_iterations {
            match &mut spec {
                ControllerSpec::Mpc(s) | ControllerSpec::Ampc(s) => s.qp.max_iter = n,
                ControllerSpec::Nmpc(s) => s.qp.max_iter = n,
                _ => {
                    return Err(self.error(
                        "faults.solver_iterations",
                        format!(
                        "the {kind} controller has no QP solver to cap (mpc, ampc and nmpc have)"
                    ),
                    ))
                }
            }
        }
        self.cascaded(spec)
    }

    /// `spec` as the outer loop of the world's cascade when `[controller.cascade]` lists its kind
    /// in `outer`, else `spec` itself.
    pub fn cascaded(&self, spec: ControllerSpec) -> Result<ControllerSpec, WorldError> {
        let Some(c) = &self.world.controller.cascade else {
            return Ok(spec);
        };
        let kind = spec.kind();
        if !c.outer.contains(&kind) {
            return Ok(spec);
        }
        let key = "controller.cascade";
        if matches!(&spec, ControllerSpec::Pid(t) if t.tune.is_some()) {
            return Err(self.error(
                &format!("{key}.outer"),
                "a tuned pid (controller.pid.tune) cannot be an outer loop: give its gains",
            ));
        }
        if c.outer.contains(&c.inner) {
            return Err(self.error(
                &format!("{key}.outer"),
                format!(
                    "{} is the inner loop; it cannot also run over itself",
                    c.inner
                ),
            ));
        }
        let inner = self.world.controller.spec(c.inner).ok_or_else(|| {
            self.error(
                &format!("{key}.inner"),
                format!("the world has no [controller.{}] table", c.inner),
            )
        })?;
        if matches!(&inner, ControllerSpec::Pid(t) if t.tune.is_some()) {
            return Err(self.error(
                &format!("{key}.inner"),
                "a tuned pid (controller.pid.tune) cannot be an inner loop: give its gains",
            ));
        }
        Ok(ControllerSpec::Cascade(Box::new(CascadeSpec {
            outer: spec,
            inner,
            sets: c.sets.clone(),
            every: c.every,
        })))
    }

    /// The linear plant's spec, for a world with `[plant] kind = "linear"`.
    pub fn linear(&self) -> Option<&crate::plant::LinearPlantSpec> {
        match self.world.plant.kind {
            PlantKind::Linear => self.world.plant.linear.as_ref(),
            PlantKind::Rapier => None,
        }
    }

    /// Names of the actuated joints (a linear plant's inputs), in effort order.
    pub fn actuated(&self) -> Vec<String> {
        if self.drive.is_some() {
            return crate::plant::DRIVE_INPUTS.map(String::from).to_vec();
        }
        if let Some(spec) = self.linear() {
            return spec.inputs.clone();
        }
        self.plant_robot
            .actuated_joints()
            .iter()
            .map(|&j| self.plant_robot.joints[j].name.clone())
            .collect()
    }
}
