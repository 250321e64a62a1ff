//! The closed loop: every control period, read the sensors, step the controller, hold its effort
//! (zero-order hold) over the physics substeps, log. A run ends at its duration or at a failure
//! condition; either way the log so far is kept and the status says which.

mod delay;
mod disturb;
pub mod factory;
pub mod faults;
pub mod imu;
mod log;
pub mod plants;
pub mod sensors;

pub use delay::InputDelay;
pub use disturb::Disturbances;
pub use faults::FaultCounts;
pub use log::{Record, RunLog, RunStatus};

use crate::rig::{Rig, StateMap};
use crate::world::{ControllerSpec, Scenario, WorldError};
use factory::Built;
use faults::FaultState;
use mpc_controllers::{Command, Controller, Observation, Preview, Profile, SolveStatus};
use nalgebra::{DVector, Vector3};
use plants::SimPlant;
use sensors::Sensors;
use std::time::Instant;

/// Runs `built` (the controller of `spec`) on a new plant of the rig, tracking `reference`
/// (channels in name order), for the world's duration.
pub fn run(
    scenario: &Scenario,
    rig: &Rig,
    reference: &[(String, Profile)],
    spec: ControllerSpec,
    built: Built,
) -> Result<RunLog, WorldError> {
    let plant = new_plant(scenario, rig)?;
    let mut run = ClosedLoop::new(scenario, rig, reference, plant, built);
    run.imu = imu::Imu::from_scenario(scenario, rig)?;
    let start = Instant::now();
    // The true signals at the start of each period are those read at the end of the previous one.
    let mut truth = run.plant.read(rig.layout());
    let mut status = run.non_finite(&truth, 0.0).unwrap_or(RunStatus::Ok);
    let progress = crate::progress::Task::start(
        &format!("run {}", spec.kind().name()),
        Some(scenario.steps as u64),
    );
    if status == RunStatus::Ok {
        for k in 0..scenario.steps {
            progress.set(k as u64);
            if let Some(signal) = crate::interrupt::requested() {
                status = RunStatus::Interrupted(format!(
                    "{signal} at t = {:.4} s",
                    k as f64 * scenario.period
                ));
                break;
            }
            match run.period(k, truth) {
                Ok(next) => truth = next,
                Err(end) => {
                    status = end;
                    break;
                }
            }
        }
    }
    if let (RunStatus::Ok, Some(first)) = (&status, &run.first_model_error) {
        status = RunStatus::ControllerError(format!(
            "model error in {} steps, the first {first}",
            run.model_error_steps
        ));
    }
    let wall_time = start.elapsed().as_secs_f64();
    Ok(run.finish(spec, status, wall_time))
}

/// A fresh plant of the rig: the linear plant of a linear world, else the robot.
pub fn new_plant(scenario: &Scenario, rig: &Rig) -> Result<Box<dyn SimPlant>, WorldError> {
    match rig.linear_plant() {
        Some(p) => Ok(Box::new(p.map_err(|e| {
            scenario.error(&format!("plant.linear.{}", e.key), e.message)
        })?)),
        None => {
            let plant = rig
                .plant()
                .map_err(|e| scenario.error("robot", e.to_string()))?;
            Ok(match rig.drive() {
                Some(d) => Box::new(plants::DrivenPlant::new(plant, d.clone())),
                None => Box::new(plant),
            })
        }
    }
}

/// The state of a run between control periods.
struct ClosedLoop<'a> {
    scenario: &'a Scenario,
    rig: &'a Rig,
    reference: &'a [(String, Profile)],
    plant: Box<dyn SimPlant>,
    controller: Box<dyn Controller>,
    state_map: Option<StateMap>,
    sensors: Sensors,
    imu: Option<imu::Imu>,
    disturbances: Disturbances<'a>,
    faults: FaultState<'a>,
    input_delay: InputDelay,
    preview_len: usize,
    records: Vec<Record>,
    extra_names: Vec<String>,
    timing_names: Vec<String>,
    fallback_steps: usize,
    model_error_steps: usize,
    /// The first model error's reason and time.
    first_model_error: Option<String>,
    momentum0: (Vector3<f64>, Vector3<f64>),
    momentum_dev: (f64, f64),
}

