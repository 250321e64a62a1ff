//! Resolving a parsed [`WorldFile`] into a [`Scenario`]: the robot and its two mismatched
//! copies, physics and timing, the initial state, effort limits and the world's reference; then
//! the name checks of [`super::check`].

use super::limits;
use super::schema::{InitialTable, PlantKind};
use super::source::locate;
use super::{Scenario, WorldError, WorldFile};
use crate::plant::{Ground, InitialState, LinearPlant, PlantConfig, SignalLayout, SolverOptions};
use crate::robot::{
    load_urdf, rpy_to_rotation, Inertial, Link, LoadOptions, RobotDescription, RootJoint,
};
use mpc_controllers::Profile;
use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use std::path::{Path, PathBuf};

/// Checks against one world file (its path and effective text, for lines).
pub(super) struct Checker<'a> {
    pub file: &'a Path,
    pub text: &'a str,
}

pub(super) fn finite_positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The robot three ways: as written, as the plant has it, as the model has it.
struct Robots {
    robot: RobotDescription,
    plant: RobotDescription,
    model: RobotDescription,
}

/// Control period, physics steps per period, control steps of the run.
struct Timing {
    period: f64,
    substeps: usize,
    steps: usize,
}

impl Checker<'_> {
    /// An error about `key`, with the key's line in the file.
    pub fn err(&self, key: &str, message: impl Into<String>) -> WorldError {
        WorldError {
            file: self.file.to_path_buf(),
            line: locate(self.text, key),
            key: key.into(),
            message: message.into(),
        }
    }

    pub fn finite(&self, key: &str, values: &[f64]) -> Result<(), WorldError> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.err(key, format!("must be finite numbers, got {values:?}")))
        }
    }

    fn dir(&self) -> PathBuf {
        self.file
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    pub fn resolve(&self, w: WorldFile) -> Result<Scenario, WorldError> {
        let name = w.name.clone().unwrap_or_else(|| {
            self.file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "world".into())
        });
        let robots = match w.plant.kind {
            PlantKind::Rapier => self.robots(&w)?,
            PlantKind::Linear => self.linear_robots(&w)?,
        };
        let plant = self.physics(&w)?;
        let timing = self.timing(&w)?;
        let initial = self.initial(&w, &robots.robot)?;
        let joint_limits = self.effort_limits(&w, &robots.plant)?;
        let drive = self.drive(&w, &robots.robot, &robots.plant, &joint_limits)?;
        if w.model.kind == super::ModelKind::Unicycle && drive.is_none() {
            return Err(self.err(
                "model.kind",
                "a unicycle model's inputs are (v, omega): it needs a driven robot ([plant.drive])",
            ));
        }
        let effort_limits = match &drive {
            Some(d) => vec![d.v_max, d.omega_max],
            None => joint_limits,
        };
        let motors = self.motors(&w, &robots.plant)?;
        let mut reference = Vec::new();
        for (sig, spec) in super::flatten(&w.reference) {
            let p = spec
                .to_profile(&self.dir())
                .map_err(|e| self.err(&format!("reference.{sig}"), e.to_string()))?;
            self.covers_run(&sig, &p, &timing)?;
            reference.push((sig, p));
        }
        let signals = match (&w.plant.kind, &w.plant.linear) {
            (PlantKind::Linear, Some(spec)) => SignalLayout::linear(spec),
            _ => SignalLayout::new(&robots.plant, w.root(), &w.sensors.links),
        };
        let mut scenario = Scenario {
            name,
            file: self.file.to_path_buf(),
            robot: robots.robot,
            plant_robot: robots.plant,
            model_robot: robots.model,
            plant,
            initial,
            effort_limits,
            motors,
            drive,
            noise: vec![0.0; signals.len()],
            delay: vec![0; signals.len()],
            signals,
            failure: Vec::new(),
            disturbances: Vec::new(),
            faults: Default::default(),
            period: timing.period,
            substeps: timing.substeps,
            steps: timing.steps,
            reference,
            world: w,
            text: String::new(),
        };
        self.check_names(&mut scenario)?;
        scenario.faults = self.faults(
            &scenario.world.faults,
            &scenario.actuated(),
            &scenario.effort_limits,
            scenario.signals.names(),
        )?;
        Ok(scenario)
    }

    /// A linear plant has no robot: an empty description (one massless root link, no joints),
    /// and the plant's spec checked by discretising it.
    fn linear_robots(&self, w: &WorldFile) -> Result<Robots, WorldError> {
        if w.robot.is_some() {
            return Err(self.err(
                "robot",
                "a linear plant (plant.kind = \"linear\") takes no [robot] table",
            ));
        }
        let Some(spec) = &w.plant.linear else {
            return Err(self.err(
                "plant.linear",
                "plant.kind = \"linear\" needs a [plant.linear] table",
            ));
        };
        LinearPlant::new(spec, w.physics.dt)
            .map_err(|e| self.err(&format!("plant.linear.{}", e.key), e.message))?;
        let empty = RobotDescription {
            name: "linear".into(),
            source: self.file.to_path_buf(),
            links: vec![Link {
                name: "plant".into(),
                inertial: None,
                collisions: Vec::new(),
                visuals: Vec::new(),
                parent_joint: None,
                child_joints: Vec::new(),
            }],
            joints: Vec::new(),
            root: 0,
        };
        Ok(Robots {
            robot: empty.clone(),
            plant: empty.clone(),
            model: empty,
        })
    }

    fn robots(&self, w: &WorldFile) -> Result<Robots, WorldError> {
        let Some(table) = &w.robot else {
            return Err(self.err(
                "robot",
                "missing [robot] table (required unless plant.kind = \"linear\")",
            ));
        };
        if w.plant.linear.is_some() {
            return Err(self.err("plant.linear", "needs plant.kind = \"linear\""));
        }
        let mut options = LoadOptions::default();
        if let Some(d) = &table.default_inertial {
            if !finite_positive(d.mass) || !d.inertia.iter().all(|v| finite_positive(*v)) {
                return Err(self.err(
                    "robot.default_inertial",
                    "mass and inertia must be positive finite numbers",
                ));
            }
            options.default_inertial = Some(Inertial {
                mass: d.mass,
                origin: Isometry3::identity(),
                inertia: Matrix3::from_diagonal(&Vector3::from(d.inertia)),
            });
        }
        let urdf_path = self.dir().join(&table.urdf);
        let robot =
            load_urdf(&urdf_path, &options).map_err(|e| self.err("robot.urdf", e.to_string()))?;
        for (side, m) in [
            ("plant.mismatch", &w.plant.mismatch),
            ("model.mismatch", &w.model.mismatch),
        ] {
            m.validate(&robot)
                .map_err(|e| self.err(side, e.to_string()))?;
        }
        let plant = w.plant.mismatch.apply(&robot);
        let model = w.model.mismatch.apply(&robot);
        if table.root != RootJoint::Fixed && plant.links[plant.root].inertial.is_none() {
            return Err(self.err(
                "robot.root",
                format!(
                    "root link '{}' has no <inertial>, so it cannot float",
                    plant.links[plant.root].name
                ),
            ));
        }
        Ok(Robots {
            robot,
            plant,
            model,
        })
    }

    fn physics(&self, w: &WorldFile) -> Result<PlantConfig, WorldError> {
        let p = &w.physics;
        self.finite("physics.gravity", &p.gravity)?;
        if !finite_positive(p.dt) {
            return Err(self.err(
                "physics.dt",
                format!("must be a positive number of seconds, got {}", p.dt),
            ));
        }
        let (preset_iterations, preset) = p.preset.settings(p.ground.is_some());
        let solver_iterations = p.solver_iterations.unwrap_or(preset_iterations);
        let max = limits::MAX_SOLVER_ITERATIONS;
        for (key, n, min) in [
            ("physics.solver_iterations", Some(solver_iterations), 1),
            ("physics.pgs_iterations", p.pgs_iterations, 1),
            (
                "physics.stabilization_iterations",
                p.stabilization_iterations,
                0,
            ),
        ] {
            match n {
                Some(n) if n < min => {
                    return Err(self.err(key, format!("must be at least {min}, got {n}")))
                }
                Some(n) if n > max => {
                    return Err(self.err(key, format!("must be at most {max}, got {n}")))
                }
                _ => {}
            }
        }
        let solver = SolverOptions {
            pgs_iterations: p.pgs_iterations.unwrap_or(preset.pgs_iterations),
            stabilization_iterations: p
                .stabilization_iterations
                .unwrap_or(preset.stabilization_iterations),
            warmstart_joints: p.warmstart_joints.unwrap_or(preset.warmstart_joints),
            ..preset
        };
        if let Some(g) = &p.ground {
            self.finite("physics.ground", &[g.height, g.friction])?;
            if g.friction < 0.0 {
                return Err(self.err("physics.ground.friction", "must not be negative"));
            }
        }
        Ok(PlantConfig {
            root: w.root(),
            gravity: Vector3::from(p.gravity),
            dt: p.dt,
            solver_iterations,
            solver,
            ground: p.ground.as_ref().map(|g| Ground {
                height: g.height,
                friction: g.friction,
            }),
        })
    }

    fn timing(&self, w: &WorldFile) -> Result<Timing, WorldError> {
        let s = &w.sim;
        if !finite_positive(s.duration) {
            return Err(self.err(
                "sim.duration",
                format!("must be a positive number of seconds, got {}", s.duration),
            ));
        }
        if !finite_positive(s.control_period) {
            return Err(self.err(
                "sim.control_period",
                format!(
                    "must be a positive number of seconds, got {}",
                    s.control_period
                ),
            ));
        }
        let dt = w.physics.dt;
        let ratio = s.control_period / dt;
        let substeps = ratio.round();
        if substeps < 1.0 || (ratio - substeps).abs() > 1e-6 * ratio.max(1.0) {
            return Err(self.err(
                "sim.control_period",
                format!(
                    "must be a whole number of physics steps: {} / {dt} = {ratio}",
                    s.control_period
                ),
            ));
        }
        if w.model.substeps == 0 {
            return Err(self.err("model.substeps", "must be at least 1"));
        }
        let (periods, physics_steps) = (s.duration / s.control_period, s.duration / dt);
        if periods > limits::MAX_CONTROL_STEPS || physics_steps > limits::MAX_PHYSICS_STEPS {
            return Err(self.err(
                "sim.duration",
                format!(
                    "{} s is {periods:.3e} control periods and {physics_steps:.3e} physics steps, \
                     beyond the limits of {:e} and {:e}",
                    s.duration,
                    limits::MAX_CONTROL_STEPS,
                    limits::MAX_PHYSICS_STEPS
                ),
            ));
        }
        Ok(Timing {
            period: s.control_period,
            substeps: substeps as usize,
            steps: (s.duration / s.control_period - 1e-9).ceil().max(1.0) as usize,
        })
    }

    fn initial(&self, w: &WorldFile, robot: &RobotDescription) -> Result<InitialState, WorldError> {
        let moving = robot.moving_joints();
        let names: Vec<&str> = moving
            .iter()
            .map(|&j| robot.joints[j].name.as_str())
            .collect();
        let default = InitialTable::default();
        let init = w.robot.as_ref().map_or(&default, |r| &r.initial);
        let mut q = vec![0.0; moving.len()];
        let mut v = vec![0.0; moving.len()];
        for (table, out, key) in [(&init.q, &mut q, "q"), (&init.v, &mut v, "v")] {
            for (j, val) in table {
                let k = names.iter().position(|n| n == j).ok_or_else(|| {
                    self.err(
                        &format!("robot.initial.{key}.{j}"),
                        format!(
                            "no moving joint '{j}' (moving joints: {})",
                            names.join(", ")
                        ),
                    )
                })?;
                self.finite(&format!("robot.initial.{key}.{j}"), &[*val])?;
                out[k] = *val;
            }
        }
        let i = init;
        for (k, vals) in [
            ("robot.initial.base_position", &i.base_position),
            ("robot.initial.base_rpy", &i.base_rpy),
            (
                "robot.initial.base_linear_velocity",
                &i.base_linear_velocity,
            ),
            (
                "robot.initial.base_angular_velocity",
                &i.base_angular_velocity,
            ),
        ] {
            self.finite(k, vals)?;
        }
        if w.root() == RootJoint::Fixed
            && (i.base_linear_velocity != [0.0; 3] || i.base_angular_velocity != [0.0; 3])
        {
            return Err(self.err(
                "robot.initial.base_linear_velocity",
                "a fixed root cannot have a base velocity",
            ));
        }
        Ok(InitialState {
            base_pose: Isometry3::from_parts(
                Translation3::from(Vector3::from(i.base_position)),
                rpy_to_rotation(i.base_rpy),
            ),
            base_linear_velocity: Vector3::from(i.base_linear_velocity),
            base_angular_velocity: Vector3::from(i.base_angular_velocity),
            q,
            v,
        })
    }

    /// A tabulated reference must reach the run's last control sample: past its end it would
    /// hold its last value, which no reference file means.
    fn covers_run(&self, sig: &str, p: &Profile, timing: &Timing) -> Result<(), WorldError> {
        let Profile::Table { times, .. } = p else {
            return Ok(());
        };
        let last_sample = (timing.steps.saturating_sub(1)) as f64 * timing.period;
        match times.last() {
            Some(&end) if end + 1e-9 * timing.period.max(1.0) < last_sample => Err(self.err(
                &format!("reference.{sig}"),
                format!("the reference ends at t = {end} s, before the run's last control sample at t = {last_sample} s (sim.duration = {} s)", timing.period * timing.steps as f64),
            )),
            _ => Ok(()),
        }
    }

    fn effort_limits(
        &self,
        w: &WorldFile,
        plant_robot: &RobotDescription,
    ) -> Result<Vec<f64>, WorldError> {
        let (actuated_names, mut effort_limits): (Vec<&str>, Vec<f64>) = match &w.plant.linear {
            Some(spec) => spec
                .inputs
                .iter()
                .map(|n| (n.as_str(), f64::INFINITY))
                .unzip(),
            None => plant_robot
                .actuated_joints()
                .iter()
                .map(|&j| {
                    let joint = &plant_robot.joints[j];
                    (
                        joint.name.as_str(),
                        joint.limits.effort.unwrap_or(f64::INFINITY),
                    )
                })
                .unzip(),
        };
        for (j, lim) in &w.plant.effort_limit {
            let key = format!("plant.effort_limit.{j}");
            let k = actuated_names.iter().position(|n| n == j).ok_or_else(|| {
                self.err(&key, format!("no actuated joint '{j}' (actuated: {}; a joint is actuated when its URDF <limit effort> is positive)", actuated_names.join(", ")))
            })?;
            if !(lim.is_finite() && *lim > 0.0) {
                return Err(self.err(&key, format!("must be a positive finite effort, got {lim}")));
            }
            effort_limits[k] = *lim;
        }
        Ok(effort_limits)
    }

    /// The motor of each actuated joint that `[plant.motor]` gives one.
    fn motors(
        &self,
        w: &WorldFile,
        plant_robot: &RobotDescription,
    ) -> Result<Vec<Option<crate::plant::motor::DcMotor>>, WorldError> {
        let actuated: Vec<&str> = plant_robot
            .actuated_joints()
            .iter()
            .map(|&j| plant_robot.joints[j].name.as_str())
            .collect();
        let mut out = vec![None; actuated.len()];
        for (j, m) in &w.plant.motor {
            let key = format!("plant.motor.{j}");
            if w.plant.linear.is_some() {
                return Err(self.err(&key, "a linear plant has no joints to put a motor on"));
            }
            let k = actuated.iter().position(|n| n == j).ok_or_else(|| {
                self.err(
                    &key,
                    format!(
                        "no actuated joint '{j}' (actuated: {})",
                        actuated.join(", ")
                    ),
                )
            })?;
            m.check()
                .map_err(|(field, what)| self.err(&format!("{key}.{field}"), what))?;
            out[k] = Some(*m);
        }
        Ok(out)
    }
}
