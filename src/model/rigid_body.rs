//! [`RigidBodyModel`]: the model as the controllers crate sees it, implementing its `Dynamics`
//! and `RigidBody` traits, with its own workspaces.

use super::algorithms::*;
use super::build::Model;
use super::jacobians::{continuous_jacobians, output_jacobian, step_jacobians, StateJacobians};
use super::state::{
    config_rate, discrete_step, outputs, state_derivative, Output, StateWork, StepSettings,
};
use super::tangent::JacobianWork;
use super::{check_len, ModelError};
use crate::robot::RootJoint;
use mpc_controllers::model::{
    check_finite, check_len as seam_check_len, Dynamics, Linearization, ModelError as SeamError,
    RigidBody,
};
use mpc_controllers::names::{self, FrameQuantity};
use nalgebra::{DMatrix, DVector, Vector3};
use num_dual::Dual64;
use std::sync::Mutex;

/// The URDF-built model as a controller sees it: state `x = (q, v)`, input `u` (joint efforts),
/// outputs `y = g(x)`, discrete step settings. Implements `Dynamics` and `RigidBody` of the
/// controllers crate.
///
/// State names (the plant's signal names): `q` then `v` entries, `base.x ...` for a floating or
/// planar root (see the module docs), `<joint>.q` / `<joint>.v` per moving joint.
///
/// `Dynamics::linearize` returns `A`, `B` in these raw state coordinates (for a floating root the
/// four quaternion entries included; the discrete `A` is the derivative of the step with its
/// quaternion normalisation, so it has no component along the quaternion's radial direction), and
/// `C = dg/dx`, `D = 0`.
///
/// The trait methods return the controllers crate's `ModelError` for wrong lengths, non-finite
/// entries (naming the state), a zero base quaternion and the model's own errors; the `try_*`
/// methods take slices and return this crate's [`ModelError`].
pub struct RigidBodyModel {
    model: Model,
    settings: StepSettings,
    outputs: Vec<Output>,
    output_names: Vec<String>,
    work: Mutex<Workspace>,
}

/// The model's own workspaces, allocated once, reused by every call.
struct Workspace {
    state: StateWork<f64>,
    jacobians: JacobianWork,
}

impl Workspace {
    fn new(model: &Model) -> Self {
        Workspace {
            state: StateWork::new(model),
            jacobians: JacobianWork::new(model),
        }
    }
}

impl Clone for RigidBodyModel {
    fn clone(&self) -> Self {
        RigidBodyModel {
            model: self.model.clone(),
            settings: self.settings,
            outputs: self.outputs.clone(),
            output_names: self.output_names.clone(),
            work: Mutex::new(Workspace::new(&self.model)),
        }
    }
}

impl std::fmt::Debug for RigidBodyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RigidBodyModel")
            .field("model", &self.model.name)
            .field("root", &self.model.root)
            .field("settings", &self.settings)
            .field("outputs", &self.output_names)
            .finish()
    }
}

impl RigidBodyModel {
    /// Wraps a model; the outputs default to the whole state, the step to one RK4 substep.
    pub fn new(model: Model) -> Self {
        let output_names = model
            .q_names
            .iter()
            .chain(&model.v_names)
            .cloned()
            .collect();
        let outputs = (0..model.nq + model.nv).map(Output::State).collect();
        let work = Mutex::new(Workspace::new(&model));
        RigidBodyModel {
            model,
            settings: StepSettings::default(),
            outputs,
            output_names,
            work,
        }
    }

    /// Sets the discrete step's integrator and substeps (`substeps >= 1`).
    pub fn with_step(mut self, settings: StepSettings) -> Result<Self, ModelError> {
        if settings.substeps == 0 {
            return Err(ModelError::Invalid("substeps must be at least 1".into()));
        }
        self.settings = settings;
        Ok(self)
    }

