//! Single shooting: the inputs are the variables, the states are simulated.

use super::*;

pub(super) struct Shooting<'a> {
    pub(super) c: Common<'a>,
}

pub(super) struct ShootTr<'a> {
    pub(super) s: Shooting<'a>,
    pub(super) w: Vec<f64>,
    pub(super) b: Vec<(usize, f64, f64)>,
}

impl<'a> Shooting<'a> {
    pub(super) fn n(&self) -> usize {
        (self.c.knots - 1) * self.c.nu
    }
    pub(super) fn initial_guess(&self) -> Vec<f64> {
        (0..self.n())
            .map(|i| self.c.clamp_u(i % self.c.nu, 0.0))
            .collect()
    }
    pub(super) fn into_tr(self) -> ShootTr<'a> {
        let nu = self.c.nu;
        let w = vec![self.c.h; self.n()];
        let b = (0..self.n())
            .map(|i| (i, self.c.u_min[i % nu], self.c.u_max[i % nu]))
            .collect();
        ShootTr { s: self, w, b }
    }
    pub(super) fn u(&self, z: &[f64], k: usize) -> DVector<f64> {
        let nu = self.c.nu;
        DVector::from_column_slice(&z[k * nu..(k + 1) * nu])
    }
    /// Gradient of `Σ_i ν_i y_i(x_N(u))` over the terminal targets (adjoint sweep).
    pub(super) fn weighted_gradient(&self, z: &[f64], nu_t: &DVector<f64>) -> Option<DVector<f64>> {
        let c = &self.c;
        let nu = c.nu;
        let dt = c.h / c.substeps as f64;
        let mut x = c.x0.clone();
        let mut lins = Vec::with_capacity((c.knots - 1) * c.substeps);
        for k in 0..c.knots - 1 {
            let u = self.u(z, k);
            for _ in 0..c.substeps {
                let l = c.dyn_.linearize_state(&x, &u, Some(dt)).ok()?;
                x = l.f0;
                lins.push((l.a, l.b));
            }
        }
        if !finite(x.as_slice()) {
            return None;
        }
        let cy = c.dyn_.linearize(&x, &DVector::zeros(nu), None).ok()?.c;
        let mut sv = DMatrix::zeros(1, c.nx);
        for (r, t) in c.targets.iter().enumerate() {
            for j in 0..c.nx {
                sv[(0, j)] += nu_t[r] * cy[(t.0, j)];
            }
        }
        let mut g = DVector::zeros(self.n());
        for k in (0..c.knots - 1).rev() {
            for j in (0..c.substeps).rev() {
                let (a, b) = &lins[k * c.substeps + j];
                let sb = &sv * b;
                for q in 0..nu {
                    g[k * nu + q] += sb[(0, q)];
                }
                sv = &sv * a;
            }
        }
        finite(g.as_slice()).then_some(g)
    }
    /// Knot states (`knots` entries), or None when the simulation leaves the finite numbers or
    /// the model fails.
    pub(super) fn simulate(&self, z: &[f64]) -> Option<Vec<DVector<f64>>> {
        let c = &self.c;
        let dt = c.h / c.substeps as f64;
        let mut xs = Vec::with_capacity(c.knots);
        let mut x = c.x0.clone();
        xs.push(x.clone());
        for k in 0..c.knots - 1 {
            let u = self.u(z, k);
            for _ in 0..c.substeps {
                x = c.dyn_.step(&x, &u, dt).ok()?;
            }
            if !finite(x.as_slice()) {
                return None;
            }
            xs.push(x.clone());
        }
        Some(xs)
    }
}

