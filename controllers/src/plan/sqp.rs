//! The SQP of the transcriptions: trust region, L1 merit, elastic phase.

use super::*;

/// How an SQP solve ended: the last iterate, the iterations, the constraint violation there.
pub(super) struct SqpOutcome {
    pub(super) z: Vec<f64>,
    pub(super) iterations: usize,
    pub(super) violation: f64,
    pub(super) status: PlanStatus,
}

pub(super) const PROX: f64 = 1e-10;

pub(super) fn bound_violation(boxes: &[(usize, f64, f64)], z: &[f64]) -> f64 {
    boxes
        .iter()
        .map(|&(i, lo, hi)| (lo - z[i]).max(z[i] - hi).max(0.0))
        .fold(0.0, f64::max)
}

/// Projects onto the box and snaps entries within `1e-9 (1 + |bound|)` of a bound onto it (the
/// interior-point QP approaches an active bound from inside).
pub(super) fn project(boxes: &[(usize, f64, f64)], z: &mut [f64]) {
    for &(i, lo, hi) in boxes {
        let mut v = z[i].max(lo).min(hi);
        if hi.is_finite() && (hi - v) <= 1e-9 * (1.0 + hi.abs()) {
            v = hi;
        } else if lo.is_finite() && (v - lo) <= 1e-9 * (1.0 + lo.abs()) {
            v = lo;
        }
        z[i] = v;
    }
}

/// The QP of the step at `z`: `H = diag(2 w)`, gradient `2 w z`, constraint values `res`.
/// `elastic = Some(rho)` adds one slack `s_i >= 0` per nonlinear inequality row
/// (`c_i + J_i p <= s_i`) with the cost `rho Σ s_i`, so the QP is feasible whatever the
/// linearisation (the slacks follow the step variables). `delta` bounds each input entry of the
/// step (trust region; infinite: none).
pub(super) fn build_qp(
    tr: &dyn Transcription,
    z: &[f64],
    res: &Residuals,
    jac: &Jacobian,
    elastic: Option<f64>,
    delta: f64,
    hess: &[(usize, usize, f64)],
) -> crate::solve::qp::Qp {
    let n = z.len();
    let m_in = res.ineq.len();
    let n_all = if elastic.is_some() { n + m_in } else { n };
    let w = tr.weights();
    let mut b = QpBuilder::new(n_all);
    for i in 0..n {
        // A tiny proximal term keeps P positive definite (states have no cost); it shortens the
        // step by a relative 1e-10 and leaves the fixed point (p = 0) alone.
        b.hess(i, i, 2.0 * w[i] + PROX);
        b.lin(i, 2.0 * w[i] * z[i]);
    }
    for &(i, j, v) in hess {
        b.hess(i, j, v);
    }
    for (row, r) in jac.eq.iter().zip(&res.eq) {
        b.eq(row.clone(), -r);
    }
    for (k, (row, r)) in jac.ineq.iter().zip(&res.ineq).enumerate() {
        let mut row = row.clone();
        if elastic.is_some() {
            row.push((n + k, -1.0));
        }
        b.le(row, -r);
    }
    for &(i, lo, hi) in tr.boxes() {
        b.le(vec![(i, 1.0)], (hi - z[i]).min(delta));
        b.le(vec![(i, -1.0)], (z[i] - lo).min(delta));
    }
    if let Some(rho) = elastic {
        for k in 0..m_in {
            b.lin(n + k, rho);
            b.le(vec![(n + k, -1.0)], 0.0);
        }
    }
    b.build()
}

/// `Σ|c_eq + J p| + Σ max(0, c_in + J p)`: the L1 violation of the linearised constraints.
pub(super) fn linear_l1(res: &Residuals, jac: &Jacobian, p: &[f64]) -> f64 {
    let dot = |row: &Vec<(usize, f64)>| row.iter().map(|&(j, v)| v * p[j]).sum::<f64>();
    jac.eq
        .iter()
        .zip(&res.eq)
        .map(|(row, c)| (c + dot(row)).abs())
        .sum::<f64>()
        + jac
            .ineq
            .iter()
            .zip(&res.ineq)
            .map(|(row, c)| (c + dot(row)).max(0.0))
            .sum::<f64>()
}