    /// Sets the outputs by name: a state name (`joint1.q`, `base.x`) or `<frame>.x|y|z|vx|vy|vz`
    /// (world position or velocity of a frame origin, e.g. `tip.x`, `tip.vy`).
    pub fn with_outputs<S: AsRef<str>>(mut self, names: &[S]) -> Result<Self, ModelError> {
        let states = self.state_names();
        let mut outs = Vec::with_capacity(names.len());
        for n in names {
            let n = n.as_ref();
            let unknown = || ModelError::UnknownOutput {
                name: n.to_string(),
                states: states.join(", "),
            };
            if let Some(i) = states.iter().position(|s| s == n) {
                outs.push(Output::State(i));
                continue;
            }
            let (frame, quantity) = names::frame_output(n).ok_or_else(unknown)?;
            let frame = self.model.frame_index(frame).map_err(|_| unknown())?;
            outs.push(match quantity {
                FrameQuantity::Position(axis) => Output::FramePosition { frame, axis },
                FrameQuantity::Velocity(axis) => Output::FrameVelocity { frame, axis },
            });
        }
        self.outputs = outs;
        self.output_names = names.iter().map(|s| s.as_ref().to_string()).collect();
        Ok(self)
    }

    /// The rigid-body model.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The step settings.
    pub fn step_settings(&self) -> StepSettings {
        self.settings
    }
    /// Output names, in `y` order.
    pub fn output_names(&self) -> &[String] {
        &self.output_names
    }
    /// The outputs, in `y` order.
    pub fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    /// Runs `f` on the model's workspace; a call made while another thread holds it (the model
    /// shared by reference) gets a fresh one.
    fn with_workspace<R>(&self, f: impl FnOnce(&mut Workspace) -> R) -> R {
        match self.work.try_lock() {
            Ok(mut w) => f(&mut w),
            Err(_) => f(&mut Workspace::new(&self.model)),
        }
    }

    fn with_work<R>(&self, f: impl FnOnce(&mut StateWork<f64>) -> R) -> R {
        self.with_workspace(|w| f(&mut w.state))
    }

    /// `f(x, u)` (nx), or an error on wrong lengths.
    pub fn try_f(&self, x: &[f64], u: &[f64]) -> Result<DVector<f64>, ModelError> {
        let mut xd = DVector::zeros(self.model.nq + self.model.nv);
        self.with_work(|w| state_derivative(&self.model, w, x, u, xd.as_mut_slice()))?;
        Ok(xd)
    }

    /// The discrete step from `x` with `u` held over `dt` (nx).
    pub fn try_step(&self, x: &[f64], u: &[f64], dt: f64) -> Result<DVector<f64>, ModelError> {
        let mut xn = DVector::zeros(self.model.nq + self.model.nv);
        self.with_work(|w| {
            discrete_step(&self.model, w, x, u, dt, self.settings, xn.as_mut_slice())
        })?;
        Ok(xn)
    }

    /// Outputs `y = g(x)`.
    pub fn try_outputs(&self, x: &[f64]) -> Result<DVector<f64>, ModelError> {
        let mut y = DVector::zeros(self.outputs.len());
        self.with_work(|w| outputs(&self.model, &mut w.data, x, &self.outputs, y.as_mut_slice()))?;
        Ok(y)
    }

    /// Linearization around `(x, u)`: continuous (`dt = None`) or of the discrete step over `dt`.
    pub fn try_linearize(
        &self,
        x: &[f64],
        u: &[f64],
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        let mut lin = self.try_linearize_state(x, u, dt)?;
        (lin.y0, lin.c) = output_jacobian(&self.model, x, &self.outputs)?;
        lin.d = DMatrix::zeros(self.outputs.len(), self.model.nu);
        Ok(lin)
    }

