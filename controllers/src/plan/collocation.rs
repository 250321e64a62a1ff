//! Direct collocation, trapezoidal and Hermite-Simpson (compressed).

use super::*;

pub(super) struct Collocation<'a> {
    pub(super) c: Common<'a>,
    pub(super) simpson: bool,
}

impl Collocation<'_> {
    pub(super) fn block(&self) -> usize {
        self.c.nx + self.c.nu
    }
    pub(super) fn xi(&self, k: usize) -> usize {
        k * self.block()
    }
    pub(super) fn ui(&self, k: usize) -> usize {
        k * self.block() + self.c.nx
    }
    /// Midpoint input of interval k (Hermite-Simpson).
    pub(super) fn mi(&self, k: usize) -> usize {
        self.c.knots * self.block() + k * self.c.nu
    }
    pub(super) fn n(&self) -> usize {
        let mut n = self.c.knots * self.block();
        if self.simpson {
            n += (self.c.knots - 1) * self.c.nu;
        }
        n
    }
    pub(super) fn x(&self, z: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&z[self.xi(k)..self.xi(k) + self.c.nx])
    }
    pub(super) fn u(&self, z: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&z[self.ui(k)..self.ui(k) + self.c.nu])
    }
    pub(super) fn um(&self, z: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&z[self.mi(k)..self.mi(k) + self.c.nu])
    }
    pub(super) fn initial_guess(&self) -> Vec<f64> {
        let mut z = vec![0.0; self.n()];
        for k in 0..self.c.knots {
            z[self.xi(k)..self.xi(k) + self.c.nx].copy_from_slice(self.c.x0.as_slice());
        }
        for &(i, lo, hi) in &self.boxes_vec() {
            z[i] = z[i].max(lo).min(hi);
        }
        z
    }
    pub(super) fn boxes_vec(&self) -> Vec<(usize, f64, f64)> {
        let mut b = Vec::new();
        for k in 0..self.c.knots {
            for j in 0..self.c.nu {
                b.push((self.ui(k) + j, self.c.u_min[j], self.c.u_max[j]));
            }
        }
        if self.simpson {
            for k in 0..self.c.knots - 1 {
                for j in 0..self.c.nu {
                    b.push((self.mi(k) + j, self.c.u_min[j], self.c.u_max[j]));
                }
            }
        }
        b
    }
    pub(super) fn weights_vec(&self) -> Vec<f64> {
        let h = self.c.h;
        let n_k = self.c.knots;
        let mut w = vec![0.0; self.n()];
        for k in 0..n_k {
            let end = k == 0 || k == n_k - 1;
            let wk = match (self.simpson, end) {
                (false, true) => h / 2.0,
                (false, false) => h,
                (true, true) => h / 6.0,
                (true, false) => h / 3.0,
            };
            for j in 0..self.c.nu {
                w[self.ui(k) + j] = wk;
            }
        }
        if self.simpson {
            for k in 0..n_k - 1 {
                for j in 0..self.c.nu {
                    w[self.mi(k) + j] = 2.0 * h / 3.0;
                }
            }
        }
        w
    }
}

pub(super) type Blocks = (
    DVector<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    Option<DMatrix<f64>>,
);

