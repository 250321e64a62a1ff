//! What the transcriptions share: the problem data, residuals and Jacobians, the transcription
//! trait the SQP works on, and the Hessian helpers.

use super::*;

pub(super) struct Common<'a> {
    pub(super) dyn_: &'a dyn Dynamics,
    pub(super) method: Method,
    pub(super) nx: usize,
    pub(super) nu: usize,
    pub(super) knots: usize,
    pub(super) h: f64,
    pub(super) x0: DVector<f64>,
    pub(super) u_min: Vec<f64>,
    pub(super) u_max: Vec<f64>,
    /// (output index, value, tolerance).
    pub(super) targets: Vec<(usize, f64, f64)>,
    pub(super) substeps: usize,
}

impl<'a> Common<'a> {
    pub(super) fn new(d: &'a dyn Dynamics, p: &PlanProblem) -> Result<Self, ControlError> {
        let nx = d.nx();
        let nu = d.nu();
        if p.knots < 2 {
            return Err(ControlError::Config(format!(
                "plan.knots must be >= 2 (got {})",
                p.knots
            )));
        }
        if !(p.duration.is_finite() && p.duration > 0.0) {
            return Err(ControlError::Config(format!(
                "plan.duration must be finite and > 0 (got {})",
                p.duration
            )));
        }
        if p.x0.len() != nx {
            return Err(ControlError::Dimension(format!(
                "plan.x0 has {} entries, the model has {nx} states",
                p.x0.len()
            )));
        }
        if let Some(i) = p.x0.iter().position(|v| !v.is_finite()) {
            return Err(ControlError::Config(format!(
                "plan.x0[{i}] is not finite ({})",
                p.x0[i]
            )));
        }
        for (name, v) in [("u_min", &p.u_min), ("u_max", &p.u_max)] {
            if v.len() != nu {
                return Err(ControlError::Dimension(format!(
                    "plan.{name} has {} entries, the model has {nu} inputs",
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| x.is_nan()) {
                return Err(ControlError::Config(format!("plan.{name}[{i}] is NaN")));
            }
        }
        for i in 0..nu {
            if p.u_min[i] > p.u_max[i] {
                return Err(ControlError::Config(format!(
                    "plan.u_min[{i}] = {} > plan.u_max[{i}] = {}",
                    p.u_min[i], p.u_max[i]
                )));
            }
            if p.u_min[i] == f64::INFINITY || p.u_max[i] == f64::NEG_INFINITY {
                return Err(ControlError::Config(format!(
                    "plan.u_min[{i}] / plan.u_max[{i}]: the box is empty"
                )));
            }
        }
        if p.max_iterations == 0 {
            return Err(ControlError::Config(
                "plan.max_iterations must be >= 1".into(),
            ));
        }
        if !(p.tolerance.is_finite() && p.tolerance > 0.0) {
            return Err(ControlError::Config(format!(
                "plan.tolerance must be finite and > 0 (got {})",
                p.tolerance
            )));
        }
        if p.shooting_substeps == 0 {
            return Err(ControlError::Config(
                "plan.shooting_substeps must be >= 1".into(),
            ));
        }
        let names = d.output_names();
        let mut targets = Vec::with_capacity(p.terminal.len());
        for (k, t) in p.terminal.iter().enumerate() {
            let i = names.iter().position(|n| *n == t.output).ok_or_else(|| {
                ControlError::Config(format!(
                    "plan.terminal[{k}].output '{}' is not an output of the model (outputs: {})",
                    t.output,
                    names.join(", ")
                ))
            })?;
            if !t.value.is_finite() {
                return Err(ControlError::Config(format!(
                    "plan.terminal[{k}].value must be finite (got {})",
                    t.value
                )));
            }
            if !(t.tolerance.is_finite() && t.tolerance >= 0.0) {
                return Err(ControlError::Config(format!(
                    "plan.terminal[{k}].tolerance must be finite and >= 0 (got {})",
                    t.tolerance
                )));
            }
            targets.push((i, t.value, t.tolerance));
        }
        Ok(Common {
            dyn_: d,
            method: p.method,
            nx,
            nu,
            knots: p.knots,
            h: p.duration / (p.knots - 1) as f64,
            x0: p.x0.clone(),
            u_min: p.u_min.iter().copied().collect(),
            u_max: p.u_max.iter().copied().collect(),
            targets,
            substeps: p.shooting_substeps,
        })
    }

    pub(super) fn clamp_u(&self, j: usize, v: f64) -> f64 {
        v.max(self.u_min[j]).min(self.u_max[j])
    }

    /// Terminal rows `y - t - tol <= 0`, `t - y - tol <= 0` (values).
    pub(super) fn terminal_values(&self, y: &DVector<f64>, out: &mut Vec<f64>) {
        for &(i, v, tol) in &self.targets {
            out.push(y[i] - v - tol);
            out.push(v - y[i] - tol);
        }
    }

    /// Terminal rows' Jacobians from output rows `c` (ny x nx) on the states at column `col`.
    pub(super) fn terminal_rows(
        &self,
        c: &DMatrix<f64>,
        col: usize,
        out: &mut Vec<Vec<(usize, f64)>>,
    ) {
        for &(i, _, _) in &self.targets {
            let row: Vec<(usize, f64)> = (0..self.nx).map(|j| (col + j, c[(i, j)])).collect();
            out.push(row.clone());
            out.push(row.into_iter().map(|(j, v)| (j, -v)).collect());
        }
    }

    pub(super) fn times(&self) -> Vec<f64> {
        (0..self.knots).map(|k| k as f64 * self.h).collect()
    }
}

/// The outputs at the states `xs`; NaN where the model cannot give them (a state the SQP left
/// non-finite or degenerate, which the plan's status reports).
pub(super) fn outputs_or_nan(d: &dyn Dynamics, xs: &[DVector<f64>]) -> Vec<DVector<f64>> {
    let ny = d.output_names().len();
    xs.iter()
        .map(|x| {
            d.output(x)
                .unwrap_or_else(|_| DVector::from_element(ny, f64::NAN))
        })
        .collect()
}

pub(super) fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

pub(super) fn objective(w: &[f64], z: &[f64]) -> f64 {
    w.iter().zip(z).map(|(w, z)| w * z * z).sum()
}

pub(super) struct Residuals {
    pub(super) eq: Vec<f64>,
    pub(super) ineq: Vec<f64>,
}

impl Residuals {
    pub(super) fn l1(&self) -> f64 {
        self.eq.iter().map(|v| v.abs()).sum::<f64>()
            + self.ineq.iter().map(|v| v.max(0.0)).sum::<f64>()
    }
    pub(super) fn max(&self) -> f64 {
        self.eq
            .iter()
            .map(|v| v.abs())
            .chain(self.ineq.iter().map(|v| v.max(0.0)))
            .fold(0.0, f64::max)
    }
}

pub(super) struct Jacobian {
    pub(super) eq: Vec<Vec<(usize, f64)>>,
    pub(super) ineq: Vec<Vec<(usize, f64)>>,
}

pub(super) trait Transcription {
    fn weights(&self) -> &[f64];
    /// (variable index, lower, upper) for the input entries.
    fn boxes(&self) -> &[(usize, f64, f64)];
    fn residuals(&self, z: &[f64]) -> Option<Residuals>;
    fn linearize(&self, z: &[f64]) -> Option<(Residuals, Jacobian)>;
    /// The constraint part `∇²(λᵀ c)` of the Lagrangian Hessian as element blocks (variable
    /// indices, symmetric block): the exact second derivative of each element (collocation knot /
    /// interval, terminal state, shooting inputs) by forward differences of its exact gradient
    /// `Jᵀ λ`, symmetrised, possibly indefinite ([`block_entries`] projects). A block is `None`
    /// without multipliers (the pattern with zero values).
    fn hessian_blocks(&self, z: &[f64], lam: Option<(&[f64], &[f64])>) -> Vec<HessBlock>;
    fn assemble(&self, z: &[f64]) -> Plan;
    /// Whether the curvature comes from damped BFGS instead of [`Transcription::hessian`]
    /// (shooting: a finite-difference Hessian would cost one adjoint sweep per input).
    fn quasi_newton(&self) -> bool {
        false
    }
}

/// An element block of the constraint Hessian: its variable indices and values.
pub(super) type HessBlock = (Vec<usize>, Option<DMatrix<f64>>);

/// Forward-difference Jacobian of `grad` at `v`, symmetrised.
pub(super) fn fd_hessian(
    v: &[f64],
    grad: &dyn Fn(&[f64]) -> Option<DVector<f64>>,
) -> Option<DMatrix<f64>> {
    let n = v.len();
    let g0 = grad(v)?;
    let mut h = DMatrix::zeros(n, n);
    let mut vp = v.to_vec();
    for j in 0..n {
        let eps = 1e-7 * (1.0 + v[j].abs());
        vp[j] = v[j] + eps;
        let g = grad(&vp)?;
        vp[j] = v[j];
        for i in 0..n {
            h[(i, j)] = (g[i] - g0[i]) / eps;
        }
    }
    let h = (&h + h.transpose()) * 0.5;
    finite(h.as_slice()).then_some(h)
}

/// The PSD projection of a symmetric matrix (negative eigenvalues clipped); the zero matrix
/// (the Hessian block dropped, leaving a first-order step) when the decomposition fails.
pub(super) fn project_psd(h: &DMatrix<f64>) -> DMatrix<f64> {
    let Some(eig) = crate::solve::eigen::symmetric_eigen(h.clone()) else {
        return DMatrix::zeros(h.nrows(), h.ncols());
    };
    let d = eig.eigenvalues.map(|e| e.max(0.0));
    &eig.eigenvectors * DMatrix::from_diagonal(&d) * eig.eigenvectors.transpose()
}

/// Upper-triangle triplets of the blocks (fixed pattern, duplicates add up; zeros for a `None`
/// block), each block projected onto the PSD cone when `project`.
pub(super) fn block_entries(blocks: &[HessBlock], project: bool) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for (idx, h) in blocks {
        let h = h
            .as_ref()
            .map(|h| if project { project_psd(h) } else { h.clone() });
        for a in 0..idx.len() {
            for b in 0..idx.len() {
                let (i, j) = (idx[a], idx[b]);
                if i <= j {
                    out.push((i, j, h.as_ref().map_or(0.0, |h| h[(a, b)])));
                }
            }
        }
    }
    out
}

/// Whether the symmetric `a + rho g` is positive definite, by a Cholesky factorisation inside its
/// envelope (row `i` from its first nonzero column: no fill outside it, so a banded collocation
/// Hessian costs `n b^2`, not `n^3 / 3`). `work` is scratch of `n * n`.
pub(super) fn positive_definite(
    a: &DMatrix<f64>,
    g: Option<(&DMatrix<f64>, f64)>,
    first: &[usize],
    work: &mut [f64],
) -> bool {
    let n = a.nrows();
    let at = |i: usize, j: usize| a[(i, j)] + g.map_or(0.0, |(g, r)| r * g[(i, j)]);
    for i in 0..n {
        for j in first[i]..=i {
            let k0 = first[i].max(first[j]);
            let mut s = at(i, j);
            for k in k0..j {
                s -= work[i * n + k] * work[j * n + k];
            }
            if j < i {
                work[i * n + j] = s / work[j * n + j];
            } else if s > 0.0 && s.is_finite() {
                work[i * n + i] = s.sqrt();
            } else {
                return false;
            }
        }
    }
    true
}

/// First nonzero column of each row (lower triangle) of the symmetric patterns `mats`.
pub(super) fn envelope(n: usize, mats: &[&DMatrix<f64>]) -> Vec<usize> {
    (0..n)
        .map(|i| {
            (0..=i)
                .find(|&j| mats.iter().any(|m| m[(i, j)] != 0.0))
                .unwrap_or(i)
        })
        .collect()
}

/// Signed terminal multipliers `ν_i = λ⁺_i - λ⁻_i` (rows `y - t - tol <= 0`, `t - y - tol <= 0`).
pub(super) fn terminal_nu(lam_in: &[f64]) -> Vec<f64> {
    lam_in.chunks(2).map(|c| c[0] - c[1]).collect()
}
