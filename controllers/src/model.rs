//! What a model-based controller may know about its robot: continuous dynamics `x' = f(x, u)`,
//! a discrete step, their linearization, and for rigid bodies `M(q)`, the bias `h(q, v)` and
//! frame Jacobians. The testbed's URDF-built model implements these; so can any analytic model.
//!
//! Every query returns `Result<_, ModelError>`: a model evaluated at a non-finite or degenerate
//! point says so instead of panicking, and the controller maps the error to its fallback.

use nalgebra::{DMatrix, DVector, Vector3};

/// Why a model could not answer a query.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A state, input or result entry is NaN or infinite.
    #[error("non-finite {what}: {value}")]
    NonFinite {
        /// Which entry, e.g. `state base.qw` or `input entry 0`.
        what: String,
        /// The value found.
        value: f64,
    },
    /// The mass matrix (or an articulated inertia) is not positive definite.
    #[error("singular mass matrix: {0}")]
    SingularMassMatrix(String),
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
    /// No frame of that name.
    #[error("no frame named '{0}'")]
    UnknownFrame(String),
    /// The model does not provide this query.
    #[error("the model does not provide {0}")]
    Unsupported(&'static str),
    /// Anything else the model reports, with its message.
    #[error("{0}")]
    Other(String),
}

/// `Err(NonFinite)` naming the first non-finite entry of `v` (`what` and its index), else `Ok`.
pub fn check_finite(what: &str, v: &[f64]) -> Result<(), ModelError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(ModelError::NonFinite {
            what: format!("{what} entry {i}"),
            value: v[i],
        }),
    }
}

/// `Err(Dimension)` unless `got == expected`.
pub fn check_len(what: &str, expected: usize, got: usize) -> Result<(), ModelError> {
    if got == expected {
        Ok(())
    } else {
        Err(ModelError::Dimension {
            what: what.to_string(),
            expected,
            got,
        })
    }
}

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
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError>;
    /// Discrete step over `dt` with `u` held (zero-order hold).
    fn step(&self, x: &DVector<f64>, u: &DVector<f64>, dt: f64)
        -> Result<DVector<f64>, ModelError>;
    /// Linearization of `f` (when `dt` is `None`) or of the discrete step over `dt`.
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError>;
    /// [`Dynamics::linearize`] for callers that need only `a`, `b`, `f0`: a model may skip the
    /// outputs (`c`, `d`, `y0` then have no rows). Default: `linearize`.
    fn linearize_state(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        self.linearize(x, u, dt)
    }
    /// The outputs `y0 = g(x)` and their Jacobian `C = dg/dx` (ny x nx) alone, for callers that
    /// need no `A`, `B` (the terminal sample of a horizon). Default: `y0`, `c` of the continuous
    /// [`Dynamics::linearize`] at `(x, u)`.
    fn output_linearization(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Result<(DVector<f64>, DMatrix<f64>), ModelError> {
        let l = self.linearize(x, u, None)?;
        Ok((l.y0, l.c))
    }
    /// The state an operating point defaults to when a setting gives none (default zeros). A
    /// model whose state holds a unit quaternion gives the identity there: zeros are no
    /// orientation.
    fn neutral_state(&self) -> DVector<f64> {
        DVector::zeros(self.nx())
    }
    /// Names of the state entries (e.g. `pole.q`, `pole.v`), used to match measured signals.
    fn state_names(&self) -> Vec<String>;
    /// Names of the outputs `y = g(x)` (default: the state names, `y = x`).
    fn output_names(&self) -> Vec<String> {
        self.state_names()
    }
    /// Outputs `y = g(x)` (default: `y = x`); `Linearization::c` is their Jacobian.
    fn output(&self, x: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(x.clone())
    }
}