    /// [`RigidBodyModel::try_linearize`] without the outputs (`c`, `d`, `y0` have no rows).
    pub fn try_linearize_state(
        &self,
        x: &[f64],
        u: &[f64],
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        let StateJacobians { value: f0, a, b } = self.with_workspace(|w| match dt {
            None => continuous_jacobians(&self.model, &mut w.jacobians, x, u),
            Some(dt) => step_jacobians(&self.model, &mut w.jacobians, x, u, dt, self.settings),
        })?;
        let nx = self.model.nq + self.model.nv;
        Ok(Linearization {
            a,
            b,
            c: DMatrix::zeros(0, nx),
            d: DMatrix::zeros(0, self.model.nu),
            x0: DVector::from_column_slice(x),
            u0: DVector::from_column_slice(u),
            f0,
            y0: DVector::zeros(0),
        })
    }

    /// `M(q)` (nv x nv).
    pub fn try_mass_matrix(&self, q: &[f64]) -> Result<DMatrix<f64>, ModelError> {
        let mut m = DMatrix::zeros(self.model.nv, self.model.nv);
        self.with_work(|w| crba(&self.model, &mut w.data, q, &mut m))?;
        Ok(m)
    }

    /// `h(q, v) = C(q, v) v + g(q)` (nv).
    pub fn try_bias(&self, q: &[f64], v: &[f64]) -> Result<DVector<f64>, ModelError> {
        let mut h = DVector::zeros(self.model.nv);
        self.with_work(|w| bias(&self.model, &mut w.data, q, v, h.as_mut_slice()))?;
        Ok(h)
    }

    /// Inverse dynamics `tau = M a + h` (nv, no damping).
    pub fn try_inverse_dynamics(
        &self,
        q: &[f64],
        v: &[f64],
        a: &[f64],
    ) -> Result<DVector<f64>, ModelError> {
        let mut tau = DVector::zeros(self.model.nv);
        self.with_work(|w| rnea(&self.model, &mut w.data, q, v, a, None, tau.as_mut_slice()))?;
        Ok(tau)
    }

    /// Forward dynamics for generalized forces `tau` (nv): `qdd = M^-1 (tau - h)`, no damping.
    pub fn try_forward_dynamics(
        &self,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
    ) -> Result<DVector<f64>, ModelError> {
        let mut qdd = DVector::zeros(self.model.nv);
        self.with_work(|w| {
            aba(
                &self.model,
                &mut w.data,
                q,
                v,
                tau,
                None,
                qdd.as_mut_slice(),
            )
        })?;
        Ok(qdd)
    }

    /// World position of a frame.
    pub fn try_frame_position(&self, frame: &str, q: &[f64]) -> Result<Vector3<f64>, ModelError> {
        let fi = self.model.frame_index(frame)?;
        self.with_work(|w| {
            forward_kinematics(&self.model, &mut w.data, q, None)?;
            Ok(frame_pose(&self.model, &w.data, fi).trans)
        })
    }

    /// Twist of a frame: `(angular, velocity of its origin)`, world axes.
    pub fn try_frame_velocity(
        &self,
        frame: &str,
        q: &[f64],
        v: &[f64],
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        let fi = self.model.frame_index(frame)?;
        self.with_work(|w| {
            forward_kinematics(&self.model, &mut w.data, q, Some(v))?;
            let m = frame_velocity(&self.model, &w.data, fi);
            Ok((m.w, m.v))
        })
    }

    /// Frame Jacobian (6 x nv), see [`frame_jacobian`].
    pub fn try_frame_jacobian(&self, frame: &str, q: &[f64]) -> Result<DMatrix<f64>, ModelError> {
        let fi = self.model.frame_index(frame)?;
        let mut j = DMatrix::zeros(6, self.model.nv);
        self.with_work(|w| frame_jacobian(&self.model, &mut w.data, q, fi, &mut j))?;
        Ok(j)
    }

    /// Generalized Jacobian (6 x joint coordinates), see [`generalized_jacobian`].
    pub fn try_generalized_jacobian(
        &self,
        frame: &str,
        q: &[f64],
    ) -> Result<DMatrix<f64>, ModelError> {
        let fi = self.model.frame_index(frame)?;
        let mut j = DMatrix::zeros(6, self.model.nv - self.model.root.nv());
        self.with_work(|w| generalized_jacobian(&self.model, &mut w.data, q, fi, &mut j))?;
        Ok(j)
    }

