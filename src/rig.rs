//! The rig of a world: what planning, tuning and the run share, built once from a resolved
//! [`Scenario`]: the plant's recipe (robot after `[plant.mismatch]`, engine settings, initial
//! state, effort limits), its signal layout, the controller's model (robot after
//! `[model.mismatch]`, the world's root, gravity, substeps and outputs) and the map from measured
//! signals to the model's state, with the signals at the start (read once off a plant built as
//! every run builds it, so a plan starts exactly where the run does).

use crate::model::{Model, ModelError, RigidBodyModel, StepSettings};
use crate::plant::linear::LinearPlantError;
use crate::plant::{
    InitialState, LinearPlant, LinearPlantSpec, Plant, PlantConfig, PlantError, SignalLayout,
    WheelDrive,
};
use crate::robot::{RobotDescription, RootJoint};
use crate::world::{ModelKind, Scenario, WorldError};
use mpc_controllers::model::Dynamics;
use mpc_controllers::models::Unicycle;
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
    /// The rigid-body model of the model robot.
    pub model: RigidBodyModel,
    /// The kinematic model the controllers use instead (`model.kind = "unicycle"`).
    pub kinematic: Option<Unicycle>,
    /// Measured signals -> the state of the model the controllers use.
    pub state_map: StateMap,
}

impl ControllerModel {
    /// The model the controllers predict with: the kinematic one when the world has one.
    pub fn dynamics(&self) -> Box<dyn Dynamics> {
        match &self.kinematic {
            Some(u) => Box::new(u.clone()),
            None => Box::new(self.model.clone()),
        }
    }
}

/// How to build the plant of a world: a fresh one at the initial state for every use.
#[derive(Debug, Clone)]
pub struct PlantRecipe {
    /// The robot after `[plant.mismatch]`.
    pub robot: RobotDescription,
    pub config: PlantConfig,
    pub initial: InitialState,
    /// Effort bound per actuated joint.
    pub effort_limits: Vec<f64>,
    /// The DC motor of each actuated joint that has one.
    pub motors: Vec<Option<crate::plant::motor::DcMotor>>,
    /// The linear plant that runs instead of the robot (`[plant] kind = "linear"`).
    pub linear: Option<LinearPlantSpec>,
    /// The differential drive between the inputs `(v, omega)` and the wheel torques.
    pub drive: Option<WheelDrive>,
}

impl PlantRecipe {
    /// A new linear plant at rest, with the effort limits (`None` for a robot world).
    pub fn build_linear(&self) -> Option<Result<LinearPlant, LinearPlantError>> {
        let spec = self.linear.as_ref()?;
        Some(LinearPlant::new(spec, self.config.dt).map(|mut p| {
            for (k, lim) in self.effort_limits.iter().enumerate() {
                p.set_effort_limit(k, *lim);
            }
            p
        }))
    }

    /// A new plant at the initial state, with the effort limits.
    pub fn build(&self) -> Result<Plant, PlantError> {
        if self.linear.is_some() {
            return Err(PlantError::Config(
                "this world's plant is linear (plant.kind = \"linear\"): it has no robot to simulate".into(),
            ));
        }
        let mut plant = Plant::new(&self.robot, &self.config, &self.initial)?;
        let limits = match &self.drive {
            Some(d) => &d.wheel_limits,
            None => &self.effort_limits,
        };
        for (k, lim) in limits.iter().enumerate() {
            plant.set_effort_limit(k, *lim);
        }
        for (k, m) in self.motors.iter().enumerate() {
            if let Some(m) = m {
                plant.set_motor(k, *m);
            }
        }
        Ok(plant)
    }
}

/// How to build a model of the world: its root, gravity and RK4 substeps per period.
#[derive(Debug, Clone, Copy)]
pub struct ModelRecipe {
    pub root: RootJoint,
    pub gravity: Vector3<f64>,
    pub substeps: usize,
}

impl ModelRecipe {
    /// A model of `robot` with `outputs` (none: the whole state).
    pub fn build(
        &self,
        robot: &RobotDescription,
        outputs: &[String],
    ) -> Result<RigidBodyModel, ModelError> {
        let model = Model::new(robot, self.root)?.with_gravity(self.gravity);
        let m = RigidBodyModel::new(model).with_step(StepSettings {
            substeps: self.substeps,
            ..Default::default()
        })?;
        if outputs.is_empty() {
            Ok(m)
        } else {
            m.with_outputs(outputs)
        }
    }
}

