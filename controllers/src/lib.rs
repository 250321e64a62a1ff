//! The controller seam of mpc-testbed and the control algorithms.
//!
//! A [`Controller`] sees, once per control period, the time, an [`Observation`] (measured signals,
//! by a layout fixed at construction) and a [`Preview`] of the reference; it returns a [`Command`]:
//! efforts on the actuated joints plus [`Diagnostics`]. It never sees the physics engine.
//!
//! Model-based controllers use their own model through the traits in [`model`], implemented by the
//! testbed's URDF-built rigid-body model and by analytic models alike.
//!
//! Layout: the seam at the top ([`Controller`] and its plain data, [`model`], [`names`],
//! [`Profile`]); [`solve`] (QP solvers, Riccati); [`estimate`] (state and model estimation);
//! [`control`] (one module per controller); [`plan`] (trajectory optimisation); [`models`]
//! (analytic models for tests and benchmarks); [`iomodel`] (input-output models of the classic
//! family); `testing` (feature `test-util`: test doubles of the model seam) and `test_rng` (a
//! deterministic random source for tests).
#![warn(missing_docs)]

pub mod control;
mod defaults;
pub mod estimate;
pub mod horizon;
pub mod iomodel;
pub mod model;
pub mod models;
pub mod names;
pub mod plan;
mod seam;
mod signal;
pub mod solve;
#[cfg(any(test, feature = "test-util"))]
pub mod test_rng;
#[cfg(feature = "test-util")]
pub mod testing;

pub use seam::*;
pub use signal::{Interpolation, Profile};
