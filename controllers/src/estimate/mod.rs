//! Estimation behind one trait, [`Estimator`], stepped once per sample: Kalman filters
//! (steady-state, time-varying, extended: [`kalman`]), online estimation of a linear model from
//! data ([`adapt`]), and the disturbance models of a linear prediction ([`disturbance`]).

pub mod adapt;
pub mod disturbance;
pub mod kalman;

use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// Ends a step whose estimate went non-finite: the error names the first such entry of `what`
/// (e.g. `the Kalman estimate`). A non-finite estimate cannot recover (every later update mixes
/// it in), so the controller stops instead of acting on it; the run then ends
/// `controller_error` with the time.
pub fn check_finite<'a>(
    what: &str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<(), ControlError> {
    match values.into_iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((i, v)) => Err(ControlError::Failed(format!(
            "non-finite estimator state: entry {i} of {what} is {v}"
        ))),
        None => Ok(()),
    }
}

/// A recursive estimator, stepped once per sample with what that sample brings.
pub trait Estimator {
    /// What one sample brings (a measurement, the transition since the last sample).
    type Sample<'a>;
    /// What is estimated.
    type Estimate: ?Sized;
    /// Takes in one sample: the time update over the last period when the sample carries one,
    /// then the measurement update. Returns the estimate after it.
    fn step(&mut self, sample: Self::Sample<'_>) -> &Self::Estimate;
}

/// The transition of a linear model over one period, `x+ = A x + B u + e`, with `u` applied.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// `A`.
    pub a: &'a DMatrix<f64>,
    /// `B`.
    pub b: &'a DMatrix<f64>,
    /// The applied input.
    pub u: &'a DVector<f64>,
    /// `e`.
    pub e: &'a DVector<f64>,
}

/// A linear measurement `y = C x + offset`.
#[derive(Debug, Clone, Copy)]
pub struct Measurement<'a> {
    /// `C`.
    pub c: &'a DMatrix<f64>,
    /// The measured `y`.
    pub y: &'a DVector<f64>,
    /// The known offset.
    pub offset: &'a DVector<f64>,
}
