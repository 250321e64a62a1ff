//! The rig of a world: what planning, tuning and the run share, built once from a resolved
//! [`Scenario`]: the plant's recipe (robot after `[plant.mismatch]`, engine settings, initial
//! state, effort limits), its signal layout, the controller's model (robot after
//! `[model.mismatch]`, the world's root, gravity, substeps and outputs) and the map from measured
//! signals to the model's state, with the signals at the start (read once off a plant built as
//! every run builds it, so a plan starts exactly where the run does).

use crate::model::{Model, ModelError, RigidBodyModel, StepSettings};
use crate::plant::{InitialState, Plant, PlantConfig, PlantError, SignalLayout};
use crate::robot::RobotDescription;
use crate::world::{Scenario, WorldError};
use mpc_controllers::model::Dynamics;
use mpc_controllers::Signals;
use nalgebra::{DVector, Vector3};

/// A model state name that is no measured signal.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the model's state '{0}' is not a measured signal")]
pub struct UnmeasuredState(pub String);

/// Maps measured signals to a model's state vector `x` (by name).
#[derive(Debug, Clone)]
pub struct StateMap {
    index: Vec<usize>,
}

impl StateMap {
    /// `names` are the model's state names; each must be a signal of `layout`.
    pub fn new(names: &[String], layout: &SignalLayout) -> Result<StateMap, UnmeasuredState> {
        let index = names
            .iter()
            .map(|n| layout.index(n).ok_or_else(|| UnmeasuredState(n.clone())))
            .collect::<Result<_, _>>()?;
        Ok(StateMap { index })
    }

    /// The state from measured signals.
    pub fn state(&self, y: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(self.index.len(), self.index.iter().map(|&i| y[i]))
    }
}

/// The controller's model and how to read its state off the signals.
#[derive(Debug, Clone)]
pub struct ControllerModel {
    pub model: RigidBodyModel,
    pub state_map: StateMap,
}

/// Built once per world; see the module docs.
#[derive(Debug, Clone)]
pub struct Rig {
    robot: RobotDescription,
    config: PlantConfig,
    initial: InitialState,
    effort_limits: Vec<f64>,
    layout: SignalLayout,
    actuated: Vec<String>,
    period: f64,
    gravity: Vector3<f64>,
    model_substeps: usize,
    /// The model, or why it cannot be built (only controllers that predict need it).
    model: Result<ControllerModel, WorldError>,
    initial_signals: DVector<f64>,
}

impl Rig {
    /// The rig of a resolved world. Builds one plant (to read the initial signals) and the
    /// controller's model.
    pub fn new(scenario: &Scenario) -> Result<Rig, WorldError> {
        let mut rig = Rig {
            robot: scenario.plant_robot.clone(),
            config: scenario.plant.clone(),
            initial: scenario.initial.clone(),
            effort_limits: scenario.effort_limits.clone(),
            layout: scenario.signals.clone(),
            actuated: scenario.actuated(),
            period: scenario.period,
            gravity: scenario.plant.gravity,
            model_substeps: scenario.world.model.substeps,
            model: Err(scenario.error("robot", "no model")),
            initial_signals: DVector::zeros(0),
        };
        let plant = rig
            .plant()
            .map_err(|e| scenario.error("robot", e.to_string()))?;
        rig.initial_signals = rig.layout.read(&plant);
        rig.model = rig.controller_model(scenario);
        Ok(rig)
    }

    fn controller_model(&self, scenario: &Scenario) -> Result<ControllerModel, WorldError> {
        let base = self
            .model_of(&scenario.model_robot, &[])
            .map_err(|e| scenario.error("robot.urdf", e.to_string()))?;
        let outputs = &scenario.world.model.outputs;
        let model = if outputs.is_empty() {
            base
        } else {
            base.with_outputs(outputs)
                .map_err(|e| scenario.error("model.outputs", e.to_string()))?
        };
        let state_map = StateMap::new(&model.state_names(), &self.layout)
            .map_err(|e| scenario.error("robot.root", e.to_string()))?;
        Ok(ControllerModel { model, state_map })
    }

    /// A model of `robot` with the world's root, gravity and model substeps, and `outputs`
    /// (none: the whole state).
    pub fn model_of(
        &self,
        robot: &RobotDescription,
        outputs: &[String],
    ) -> Result<RigidBodyModel, ModelError> {
        let model = Model::new(robot, self.config.root)?.with_gravity(self.gravity);
        let m = RigidBodyModel::new(model).with_step(StepSettings {
            substeps: self.model_substeps,
            ..Default::default()
        })?;
        if outputs.is_empty() {
            Ok(m)
        } else {
            m.with_outputs(outputs)
        }
    }

    /// A new plant at the world's initial state, with its effort limits.
    pub fn plant(&self) -> Result<Plant, PlantError> {
        let mut plant = Plant::new(&self.robot, &self.config, &self.initial)?;
        for (k, lim) in self.effort_limits.iter().enumerate() {
            plant.set_effort_limit(k, *lim);
        }
        Ok(plant)
    }

    /// The plant's signals.
    pub fn layout(&self) -> &SignalLayout {
        &self.layout
    }

    /// The true signals at the start of every run.
    pub fn initial_signals(&self) -> &DVector<f64> {
        &self.initial_signals
    }

    /// The controller's model with its state map, or why the world cannot give one.
    pub fn model(&self) -> Result<&ControllerModel, WorldError> {
        self.model.as_ref().map_err(Clone::clone)
    }

    /// Actuated joints, in effort order.
    pub fn actuated(&self) -> &[String] {
        &self.actuated
    }

    /// Effort bound per actuated joint.
    pub fn effort_limits(&self) -> &[f64] {
        &self.effort_limits
    }

    /// What a controller is wired to: the measured signals, the given reference channels, the
    /// actuated joints and their limits, the control period.
    pub fn signals(&self, reference: &[String]) -> Signals {
        Signals {
            measured: self.layout.names().to_vec(),
            reference: reference.to_vec(),
            actuated: self.actuated.clone(),
            effort_limit: self.effort_limits.clone(),
            period: self.period,
        }
    }
}