impl Collocation<'_> {
    /// Defect of an interval and its Jacobian blocks w.r.t. `x_k, u_k, x_{k+1}, u_{k+1}` and (HS)
    /// the midpoint input, from the knots' continuous linearizations.
    pub(super) fn interval(
        &self,
        l0: &Linearization,
        l1: &Linearization,
        um: Option<&DVector<f64>>,
    ) -> Result<Blocks, ModelError> {
        let h = self.c.h;
        let nx = self.c.nx;
        let eye = DMatrix::<f64>::identity(nx, nx);
        match um {
            Some(um) => {
                let xm = (&l0.x0 + &l1.x0) * 0.5 + (&l0.f0 - &l1.f0) * (h / 8.0);
                let lm = self.c.dyn_.linearize_state(&xm, um, None)?;
                let def = &l1.x0 - &l0.x0 - (&l0.f0 + &lm.f0 * 4.0 + &l1.f0) * (h / 6.0);
                let am4 = &lm.a * 4.0;
                let jx0 = -&eye - (&l0.a + &am4 * (&eye * 0.5 + &l0.a * (h / 8.0))) * (h / 6.0);
                let ju0 = -(&l0.b + &am4 * &l0.b * (h / 8.0)) * (h / 6.0);
                let jx1 = &eye - (&l1.a + &am4 * (&eye * 0.5 - &l1.a * (h / 8.0))) * (h / 6.0);
                let ju1 = -(&l1.b - &am4 * &l1.b * (h / 8.0)) * (h / 6.0);
                let jum = -&lm.b * (4.0 * h / 6.0);
                Ok((def, jx0, ju0, jx1, ju1, Some(jum)))
            }
            None => {
                let def = &l1.x0 - &l0.x0 - (&l0.f0 + &l1.f0) * (h / 2.0);
                let jx0 = -&eye - &l0.a * (h / 2.0);
                let ju0 = -&l0.b * (h / 2.0);
                let jx1 = &eye - &l1.a * (h / 2.0);
                let ju1 = -&l1.b * (h / 2.0);
                Ok((def, jx0, ju0, jx1, ju1, None))
            }
        }
    }
}

/// Collocation with its precomputed weights and boxes.
pub(super) struct ColTr<'a> {
    pub(super) col: Collocation<'a>,
    pub(super) w: Vec<f64>,
    pub(super) b: Vec<(usize, f64, f64)>,
}

impl<'a> Collocation<'a> {
    pub(super) fn into_tr(self) -> ColTr<'a> {
        let w = self.weights_vec();
        let b = self.boxes_vec();
        ColTr { col: self, w, b }
    }
}