impl<'a> ClosedLoop<'a> {
    fn new(
        scenario: &'a Scenario,
        rig: &'a Rig,
        reference: &'a [(String, Profile)],
        plant: Box<dyn SimPlant>,
        built: Built,
    ) -> Self {
        let preview_len = built.controller.preview_len().max(1);
        ClosedLoop {
            scenario,
            rig,
            reference,
            momentum0: plant.momentum(),
            plant,
            controller: built.controller,
            state_map: built.state_map,
            sensors: Sensors::new(
                scenario.noise.clone(),
                scenario.delay.clone(),
                scenario.world.sim.seed,
            ),
            imu: None,
            disturbances: Disturbances::new(&scenario.disturbances),
            faults: FaultState::new(&scenario.faults, rig.effort_limits().len(), scenario.period),
            input_delay: InputDelay::new(scenario.world.plant.input_delay),
            preview_len,
            records: Vec::with_capacity(scenario.steps),
            extra_names: Vec::new(),
            timing_names: Vec::new(),
            fallback_steps: 0,
            model_error_steps: 0,
            first_model_error: None,
            momentum_dev: (0.0, 0.0),
        }
    }

    /// `failed: non-finite <signal>` for the first non-finite signal of `y`.
    fn non_finite(&self, y: &DVector<f64>, t: f64) -> Option<RunStatus> {
        y.iter().position(|v| !v.is_finite()).map(|i| {
            RunStatus::Failed(format!(
                "non-finite {} at t = {t:.4} s",
                self.rig.layout().names()[i]
            ))
        })
    }

    fn reference_at(&self, t: f64) -> DVector<f64> {
        DVector::from_iterator(
            self.reference.len(),
            self.reference.iter().map(|(_, p)| p.eval(t)),
        )
    }

    /// Control period `k` from the true signals `truth` at its start: measure, control, hold
    /// the effort over the substeps, log. Returns the true signals at its end, or the status the
    /// run ends with.
    fn period(&mut self, k: usize, truth: DVector<f64>) -> Result<DVector<f64>, RunStatus> {
        let period = self.scenario.period;
        let t = k as f64 * period;
        let mut measured = self.sensors.measure(&truth);
        if let Some(imu) = &mut self.imu {
            imu.update(&truth, &mut measured);
        }
        self.faults.sense(t, &mut measured);
        let obs = Observation {
            x: self
                .state_map
                .as_ref()
                .map(|m| m.state(&measured))
                .unwrap_or_default(),
            y: measured.clone(),
        };
        if k == 0 {
            self.controller.reset(&obs);
        }
        let preview = Preview {
            dt: period,
            values: (0..self.preview_len)
                .map(|i| self.reference_at(t + i as f64 * period))
                .collect(),
        };
        let t0 = Instant::now();
        let result = self.controller.step(t, &obs, &preview);
        let solve_time = t0.elapsed().as_secs_f64();
        let mut cmd = self.checked(result, t)?;
        cmd.u = self.faults.deadline(k, cmd.u);
        if self.extra_names.is_empty() && !cmd.diag.extra.is_empty() {
            self.extra_names = cmd.diag.extra.iter().map(|(n, _)| n.to_string()).collect();
        }
        if self.timing_names.is_empty() && !cmd.diag.timings.is_empty() {
            self.timing_names = cmd
                .diag
                .timings
                .iter()
                .map(|(n, _)| n.to_string())
                .collect();
        }
        match &cmd.diag.status {
            SolveStatus::Fallback(_) => self.fallback_steps += 1,
            SolveStatus::ModelError(reason) => {
                self.model_error_steps += 1;
                if self.first_model_error.is_none() {
                    self.first_model_error = Some(format!("at t = {t:.4} s: {reason}"));
                }
            }
            _ => {}
        }
        let poses = self.plant.link_poses();
        let applied = self.faults.actuate(t, &cmd.u);
        let saturated = self.hold(k, applied.as_slice());
        self.records.push(Record {
            t,
            truth,
            measured,
            reference: preview.values[0].clone(),
            saturated,
            status: cmd.diag.status.code(),
            iterations: cmd.diag.iterations,
            extra: cmd.diag.extra.iter().map(|(_, v)| *v).collect(),
            timings: cmd.diag.timings.iter().map(|(_, v)| *v).collect(),
            poses,
            u: cmd.u,
            applied,
            solve_time,
        });
        let truth = self.plant.read(self.rig.layout());
        let (p, l) = self.plant.momentum();
        self.momentum_dev.0 = self.momentum_dev.0.max((p - self.momentum0.0).norm());
        self.momentum_dev.1 = self.momentum_dev.1.max((l - self.momentum0.1).norm());
        let t_end = t + period;
        if let Some(at) = self.plant.non_finite() {
            return Err(RunStatus::Failed(format!("non-finite plant state: {at}")));
        }
        if let Some(s) = self.non_finite(&truth, t_end) {
            return Err(s);
        }
        let broken = self
            .scenario
            .failure
            .iter()
            .find(|f| truth[f.signal].abs() > f.max_abs);
        if let Some(f) = broken {
            return Err(RunStatus::Failed(format!(
                "|{}| > {} at t = {t_end:.4} s",
                f.name, f.max_abs
            )));
        }
        Ok(truth)
    }

