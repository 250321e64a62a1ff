//! The controller's rigid-body model, built from a [`RobotDescription`](crate::robot::RobotDescription)
//! (after the world's mismatch): kinematics, dynamics and exact derivatives.
//!
//! Layout, after Pinocchio:
//! - [`Model`]: constant topology and parameters (bodies after merging fixed joints, frames, root
//!   joint, damping, gravity, `nq`/`nv`).
//! - [`Data`]: a reusable workspace for one scalar type; allocate once, pass to every call.
//! - Algorithms are free functions over `(model, data, q, v, ...)`, generic over the [`Scalar`]
//!   (`f64` or a num-dual dual number, which gives exact derivatives): [`forward_kinematics`],
//!   [`rnea`], [`crba`], [`bias`], [`aba`], [`frame_jacobian`], [`generalized_jacobian`],
//!   [`center_of_mass`], [`momentum`].
//! - [`RigidBodyModel`]: the state-space view `x = (q, v)`, `u` = joint efforts, implementing the
//!   controllers crate's `Dynamics` and `RigidBody` traits.
//!
//! # Coordinates
//! `q` has `nq` entries, `v` and `tau` have `nv`. The root joint's coordinates come first, then one
//! coordinate per 1-DOF joint in [`RobotDescription::moving_joints`](crate::robot::RobotDescription::moving_joints) order:
//! - [`RootJoint::Fixed`] adds no coordinates.
//! - [`RootJoint::Floating`] adds `q = [x, y, z, qw, qx, qy, qz]` (world position of the root link frame's
//!   origin, unit quaternion root->world), `v = [vx, vy, vz, wx, wy, wz]`: the WORLD-frame linear
//!   velocity of the root link frame's ORIGIN (not of the centre of mass) and the world-frame angular
//!   velocity. `nq = nv + 1`. The rotation is computed from the normalised quaternion.
//! - [`RootJoint::Planar`] adds `q = [x, y, yaw]`, `v = [vx, vy, wz]`, world frame, root frame origin; the
//!   plane is the world x-y plane at z = 0.
//!
//! The mass matrix, bias, Jacobians and generalized forces are all expressed in these velocity
//! coordinates (internally each body's twist is in its own frame; the root joint's motion subspace
//! maps the world-frame base velocity to it).
//!
//! # Not modelled
//! Coulomb friction and joint limits are not in the model's dynamics (the URDF's viscous damping is).

// Index loops read like the equations in this numerical code.
#![allow(clippy::needless_range_loop)]

mod algorithms;
mod build;
mod derivatives;
mod jacobians;
mod report;
mod rigid_body;
pub mod spatial;
mod state;
mod tangent;

pub use algorithms::*;
pub use build::*;
pub use derivatives::{rnea_derivatives, RneaPartials};
pub use jacobians::*;
pub use report::{dynamics_report, report_for_model};
pub use rigid_body::RigidBodyModel;
pub use state::*;
pub use tangent::JacobianWork;

use num_dual::{Dual64, DualSVec64};

/// Scalars the algorithms run on: `f64`, and num-dual's dual numbers for exact derivatives.
pub trait Scalar:
    nalgebra::RealField
    + Copy
    + std::ops::Mul<f64, Output = Self>
    + std::ops::Add<f64, Output = Self>
    + std::ops::Sub<f64, Output = Self>
    + std::ops::Div<f64, Output = Self>
{
    /// A constant.
    fn cst(x: f64) -> Self;
    /// The real (value) part.
    fn re(&self) -> f64;
}

impl Scalar for f64 {
    #[inline]
    fn cst(x: f64) -> Self {
        x
    }
    #[inline]
    fn re(&self) -> f64 {
        *self
    }
}

impl Scalar for Dual64 {
    #[inline]
    fn cst(x: f64) -> Self {
        Dual64::from_re(x)
    }
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
}

impl<const N: usize> Scalar for DualSVec64<N> {
    #[inline]
    fn cst(x: f64) -> Self {
        DualSVec64::from_re(x)
    }
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
}

/// What can go wrong building or querying a model. Wrong input lengths are errors, not panics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A vector has the wrong number of entries.
    #[error("{what}: expected {expected} entries, got {got}")]
    Dimension {
        /// Which argument.
        what: String,
        /// The length the model needs.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The robot has something the model does not support.
    #[error("robot '{robot}': {message}")]
    Unsupported {
        /// Robot name.
        robot: String,
        /// What and where.
        message: String,
    },
    /// No link or frame of that name.
    #[error("no frame named '{name}' (frames: {available})")]
    UnknownFrame {
        /// The name asked for.
        name: String,
        /// Comma-separated frame names.
        available: String,
    },
    /// An output name that is neither a state name nor `<frame>.x|y|z|vx|vy|vz`.
    #[error("unknown output '{name}': use a state name ({states}) or <frame>.x|y|z|vx|vy|vz")]
    UnknownOutput {
        /// The name asked for.
        name: String,
        /// Comma-separated state names.
        states: String,
    },
    /// The articulated inertia of a joint is not positive (a massless moving subtree).
    #[error("singular dynamics: {0}")]
    Singular(String),
    /// A workspace built for another model.
    #[error("Data was built for another Model")]
    DataMismatch,
    /// A bad setting (substeps, time step, ...).
    #[error("{0}")]
    Invalid(String),
}

pub(crate) fn check_len(what: &str, expected: usize, got: usize) -> Result<(), ModelError> {
    if expected == got {
        Ok(())
    } else {
        Err(ModelError::Dimension {
            what: what.to_string(),
            expected,
            got,
        })
    }
}
