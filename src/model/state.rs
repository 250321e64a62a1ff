//! The state-space view of a [`Model`]: `x = (q, v)` (nx = nq + nv), `u` = efforts on the actuated
//! joints (nu), continuous dynamics, discrete steps, outputs and their exact derivatives.

use super::algorithms::*;
use super::build::{Model, RootJoint};
use super::{check_len, ModelError, Scalar};
use mpc_controllers::model::{Dynamics, Linearization, RigidBody};
use mpc_controllers::names::{self, FrameQuantity};
use nalgebra::{DMatrix, DVector, Vector3};
use num_dual::{Dual64, DualSVec64};
use std::sync::Mutex;

/// Time integration of the discrete step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classic 4th-order Runge-Kutta on `x' = f(x, u)`; a floating root's quaternion is
    /// normalised after each substep.
    Rk4,
    /// Semi-implicit (symplectic) Euler: `v+ = v + h qdd(q, v)`, then `q+ = q + h qdot(q, v+)`
    /// (quaternion normalised).
    SemiImplicitEuler,
}

/// `qdot(q, v)` (nq): joint rates are `v`; a floating root's quaternion moves as
/// `qdot = 1/2 (0, w) * q` (world-frame `w`, Hamilton product), its position as the world-frame
/// velocity of the root origin; a planar root's `(x, y, yaw)` rates are `(vx, vy, wz)`.
pub fn config_rate<T: Scalar>(model: &Model, q: &[T], v: &[T], qdot: &mut [T]) {
    let (kq, kv) = (model.root.nq(), model.root.nv());
    match model.root {
        RootJoint::Fixed => {}
        RootJoint::Planar => qdot[..3].copy_from_slice(&v[..3]),
        RootJoint::Floating => {
            qdot[..3].copy_from_slice(&v[..3]);
            let (w, x, y, z) = (q[3], q[4], q[5], q[6]);
            let (ox, oy, oz) = (v[3], v[4], v[5]);
            let h = T::cst(0.5);
            qdot[3] = -(ox * x + oy * y + oz * z) * h;
            qdot[4] = (w * ox + (oy * z - oz * y)) * h;
            qdot[5] = (w * oy + (oz * x - ox * z)) * h;
            qdot[6] = (w * oz + (ox * y - oy * x)) * h;
        }
    }
    qdot[kq..].copy_from_slice(&v[kv..]);
}

fn normalize_quaternion<T: Scalar>(model: &Model, q: &mut [T]) {
    if model.root == RootJoint::Floating {
        let n = (q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6]).sqrt();
        for qi in &mut q[3..7] {
            *qi /= n;
        }
    }
}

/// Scratch for the state-space functions (one per scalar type; no allocation once built).
#[derive(Debug, Clone)]
pub struct StateWork<T: Scalar> {
    /// The rigid-body workspace.
    pub data: Data<T>,
    k: [Vec<T>; 4],
    tmp: Vec<T>,
    tau: Vec<T>,
    x: Vec<T>,
}

impl<T: Scalar> StateWork<T> {
    /// Scratch for `model`.
    pub fn new(model: &Model) -> Self {
        let nx = model.nq + model.nv;
        let z = || vec![T::zero(); nx];
        StateWork {
            data: Data::new(model),
            k: [z(), z(), z(), z()],
            tmp: z(),
            tau: vec![T::zero(); model.nv],
            x: z(),
        }
    }
}

/// Continuous dynamics `xdot = f(x, u) = (qdot(q, v), qdd)` with
/// `qdd = M^-1 (S u - D v - C v - g)` (damping `D` from the URDF; no Coulomb friction).
/// `x`: nq + nv, `u`: nu, `xdot`: nq + nv.
pub fn state_derivative<T: Scalar>(
    model: &Model,
    work: &mut StateWork<T>,
    x: &[T],
    u: &[T],
    xdot: &mut [T],
) -> Result<(), ModelError> {
    let nx = model.nq + model.nv;
    check_len("x", nx, x.len())?;
    check_len("u", model.nu, u.len())?;
    check_len("xdot", nx, xdot.len())?;
    work.data.check(model)?;
    f_inner(model, &mut work.data, &mut work.tau, x, u, xdot)
}

