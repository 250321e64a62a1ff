//! Inverse kinematics through a model's outputs: a state whose named outputs take given values.

use crate::model::{Dynamics, ModelError};
use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// Finds a state whose named outputs take given values by moving only the named state entries
/// (e.g. joint angles for a tip position: inverse kinematics through [`Dynamics::output`]).
/// Damped Gauss-Newton (Levenberg-Marquardt) from `x_guess` with the output Jacobian `C` of
/// [`Dynamics::linearize`] at `u = 0`; the branch found (elbow up or down) is the one of the
/// guess. Fails with [`ControlError::Failed`] when `max |y - target| <= tolerance` is not reached
/// within `max_iterations`.
pub fn solve_outputs(
    dynamics: &dyn Dynamics,
    x_guess: &DVector<f64>,
    free: &[&str],
    targets: &[(&str, f64)],
    tolerance: f64,
    max_iterations: usize,
) -> Result<DVector<f64>, ControlError> {
    let nx = dynamics.nx();
    if x_guess.len() != nx {
        return Err(ControlError::Dimension(format!(
            "x_guess has {} entries, the model {nx}",
            x_guess.len()
        )));
    }
    let states = dynamics.state_names();
    let outs = dynamics.output_names();
    let cols: Vec<usize> = free
        .iter()
        .map(|n| {
            states.iter().position(|s| s == n).ok_or_else(|| {
                ControlError::Config(format!("no state '{n}' (states: {})", states.join(", ")))
            })
        })
        .collect::<Result<_, _>>()?;
    let rows: Vec<(usize, f64)> = targets
        .iter()
        .map(|(n, v)| {
            outs.iter()
                .position(|s| s == n)
                .map(|i| (i, *v))
                .ok_or_else(|| {
                    ControlError::Config(format!("no output '{n}' (outputs: {})", outs.join(", ")))
                })
        })
        .collect::<Result<_, _>>()?;
    let u0 = DVector::zeros(dynamics.nu());
    let mut x = x_guess.clone();
    let resid = |x: &DVector<f64>| -> Result<DVector<f64>, ModelError> {
        let y = dynamics.output(x)?;
        Ok(DVector::from_iterator(
            rows.len(),
            rows.iter().map(|&(i, v)| y[i] - v),
        ))
    };
    let mut r = resid(&x)?;
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        if r.amax() <= tolerance {
            return Ok(x);
        }
        let c = dynamics.linearize(&x, &u0, None)?.c;
        let j = DMatrix::from_fn(rows.len(), cols.len(), |a, b| c[(rows[a].0, cols[b])]);
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..30 {
            let mut m = jtj.clone();
            for d in 0..cols.len() {
                m[(d, d)] += lambda * (1.0 + jtj[(d, d)]);
            }
            let Some(ch) = m.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let dx = ch.solve(&(-&g));
            let mut xn = x.clone();
            for (d, &ci) in cols.iter().enumerate() {
                xn[ci] += dx[d];
            }
            // A step to where the model fails counts as no decrease.
            let Ok(rn) = resid(&xn) else {
                lambda *= 10.0;
                continue;
            };
            if rn.iter().all(|v| v.is_finite()) && rn.norm() < r.norm() {
                x = xn;
                r = rn;
                lambda = (lambda * 0.1).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    if r.amax() <= tolerance {
        return Ok(x);
    }
    Err(ControlError::Failed(format!(
        "solve_outputs: residual {:.3e} above {tolerance:.1e} (target unreachable from this guess?)",
        r.amax()
    )))
}
