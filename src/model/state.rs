//! The state-space view of a [`Model`]: `x = (q, v)` (nx = nq + nv), `u` = efforts on the actuated
//! joints (nu), continuous dynamics, discrete steps and outputs.

use super::algorithms::*;
use super::build::{Model, RootJoint};
use super::{check_len, ModelError, Scalar};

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
