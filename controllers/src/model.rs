//! What a model-based controller may know about its robot: continuous dynamics `x' = f(x, u)`,
//! a discrete step, their linearization, and for rigid bodies `M(q)`, the bias `h(q, v)` and
//! frame Jacobians. The testbed's URDF-built model implements these; so can any analytic model.

use nalgebra::{DMatrix, DVector};

/// A linearization `dx = A dx + B du` (continuous) or `x+ = A x + B u` (discrete), with outputs
/// `y = C x + D u`, around the point `(x0, u0)` where `f0 = f(x0, u0)` (or the next state).
#[derive(Debug, Clone)]
pub struct Linearization {
    /// State Jacobian (nx x nx).
    pub a: DMatrix<f64>,
    /// Input Jacobian (nx x nu).
    pub b: DMatrix<f64>,
    /// Output Jacobian (ny x nx).
    pub c: DMatrix<f64>,
    /// Output feed-through (ny x nu).
    pub d: DMatrix<f64>,
    /// State of the operating point.
    pub x0: DVector<f64>,
    /// Input of the operating point.
    pub u0: DVector<f64>,
    /// `f(x0, u0)` (continuous) or the discrete step from `(x0, u0)`.
    pub f0: DVector<f64>,
    /// Outputs at the operating point.
    pub y0: DVector<f64>,
}

/// State-space dynamics. `x` is the state in the model's coordinates, `u` the actuated efforts.
pub trait Dynamics {
    /// State dimension.
    fn nx(&self) -> usize;
    /// Input dimension.
    fn nu(&self) -> usize;
    /// Continuous dynamics `x' = f(x, u)`.
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64>;
    /// Discrete step over `dt` with `u` held (zero-order hold).
    fn step(&self, x: &DVector<f64>, u: &DVector<f64>, dt: f64) -> DVector<f64>;
    /// Linearization of `f` (when `dt` is `None`) or of the discrete step over `dt`.
    fn linearize(&self, x: &DVector<f64>, u: &DVector<f64>, dt: Option<f64>) -> Linearization;
    /// Names of the state entries (e.g. `pole.q`, `pole.v`), used to match measured signals.
    fn state_names(&self) -> Vec<String>;
}

/// Rigid-body queries for controllers such as computed torque. `q` has `nq` entries and `v`
/// has `nv`; both follow the model's coordinate order.
pub trait RigidBody: Dynamics {
    /// Number of configuration coordinates.
    fn nq(&self) -> usize;
    /// Number of velocity coordinates.
    fn nv(&self) -> usize;
    /// Joint-space mass matrix `M(q)` (nv x nv).
    fn mass_matrix(&self, q: &DVector<f64>) -> DMatrix<f64>;
    /// Bias `h(q, v) = C(q, v) v + g(q)` (nv).
    fn bias(&self, q: &DVector<f64>, v: &DVector<f64>) -> DVector<f64>;
    /// Selection matrix mapping actuated efforts to generalized forces (nv x nu).
    fn actuation(&self) -> DMatrix<f64>;
    /// World position of a named frame.
    fn frame_position(&self, frame: &str, q: &DVector<f64>) -> Option<nalgebra::Vector3<f64>>;
    /// Jacobian of a frame's spatial velocity (6 x nv: angular rows first, world frame) .
    fn frame_jacobian(&self, frame: &str, q: &DVector<f64>) -> Option<DMatrix<f64>>;
}