/// The constraint-curvature entries of the QP Hessian at multipliers `lam` (previous QP):
/// the exact element Hessians when `2W + H_c + ρ J_aᵀ J_a` is positive definite for some `ρ`
/// (`J_a`: the equality rows and the terminal rows with a nonzero multiplier; on the linearised
/// active set the term `ρ |J_a p|²` is constant, so the QP's minimiser is the one of the exact
/// Hessian), else the PSD-projected element Hessians. Returns the entries and a label.
pub(super) fn curvature(
    tr: &dyn Transcription,
    z: &[f64],
    lam: Option<(&[f64], &[f64])>,
    jac: &Jacobian,
    rho_hint: &mut f64,
) -> (Vec<(usize, usize, f64)>, &'static str) {
    let Some((le, li)) = lam else {
        return (block_entries(&tr.hessian_blocks(z, None), false), "gn");
    };
    let n = z.len();
    let w = tr.weights();
    let blocks = tr.hessian_blocks(z, lam);
    let hx = block_entries(&blocks, false);
    let mut hd = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        hd[(i, i)] = 2.0 * w[i] + PROX;
    }
    for &(i, j, v) in &hx {
        hd[(i, j)] += v;
        if i != j {
            hd[(j, i)] += v;
        }
    }
    if !finite(hd.as_slice()) {
        return (block_entries(&blocks, true), "projected");
    }
    let mut work = vec![0.0; n * n];
    if positive_definite(&hd, None, &envelope(n, &[&hd]), &mut work) {
        return (hx, "exact");
    }
    let lmax = le.iter().chain(li).fold(0.0f64, |m, v| m.max(v.abs()));
    let mut g = DMatrix::<f64>::zeros(n, n);
    let active = jac.eq.iter().chain(
        jac.ineq
            .iter()
            .zip(li)
            .filter(|(_, l)| l.abs() > 1e-9 * (1.0 + lmax))
            .map(|(r, _)| r),
    );
    for row in active {
        for &(a, va) in row {
            for &(b, vb) in row {
                g[(a, b)] += va * vb;
            }
        }
    }
    let dmax = (0..n).fold(0.0f64, |m, i| m.max(hd[(i, i)].abs()));
    let gmax = (0..n).fold(0.0f64, |m, i| m.max(g[(i, i)]));
    if gmax > 0.0 {
        let first = envelope(n, &[&hd, &g]);
        let s0 = dmax.max(1e-12) / gmax;
        // Start just below the last penalty that worked (the augmentation changes slowly).
        let mut rho = if *rho_hint > 0.0 {
            (0.1 * *rho_hint).max(1e-2 * s0)
        } else {
            1e-2 * s0
        };
        while rho <= 1e8 * s0 {
            if positive_definite(&hd, Some((&g, rho)), &first, &mut work) {
                *rho_hint = rho;
                let mut out = hx;
                for j in 0..n {
                    for i in 0..=j {
                        if g[(i, j)] != 0.0 {
                            out.push((i, j, rho * g[(i, j)]));
                        }
                    }
                }
                return (out, "augmented");
            }
            rho *= 10.0;
        }
    }
    (block_entries(&blocks, true), "projected")
}

/// The state the SQP carries between iterations.
struct SqpState {
    w: Vec<f64>,
    n: usize,
    boxes: Vec<(usize, f64, f64)>,
    /// Merit penalty on the constraint violation.
    mu: f64,
    /// Elastic-mode penalty (0 until the first elastic QP).
    rho: f64,
    /// Trust region on the input entries of the step.
    delta: f64,
    /// Multipliers of the last QP's nonlinear rows (equalities, inequalities).
    lam_prev: Option<(Vec<f64>, Vec<f64>)>,
    rho_aug: f64,
    /// Previous iterate and its constraint Jacobian (BFGS), and the BFGS matrix.
    prev: Option<(Vec<f64>, Jacobian)>,
    bfgs: DMatrix<f64>,
}

/// The step of one iteration: the QP solution and whether it was solved in elastic mode.
struct QpStep {
    sol: QpSolution,
    elastic: Option<f64>,
}