    /// Time derivative of the generalized Jacobian along `v`: `dJ*/dt = sum_k dJ*/dq_k qdot_k`
    /// (6 x joint coordinates), exact, by one dual-number direction.
    pub fn try_generalized_jacobian_rate(
        &self,
        frame: &str,
        q: &[f64],
        v: &[f64],
    ) -> Result<DMatrix<f64>, ModelError> {
        let fi = self.model.frame_index(frame)?;
        check_len("q", self.model.nq, q.len())?;
        check_len("v", self.model.nv, v.len())?;
        let mut qd = vec![0.0; self.model.nq];
        config_rate(&self.model, q, v, &mut qd);
        let qq: Vec<Dual64> = q
            .iter()
            .zip(&qd)
            .map(|(&a, &b)| Dual64::new(a, b))
            .collect();
        let mut data = Data::<Dual64>::new(&self.model);
        let mut j = DMatrix::<Dual64>::zeros(6, self.model.nv - self.model.root.nv());
        generalized_jacobian(&self.model, &mut data, &qq, fi, &mut j)?;
        Ok(j.map(|x| x.eps))
    }

    /// Total momentum `(linear, angular about the world origin)`, world axes.
    pub fn try_momentum(
        &self,
        q: &[f64],
        v: &[f64],
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        self.with_work(|w| {
            forward_kinematics(&self.model, &mut w.data, q, Some(v))?;
            let h = momentum(&self.model, &w.data);
            Ok((h.f, h.n))
        })
    }

    /// Centre of mass (world).
    pub fn try_center_of_mass(&self, q: &[f64]) -> Result<Vector3<f64>, ModelError> {
        self.with_work(|w| {
            forward_kinematics(&self.model, &mut w.data, q, None)?;
            Ok(center_of_mass(&self.model, &w.data))
        })
    }

    /// Frame acceleration bias `J'(q, v) v` = `(angular, linear)` acceleration of the frame at
    /// zero joint acceleration, world axes, no gravity.
    pub fn try_frame_acceleration_bias(
        &self,
        frame: &str,
        q: &[f64],
        v: &[f64],
    ) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
        let fi = self.model.frame_index(frame)?;
        let zeros = vec![0.0; self.model.nv];
        self.with_work(|w| {
            let m = frame_acceleration(&self.model, &mut w.data, q, v, &zeros, fi)?;
            Ok((m.w, m.v))
        })
    }
}

impl RigidBodyModel {
    /// The state's length and finiteness (naming the first bad entry), and for a floating root a
    /// quaternion that can be normalised.
    fn check_state(&self, x: &DVector<f64>) -> Result<(), SeamError> {
        let nx = self.model.nq + self.model.nv;
        seam_check_len("state", nx, x.len())?;
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(SeamError::NonFinite {
                what: format!("state {}", self.state_name(i)),
                value: x[i],
            });
        }
        if self.model.root == RootJoint::Floating {
            // The root's q entries come first: position (3), then the quaternion (4).
            let quat = 3..7;
            if x.rows(quat.start, quat.len()).norm() == 0.0 {
                let names: Vec<String> = quat.map(|i| self.state_name(i)).collect();
                return Err(SeamError::Other(format!(
                    "state {} is a zero quaternion: the base orientation needs a unit \
                     quaternion (e.g. {} = 1)",
                    names.join(", "),
                    names[0]
                )));
            }
        }
        Ok(())
    }

    /// An input's length and finiteness.
    fn check_input(&self, u: &DVector<f64>) -> Result<(), SeamError> {
        seam_check_len("input", self.model.nu, u.len())?;
        check_finite("input", u.as_slice())
    }

    fn state_name(&self, i: usize) -> String {
        let nq = self.model.nq;
        let name = if i < nq {
            self.model.q_names.get(i)
        } else {
            self.model.v_names.get(i - nq)
        };
        name.cloned().unwrap_or_else(|| format!("entry {i}"))
    }

    /// `(q, v)` of a configuration and velocity checked as a state.
    fn check_qv(&self, q: &DVector<f64>, v: Option<&DVector<f64>>) -> Result<(), SeamError> {
        seam_check_len("q", self.model.nq, q.len())?;
        check_finite("q", q.as_slice())?;
        if let Some(v) = v {
            seam_check_len("v", self.model.nv, v.len())?;
            check_finite("v", v.as_slice())?;
        }
        Ok(())
    }
}