impl Transcription for ShootTr<'_> {
    fn weights(&self) -> &[f64] {
        &self.w
    }
    fn boxes(&self) -> &[(usize, f64, f64)] {
        &self.b
    }
    fn residuals(&self, z: &[f64]) -> Option<Residuals> {
        let xs = self.s.simulate(z)?;
        let y = self.s.c.dyn_.output(&xs[xs.len() - 1]).ok()?;
        let mut ineq = Vec::new();
        self.s.c.terminal_values(&y, &mut ineq);
        finite(&ineq).then_some(Residuals {
            eq: Vec::new(),
            ineq,
        })
    }
    fn linearize(&self, z: &[f64]) -> Option<(Residuals, Jacobian)> {
        let c = &self.s.c;
        let (nx, nu) = (c.nx, c.nu);
        let dt = c.h / c.substeps as f64;
        let mut x = c.x0.clone();
        let mut lins: Vec<(DMatrix<f64>, DMatrix<f64>)> =
            Vec::with_capacity((c.knots - 1) * c.substeps);
        for k in 0..c.knots - 1 {
            let u = self.s.u(z, k);
            for _ in 0..c.substeps {
                let l = c.dyn_.linearize_state(&x, &u, Some(dt)).ok()?;
                x = l.f0;
                lins.push((l.a, l.b));
            }
            if !finite(x.as_slice()) {
                return None;
            }
        }
        let lt = c.dyn_.linearize(&x, &DVector::zeros(nu), None).ok()?;
        let mut ineq = Vec::new();
        c.terminal_values(&lt.y0, &mut ineq);
        // Backward: S = C_sel; for each substep (reverse) G_k += S B; S = S A.
        let rows: Vec<usize> = c.targets.iter().map(|t| t.0).collect();
        let mut sm = DMatrix::from_fn(rows.len(), nx, |a, j| lt.c[(rows[a], j)]);
        let mut g = DMatrix::<f64>::zeros(rows.len(), self.s.n());
        for k in (0..c.knots - 1).rev() {
            for j in (0..c.substeps).rev() {
                let (a, b) = &lins[k * c.substeps + j];
                let sb = &sm * b;
                for r in 0..rows.len() {
                    for q in 0..nu {
                        g[(r, k * nu + q)] += sb[(r, q)];
                    }
                }
                sm = &sm * a;
            }
        }
        let mut jin = Vec::with_capacity(2 * rows.len());
        for r in 0..rows.len() {
            let row: Vec<(usize, f64)> = (0..self.s.n()).map(|i| (i, g[(r, i)])).collect();
            jin.push(row.clone());
            jin.push(row.into_iter().map(|(i, v)| (i, -v)).collect());
        }
        let ok = finite(&ineq) && finite(g.as_slice());
        ok.then_some((
            Residuals {
                eq: Vec::new(),
                ineq,
            },
            Jacobian {
                eq: Vec::new(),
                ineq: jin,
            },
        ))
    }
    fn quasi_newton(&self) -> bool {
        true
    }
    fn hessian_blocks(&self, z: &[f64], lam: Option<(&[f64], &[f64])>) -> Vec<HessBlock> {
        let idx: Vec<usize> = (0..self.s.n()).collect();
        let blk = lam.and_then(|(_, li)| {
            let nu_t = DVector::from_vec(terminal_nu(li));
            let grad = |v: &[f64]| self.s.weighted_gradient(v, &nu_t);
            fd_hessian(z, &grad)
        });
        vec![(idx, blk)]
    }
    fn assemble(&self, z: &[f64]) -> Plan {
        let c = &self.s.c;
        let x = self
            .s
            .simulate(z)
            .unwrap_or_else(|| vec![DVector::from_element(c.nx, f64::NAN); c.knots]);
        let y = outputs_or_nan(c.dyn_, &x);
        let mut u: Vec<_> = (0..c.knots - 1).map(|k| self.s.u(z, k)).collect();
        u.push(u[c.knots - 2].clone());
        Plan {
            method: Method::Shooting,
            t: c.times(),
            x,
            u,
            u_mid: Vec::new(),
            y,
            iterations: 0,
            constraint_violation: f64::NAN,
            objective: f64::NAN,
            solve_time: Duration::ZERO,
            status: PlanStatus::IterationLimit,
        }
    }
}
