//! Builds the controller a world names, from its `[controller.<kind>]` table.

use super::signals::SignalLayout;
use crate::plant::Plant;
use crate::world::{Scenario, WorldError};
use mpc_controllers::{open_loop::OpenLoop, pid::Pid, Controller, Signals};
use nalgebra::DVector;

/// Maps measured signals to the model's state vector `x` (by name).
pub struct StateMap {
    index: Vec<usize>,
}

impl StateMap {
    /// `names` are the model's state names; each must be a measured signal.
    pub fn new(names: &[String], layout: &SignalLayout) -> Result<StateMap, String> {
        let index = names
            .iter()
            .map(|n| {
                layout
                    .index(n)
                    .ok_or_else(|| format!("the model's state '{n}' is not a measured signal"))
            })
            .collect::<Result<_, _>>()?;
        Ok(StateMap { index })
    }

    /// The state from measured signals.
    pub fn state(&self, y: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(self.index.len(), self.index.iter().map(|&i| y[i]))
    }
}

/// A controller ready to run, and how to fill its `Observation::x`.
pub struct Built {
    pub controller: Box<dyn Controller>,
    pub state_map: Option<StateMap>,
}

/// Controller kinds this build knows.
pub const KINDS: &[&str] = &["open_loop", "pid", "lqr", "mpc", "ampc", "inverse_dynamics"];

/// The controller's own model: the scenario's model robot (after `[model.mismatch]`), with the
/// world's root, gravity and `[model] outputs`, as a state-space `Dynamics` whose state names are
/// signal names.
pub fn model_of(scenario: &Scenario) -> Result<crate::model::RigidBodyModel, WorldError> {
    model_from(
        scenario,
        &scenario.model_robot,
        &scenario.world.model.outputs,
    )
}

/// A model of `robot` with the world's root and gravity and the given outputs.
pub fn model_from(
    scenario: &Scenario,
    robot: &crate::robot::RobotDescription,
    outputs: &[String],
) -> Result<crate::model::RigidBodyModel, WorldError> {
    use crate::model::{Model, RigidBodyModel, RootJoint};
    let root = match scenario.plant.root {
        crate::plant::RootMode::Fixed => RootJoint::Fixed,
        crate::plant::RootMode::Floating => RootJoint::Floating,
        crate::plant::RootMode::Planar => RootJoint::Planar,
    };
    let model = Model::new(robot, root).map_err(|e| scenario.error("robot.urdf", e.to_string()))?;
    let substeps = scenario.world.model.substeps;
    if substeps == 0 {
        return Err(scenario.error("model.substeps", "must be at least 1"));
    }
    let m = RigidBodyModel::new(model.with_gravity(scenario.plant.gravity))
        .with_step(crate::model::StepSettings {
            substeps,
            ..Default::default()
        })
        .map_err(|e| scenario.error("model.substeps", e.to_string()))?;
    if outputs.is_empty() {
        return Ok(m);
    }
    m.with_outputs(outputs)
        .map_err(|e| scenario.error("model.outputs", e.to_string()))
}

/// Builds controller `kind` for the scenario.
pub fn build(
    scenario: &Scenario,
    kind: &str,
    layout: &SignalLayout,
    plant: &Plant,
) -> Result<Built, WorldError> {
    let signals = Signals {
        measured: layout.names().to_vec(),
        reference: scenario.reference.iter().map(|(n, _)| n.clone()).collect(),
        actuated: plant.actuated_names(),
        effort_limit: scenario.effort_limits.clone(),
        period: scenario.period,
    };
    let key = format!("controller.{kind}");
    let missing = || scenario.error(&key, format!("the world has no [{key}] table"));
    let cfg_err = |e: mpc_controllers::ControlError| scenario.error(&key, e.to_string());
    let c = &scenario.world.controller;
    let controller: Box<dyn Controller> = match kind {
        "open_loop" => {
            let table = c.open_loop.as_ref().ok_or_else(missing)?;
            let mut schedule = Vec::new();
            for (joint, spec) in table {
                let p = spec
                    .to_profile(&scenario.dir())
                    .map_err(|e| scenario.error(&format!("{key}.{joint}"), e))?;
                schedule.push((joint.clone(), p));
            }
            Box::new(OpenLoop::new(&signals, &schedule).map_err(cfg_err)?)
        }
        "feedforward" => {
            Box::new(mpc_controllers::open_loop::FeedForward::new(&signals).map_err(cfg_err)?)
        }
        "pid" => {
            let table = c.pid.as_ref().ok_or_else(missing)?;
            match &table.tune {
                None => Box::new(Pid::new(&signals, &table.loops).map_err(cfg_err)?),
                Some(spec) => Box::new(
                    crate::tune::Tuned::new(scenario, &table.loops, spec, &signals).map_err(
                        |e| {
                            scenario.error(
                                &format!("{key}.tune"),
                                format!("Ziegler-Nichols tuning: {e}"),
                            )
                        },
                    )?,
                ),
            }
        }
        "lqr" | "mpc" | "ampc" | "nmpc" | "inverse_dynamics" => {
            let model = model_of(scenario)?;
            let names = mpc_controllers::model::Dynamics::state_names(&model);
            let state_map = StateMap::new(&names, layout).map_err(|e| scenario.error(&key, e))?;
            let controller: Box<dyn Controller> = match kind {
                "nmpc" => {
                    let settings = c.nmpc.as_ref().ok_or_else(missing)?;
                    Box::new(
                        mpc_controllers::nmpc::Nmpc::new(&signals, settings, Box::new(model))
                            .map_err(cfg_err)?,
                    )
                }
                "inverse_dynamics" => {
                    let settings = c.inverse_dynamics.as_ref().ok_or_else(missing)?;
                    Box::new(
                        mpc_controllers::inverse_dynamics::InverseDynamics::new(
                            &signals,
                            settings,
                            Box::new(model),
                        )
                        .map_err(cfg_err)?,
                    )
                }
                "lqr" => {
                    let settings = c.lqr.as_ref().ok_or_else(missing)?;
                    Box::new(
                        mpc_controllers::lqr::Lqr::new(&signals, settings, Some(&model))
                            .map_err(cfg_err)?,
                    )
                }
                _ => {
                    let settings = if kind == "mpc" {
                        c.mpc.as_ref()
                    } else {
                        c.ampc.as_ref()
                    }
                    .ok_or_else(missing)?;
                    Box::new(
                        mpc_controllers::predictive::Mpc::new(
                            &signals,
                            settings,
                            Some(Box::new(model)),
                        )
                        .map_err(cfg_err)?,
                    )
                }
            };
            return Ok(Built {
                controller,
                state_map: Some(state_map),
            });
        }
        other => {
            return Err(scenario.error(
                "controller.kind",
                format!("unknown controller '{other}' (known: {})", KINDS.join(", ")),
            ))
        }
    };
    Ok(Built {
        controller,
        state_map: None,
    })
}
