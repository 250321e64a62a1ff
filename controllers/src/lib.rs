//! The controller seam of mpc-testbed and the control algorithms.
//!
//! A [`Controller`] sees, once per control period, the time, an [`Observation`] (measured signals,
//! by a layout fixed at construction) and a [`Preview`] of the reference; it returns a [`Command`]:
//! efforts on the actuated joints plus [`Diagnostics`]. It never sees the physics engine.
//!
//! Model-based controllers use their own model through the traits in [`model`], implemented by the
//! testbed's URDF-built rigid-body model and by analytic models alike.
#![warn(missing_docs)]

pub mod adapt;
pub mod analytic;
pub mod control;
pub mod dense_qp;
pub mod inverse_dynamics;
pub mod iomodel;
pub mod kalman;
pub mod lqr;
pub mod model;
pub mod mpc;
pub mod names;
pub mod nmpc;
pub mod open_loop;
pub mod pid;
pub mod predictive;
pub mod qp;
pub mod riccati;
mod seam;
mod signal;
pub mod trajopt;

pub use seam::*;
pub use signal::{Interpolation, Profile};