fn f_inner<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    tau: &mut [T],
    x: &[T],
    u: &[T],
    xdot: &mut [T],
) -> Result<(), ModelError> {
    let (q, v) = x.split_at(model.nq);
    let (qd, vd) = xdot.split_at_mut(model.nq);
    config_rate(model, q, v, qd);
    forward_dynamics_scratch(model, data, q, v, u, tau, vd)
}

/// Discrete step settings: integrator and number of substeps per `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSettings {
    /// The integration scheme (default RK4).
    pub integrator: Integrator,
    /// Substeps per step (default 1).
    pub substeps: usize,
}

impl Default for StepSettings {
    fn default() -> Self {
        StepSettings {
            integrator: Integrator::Rk4,
            substeps: 1,
        }
    }
}

/// One discrete step of length `dt` with `u` held: `x_next = F(x, u)` by `settings.substeps`
/// substeps of the chosen integrator (quaternion normalised after each).
pub fn discrete_step<T: Scalar>(
    model: &Model,
    work: &mut StateWork<T>,
    x: &[T],
    u: &[T],
    dt: f64,
    settings: StepSettings,
    x_next: &mut [T],
) -> Result<(), ModelError> {
    let nx = model.nq + model.nv;
    check_len("x", nx, x.len())?;
    check_len("u", model.nu, u.len())?;
    check_len("x_next", nx, x_next.len())?;
    work.data.check(model)?;
    if settings.substeps == 0 || !dt.is_finite() {
        return Err(ModelError::Invalid(format!(
            "step: need substeps >= 1 and a finite dt (got {}, {dt})",
            settings.substeps
        )));
    }
    let h = dt / settings.substeps as f64;
    work.x.copy_from_slice(x);
    for _ in 0..settings.substeps {
        match settings.integrator {
            Integrator::Rk4 => rk4_substep(model, work, u, h)?,
            Integrator::SemiImplicitEuler => euler_substep(model, work, u, h)?,
        }
        normalize_quaternion(model, &mut work.x[..model.nq]);
    }
    x_next.copy_from_slice(&work.x);
    Ok(())
}

fn rk4_substep<T: Scalar>(
    model: &Model,
    w: &mut StateWork<T>,
    u: &[T],
    h: f64,
) -> Result<(), ModelError> {
    let nx = w.x.len();
    let [k1, k2, k3, k4] = &mut w.k;
    f_inner(model, &mut w.data, &mut w.tau, &w.x, u, k1)?;
    for i in 0..nx {
        w.tmp[i] = w.x[i] + k1[i] * (0.5 * h);
    }
    f_inner(model, &mut w.data, &mut w.tau, &w.tmp, u, k2)?;
    for i in 0..nx {
        w.tmp[i] = w.x[i] + k2[i] * (0.5 * h);
    }
    f_inner(model, &mut w.data, &mut w.tau, &w.tmp, u, k3)?;
    for i in 0..nx {
        w.tmp[i] = w.x[i] + k3[i] * h;
    }
    f_inner(model, &mut w.data, &mut w.tau, &w.tmp, u, k4)?;
    for i in 0..nx {
        w.x[i] += (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * (h / 6.0);
    }
    Ok(())
}

fn euler_substep<T: Scalar>(
    model: &Model,
    w: &mut StateWork<T>,
    u: &[T],
    h: f64,
) -> Result<(), ModelError> {
    let nq = model.nq;
    let k1 = &mut w.k[0];
    f_inner(model, &mut w.data, &mut w.tau, &w.x, u, k1)?;
    for i in nq..w.x.len() {
        w.x[i] += k1[i] * h;
    }
    let (q, v) = w.x.split_at_mut(nq);
    config_rate(model, q, v, &mut w.tmp[..nq]);
    for i in 0..nq {
        q[i] += w.tmp[i] * h;
    }
    Ok(())
}

/// One entry of the output vector `y = g(x)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// State entry `i` (a joint value or rate, a base coordinate).
    State(usize),
    /// World coordinate `axis` (0..3) of a frame's origin.
    FramePosition {
        /// Frame index in [`Model::frames`].
        frame: usize,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
    },
    /// World coordinate `axis` of the velocity of a frame's origin.
    FrameVelocity {
        /// Frame index in [`Model::frames`].
        frame: usize,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
    },
}

