//! Active-set polish of a dense QP's interior-point solution.

use super::dense_qp::DenseQp;
use nalgebra::{DMatrix, DVector};

/// Active-set polish of an interior-point solution of a dense QP (as OSQP's): the rows whose
/// multiplier exceeds their slack are taken as active and the equality-constrained QP on them is
/// solved exactly (one LU of its KKT matrix). Kept when it is primal feasible, its multipliers
/// have the right signs and the KKT system was solved accurately; `None` otherwise (the interior
/// point's solution is used). It removes the interior point's offsets from weakly active bounds,
/// which would otherwise show as a noise floor of about 1e-6 in the SQP step.
pub fn polish(qp: &DenseQp, x: &[f64], z: &[f64]) -> Option<DVector<f64>> {
    let n = qp.h.nrows();
    let m = qp.g.nrows();
    if x.len() != n || z.len() != m || z.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let xv = DVector::from_column_slice(x);
    let gx = &qp.g * &xv;
    // (row, upper side?)
    let mut act: Vec<(usize, bool)> = Vec::new();
    for r in 0..m {
        let (up, lo) = (qp.hi[r] - gx[r], gx[r] - qp.lo[r]);
        if z[r] > 0.0 && z[r] > up {
            act.push((r, true));
        } else if z[r] < 0.0 && -z[r] > lo {
            act.push((r, false));
        }
    }
    let scale_b = qp
        .lo
        .iter()
        .chain(qp.hi.iter())
        .filter(|v| v.is_finite())
        .fold(1.0_f64, |a, v| a.max(v.abs()));
    let scale_c = 1.0 + inf_norm(&qp.c);
    let (tol_p, tol_d) = (1e-9 * scale_b, 1e-9 * scale_c);
    // A few active-set corrections of the interior point's guess: drop rows whose multiplier has
    // the wrong sign, add rows the solution violates.
    for _ in 0..POLISH_ROUNDS {
        let na = act.len();
        if na > n {
            return None;
        }
        let mut k = DMatrix::<f64>::zeros(n + na, n + na);
        k.view_mut((0, 0), (n, n)).copy_from(&qp.h);
        let mut rhs = DVector::<f64>::zeros(n + na);
        rhs.rows_mut(0, n).copy_from(&(-&qp.c));
        for (i, &(r, upper)) in act.iter().enumerate() {
            for j in 0..n {
                k[(n + i, j)] = qp.g[(r, j)];
                k[(j, n + i)] = qp.g[(r, j)];
            }
            rhs[n + i] = if upper { qp.hi[r] } else { qp.lo[r] };
        }
        let sol = k.clone().lu().solve(&rhs)?;
        if !finite_v(&sol) || inf_norm(&(&k * &sol - &rhs)) > 1e-9 * scale_c.max(scale_b) {
            return None;
        }
        let xp = sol.rows(0, n).into_owned();
        let gxp = &qp.g * &xp;
        // Stationarity H x + c + G_A' y = 0: y >= 0 on upper sides, <= 0 on lower sides.
        let wrong: Vec<usize> = act
            .iter()
            .enumerate()
            .filter(|(i, &(_, upper))| {
                let y = sol[n + i];
                (upper && y < -tol_d) || (!upper && y > tol_d)
            })
            .map(|(i, _)| i)
            .collect();
        let violated: Vec<(usize, bool)> = (0..m)
            .filter_map(|r| {
                if gxp[r] > qp.hi[r] + tol_p {
                    Some((r, true))
                } else if gxp[r] < qp.lo[r] - tol_p {
                    Some((r, false))
                } else {
                    None
                }
            })
            .collect();
        if wrong.is_empty() && violated.is_empty() {
            return Some(xp);
        }
        let mut next: Vec<(usize, bool)> = act
            .iter()
            .enumerate()
            .filter(|(i, _)| !wrong.contains(i))
            .map(|(_, a)| *a)
            .collect();
        for v in violated {
            if !next.iter().any(|a| a.0 == v.0) {
                next.push(v);
            }
        }
        act = next;
    }
    None
}

/// Active-set corrections tried by [`polish`].
const POLISH_ROUNDS: usize = 4;

fn finite_v(v: &DVector<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn inf_norm(v: &DVector<f64>) -> f64 {
    v.iter().fold(0.0_f64, |a, x| a.max(x.abs()))
}
