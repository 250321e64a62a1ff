//! Estimation behind one trait, [`Estimator`], stepped once per sample: Kalman filters
//! (steady-state, time-varying, extended: [`kalman`]), online estimation of a linear model from
//! data ([`adapt`]), and the disturbance models of a linear prediction ([`disturbance`]).

pub mod adapt;
pub mod disturbance;
pub mod kalman;

use nalgebra::{DMatrix, DVector};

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
