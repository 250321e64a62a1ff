//! The closed loop: every control period, read the sensors, step the controller, hold its effort
//! (zero-order hold) over the physics substeps, log. A run ends at its duration or at a failure
//! condition; either way the log so far is kept and the status says which.

pub mod factory;
pub mod sensors;
pub mod signals;

use crate::plant::{ExternalWrench, Plant};
use crate::world::{flatten, DisturbanceSpec, Scenario};
use mpc_controllers::{Controller, Observation, Preview};
use nalgebra::{DVector, Vector3};
use sensors::Sensors;
use signals::SignalLayout;
use std::time::Instant;

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    Ok,
    /// A failure condition of the world was met (or the state became non-finite).
    Failed(String),
    /// The controller returned an error or a non-finite effort.
    ControllerError(String),
}

impl RunStatus {
    /// `ok`, `failed: reason` or `controller_error: reason`.
    pub fn text(&self) -> String {
        match self {
            RunStatus::Ok => "ok".into(),
            RunStatus::Failed(r) => format!("failed: {r}"),
            RunStatus::ControllerError(r) => format!("controller_error: {r}"),
        }
    }
}

/// One control step of the log: the state at `t` and the effort held over `[t, t + period)`.
#[derive(Debug, Clone)]
pub struct Record {
    pub t: f64,
    /// True plant signals (layout [`RunLog::signals`]).
    pub truth: DVector<f64>,
    /// Measured signals (same layout).
    pub measured: DVector<f64>,
    /// Reference now (layout [`RunLog::reference`]).
    pub reference: DVector<f64>,
    /// Commanded effort per actuated joint (before plant saturation).
    pub u: DVector<f64>,
    /// True if the plant clipped any effort during this period.
    pub saturated: bool,
    pub status: u8,
    pub iterations: u32,
    pub extra: Vec<f64>,
    /// Wall time of the controller step (s); not part of the deterministic trajectory.
    pub solve_time: f64,
}

/// Everything a run produced, as plain data.
#[derive(Debug, Clone)]
pub struct RunLog {
    pub world: String,
    pub controller: String,
    pub signals: Vec<String>,
    pub reference: Vec<String>,
    pub joints: Vec<String>,
    pub extra_names: Vec<String>,
    pub records: Vec<Record>,
    pub status: RunStatus,
    pub wall_time: f64,
    pub period: f64,
    /// Steps whose command was a solver fallback.
    pub fallback_steps: usize,
    /// Values the controller reports (tuned gains, settings).
    pub controller_report: Vec<(String, f64)>,
    /// What the plant could not model as asked (e.g. joint friction).
    pub warnings: Vec<String>,
    /// Plant total momentum (linear, angular about the world origin) at the start and at the end.
    pub momentum: [(Vector3<f64>, Vector3<f64>); 2],
    /// Largest distance of the momentum (linear, angular) from its start value, over the
    /// momentum read at the end of every control period.
    pub momentum_max_deviation: (f64, f64),
}