    /// The controller's command, or the `controller_error` status it ends the run with.
    fn checked(
        &self,
        result: Result<Command, mpc_controllers::ControlError>,
        t: f64,
    ) -> Result<Command, RunStatus> {
        let nu = self.rig.effort_limits().len();
        match result {
            Ok(c) if c.u.len() == nu && c.u.iter().all(|v| v.is_finite()) => Ok(c),
            Ok(c) => Err(RunStatus::ControllerError(format!(
                "effort {:?} at t = {t:.4} s is not {nu} finite numbers",
                c.u.as_slice()
            ))),
            Err(e) => Err(RunStatus::ControllerError(format!("{e} (t = {t:.4} s)"))),
        }
    }

    /// Holds `u` (after the world's input delay) over the physics substeps of period `k`, with
    /// the disturbances; true if the plant saturated an effort.
    fn hold(&mut self, k: usize, u: &[f64]) -> bool {
        let u = &self.input_delay.apply(u)[..];
        let substeps = self.scenario.substeps;
        let dt = self.scenario.plant.dt;
        let mut saturated = false;
        for sub in 0..substeps {
            // Substep time from integers (no accumulated rounding).
            let ts = (k * substeps + sub) as f64 * dt;
            saturated |= self.plant.substep(u, ts, dt, &mut self.disturbances);
        }
        saturated
    }

    fn finish(self, spec: ControllerSpec, status: RunStatus, wall_time: f64) -> RunLog {
        RunLog {
            world: self.scenario.name.clone(),
            controller: spec.kind(),
            spec,
            signals: self.rig.layout().names().to_vec(),
            reference: self.reference.iter().map(|(n, _)| n.clone()).collect(),
            joints: self.plant.actuated_names(),
            links: self.plant.link_names(),
            extra_names: self.extra_names,
            actuator_faults: !self.scenario.faults.actuator.is_empty(),
            timing_names: self.timing_names,
            records: self.records,
            status,
            wall_time,
            period: self.scenario.period,
            fallback_steps: self.fallback_steps,
            model_error_steps: self.model_error_steps,
            faults: self.faults.counts,
            controller_report: self.controller.report(),
            warnings: self.plant.warnings().to_vec(),
            momentum: [self.momentum0, self.plant.momentum()],
            momentum_max_deviation: self.momentum_dev,
        }
    }
}