impl Transcription for ColTr<'_> {
    fn weights(&self) -> &[f64] {
        &self.w
    }
    fn boxes(&self) -> &[(usize, f64, f64)] {
        &self.b
    }

    fn residuals(&self, z: &[f64]) -> Option<Residuals> {
        let s = &self.col;
        let c = &s.c;
        let d = c.dyn_;
        let h = c.h;
        let mut eq = Vec::with_capacity(c.knots * c.nx);
        let x_first = s.x(z, 0);
        eq.extend((0..c.nx).map(|i| x_first[i] - c.x0[i]));
        let xs: Vec<DVector<f64>> = (0..c.knots).map(|k| s.x(z, k)).collect();
        let fs: Vec<DVector<f64>> = (0..c.knots)
            .map(|k| d.f(&xs[k], &s.u(z, k)))
            .collect::<Result<_, _>>()
            .ok()?;
        for k in 0..c.knots - 1 {
            let def = if s.simpson {
                let xm = (&xs[k] + &xs[k + 1]) * 0.5 + (&fs[k] - &fs[k + 1]) * (h / 8.0);
                let fm = d.f(&xm, &s.um(z, k)).ok()?;
                &xs[k + 1] - &xs[k] - (&fs[k] + fm * 4.0 + &fs[k + 1]) * (h / 6.0)
            } else {
                &xs[k + 1] - &xs[k] - (&fs[k] + &fs[k + 1]) * (h / 2.0)
            };
            eq.extend(def.iter());
        }
        let y = d.output(&xs[c.knots - 1]).ok()?;
        let mut ineq = Vec::new();
        c.terminal_values(&y, &mut ineq);
        (finite(&eq) && finite(&ineq)).then_some(Residuals { eq, ineq })
    }

    fn linearize(&self, z: &[f64]) -> Option<(Residuals, Jacobian)> {
        let s = &self.col;
        let c = &s.c;
        let d = c.dyn_;
        let (nx, nu) = (c.nx, c.nu);
        let mut eq = Vec::with_capacity(c.knots * nx);
        let mut jeq: Vec<Vec<(usize, f64)>> = Vec::with_capacity(c.knots * nx);
        let x_first = s.x(z, 0);
        for i in 0..nx {
            eq.push(x_first[i] - c.x0[i]);
            jeq.push(vec![(s.xi(0) + i, 1.0)]);
        }
        let lins: Vec<_> = (0..c.knots)
            .map(|k| {
                // Outputs only at the last knot (the terminal rows).
                if k + 1 == c.knots {
                    d.linearize(&s.x(z, k), &s.u(z, k), None)
                } else {
                    d.linearize_state(&s.x(z, k), &s.u(z, k), None)
                }
            })
            .collect::<Result<_, _>>()
            .ok()?;
        for k in 0..c.knots - 1 {
            let (l0, l1) = (&lins[k], &lins[k + 1]);
            // Jacobian blocks of the defect w.r.t. x_k, u_k, x_{k+1}, u_{k+1} (and u_m).
            let um = s.simpson.then(|| s.um(z, k));
            let (def, jx0, ju0, jx1, ju1, jum) = s.interval(l0, l1, um.as_ref()).ok()?;
            for i in 0..nx {
                let mut row = Vec::with_capacity(2 * (nx + nu) + nu);
                row.extend((0..nx).map(|j| (s.xi(k) + j, jx0[(i, j)])));
                row.extend((0..nu).map(|j| (s.ui(k) + j, ju0[(i, j)])));
                row.extend((0..nx).map(|j| (s.xi(k + 1) + j, jx1[(i, j)])));
                row.extend((0..nu).map(|j| (s.ui(k + 1) + j, ju1[(i, j)])));
                if let Some(jum) = &jum {
                    row.extend((0..nu).map(|j| (s.mi(k) + j, jum[(i, j)])));
                }
                eq.push(def[i]);
                jeq.push(row);
            }
        }
        let last = &lins[c.knots - 1];
        let mut ineq = Vec::new();
        let mut jin = Vec::new();
        c.terminal_values(&last.y0, &mut ineq);
        c.terminal_rows(&last.c, s.xi(c.knots - 1), &mut jin);
        let ok = finite(&eq)
            && finite(&ineq)
            && jeq
                .iter()
                .chain(&jin)
                .all(|r| r.iter().all(|e| e.1.is_finite()));
        ok.then_some((Residuals { eq, ineq }, Jacobian { eq: jeq, ineq: jin }))
    }

    fn hessian_blocks(&self, z: &[f64], lam: Option<(&[f64], &[f64])>) -> Vec<HessBlock> {
        let s = &self.col;
        let c = &s.c;
        let d = c.dyn_;
        let (nx, nu, h, nk) = (c.nx, c.nu, c.h, c.knots);
        let mut out = Vec::new();
        let lam_def = |k: usize| -> Option<DVector<f64>> {
            lam.map(|(le, _)| DVector::from_column_slice(&le[nx + k * nx..nx + (k + 1) * nx]))
        };
        let nu_t: Option<Vec<f64>> = lam.map(|(_, li)| terminal_nu(li));
        let rows: Vec<usize> = c.targets.iter().map(|t| t.0).collect();
        let knot_idx = |k: usize| -> Vec<usize> {
            (s.xi(k)..s.xi(k) + nx)
                .chain(s.ui(k)..s.ui(k) + nu)
                .collect()
        };
        if !s.simpson {
            // Trapezoidal: block diagonal per knot, φ_k = σ_kᵀ f(x_k, u_k) (+ νᵀ y(x_N) at the
            // end) with σ_k = -h/2 (λ_{k-1} + λ_k).
            for k in 0..nk {
                let idx = knot_idx(k);
                let blk = lam.and_then(|_| {
                    let mut sigma = DVector::zeros(nx);
                    if k > 0 {
                        sigma += lam_def(k - 1)?;
                    }
                    if k + 1 < nk {
                        sigma += lam_def(k)?;
                    }
                    sigma *= -h / 2.0;
                    let last = k + 1 == nk && !rows.is_empty();
                    let nu_t = nu_t.clone();
                    let v: Vec<f64> = idx.iter().map(|&i| z[i]).collect();
                    let grad = |v: &[f64]| -> Option<DVector<f64>> {
                        let (x, u) = (
                            DVector::from_column_slice(&v[..nx]),
                            DVector::from_column_slice(&v[nx..]),
                        );
                        let l = if last {
                            d.linearize(&x, &u, None)
                        } else {
                            d.linearize_state(&x, &u, None)
                        }
                        .ok()?;
                        let mut g = DVector::zeros(nx + nu);
                        g.rows_mut(0, nx).copy_from(&(l.a.transpose() * &sigma));
                        g.rows_mut(nx, nu).copy_from(&(l.b.transpose() * &sigma));
                        if last {
                            let nu_t = nu_t.as_ref()?;
                            for (r, &yi) in rows.iter().enumerate() {
                                for j in 0..nx {
                                    g[j] += nu_t[r] * l.c[(yi, j)];
                                }
                            }
                        }
                        Some(g)
                    };
                    fd_hessian(&v, &grad)
                });
                out.push((idx, blk));
            }
            return out;
        }
        // Hermite-Simpson: one element per interval (x_k, u_k, x_{k+1}, u_{k+1}, u_m), and the
        // terminal state.
        for k in 0..nk - 1 {
            let mut idx = knot_idx(k);
            idx.extend(knot_idx(k + 1));
            idx.extend(s.mi(k)..s.mi(k) + nu);
            let blk = lam.and_then(|_| {
                let lk = lam_def(k)?;
                let v: Vec<f64> = idx.iter().map(|&i| z[i]).collect();
                let grad = |v: &[f64]| -> Option<DVector<f64>> {
                    let b = nx + nu;
                    let l0 = d
                        .linearize_state(
                            &DVector::from_column_slice(&v[..nx]),
                            &DVector::from_column_slice(&v[nx..b]),
                            None,
                        )
                        .ok()?;
                    let l1 = d
                        .linearize_state(
                            &DVector::from_column_slice(&v[b..b + nx]),
                            &DVector::from_column_slice(&v[b + nx..2 * b]),
                            None,
                        )
                        .ok()?;
                    let um = DVector::from_column_slice(&v[2 * b..]);
                    let (_, jx0, ju0, jx1, ju1, jum) = s.interval(&l0, &l1, Some(&um)).ok()?;
                    let mut g = DVector::zeros(v.len());
                    g.rows_mut(0, nx).copy_from(&(jx0.transpose() * &lk));
                    g.rows_mut(nx, nu).copy_from(&(ju0.transpose() * &lk));
                    g.rows_mut(b, nx).copy_from(&(jx1.transpose() * &lk));
                    g.rows_mut(b + nx, nu).copy_from(&(ju1.transpose() * &lk));
                    g.rows_mut(2 * b, nu).copy_from(&(jum?.transpose() * &lk));
                    Some(g)
                };
                fd_hessian(&v, &grad)
            });
            out.push((idx, blk));
        }
        if !rows.is_empty() {
            let idx: Vec<usize> = (s.xi(nk - 1)..s.xi(nk - 1) + nx).collect();
            let blk = nu_t.as_ref().and_then(|nu_t| {
                let v: Vec<f64> = idx.iter().map(|&i| z[i]).collect();
                let u = s.u(z, nk - 1);
                let grad = |v: &[f64]| -> Option<DVector<f64>> {
                    let l = d.linearize(&DVector::from_column_slice(v), &u, None).ok()?;
                    let mut g = DVector::zeros(nx);
                    for (r, &yi) in rows.iter().enumerate() {
                        for j in 0..nx {
                            g[j] += nu_t[r] * l.c[(yi, j)];
                        }
                    }
                    Some(g)
                };
                fd_hessian(&v, &grad)
            });
            out.push((idx, blk));
        }
        out
    }

    fn assemble(&self, z: &[f64]) -> Plan {
        let s = &self.col;
        let c = &s.c;
        let x: Vec<_> = (0..c.knots).map(|k| s.x(z, k)).collect();
        let y = outputs_or_nan(c.dyn_, &x);
        Plan {
            method: c.method,
            t: c.times(),
            u: (0..c.knots).map(|k| s.u(z, k)).collect(),
            u_mid: if s.simpson {
                (0..c.knots - 1).map(|k| s.um(z, k)).collect()
            } else {
                Vec::new()
            },
            x,
            y,
            iterations: 0,
            constraint_violation: f64::NAN,
            objective: f64::NAN,
            solve_time: Duration::ZERO,
            status: PlanStatus::IterationLimit,
        }
    }
}
