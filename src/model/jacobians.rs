//! Exact Jacobians of the state-space functions: the fast f64 path ([`continuous_jacobians`],
//! [`step_jacobians`], through the `tangent` module), the dual-number reference through the
//! algorithms themselves, the output Jacobian, and central finite differences for cross-checks.

use super::build::Model;
use super::state::{
    discrete_step, outputs, state_derivative, Integrator, Output, StateWork, StepSettings,
};
use super::tangent::{fast_continuous, fast_rk4, JacobianWork, Rk4};
use super::{check_len, ModelError, Scalar};
use nalgebra::{DMatrix, DVector};
use num_dual::DualSVec64;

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

impl StateJacobians {
    /// Zeros of the model's sizes.
    fn zeros(model: &Model) -> Self {
        let nx = model.nq + model.nv;
        StateJacobians {
            value: DVector::zeros(nx),
            a: DMatrix::zeros(nx, nx),
            b: DMatrix::zeros(nx, model.nu),
        }
    }
}

/// Exact Jacobians of the continuous dynamics: `A = df/dx` (nx x nx), `B = df/du` (nx x nu), and
/// `f(x, u)`.
///
/// Computed in f64 by implicit differentiation of the equations of motion with the analytical
/// RNEA derivatives (see the `tangent` module), in the model's workspace `work`; equal to
/// [`continuous_jacobians_dual`] to round-off.
pub fn continuous_jacobians(
    model: &Model,
    work: &mut JacobianWork,
    x: &[f64],
    u: &[f64],
) -> Result<StateJacobians, ModelError> {
    check_len("x", model.nq + model.nv, x.len())?;
    check_len("u", model.nu, u.len())?;
    let mut out = StateJacobians::zeros(model);
    match fast_continuous(model, work, x, u, &mut out) {
        Some(r) => r?,
        None => return continuous_jacobians_dual(model, x, u),
    }
    Ok(out)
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
/// `F(x, u)`, quaternion normalisation included.
///
/// For RK4 the tangent is propagated through the stages analytically in f64, each stage's
/// continuous Jacobian by implicit differentiation (see the `tangent` module), in the model's
/// workspace `work`; equal to [`step_jacobians_dual`] to round-off, and `value` equals
/// [`discrete_step`]. The semi-implicit Euler integrator goes through the dual-number path.
pub fn step_jacobians(
    model: &Model,
    work: &mut JacobianWork,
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
    let mut out = StateJacobians::zeros(model);
    let step = Rk4 {
        dt,
        substeps: settings.substeps,
    };
    match fast_rk4(model, work, x, u, step, &mut out) {
        Some(r) => r?,
        None => return step_jacobians_dual(model, x, u, dt, settings),
    }
    Ok(out)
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
    let mut jac = DMatrix::zeros(outs.len(), x.len());
    // State entries (joint coordinates and rates) are unit rows: no dual numbers.
    let states: Option<Vec<usize>> = outs
        .iter()
        .map(|o| match *o {
            Output::State(i) if i < x.len() => Some(i),
            _ => None,
        })
        .collect();
    if let Some(states) = states {
        for (r, &i) in states.iter().enumerate() {
            jac[(r, i)] = 1.0;
        }
        return Ok((
            DVector::from_iterator(states.len(), states.iter().map(|&i| x[i])),
            jac,
        ));
    }
    let mut value = vec![0.0; outs.len()];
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