impl SqpState {
    /// Damped BFGS (Powell) on the Lagrangian Hessian, from the objective's 2W; the entries
    /// beyond the objective's diagonal (upper triangle).
    fn bfgs_hessian(&mut self, z: &[f64], jac: &Jacobian) -> Vec<(usize, usize, f64)> {
        let (n, w) = (self.n, &self.w);
        if let (Some((z_old, jac_old)), Some((le, li))) = (&self.prev, &self.lam_prev) {
            let jt_lam = |j: &Jacobian| {
                let mut g = vec![0.0; n];
                for (row, l) in j.eq.iter().zip(le).chain(j.ineq.iter().zip(li)) {
                    for &(c, v) in row {
                        g[c] += v * l;
                    }
                }
                g
            };
            let (g1, g0) = (jt_lam(jac), jt_lam(jac_old));
            let sv = DVector::from_iterator(n, (0..n).map(|i| z[i] - z_old[i]));
            let mut yv =
                DVector::from_iterator(n, (0..n).map(|i| 2.0 * w[i] * sv[i] + g1[i] - g0[i]));
            let bs = &self.bfgs * &sv;
            let sbs = sv.dot(&bs);
            let sy = sv.dot(&yv);
            if sbs > 1e-300 && finite(yv.as_slice()) {
                if sy < 0.2 * sbs {
                    let theta = 0.8 * sbs / (sbs - sy);
                    yv = &yv * theta + &bs * (1.0 - theta);
                }
                let sy = sv.dot(&yv);
                self.bfgs += &yv * yv.transpose() / sy - &bs * bs.transpose() / sbs;
            }
        }
        let mut out = Vec::with_capacity(n * (n + 1) / 2);
        for j in 0..n {
            for (i, wi) in w.iter().enumerate().take(j + 1) {
                let base = if i == j { 2.0 * wi + PROX } else { 0.0 };
                out.push((i, j, self.bfgs[(i, j)] - base));
            }
        }
        out
    }

    /// The QP step at `z`: the plain QP, else (inconsistent linearisation) elastic mode with the
    /// penalty steered up, else (numerical trouble) elastic mode in a smaller trust region.
    #[allow(clippy::too_many_arguments)]
    fn qp_step(
        &mut self,
        tr: &dyn Transcription,
        solver: &mut QpSolver,
        z: &[f64],
        res: &Residuals,
        jac: &Jacobian,
        hess: &[(usize, usize, f64)],
        trace: bool,
        it: usize,
    ) -> QpStep {
        let (n, w) = (self.n, &self.w);
        let gmax = (0..n).fold(0.0f64, |m, i| m.max((2.0 * w[i] * z[i]).abs()));
        let mut sol = solver.solve(&build_qp(tr, z, res, jac, None, self.delta, hess));
        let mut elastic = None;
        if matches!(sol.status, QpStatus::PrimalInfeasible) {
            // Inconsistent linearisation (or trust region): elastic mode, L1-penalised slacks on
            // the nonlinear inequality rows.
            if self.rho == 0.0 {
                self.rho = 10.0 * (1.0 + self.mu.max(gmax));
            }
            sol = solver.solve(&build_qp(tr, z, res, jac, Some(self.rho), self.delta, hess));
            // Steering: raise the penalty until the step removes at least a tenth of the
            // violation in the linearisation (or the penalty is at its cap).
            let c1 = res.l1();
            while sol.status.is_ok()
                && self.rho < 1e8
                && c1 - linear_l1(res, jac, &sol.x[..n]) < 0.1 * c1
            {
                self.rho *= 10.0;
                sol = solver.solve(&build_qp(tr, z, res, jac, Some(self.rho), self.delta, hess));
            }
            elastic = Some(self.rho);
        }
        if !sol.status.is_ok() && !matches!(sol.status, QpStatus::PrimalInfeasible) {
            // Numerical trouble: once more in elastic mode inside a smaller trust region.
            if self.rho == 0.0 {
                self.rho = 10.0 * (1.0 + self.mu.max(gmax));
            }
            let pu_prev = if self.delta.is_finite() {
                self.delta
            } else {
                1.0
            };
            let d2 = 0.5 * pu_prev;
            let sol2 = solver.solve(&build_qp(tr, z, res, jac, Some(self.rho), d2, hess));
            if trace {
                eprintln!(
                    "sqp {it:>3}: QP {} -> elastic retry in delta {d2:.2e}: {}",
                    sol.status.describe(),
                    sol2.status.describe()
                );
            }
            if sol2.status.is_ok() {
                sol = sol2;
                elastic = Some(self.rho);
                self.delta = d2;
            }
        }
        QpStep { sol, elastic }
    }