/// Runs `scenario` with the controller `kind` (a table under `[controller]`).
pub fn run(scenario: &Scenario, kind: &str) -> Result<RunLog, crate::world::WorldError> {
    let mut plant = Plant::new(&scenario.plant_robot, &scenario.plant, &scenario.initial)
        .map_err(|e| scenario.error("robot", e.to_string()))?;
    for (k, lim) in scenario.effort_limits.iter().enumerate() {
        plant.set_effort_limit(k, *lim);
    }
    let w = &scenario.world;
    let layout = SignalLayout::new(&plant, &w.sensors.links);
    let channel = |key: &str, sig: &str| {
        layout.index(sig).ok_or_else(|| {
            scenario.error(
                &format!("{key}.{sig}"),
                format!("no signal '{sig}' (signals: {})", layout.names().join(", ")),
            )
        })
    };
    let mut noise = vec![0.0; layout.names().len()];
    let mut delay = vec![0usize; layout.names().len()];
    for (sig, sd) in flatten(&w.sensors.noise) {
        noise[channel("sensors.noise", &sig)?] = sd;
    }
    for (sig, d) in flatten(&w.sensors.delay) {
        delay[channel("sensors.delay", &sig)?] = d as usize;
    }
    let mut failure = Vec::new();
    for (sig, b) in flatten(&w.failure.max_abs) {
        failure.push((channel("failure.max_abs", &sig)?, sig, b));
    }
    // Reference channels name signals, or `<joint>.u` feed-forward efforts of actuated joints.
    let actuated = plant.actuated_names();
    for (sig, _) in &scenario.reference {
        let feedforward = sig
            .strip_suffix(".u")
            .is_some_and(|j| actuated.iter().any(|a| a == j));
        if !feedforward {
            channel("reference", sig)?;
        }
    }
    let built = factory::build(scenario, kind, &layout, &plant)?;
    let mut controller: Box<dyn Controller> = built.controller;
    let reference_names: Vec<String> = scenario.reference.iter().map(|(n, _)| n.clone()).collect();
    let mut sensors = Sensors::new(noise, delay, w.sim.seed);
    let disturbances: Vec<(usize, DisturbanceSpec)> = w
        .disturbances
        .iter()
        .map(|d| {
            let link = match d {
                DisturbanceSpec::Impulse { link, .. } | DisturbanceSpec::Force { link, .. } => link,
            };
            (
                scenario.plant_robot.link_index(link).unwrap_or(0),
                d.clone(),
            )
        })
        .collect();
    let mut impulse_done = vec![false; disturbances.len()];
    let period = scenario.period;
    let preview_len = controller.preview_len().max(1);
    let ref_at = |t: f64| {
        DVector::from_iterator(
            scenario.reference.len(),
            scenario.reference.iter().map(|(_, p)| p.eval(t)),
        )
    };
    let momentum0 = plant.momentum();
    let mut momentum_dev = (0.0f64, 0.0f64);
    let mut records = Vec::with_capacity(scenario.steps);
    let mut status = RunStatus::Ok;
    let mut fallback_steps = 0;
    let mut extra_names: Vec<String> = Vec::new();
    let non_finite = |y: &DVector<f64>, t: f64| {
        y.iter()
            .position(|v| !v.is_finite())
            .map(|i| RunStatus::Failed(format!("non-finite {} at t = {t:.4} s", layout.names()[i])))
    };
    let start = Instant::now();
    // The true signals at the start of each period are those read at the end of the previous one.
    let mut truth = layout.read(&plant);
    let steps = match non_finite(&truth, 0.0) {
        Some(s) => {
            status = s;
            0
        }
        None => scenario.steps,
    };
    for k in 0..steps {
        let t = k as f64 * period;
        let measured = sensors.measure(&truth);
        let obs = Observation {
            x: built
                .state_map
                .as_ref()
                .map(|m| m.state(&measured))
                .unwrap_or_default(),
            y: measured.clone(),
        };
        if k == 0 {
            controller.reset(&obs);
        }
        let preview = Preview {
            dt: period,
            values: (0..preview_len)
                .map(|i| ref_at(t + i as f64 * period))
                .collect(),
        };
        let t0 = Instant::now();
        let result = controller.step(t, &obs, &preview);
        let solve_time = t0.elapsed().as_secs_f64();
        let cmd = match result {
            Ok(c)
                if c.u.len() == scenario.effort_limits.len()
                    && c.u.iter().all(|v| v.is_finite()) =>
            {
                c
            }
            Ok(c) => {
                status = RunStatus::ControllerError(format!(
                    "effort {:?} at t = {t:.4} s is not {} finite numbers",
                    c.u.as_slice(),
                    scenario.effort_limits.len()
                ));
                break;
            }
            Err(e) => {
                status = RunStatus::ControllerError(format!("{e} (t = {t:.4} s)"));
                break;
            }
        };
        if extra_names.is_empty() && !cmd.diag.extra.is_empty() {
            extra_names = cmd.diag.extra.iter().map(|(n, _)| n.to_string()).collect();
        }
        if matches!(cmd.diag.status, mpc_controllers::SolveStatus::Fallback(_)) {
            fallback_steps += 1;
        }
        let u: Vec<f64> = cmd.u.iter().copied().collect();
        let mut saturated = false;
        for sub in 0..scenario.substeps {
            // Substep time from integers (no accumulated rounding); events snap to the nearest step.
            let ts = (k * scenario.substeps + sub) as f64 * scenario.plant.dt;
            let half = 0.5 * scenario.plant.dt;
            let mut wrenches = Vec::new();
            for (i, (link, d)) in disturbances.iter().enumerate() {
                match d {
                    DisturbanceSpec::Impulse {
                        time,
                        impulse,
                        angular_impulse,
                        point,
                        ..
                    } => {
                        if !impulse_done[i] && ts >= time - half {
                            plant.apply_impulse(
                                *link,
                                Vector3::from(*point),
                                Vector3::from(*impulse),
                                Vector3::from(*angular_impulse),
                            );
                            impulse_done[i] = true;
                        }
                    }
                    DisturbanceSpec::Force {
                        start,
                        duration,
                        force,
                        torque,
                        point,
                        ..
                    } => {
                        if ts >= start - half && ts < start + duration - half {
                            wrenches.push(ExternalWrench {
                                link: *link,
                                point: Vector3::from(*point),
                                force: Vector3::from(*force),
                                torque: Vector3::from(*torque),
                            });
                        }
                    }
                }
            }
            saturated |= plant.step(&u, &wrenches).iter().any(|s| *s);
        }
        records.push(Record {
            t,
            truth: truth.clone(),
            measured,
            reference: preview.values[0].clone(),
            u: cmd.u,
            saturated,
            status: cmd.diag.status.code(),
            iterations: cmd.diag.iterations,
            extra: cmd.diag.extra.iter().map(|(_, v)| *v).collect(),
            solve_time,
        });
        truth = layout.read(&plant);
        let (p, l) = plant.momentum();
        momentum_dev.0 = momentum_dev.0.max((p - momentum0.0).norm());
        momentum_dev.1 = momentum_dev.1.max((l - momentum0.1).norm());
        if let Some(s) = non_finite(&truth, t + period) {
            status = s;
            break;
        }
        if let Some((_, sig, b)) = failure.iter().find(|(i, _, b)| truth[*i].abs() > *b) {
            status = RunStatus::Failed(format!("|{sig}| > {b} at t = {:.4} s", t + period));
            break;
        }
    }
    Ok(RunLog {
        world: scenario.name.clone(),
        controller: kind.to_string(),
        signals: layout.names().to_vec(),
        reference: reference_names,
        joints: plant.actuated_names(),
        extra_names,
        records,
        status,
        wall_time: start.elapsed().as_secs_f64(),
        period,
        fallback_steps,
        controller_report: controller.report(),
        warnings: plant.warnings().to_vec(),
        momentum: [momentum0, plant.momentum()],
        momentum_max_deviation: momentum_dev,
    })
}