/// A result checked finite: a finite state can still overflow in a step.
fn finite_result(what: &str, v: DVector<f64>) -> Result<DVector<f64>, SeamError> {
    check_finite(what, v.as_slice())?;
    Ok(v)
}

/// A matrix result checked finite (a mass matrix, a Jacobian).
fn finite_matrix(what: &str, m: DMatrix<f64>) -> Result<DMatrix<f64>, SeamError> {
    check_finite(what, m.as_slice())?;
    Ok(m)
}

/// A linearization whose every matrix and operating-point vector is finite.
fn finite_linearization(l: Linearization) -> Result<Linearization, SeamError> {
    for (what, v) in [
        ("linearization A", l.a.as_slice()),
        ("linearization B", l.b.as_slice()),
        ("linearization C", l.c.as_slice()),
        ("linearization D", l.d.as_slice()),
        ("linearization f0", l.f0.as_slice()),
        ("linearization y0", l.y0.as_slice()),
    ] {
        check_finite(what, v)?;
    }
    Ok(l)
}

impl From<ModelError> for SeamError {
    fn from(e: ModelError) -> Self {
        match e {
            ModelError::Dimension {
                what,
                expected,
                got,
            } => SeamError::Dimension {
                what,
                expected,
                got,
            },
            ModelError::Singular(m) => SeamError::SingularMassMatrix(m),
            ModelError::UnknownFrame { name, .. } => SeamError::UnknownFrame(name),
            other => SeamError::Other(other.to_string()),
        }
    }
}