    /// Updates the merit penalty from the multipliers of the step's nonlinear rows and returns
    /// the directional derivative bound of the merit along `p` and the largest multiplier.
    fn update_penalty(
        &mut self,
        z: &[f64],
        p: &[f64],
        res: &Residuals,
        jac: &Jacobian,
        step: &QpStep,
    ) -> (f64, f64) {
        let (n, w) = (self.n, &self.w);
        let n_nl = res.eq.len() + res.ineq.len();
        let lam: f64 = step.sol.z[..n_nl]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        self.lam_prev = Some((
            step.sol.z[..res.eq.len()].to_vec(),
            step.sol.z[res.eq.len()..n_nl].to_vec(),
        ));
        // Powell's update: the penalty follows the multipliers down as well as up (a penalty
        // left at an early, large value makes the line search reject useful steps).
        self.mu = if step.elastic.is_some() {
            self.mu.max(self.rho)
        } else {
            (1.1 * lam + 1e-8).max(0.5 * (self.mu + 1.1 * lam))
        };
        let c1 = res.l1();
        let c1_lin = linear_l1(res, jac, p);
        let grad_p: f64 = (0..n).map(|i| 2.0 * w[i] * z[i] * p[i]).sum();
        let php: f64 = (0..n).map(|i| 2.0 * w[i] * p[i] * p[i]).sum();
        // Directional derivative bound of the merit along p (convex in the linearised rows).
        let mut dphi = grad_p - self.mu * (c1 - c1_lin);
        if dphi > -0.5 * php && c1 - c1_lin > 1e-300 {
            // Make the step a descent direction of the merit (N&W 18.36).
            self.mu = self.mu.max((grad_p + 0.5 * php) / (0.5 * (c1 - c1_lin)));
            dphi = grad_p - self.mu * (c1 - c1_lin);
        }
        (dphi, lam)
    }

    /// Armijo line search on the L1 merit along `p` (with a second-order correction of the full
    /// step): the accepted iterate and its step length, or `None`.
    #[allow(clippy::too_many_arguments)]
    fn line_search(
        &self,
        tr: &dyn Transcription,
        solver: &mut QpSolver,
        z: &[f64],
        p: &[f64],
        jac: &Jacobian,
        hess: &[(usize, usize, f64)],
        step: &QpStep,
        dphi: f64,
        c1: f64,
    ) -> Option<(Vec<f64>, f64)> {
        let (n, w, mu) = (self.n, &self.w, self.mu);
        let merit = |z: &[f64]| -> f64 {
            match tr.residuals(z) {
                Some(r) => objective(w, z) + mu * r.l1(),
                None => f64::INFINITY,
            }
        };
        let phi0 = objective(w, z) + mu * c1;
        let trial = |alpha: f64, dir: &[f64]| -> Vec<f64> {
            let mut zn: Vec<f64> = z.iter().zip(dir).map(|(a, b)| a + alpha * b).collect();
            project(&self.boxes, &mut zn);
            zn
        };
        let eta = 1e-4;
        let full = trial(1.0, p);
        if merit(&full) <= phi0 + eta * dphi {
            return Some((full, 1.0));
        }
        if let Some(rf) = tr.residuals(&full) {
            // Second-order correction: same QP with constraint values c(z + p) - J p.
            let mut rs = Residuals {
                eq: rf.eq.clone(),
                ineq: rf.ineq.clone(),
            };
            for (k, row) in jac.eq.iter().enumerate() {
                rs.eq[k] -= row.iter().map(|&(j, v)| v * p[j]).sum::<f64>();
            }
            for (k, row) in jac.ineq.iter().enumerate() {
                rs.ineq[k] -= row.iter().map(|&(j, v)| v * p[j]).sum::<f64>();
            }
            let sol2 = solver.solve(&build_qp(tr, z, &rs, jac, step.elastic, self.delta, hess));
            if sol2.status.is_ok() {
                let soc = trial(1.0, &sol2.x[..n]);
                if merit(&soc) <= phi0 + eta * dphi {
                    return Some((soc, 1.0));
                }
            }
        }
        if dphi < 0.0 {
            let mut alpha = 0.5;
            while alpha > 1e-4 {
                let zn = trial(alpha, p);
                if merit(&zn) <= phi0 + eta * alpha * dphi {
                    return Some((zn, alpha));
                }
                alpha *= 0.5;
            }
        }
        None
    }
}