/// Evaluates outputs at state `x` (`y.len() == outputs.len()`); `x`: nq + nv.
pub fn outputs<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    x: &[T],
    outputs: &[Output],
    y: &mut [T],
) -> Result<(), ModelError> {
    check_len("x", model.nq + model.nv, x.len())?;
    check_len("y", outputs.len(), y.len())?;
    let (q, v) = x.split_at(model.nq);
    let needs_kin = outputs.iter().any(|o| !matches!(o, Output::State(_)));
    if needs_kin {
        forward_kinematics(model, data, q, Some(v))?;
    }
    for (yi, o) in y.iter_mut().zip(outputs) {
        *yi = match *o {
            Output::State(i) => x[i],
            Output::FramePosition { frame, axis } => frame_pose(model, data, frame).trans[axis],
            Output::FrameVelocity { frame, axis } => frame_velocity(model, data, frame).v[axis],
        };
    }
    Ok(())
}

/// Something differentiable by dual numbers: `out = e(z)`.
trait DualEval {
    fn eval<T: Scalar>(
        &self,
        model: &Model,
        work: &mut StateWork<T>,
        z: &[T],
        out: &mut [T],
    ) -> Result<(), ModelError>;
}

/// `out = f(x, u)` with `z = [x; u]`.
struct ContinuousEval;
/// `out = step(x, u)` with `z = [x; u]`.
struct StepEval {
    dt: f64,
    settings: StepSettings,
}
/// `out = g(x)` with `z = x`.
struct OutputEval<'a>(&'a [Output]);

impl DualEval for ContinuousEval {
    fn eval<T: Scalar>(
        &self,
        model: &Model,
        work: &mut StateWork<T>,
        z: &[T],
        out: &mut [T],
    ) -> Result<(), ModelError> {
        let nx = model.nq + model.nv;
        state_derivative(model, work, &z[..nx], &z[nx..], out)
    }
}

impl DualEval for StepEval {
    fn eval<T: Scalar>(
        &self,
        model: &Model,
        work: &mut StateWork<T>,
        z: &[T],
        out: &mut [T],
    ) -> Result<(), ModelError> {
        let nx = model.nq + model.nv;
        discrete_step(model, work, &z[..nx], &z[nx..], self.dt, self.settings, out)
    }
}

impl DualEval for OutputEval<'_> {
    fn eval<T: Scalar>(
        &self,
        model: &Model,
        work: &mut StateWork<T>,
        z: &[T],
        out: &mut [T],
    ) -> Result<(), ModelError> {
        outputs(model, &mut work.data, z, self.0, out)
    }
}

/// Value and Jacobian of `e` at `z`: `value` (n_out), `jac` (n_out x z.len()), computed with
/// dual numbers carrying `N` directions at a time.
fn dual_jacobian_n<const N: usize, E: DualEval>(
    model: &Model,
    e: &E,
    z: &[f64],
    value: &mut [f64],
    jac: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    let m = z.len();
    let nout = value.len();
    let mut work = StateWork::<DualSVec64<N>>::new(model);
    let mut zd: Vec<DualSVec64<N>> = z.iter().map(|&zi| DualSVec64::from_re(zi)).collect();
    let mut out = vec![DualSVec64::<N>::from_re(0.0); nout];
    let mut start = 0;
    while start < m {
        let width = N.min(m - start);
        for (i, zi) in zd.iter_mut().enumerate() {
            *zi = DualSVec64::from_re(z[i]);
            if i >= start && i < start + width {
                *zi = zi.derivative(i - start);
            }
        }
        e.eval(model, &mut work, &zd, &mut out)?;
        for (r, o) in out.iter().enumerate() {
            value[r] = o.re;
            if let Some(eps) = o.eps.0.as_ref() {
                for c in 0..width {
                    jac[(r, start + c)] = eps[c];
                }
            } else {
                for c in 0..width {
                    jac[(r, start + c)] = 0.0;
                }
            }
        }
        start += width;
    }
    Ok(())
}