impl Dynamics for RigidBodyModel {
    fn nx(&self) -> usize {
        self.model.nq + self.model.nv
    }
    fn nu(&self) -> usize {
        self.model.nu
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, SeamError> {
        self.check_state(x)?;
        self.check_input(u)?;
        finite_result("f(x, u)", self.try_f(x.as_slice(), u.as_slice())?)
    }
    fn step(&self, x: &DVector<f64>, u: &DVector<f64>, dt: f64) -> Result<DVector<f64>, SeamError> {
        self.check_state(x)?;
        self.check_input(u)?;
        finite_result("next state", self.try_step(x.as_slice(), u.as_slice(), dt)?)
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, SeamError> {
        self.check_state(x)?;
        self.check_input(u)?;
        finite_linearization(self.try_linearize(x.as_slice(), u.as_slice(), dt)?)
    }
    fn linearize_state(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, SeamError> {
        self.check_state(x)?;
        self.check_input(u)?;
        finite_linearization(self.try_linearize_state(x.as_slice(), u.as_slice(), dt)?)
    }
    fn output_linearization(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Result<(DVector<f64>, DMatrix<f64>), SeamError> {
        self.check_state(x)?;
        self.check_input(u)?;
        let (y0, c) = output_jacobian(&self.model, x.as_slice(), &self.outputs)?;
        check_finite("linearization C", c.as_slice())?;
        check_finite("linearization y0", y0.as_slice())?;
        Ok((y0, c))
    }
    fn neutral_state(&self) -> DVector<f64> {
        let mut x = DVector::zeros(self.model.nq + self.model.nv);
        x.rows_mut(0, self.model.nq)
            .copy_from(&self.model.neutral());
        x
    }
    fn state_names(&self) -> Vec<String> {
        self.model
            .q_names
            .iter()
            .chain(&self.model.v_names)
            .cloned()
            .collect()
    }
    fn output_names(&self) -> Vec<String> {
        self.output_names.clone()
    }
    fn output(&self, x: &DVector<f64>) -> Result<DVector<f64>, SeamError> {
        self.check_state(x)?;
        finite_result("outputs", self.try_outputs(x.as_slice())?)
    }
}

impl RigidBody for RigidBodyModel {
    fn nq(&self) -> usize {
        self.model.nq
    }
    fn nv(&self) -> usize {
        self.model.nv
    }
    fn mass_matrix(&self, q: &DVector<f64>) -> Result<DMatrix<f64>, SeamError> {
        self.check_qv(q, None)?;
        finite_matrix("mass matrix", self.try_mass_matrix(q.as_slice())?)
    }
    fn bias(&self, q: &DVector<f64>, v: &DVector<f64>) -> Result<DVector<f64>, SeamError> {
        self.check_qv(q, Some(v))?;
        finite_result("bias h(q, v)", self.try_bias(q.as_slice(), v.as_slice())?)
    }
    fn actuation(&self) -> DMatrix<f64> {
        let mut s = DMatrix::zeros(self.model.nv, self.model.nu);
        for (k, &j) in self.model.actuated_v.iter().enumerate() {
            s[(j, k)] = 1.0;
        }
        s
    }
    fn damping(&self) -> DVector<f64> {
        self.model.damping.clone()
    }
    fn frame_names(&self) -> Vec<String> {
        self.model.frames.iter().map(|f| f.name.clone()).collect()
    }
    fn frame_position(&self, frame: &str, q: &DVector<f64>) -> Result<Vector3<f64>, SeamError> {
        self.check_qv(q, None)?;
        Ok(self.try_frame_position(frame, q.as_slice())?)
    }
    fn frame_velocity(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), SeamError> {
        self.check_qv(q, Some(v))?;
        Ok(self.try_frame_velocity(frame, q.as_slice(), v.as_slice())?)
    }
    fn frame_jacobian(&self, frame: &str, q: &DVector<f64>) -> Result<DMatrix<f64>, SeamError> {
        self.check_qv(q, None)?;
        Ok(self.try_frame_jacobian(frame, q.as_slice())?)
    }
    fn frame_acceleration_bias(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), SeamError> {
        self.check_qv(q, Some(v))?;
        Ok(self.try_frame_acceleration_bias(frame, q.as_slice(), v.as_slice())?)
    }
    fn generalized_jacobian(
        &self,
        frame: &str,
        q: &DVector<f64>,
    ) -> Result<DMatrix<f64>, SeamError> {
        self.check_qv(q, None)?;
        Ok(self.try_generalized_jacobian(frame, q.as_slice())?)
    }
    fn generalized_jacobian_rate(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<DMatrix<f64>, SeamError> {
        self.check_qv(q, Some(v))?;
        Ok(self.try_generalized_jacobian_rate(frame, q.as_slice(), v.as_slice())?)
    }
    fn inverse_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        a: &DVector<f64>,
    ) -> Result<DVector<f64>, SeamError> {
        self.check_qv(q, Some(v))?;
        Ok(self.try_inverse_dynamics(q.as_slice(), v.as_slice(), a.as_slice())?)
    }
    fn forward_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        tau: &DVector<f64>,
    ) -> Result<DVector<f64>, SeamError> {
        self.check_qv(q, Some(v))?;
        Ok(self.try_forward_dynamics(q.as_slice(), v.as_slice(), tau.as_slice())?)
    }
    fn momentum(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), SeamError> {
        self.check_qv(q, Some(v))?;
        Ok(self.try_momentum(q.as_slice(), v.as_slice())?)
    }
    fn center_of_mass(&self, q: &DVector<f64>) -> Result<Vector3<f64>, SeamError> {
        self.check_qv(q, None)?;
        Ok(self.try_center_of_mass(q.as_slice())?)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn model_is_send_and_sync() {
        fn is<T: Send + Sync>() {}
        is::<super::RigidBodyModel>();
    }
}