/// Rigid-body queries for controllers such as computed torque. `q` has `nq` entries and `v`
/// has `nv`; both follow the model's coordinate order. Frame twists and Jacobians are
/// `[angular; linear]` in world axes, the linear part being the velocity of the frame origin.
pub trait RigidBody: Dynamics {
    /// Number of configuration coordinates.
    fn nq(&self) -> usize;
    /// Number of velocity coordinates.
    fn nv(&self) -> usize;
    /// Joint-space mass matrix `M(q)` (nv x nv).
    fn mass_matrix(&self, q: &DVector<f64>) -> Result<DMatrix<f64>, ModelError>;
    /// Bias `h(q, v) = C(q, v) v + g(q)` (nv), without passive joint forces.
    fn bias(&self, q: &DVector<f64>, v: &DVector<f64>) -> Result<DVector<f64>, ModelError>;
    /// Selection matrix mapping actuated efforts to generalized forces (nv x nu).
    fn actuation(&self) -> DMatrix<f64>;
    /// World position of a named frame.
    fn frame_position(&self, frame: &str, q: &DVector<f64>) -> Result<Vector3<f64>, ModelError>;
    /// Jacobian of a frame's twist (6 x nv: angular rows first, world axes, linear rows = velocity
    /// of the frame origin).
    fn frame_jacobian(&self, frame: &str, q: &DVector<f64>) -> Result<DMatrix<f64>, ModelError>;
    /// Viscous damping coefficient per velocity coordinate (nv; default zeros). The passive force
    /// is `-damping .* v`.
    fn damping(&self) -> DVector<f64> {
        DVector::zeros(self.nv())
    }
    /// Names of the frames the queries accept (default none).
    fn frame_names(&self) -> Vec<String> {
        Vec::new()
    }
    /// Twist of a frame `(angular, velocity of its origin)`, world axes (default `J(q) v`).
    fn frame_velocity(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        let t = self.frame_jacobian(frame, q)? * v;
        Ok((
            Vector3::new(t[0], t[1], t[2]),
            Vector3::new(t[3], t[4], t[5]),
        ))
    }
    /// `J'(q, v) v`: the frame's `(angular, linear)` acceleration at zero joint acceleration and
    /// without gravity, world axes (default unsupported).
    fn frame_acceleration_bias(
        &self,
        _frame: &str,
        _q: &DVector<f64>,
        _v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        Err(ModelError::Unsupported("frame_acceleration_bias"))
    }
    /// Generalized Jacobian of a free-floating robot (6 x joint coordinates, `nv` minus the base's):
    /// the frame twist produced by joint
    /// rates at zero momentum, `J* = J_m - J_0 H_0^-1 H_0m`; equals the joint columns of
    /// [`RigidBody::frame_jacobian`] for a fixed base (default unsupported).
    fn generalized_jacobian(
        &self,
        _frame: &str,
        _q: &DVector<f64>,
    ) -> Result<DMatrix<f64>, ModelError> {
        Err(ModelError::Unsupported("generalized_jacobian"))
    }
    /// Time derivative of the generalized Jacobian along the motion `(q, v)` (default
    /// unsupported).
    fn generalized_jacobian_rate(
        &self,
        _frame: &str,
        _q: &DVector<f64>,
        _v: &DVector<f64>,
    ) -> Result<DMatrix<f64>, ModelError> {
        Err(ModelError::Unsupported("generalized_jacobian_rate"))
    }
    /// Inverse dynamics `tau = M(q) a + h(q, v)` (nv), without passive joint forces.
    fn inverse_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        a: &DVector<f64>,
    ) -> Result<DVector<f64>, ModelError> {
        Ok(self.mass_matrix(q)? * a + self.bias(q, v)?)
    }
    /// Forward dynamics `qdd = M(q)^-1 (tau - h(q, v))` (nv), without passive joint forces;
    /// an error if `M` is not positive definite.
    fn forward_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        tau: &DVector<f64>,
    ) -> Result<DVector<f64>, ModelError> {
        let rhs = tau - self.bias(q, v)?;
        match self.mass_matrix(q)?.cholesky() {
            Some(c) => Ok(c.solve(&rhs)),
            None => Err(ModelError::SingularMassMatrix(
                "no Cholesky factor of M(q)".into(),
            )),
        }
    }
    /// Total momentum `(linear, angular about the world origin)`, world axes (default
    /// unsupported).
    fn momentum(
        &self,
        _q: &DVector<f64>,
        _v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        Err(ModelError::Unsupported("momentum"))
    }
    /// Centre of mass in the world (default unsupported).
    fn center_of_mass(&self, _q: &DVector<f64>) -> Result<Vector3<f64>, ModelError> {
        Err(ModelError::Unsupported("center_of_mass"))
    }
}
