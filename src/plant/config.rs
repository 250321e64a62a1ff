//! The plant's settings and inputs: engine settings, initial state, external wrenches, errors.

use crate::robot::RootJoint;
use nalgebra::{Isometry3, Vector3};

/// A ground half-space `z = height` with Coulomb friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    pub height: f64,
    pub friction: f64,
}

/// Engine settings of a plant.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    pub root: RootJoint,
    /// Gravity (m/s^2), world frame (z up).
    pub gravity: Vector3<f64>,
    /// Physics step (s).
    pub dt: f64,
    /// Rapier solver iterations per step.
    pub solver_iterations: usize,
    /// The rest of the engine's solver settings and the plant's time stepping.
    pub solver: SolverOptions,
    pub ground: Option<Ground>,
}

/// rapier's solver settings beyond the iteration count. [`SolverOptions::default`] is rapier's
/// own default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Projected Gauss-Seidel iterations inside each rapier substep.
    pub pgs_iterations: usize,
    /// Stabilisation iterations inside each rapier substep: a second, unbiased velocity solve
    /// that removes the velocity the position correction added. On the robots' joints it is
    /// the larger part of rapier's first-order error (docs/performance.md, plant section);
    /// contacts need it to rest without bouncing off.
    pub stabilization_iterations: usize,
    /// Joint impulses of the previous step as the solver's starting point.
    pub warmstart_joints: bool,
    /// Natural frequency (Hz) of the joints' locked axes (their constraint softness).
    pub joint_frequency: f64,
    /// Damping ratio of the joints' locked axes.
    pub joint_damping_ratio: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            pgs_iterations: 1,
            stabilization_iterations: 1,
            warmstart_joints: false,
            joint_frequency: 1.0e6,
            joint_damping_ratio: 1.0,
        }
    }
}

/// Initial state: base pose and twist (world frame, twist at the base frame origin) and the
/// moving joints' positions and velocities in [`RobotDescription::moving_joints`](crate::robot::RobotDescription::moving_joints) order.
#[derive(Debug, Clone)]
pub struct InitialState {
    pub base_pose: Isometry3<f64>,
    pub base_linear_velocity: Vector3<f64>,
    pub base_angular_velocity: Vector3<f64>,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
}

impl InitialState {
    /// Rest at the origin with all joints at zero.
    pub fn zero(n: usize) -> Self {
        InitialState {
            base_pose: Isometry3::identity(),
            base_linear_velocity: Vector3::zeros(),
            base_angular_velocity: Vector3::zeros(),
            q: vec![0.0; n],
            v: vec![0.0; n],
        }
    }
}

/// Errors building a plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("{file}: link '{link}': {message}")]
    Link {
        file: String,
        link: String,
        message: String,
    },
    #[error("{0}")]
    Config(String),
}

/// A force and torque on a link for the next step (world frame; force applied at `point`, given
/// in the link frame).
#[derive(Debug, Clone, Copy)]
pub struct ExternalWrench {
    pub link: usize,
    pub point: Vector3<f64>,
    pub force: Vector3<f64>,
    pub torque: Vector3<f64>,
}

/// Solver settings by name (`physics.preset` in a world), each measured against an RK4
/// integration of the same rigid-body equations (docs/performance.md, plant section; the bounds
/// are tests/plant_presets.rs). All three leave out rapier's stabilisation pass on a robot
/// without a ground; with a ground (contacts) they keep it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// Four rapier substeps per physics step: quick looks and sweeps.
    Fast,
    /// Sixteen substeps per physics step.
    #[default]
    Default,
    /// Thirty-two substeps per physics step: half the default's error.
    Fidelity,
}

impl Preset {
    /// The rapier solver iterations per physics step and the other solver options, for a
    /// world with or without a ground.
    pub fn settings(self, ground: bool) -> (usize, SolverOptions) {
        let iterations = match self {
            Preset::Fast => 4,
            Preset::Default => 16,
            Preset::Fidelity => 32,
        };
        let options = SolverOptions {
            stabilization_iterations: usize::from(ground),
            ..SolverOptions::default()
        };
        (iterations, options)
    }
}