/// Trust-region SQP on the L1 merit from `z` (see the module doc): at most `max_iter`
/// iterations, converged when the violation is at most `tol` and the step small.
pub(super) fn sqp(
    tr: &dyn Transcription,
    mut z: Vec<f64>,
    max_iter: usize,
    tol: f64,
) -> SqpOutcome {
    let w = tr.weights().to_vec();
    let settings = QpSettings {
        max_iter: 500,
        ..QpSettings::default()
    };
    let mut solver = match QpSolver::new(settings) {
        Ok(s) => s,
        Err(e) => {
            return SqpOutcome {
                violation: f64::NAN,
                z,
                iterations: 0,
                status: PlanStatus::QpSettings(e.to_string()),
            }
        }
    };
    let trace = std::env::var_os("TRAJOPT_TRACE").is_some();
    let n = z.len();
    let mut st = SqpState {
        bfgs: DMatrix::<f64>::from_diagonal(&DVector::from_iterator(
            n,
            (0..n).map(|i| 2.0 * w[i] + PROX),
        )),
        w,
        n,
        boxes: tr.boxes().to_vec(),
        mu: 0.0,
        rho: 0.0,
        delta: f64::INFINITY,
        lam_prev: None,
        rho_aug: 0.0,
        prev: None,
    };
    let mut status = None;
    let mut iterations = 0;
    let step_tol = 1e3 * tol;
    for it in 0..max_iter {
        iterations = it + 1;
        let t_lin = Instant::now();
        let Some((res, jac)) = tr.linearize(&z) else {
            status = Some(PlanStatus::NonFinite { iteration: it });
            break;
        };
        let viol = res.max().max(bound_violation(&st.boxes, &z));
        let d_lin = t_lin.elapsed();
        let t_hess = Instant::now();
        let (hess, hess_kind) = if tr.quasi_newton() {
            (st.bfgs_hessian(&z, &jac), "bfgs")
        } else {
            curvature(
                tr,
                &z,
                st.lam_prev
                    .as_ref()
                    .map(|(a, b)| (a.as_slice(), b.as_slice())),
                &jac,
                &mut st.rho_aug,
            )
        };
        let d_hess = t_hess.elapsed();
        let t_qp = Instant::now();
        let step = st.qp_step(tr, &mut solver, &z, &res, &jac, &hess, trace, it);
        if !step.sol.status.is_ok() {
            status = Some(PlanStatus::QpFailed {
                iteration: it,
                qp: step.sol.status.describe(),
            });
            break;
        }
        let d_qp = t_qp.elapsed();
        let p = step.sol.x[..n].to_vec();
        let pmax = p.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let pu_max = st.boxes.iter().fold(0.0f64, |m, b| m.max(p[b.0].abs()));
        let zmax = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tr_active = pu_max >= 0.999 * st.delta;
        let small = pmax <= step_tol * (1.0 + zmax) && !tr_active;
        if viol <= tol && small && step.elastic.is_none() {
            status = Some(PlanStatus::Converged { step: pmax });
            iterations = it;
            break;
        }
        if small && viol > tol && step.elastic.is_some() {
            if st.rho < 1e8 {
                st.rho *= 10.0;
                continue;
            }
            status = Some(PlanStatus::Stalled { iteration: it });
            break;
        }
        let (dphi, lam) = st.update_penalty(&z, &p, &res, &jac, &step);
        let accepted = st.line_search(tr, &mut solver, &z, &p, &jac, &hess, &step, dphi, res.l1());
        if trace {
            eprintln!(
                "sqp {it:>3}: {hess_kind} J {:.6e} viol {viol:.3e} |p| {pmax:.3e} |p_u| {pu_max:.3e} delta {:.2e} lam {lam:.2e} mu {:.3e} elastic {:?} qp {} ({} it) alpha {:?} [lin {d_lin:.1?} hess {d_hess:.1?} qp {d_qp:.1?}]",
                objective(&st.w, &z),
                st.delta,
                st.mu,
                step.elastic,
                step.sol.status.describe(),
                step.sol.iterations,
                accepted.as_ref().map(|a| a.1)
            );
        }
        // Trust region on the input entries of the step: shrink it to what the line search could
        // use, widen it after full steps that reached it.
        match accepted {
            Some((zn, alpha)) => {
                if tr.quasi_newton() {
                    st.prev = Some((z.clone(), jac));
                }
                z = zn;
                if alpha < 1.0 {
                    st.delta = alpha.max(0.1) * pu_max;
                } else if tr_active {
                    st.delta *= 2.0;
                }
            }
            None => st.delta = 1e-2 * pu_max,
        }
        if st.delta < 1e-12 {
            status = Some(PlanStatus::LineSearchFailed {
                iteration: it,
                step: pmax,
            });
            break;
        }
    }
    let violation = tr
        .residuals(&z)
        .map(|r| r.max())
        .unwrap_or(f64::NAN)
        .max(bound_violation(&st.boxes, &z));
    SqpOutcome {
        z,
        iterations,
        violation,
        status: status.unwrap_or(PlanStatus::IterationLimit),
    }
}