fn dual_jacobian<E: DualEval>(
    model: &Model,
    e: &E,
    z: &[f64],
    value: &mut [f64],
    jac: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    match z.len() {
        0..=2 => dual_jacobian_n::<2, E>(model, e, z, value, jac),
        3..=4 => dual_jacobian_n::<4, E>(model, e, z, value, jac),
        5..=8 => dual_jacobian_n::<8, E>(model, e, z, value, jac),
        9..=12 => dual_jacobian_n::<12, E>(model, e, z, value, jac),
        13..=16 => dual_jacobian_n::<16, E>(model, e, z, value, jac),
        17..=20 => dual_jacobian_n::<20, E>(model, e, z, value, jac),
        21..=24 => dual_jacobian_n::<24, E>(model, e, z, value, jac),
        _ => dual_jacobian_n::<32, E>(model, e, z, value, jac),
    }
}

/// A function of `(x, u)` and its Jacobians.
#[derive(Debug, Clone)]
pub struct StateJacobians {
    /// The value (nx): `f(x, u)` or the next state.
    pub value: DVector<f64>,
    /// Derivative with respect to `x` (nx x nx).
    pub a: DMatrix<f64>,
    /// Derivative with respect to `u` (nx x nu).
    pub b: DMatrix<f64>,
}

/// Exact Jacobians of the continuous dynamics: `A = df/dx` (nx x nx), `B = df/du` (nx x nu), and
/// `f(x, u)`, by forward-mode dual numbers.
///
/// Computed by implicit differentiation of the equations of motion with one multi-direction
/// dual-number pass of the inverse dynamics (see the `tangent` module); equal to
/// [`continuous_jacobians_dual`] to round-off.
pub fn continuous_jacobians(
    model: &Model,
    x: &[f64],
    u: &[f64],
) -> Result<StateJacobians, ModelError> {
    check_len("x", model.nq + model.nv, x.len())?;
    check_len("u", model.nu, u.len())?;
    let nx = model.nq + model.nv;
    let mut value = vec![0.0; nx];
    let mut a = DMatrix::zeros(nx, nx);
    let mut b = DMatrix::zeros(nx, model.nu);
    match super::tangent::fast_continuous(model, x, u, &mut value, &mut a, &mut b) {
        Some(r) => r?,
        None => return continuous_jacobians_dual(model, x, u),
    }
    Ok(StateJacobians {
        value: DVector::from_vec(value),
        a,
        b,
    })
}

/// [`continuous_jacobians`] by dual numbers through the forward dynamics (ABA) itself: the
/// reference path (slower), kept for cross-checks.
pub fn continuous_jacobians_dual(
    model: &Model,
    x: &[f64],
    u: &[f64],
) -> Result<StateJacobians, ModelError> {
    jacobians_of(model, &ContinuousEval, x, u)
}

/// Exact Jacobians of the discrete step: `A = dF/dx` (nx x nx), `B = dF/du` (nx x nu) and
/// `F(x, u)`, by forward-mode dual numbers through the integrator (quaternion normalisation
/// included).
///
/// For RK4 the tangent is propagated through the stages analytically, each stage's continuous
/// Jacobian coming from one multi-direction dual pass of the inverse dynamics (see the `tangent`
/// module); equal to [`step_jacobians_dual`] to round-off, and `value` equals [`discrete_step`].
pub fn step_jacobians(
    model: &Model,
    x: &[f64],
    u: &[f64],
    dt: f64,
    settings: StepSettings,
) -> Result<StateJacobians, ModelError> {
    if settings.integrator != Integrator::Rk4 || settings.substeps == 0 || !dt.is_finite() {
        return step_jacobians_dual(model, x, u, dt, settings);
    }
    check_len("x", model.nq + model.nv, x.len())?;
    check_len("u", model.nu, u.len())?;
    let nx = model.nq + model.nv;
    let mut value = vec![0.0; nx];
    let mut a = DMatrix::zeros(nx, nx);
    let mut b = DMatrix::zeros(nx, model.nu);
    let substeps = settings.substeps;
    match super::tangent::fast_rk4(model, x, u, dt, substeps, &mut value, &mut a, &mut b) {
        Some(r) => r?,
        None => return step_jacobians_dual(model, x, u, dt, settings),
    }
    Ok(StateJacobians {
        value: DVector::from_vec(value),
        a,
        b,
    })
}

