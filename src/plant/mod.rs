//! The plant: a [`RobotDescription`] as a rapier3d-f64 world. It is the truth of every run:
//! momentum, coupling and contact come from the engine.
//!
//! Formulation (chosen by measurement against an RK4 reference of the same rigid-body equations:
//! tests/plant_physics.rs and tests/plant_fidelity.rs): one rapier rigid body
//! per group of links welded by fixed joints (masses and inertias merged), and one **impulse joint**
//! per moving URDF joint. Multibody joints with a free root lose angular momentum in rapier 0.36
//! (dimforge/rapier#656), impulse joints conserve it to first order in dt.
//!
//! Joint efforts act as internal, equal-and-opposite wrenches on the two bodies of a joint,
//! saturated at the URDF effort limit. Viscous joint damping is applied the same way
//! (`-b qdot`, explicit). Coulomb joint friction (URDF `friction`) is applied by the plant too, as
//! an internal torque (force) constant over each physics step, computed before the step by
//! implicit time-stepping friction (src/plant/friction.rs): from the robot's joint-space mass matrix
//! (free base included) and the predicted end-of-step joint velocities, the torques that stop the
//! friction joints, clamped to `+-F` (projected Gauss-Seidel when several joints have friction).
//! A joint sticks when the torque needed to hold it is below `F` and slides with `|tau| = F`
//! against its motion otherwise. rapier's own joint velocity motor is not used: its constraint
//! row's effective mass is the child body's inertia about its own centre of mass, and it is
//! solved as one Gauss-Seidel row beside the joint's locks, so a point-mass link is not held
//! whatever the force bound (tests/plant_friction.rs has the probe). Contacts between robot
//! links are off (one collision group);
//! an optional ground half-space collides with the robot.
//!
//! The state is read back from body poses and velocities: joint angles from the relative
//! rotation of the joint frames (unwrapped over time, so continuous joints count turns),
//! velocities from relative body velocities. Initial states are set by forward kinematics of
//! the bodies' poses and velocities ([`Plant::set_state`]); a test reads them back.
//!
//! The second plant, [`linear::LinearPlant`], is a matrix of transfer functions or a state-space
//! model for the process-control benchmarks (`[plant] kind = "linear"`).

mod build;
mod config;
mod conserved;
mod convert;
mod friction;
pub mod linear;
pub mod motor;
mod signals;
mod state;
mod step;
pub mod wheel_speed;

pub use config::{
    ExternalWrench, Ground, InitialState, PlantConfig, PlantError, Preset, SolverOptions,
};
pub use linear::{LinearPlant, LinearPlantSpec};
pub use signals::SignalLayout;
pub use wheel_speed::{DriveSpec, WheelDrive, WheelSpeedLoop, DRIVE_INPUTS};

use crate::robot::{JointKind, RobotDescription, RootJoint};
use friction::Friction;
use nalgebra::{Isometry3, Matrix3, Vector3};
use rapier3d_f64::prelude::*;

struct Body {
    handle: RigidBodyHandle,
    /// Centre of mass in the body frame.
    local_com: Vector3<f64>,
    mass: f64,
    /// Inertia about the centre of mass, body axes.
    inertia: Matrix3<f64>,
}

struct PlantJoint {
    name: String,
    kind: JointKind,
    parent_body: usize,
    child_body: usize,
    /// Joint frame in the parent body (its x axis is the joint axis).
    frame1: Isometry3<f64>,
    /// Joint frame in the child body at zero joint position.
    frame2: Isometry3<f64>,
    effort_limit: f64,
    damping: f64,
    /// Unwrapped position, updated every step.
    q: f64,
}

/// A robot in a rapier world.
pub struct Plant {
    world: PhysicsWorld,
    desc: RobotDescription,
    root: RootJoint,
    bodies: Vec<Body>,
    /// For every link: (body index, link frame in the body frame).
    links: Vec<(usize, Isometry3<f64>)>,
    joints: Vec<PlantJoint>,
    /// Indices into `joints` of the actuated joints, in effort order.
    actuated: Vec<usize>,
    time: f64,
    warnings: Vec<String>,
    /// Coulomb joint friction (`None` when no joint has any).
    friction: Option<Friction>,
    /// The DC motor of each actuated joint that has one (its effort is then a drive command).
    motors: Vec<Option<motor::MotorState>>,
    /// Yaw of the base link frame, continuous (unwrapped every physics step, like the joint
    /// angles): a base that turns past +-pi keeps counting.
    yaw: f64,
    /// The first body the physics engine found non-finite and disabled (link name, time).
    non_finite: Option<String>,
}

impl Plant {
    /// What the plant could not model as the description asks (reported in the run summary).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Names of the moving joints, in state order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// Names of the actuated joints, in effort order.
    pub fn actuated_names(&self) -> Vec<String> {
        self.actuated
            .iter()
            .map(|&k| self.joints[k].name.clone())
            .collect()
    }

    /// Effort limits of the actuated joints.
    pub fn effort_limits(&self) -> Vec<f64> {
        self.actuated
            .iter()
            .map(|&k| self.joints[k].effort_limit)
            .collect()
    }

    /// Overrides the effort limit of actuated joint `a` (e.g. a world's bound on the input).
    pub fn set_effort_limit(&mut self, a: usize, limit: f64) {
        self.joints[self.actuated[a]].effort_limit = limit;
    }

    /// Puts a DC motor between actuated joint `a` and its effort, which becomes the motor's drive
    /// command (see [`motor`]).
    pub fn set_motor(&mut self, a: usize, m: motor::DcMotor) {
        if a < self.motors.len() {
            self.motors[a] = Some(motor::MotorState::new(m));
        }
    }

    /// Armature current of actuated joint `a`'s motor (A), if it has one.
    pub fn motor_current(&self, a: usize) -> Option<f64> {
        self.motors.get(a)?.as_ref().map(|m| m.current)
    }

    /// How the root link is attached.
    pub fn root(&self) -> RootJoint {
        self.root
    }

    /// The description the plant was built from (after the plant's mismatch).
    pub fn description(&self) -> &RobotDescription {
        &self.desc
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Physics step (s).
    pub fn dt(&self) -> f64 {
        self.world.integration_parameters.dt
    }

    /// The first body whose pose or velocity became non-finite (NaN or infinite), as `link
    /// <name> at t = <s> s`. The engine then disables the body and zeroes its velocity, so the
    /// readings stay finite but frozen: this is how a run sees it.
    pub fn non_finite(&self) -> Option<&str> {
        self.non_finite.as_deref()
    }
}
