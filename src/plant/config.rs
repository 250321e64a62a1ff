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
    pub ground: Option<Ground>,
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