/// [`step_jacobians`] by dual numbers (num-dual) through the whole integrator: the reference
/// path (slower), kept for cross-checks and used for the semi-implicit Euler integrator.
pub fn step_jacobians_dual(
    model: &Model,
    x: &[f64],
    u: &[f64],
    dt: f64,
    settings: StepSettings,
) -> Result<StateJacobians, ModelError> {
    jacobians_of(model, &StepEval { dt, settings }, x, u)
}

fn jacobians_of<E: DualEval>(
    model: &Model,
    e: &E,
    x: &[f64],
    u: &[f64],
) -> Result<StateJacobians, ModelError> {
    let nx = model.nq + model.nv;
    check_len("x", nx, x.len())?;
    check_len("u", model.nu, u.len())?;
    let z: Vec<f64> = x.iter().chain(u).copied().collect();
    let mut value = vec![0.0; nx];
    let mut jac = DMatrix::zeros(nx, nx + model.nu);
    dual_jacobian(model, e, &z, &mut value, &mut jac)?;
    Ok(StateJacobians {
        value: DVector::from_vec(value),
        a: jac.columns(0, nx).into_owned(),
        b: jac.columns(nx, model.nu).into_owned(),
    })
}

/// Exact output Jacobian `C = dg/dx` (ny x nx) and `g(x)`.
pub fn output_jacobian(
    model: &Model,
    x: &[f64],
    outs: &[Output],
) -> Result<(DVector<f64>, DMatrix<f64>), ModelError> {
    check_len("x", model.nq + model.nv, x.len())?;
    let mut value = vec![0.0; outs.len()];
    let mut jac = DMatrix::zeros(outs.len(), x.len());
    dual_jacobian(model, &OutputEval(outs), x, &mut value, &mut jac)?;
    Ok((DVector::from_vec(value), jac))
}

/// Central finite differences of `e` (cross-check of the dual-number derivatives); `h` the step.
pub fn finite_difference_jacobian(
    z: &[f64],
    nout: usize,
    h: f64,
    mut e: impl FnMut(&[f64], &mut [f64]) -> Result<(), ModelError>,
) -> Result<DMatrix<f64>, ModelError> {
    let mut jac = DMatrix::zeros(nout, z.len());
    let mut zp = z.to_vec();
    let (mut fp, mut fm) = (vec![0.0; nout], vec![0.0; nout]);
    for c in 0..z.len() {
        zp[c] = z[c] + h;
        e(&zp, &mut fp)?;
        zp[c] = z[c] - h;
        e(&zp, &mut fm)?;
        zp[c] = z[c];
        for r in 0..nout {
            jac[(r, c)] = (fp[r] - fm[r]) / (2.0 * h);
        }
    }
    Ok(jac)
}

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
/// The trait methods panic on wrong vector lengths (a programming error of the caller); the
/// `try_*` methods return [`ModelError`] instead.
pub struct RigidBodyModel {
    model: Model,
    settings: StepSettings,
    outputs: Vec<Output>,
    output_names: Vec<String>,
    cache: Mutex<StateWork<f64>>,
}

