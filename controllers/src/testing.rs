//! Test doubles for the model seam (feature `test-util`): a model that fails on demand, to check
//! that a controller maps a model error to its fallback instead of panicking.

use crate::model::{Dynamics, Linearization, ModelError, RigidBody};
use nalgebra::{DMatrix, DVector, Vector3};
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;

/// How a [`FailingModel`] answers while its switch is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// Like the wrapped model.
    None = 0,
    /// Values (next state, linearization, mass matrix, ...) full of NaN, and no error.
    Nan = 1,
    /// `Err(ModelError::SingularMassMatrix)` from every query.
    Error = 2,
}

/// The switch a test keeps to make its [`FailingModel`] fail; clones share the state.
#[derive(Debug, Clone, Default)]
pub struct FailureSwitch(Arc<SwitchState>);

#[derive(Debug, Default)]
struct SwitchState {
    failure: AtomicU8,
    /// Queries still answered like the wrapped model before `failure` applies.
    healthy: AtomicU64,
}

impl FailureSwitch {
    /// Sets how the model answers from now on.
    pub fn set(&self, failure: Failure) {
        self.set_after(0, failure);
    }

    /// The model answers `queries` more queries like the wrapped model, then as `failure` says
    /// (a failure in the middle of a run).
    pub fn set_after(&self, queries: u64, failure: Failure) {
        self.0.healthy.store(queries, Ordering::SeqCst);
        self.0.failure.store(failure as u8, Ordering::SeqCst);
    }

    /// How the model answers the next query (counts it against `set_after`).
    pub fn next(&self) -> Failure {
        let healthy = &self.0.healthy;
        if healthy
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
            .is_ok()
        {
            return Failure::None;
        }
        match self.0.failure.load(Ordering::SeqCst) {
            1 => Failure::Nan,
            2 => Failure::Error,
            _ => Failure::None,
        }
    }
}

/// A model that behaves like `inner` until its switch says otherwise.
#[derive(Debug, Clone)]
pub struct FailingModel<M> {
    inner: M,
    switch: FailureSwitch,
}

impl<M> FailingModel<M> {
    /// Wraps `inner`; returns the model and the switch that controls it (initially `None`).
    pub fn new(inner: M) -> (Self, FailureSwitch) {
        let switch = FailureSwitch::default();
        (
            FailingModel {
                inner,
                switch: switch.clone(),
            },
            switch,
        )
    }

    /// The error every query returns under [`Failure::Error`].
    pub fn error() -> ModelError {
        ModelError::SingularMassMatrix("injected by the test".into())
    }

    /// `value`, turned to NaN or an error as the switch says.
    fn answer<T>(
        &self,
        value: Result<T, ModelError>,
        nan: impl FnOnce(&mut T),
    ) -> Result<T, ModelError> {
        match self.switch.next() {
            Failure::None => value,
            Failure::Error => Err(Self::error()),
            Failure::Nan => value.map(|mut v| {
                nan(&mut v);
                v
            }),
        }
    }
}

fn nan_v(v: &mut DVector<f64>) {
    v.fill(f64::NAN);
}

fn nan_m(m: &mut DMatrix<f64>) {
    m.fill(f64::NAN);
}

fn nan_pair(p: &mut (Vector3<f64>, Vector3<f64>)) {
    p.0.fill(f64::NAN);
    p.1.fill(f64::NAN);
}

fn nan_lin(l: &mut Linearization) {
    nan_m(&mut l.a);
    nan_m(&mut l.b);
    nan_v(&mut l.f0);
}

impl<M: Dynamics> Dynamics for FailingModel<M> {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        self.answer(self.inner.f(x, u), nan_v)
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        self.answer(self.inner.step(x, u, dt), nan_v)
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        self.answer(self.inner.linearize(x, u, dt), nan_lin)
    }
    fn linearize_state(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        self.answer(self.inner.linearize_state(x, u, dt), nan_lin)
    }
    fn state_names(&self) -> Vec<String> {
        self.inner.state_names()
    }
    fn output_names(&self) -> Vec<String> {
        self.inner.output_names()
    }
    fn output(&self, x: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        self.answer(self.inner.output(x), nan_v)
    }
}

impl<M: RigidBody> RigidBody for FailingModel<M> {
    fn nq(&self) -> usize {
        self.inner.nq()
    }
    fn nv(&self) -> usize {
        self.inner.nv()
    }
    fn mass_matrix(&self, q: &DVector<f64>) -> Result<DMatrix<f64>, ModelError> {
        self.answer(self.inner.mass_matrix(q), nan_m)
    }
    fn bias(&self, q: &DVector<f64>, v: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        self.answer(self.inner.bias(q, v), nan_v)
    }
    fn actuation(&self) -> DMatrix<f64> {
        self.inner.actuation()
    }
    fn damping(&self) -> DVector<f64> {
        self.inner.damping()
    }
    fn frame_names(&self) -> Vec<String> {
        self.inner.frame_names()
    }
    fn frame_position(&self, frame: &str, q: &DVector<f64>) -> Result<Vector3<f64>, ModelError> {
        self.answer(self.inner.frame_position(frame, q), |p| p.fill(f64::NAN))
    }
    fn frame_jacobian(&self, frame: &str, q: &DVector<f64>) -> Result<DMatrix<f64>, ModelError> {
        self.answer(self.inner.frame_jacobian(frame, q), nan_m)
    }
    fn frame_velocity(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        self.answer(self.inner.frame_velocity(frame, q, v), nan_pair)
    }
    fn frame_acceleration_bias(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        self.answer(self.inner.frame_acceleration_bias(frame, q, v), nan_pair)
    }
    fn generalized_jacobian(
        &self,
        frame: &str,
        q: &DVector<f64>,
    ) -> Result<DMatrix<f64>, ModelError> {
        self.answer(self.inner.generalized_jacobian(frame, q), nan_m)
    }
    fn generalized_jacobian_rate(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<DMatrix<f64>, ModelError> {
        self.answer(self.inner.generalized_jacobian_rate(frame, q, v), nan_m)
    }
    fn inverse_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        a: &DVector<f64>,
    ) -> Result<DVector<f64>, ModelError> {
        self.answer(self.inner.inverse_dynamics(q, v, a), nan_v)
    }
    fn forward_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        tau: &DVector<f64>,
    ) -> Result<DVector<f64>, ModelError> {
        self.answer(self.inner.forward_dynamics(q, v, tau), nan_v)
    }
    fn momentum(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        self.answer(self.inner.momentum(q, v), nan_pair)
    }
    fn center_of_mass(&self, q: &DVector<f64>) -> Result<Vector3<f64>, ModelError> {
        self.answer(self.inner.center_of_mass(q), |p| p.fill(f64::NAN))
    }
}