/// Built once per world; see the module docs.
#[derive(Debug, Clone)]
pub struct Rig {
    plant: PlantRecipe,
    models: ModelRecipe,
    layout: SignalLayout,
    actuated: Vec<String>,
    period: f64,
    /// The controller's model, or why it cannot be built (only controllers that predict need it).
    model: Result<ControllerModel, WorldError>,
    initial_signals: DVector<f64>,
}

impl Rig {
    /// The rig of a resolved world. Builds one plant (to read the initial signals) and the
    /// controller's model.
    pub fn new(scenario: &Scenario) -> Result<Rig, WorldError> {
        let plant = PlantRecipe {
            robot: scenario.plant_robot.clone(),
            config: scenario.plant.clone(),
            initial: scenario.initial.clone(),
            effort_limits: scenario.effort_limits.clone(),
            motors: scenario.motors.clone(),
            linear: scenario.linear().cloned(),
            drive: scenario.drive.clone(),
        };
        let models = ModelRecipe {
            root: scenario.plant.root,
            gravity: scenario.plant.gravity,
            substeps: scenario.world.model.substeps,
        };
        let layout = scenario.signals.clone();
        let initial_signals = match plant.build_linear() {
            Some(p) => layout.read_linear(
                &p.map_err(|e| scenario.error(&format!("plant.linear.{}", e.key), e.message))?,
            ),
            None => layout.read(
                &plant
                    .build()
                    .map_err(|e| scenario.error("robot", e.to_string()))?,
            ),
        };
        let model = controller_model(scenario, &models, &layout);
        Ok(Rig {
            plant,
            models,
            layout,
            actuated: scenario.actuated(),
            period: scenario.period,
            model,
            initial_signals,
        })
    }

    /// A model of `robot` with the world's root, gravity and model substeps, and `outputs`
    /// (none: the whole state).
    pub fn model_of(
        &self,
        robot: &RobotDescription,
        outputs: &[String],
    ) -> Result<RigidBodyModel, ModelError> {
        self.models.build(robot, outputs)
    }

    /// A new plant at the world's initial state, with its effort limits (a robot world's).
    pub fn plant(&self) -> Result<Plant, PlantError> {
        self.plant.build()
    }

    /// The differential drive of the plant (`None` without `[plant.drive]`).
    pub fn drive(&self) -> Option<&WheelDrive> {
        self.plant.drive.as_ref()
    }

    /// A new linear plant at rest (`None` for a robot world).
    pub fn linear_plant(&self) -> Option<Result<LinearPlant, LinearPlantError>> {
        self.plant.build_linear()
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
        &self.plant.effort_limits
    }

    /// What a controller is wired to: the measured signals, the given reference channels, the
    /// actuated joints and their limits, the control period.
    pub fn signals(&self, reference: &[String]) -> Signals {
        Signals {
            measured: self.layout.names().to_vec(),
            reference: reference.to_vec(),
            actuated: self.actuated.clone(),
            effort_limit: self.plant.effort_limits.clone(),
            period: self.period,
        }
    }
}

/// The controller's model: the model robot with the world's outputs, and its state map.
fn controller_model(
    scenario: &Scenario,
    models: &ModelRecipe,
    layout: &SignalLayout,
) -> Result<ControllerModel, WorldError> {
    let base = models
        .build(&scenario.model_robot, &[])
        .map_err(|e| scenario.error("robot.urdf", e.to_string()))?;
    let outputs = &scenario.world.model.outputs;
    let model = if outputs.is_empty() {
        base
    } else {
        base.with_outputs(outputs)
            .map_err(|e| scenario.error("model.outputs", e.to_string()))?
    };
    let kinematic = match scenario.world.model.kind {
        ModelKind::RigidBody => None,
        ModelKind::Unicycle => Some(Unicycle::new(scenario.world.model.integrator)),
    };
    let names = match &kinematic {
        Some(u) => u.state_names(),
        None => model.state_names(),
    };
    let state_map =
        StateMap::new(&names, layout).map_err(|e| scenario.error("robot.root", e.to_string()))?;
    Ok(ControllerModel {
        model,
        kinematic,
        state_map,
    })
}