impl Clone for RigidBodyModel {
    fn clone(&self) -> Self {
        RigidBodyModel {
            model: self.model.clone(),
            settings: self.settings,
            outputs: self.outputs.clone(),
            output_names: self.output_names.clone(),
            cache: Mutex::new(StateWork::new(&self.model)),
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
        let cache = Mutex::new(StateWork::new(&model));
        RigidBodyModel {
            model,
            settings: StepSettings::default(),
            outputs,
            output_names,
            cache,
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

    fn with_work<R>(&self, f: impl FnOnce(&mut StateWork<f64>) -> R) -> R {
        match self.cache.try_lock() {
            Ok(mut w) => f(&mut w),
            Err(_) => f(&mut StateWork::new(&self.model)),
        }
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
        let StateJacobians { value: f0, a, b } = match dt {
            None => continuous_jacobians(&self.model, x, u)?,
            Some(dt) => step_jacobians(&self.model, x, u, dt, self.settings)?,
        };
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

fn expect<T>(r: Result<T, ModelError>, what: &str) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("RigidBodyModel::{what}: {e}"),
    }
}

impl Dynamics for RigidBodyModel {
    fn nx(&self) -> usize {
        self.model.nq + self.model.nv
    }
    fn nu(&self) -> usize {
        self.model.nu
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        expect(self.try_f(x.as_slice(), u.as_slice()), "f")
    }
    fn step(&self, x: &DVector<f64>, u: &DVector<f64>, dt: f64) -> DVector<f64> {
        expect(self.try_step(x.as_slice(), u.as_slice(), dt), "step")
    }
    fn linearize(&self, x: &DVector<f64>, u: &DVector<f64>, dt: Option<f64>) -> Linearization {
        expect(
            self.try_linearize(x.as_slice(), u.as_slice(), dt),
            "linearize",
        )
    }
    fn linearize_state(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Linearization {
        expect(
            self.try_linearize_state(x.as_slice(), u.as_slice(), dt),
            "linearize",
        )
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
    fn output(&self, x: &DVector<f64>) -> DVector<f64> {
        expect(self.try_outputs(x.as_slice()), "output")
    }
}

impl RigidBody for RigidBodyModel {
    fn nq(&self) -> usize {
        self.model.nq
    }
    fn nv(&self) -> usize {
        self.model.nv
    }
    fn mass_matrix(&self, q: &DVector<f64>) -> DMatrix<f64> {
        expect(self.try_mass_matrix(q.as_slice()), "mass_matrix")
    }
    fn bias(&self, q: &DVector<f64>, v: &DVector<f64>) -> DVector<f64> {
        expect(self.try_bias(q.as_slice(), v.as_slice()), "bias")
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
    fn frame_position(&self, frame: &str, q: &DVector<f64>) -> Option<Vector3<f64>> {
        self.try_frame_position(frame, q.as_slice()).ok()
    }
    fn frame_velocity(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.try_frame_velocity(frame, q.as_slice(), v.as_slice())
            .ok()
    }
    fn frame_jacobian(&self, frame: &str, q: &DVector<f64>) -> Option<DMatrix<f64>> {
        self.try_frame_jacobian(frame, q.as_slice()).ok()
    }
    fn frame_acceleration_bias(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.try_frame_acceleration_bias(frame, q.as_slice(), v.as_slice())
            .ok()
    }
    fn generalized_jacobian(&self, frame: &str, q: &DVector<f64>) -> Option<DMatrix<f64>> {
        self.try_generalized_jacobian(frame, q.as_slice()).ok()
    }
    fn generalized_jacobian_rate(
        &self,
        frame: &str,
        q: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Option<DMatrix<f64>> {
        self.try_generalized_jacobian_rate(frame, q.as_slice(), v.as_slice())
            .ok()
    }
    fn inverse_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        a: &DVector<f64>,
    ) -> DVector<f64> {
        expect(
            self.try_inverse_dynamics(q.as_slice(), v.as_slice(), a.as_slice()),
            "inverse_dynamics",
        )
    }
    fn forward_dynamics(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        tau: &DVector<f64>,
    ) -> DVector<f64> {
        expect(
            self.try_forward_dynamics(q.as_slice(), v.as_slice(), tau.as_slice()),
            "forward_dynamics",
        )
    }
    fn momentum(&self, q: &DVector<f64>, v: &DVector<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        Some(expect(
            self.try_momentum(q.as_slice(), v.as_slice()),
            "momentum",
        ))
    }
    fn center_of_mass(&self, q: &DVector<f64>) -> Option<Vector3<f64>> {
        Some(expect(
            self.try_center_of_mass(q.as_slice()),
            "center_of_mass",
        ))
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
