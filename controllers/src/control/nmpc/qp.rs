//! The QP of one SQP iteration of `nmpc`, posed sparse (Clarabel) or condensed (dense interior
//! point with its polish, or Clarabel).

use super::*;
use crate::horizon::kernels::{add_congruence_upper, gemv_cm, gemv_t_cm};
use crate::horizon::sparse::{dynamics_rows, slack_terms, soft_rows, state_cost, SparseLayout};
use crate::horizon::time_varying::{free_response, move_responses};
use crate::solve::active_set::ActiveSet;
use crate::solve::dense_qp::solve_with_clarabel;

impl Nmpc {
    /// Input part of the QP in `dU` (nv): Hessian entries `(i, j, v)` with `i <= j` (a fixed
    /// pattern) and the gradient, factor 2 as the rest.
    pub(super) fn input_terms(
        &self,
        it: &Iterate,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> (Vec<(usize, usize, f64)>, DVector<f64>) {
        let (nu, nc, np) = (self.nu, self.nc, self.np);
        let mut h = Vec::new();
        let mut g = DVector::zeros(nc * nu);
        // R on u_k - u_ref,k.
        for j in 0..nc {
            let ks: Vec<usize> = if j + 1 == nc {
                (j..np).collect()
            } else {
                vec![j]
            };
            for i in 0..nu {
                let w = self.r[i];
                h.push((j * nu + i, j * nu + i, 2.0 * w * ks.len() as f64));
                let res: f64 = ks
                    .iter()
                    .map(|&k| it.u[j][i] + self.u_off[k][i] - refs.u[k][i])
                    .sum();
                g[j * nu + i] += 2.0 * w * res;
            }
        }
        // R_du on U_j - U_{j-1}.
        if self.rdu.iter().any(|&v| v != 0.0) {
            for j in 0..nc {
                for i in 0..nu {
                    let w = self.rdu[i];
                    let prev = if j == 0 { u_prev[i] } else { it.u[j - 1][i] };
                    let res = it.u[j][i] - prev;
                    let v = j * nu + i;
                    h.push((v, v, 2.0 * w));
                    g[v] += 2.0 * w * res;
                    if j > 0 {
                        h.push((v - nu, v - nu, 2.0 * w));
                        h.push((v - nu, v, -2.0 * w));
                        g[v - nu] -= 2.0 * w * res;
                    }
                }
            }
        }
        (h, g)
    }

    pub(super) fn solve_qp(
        &mut self,
        it: &Iterate,
        lin: &Lin,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Result<Step, String> {
        let step = match self.formulation {
            NmpcFormulation::Condensed => self.solve_condensed(it, lin, refs, u_prev),
            NmpcFormulation::Sparse => self.solve_sparse(it, lin, refs, u_prev),
        }?;
        if step.du.iter().chain(&step.dx).any(|v| !finite_v(v)) || !step.eps_max.is_finite() {
            return Err("the QP solution is not finite".into());
        }
        Ok(step)
    }

    pub(super) fn solve_sparse(
        &mut self,
        it: &Iterate,
        lin: &Lin,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Result<Step, String> {
        let l = SparseLayout {
            nx: self.nx,
            nu: self.nu,
            nc: self.nc,
            np: self.np,
            ns: self.ns(),
        };
        let (nx, nu, np) = (l.nx, l.nu, l.np);
        let mut b = QpBuilder::new(l.len());
        let (hu, gu) = self.input_terms(it, refs, u_prev);
        for (i, j, v) in hu {
            b.hess(i, j, v);
        }
        for (i, &g) in gu.iter().enumerate() {
            b.lin(i, g);
        }
        for k in 1..=np {
            let q = self.qk(k);
            let cz = &lin.cz[k];
            let w = cz.transpose() * DMatrix::from_diagonal(q) * cz;
            let g = cz.transpose() * (&lin.z[k] - &refs.z[k]).component_mul(q);
            state_cost(&mut b, &l, k, &w, &g, 2.0);
        }
        dynamics_rows(&mut b, &l, &lin.models, None);
        for j in 0..l.nc {
            for i in 0..nu {
                let v = l.u(j) + i;
                b.le(vec![(v, 1.0)], self.move_hi[j][i] - it.u[j][i]);
                b.le(vec![(v, -1.0)], it.u[j][i] - self.move_lo[j][i]);
            }
        }
        for k in 1..=np {
            let s = &lin.s[k];
            soft_rows(
                &mut b,
                &l,
                k,
                &lin.cs[k],
                |i| self.soft_hi[i] - s[i],
                |i| s[i] - self.soft_lo[i],
            );
        }
        slack_terms(&mut b, &l, self.rho, 0.0);
        let sol = self.qp.solve(&b.build());
        check_solution(&sol)?;
        let du = (0..l.nc)
            .map(|j| DVector::from_column_slice(&sol.x[l.u(j)..l.u(j) + nu]))
            .collect();
        let mut dx = vec![DVector::zeros(nx)];
        for k in 1..=np {
            dx.push(DVector::from_column_slice(&sol.x[l.x(k)..l.x(k) + nx]));
        }
        let eps_max = sol.x[l.slack0()..].iter().fold(0.0_f64, |m, &v| m.max(v));
        Ok(Step {
            du,
            dx,
            eps_max,
            iterations: sol.iterations,
        })
    }

    pub(super) fn solve_condensed(
        &mut self,
        it: &Iterate,
        lin: &Lin,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Result<Step, String> {
        let (nu, np, nc, ns) = (self.nu, self.np, self.nc, self.ns());
        let nv = nc * nu;
        let n = nv + np * ns;
        let (nx, nz) = (self.nx, self.track.len());
        let mut sx = vec![DMatrix::zeros(nx, nv); np + 1];
        let mut su = vec![DMatrix::zeros(nu, nv); nc];
        move_responses(&lin.models, &DMatrix::zeros(nu, nx), nc, &mut sx, &mut su);
        let mut fx = vec![DVector::zeros(nx); np + 1];
        free_response(&lin.models, &mut fx);
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        // The upper triangle first (input terms, then the stages' congruences), mirrored below.
        let (hu, gu) = self.input_terms(it, refs, u_prev);
        for (i, j, v) in hu {
            h[(i, j)] += v;
        }
        g.rows_mut(0, nv).copy_from(&gu);
        {
            // Stage k: M = Cz_k Sx_k (its first min(k, Nc) blocks), r = z_k - ref_k + Cz_k f_k;
            // H += 2 M' Q_k M, g += 2 M' Q_k r.
            let (mut m, mut wm) = (vec![0.0; nz * nv], vec![0.0; nz * nv]);
            let (mut r, mut w) = (vec![0.0; nz], DMatrix::<f64>::zeros(nz, nz));
            for k in 1..=np {
                let cols = k.min(nc) * nu;
                let (cz, sxk) = (lin.cz[k].as_slice(), sx[k].as_slice());
                for col in 0..cols {
                    let out = &mut m[col * nz..(col + 1) * nz];
                    gemv_cm(out, cz, &sxk[col * nx..(col + 1) * nx], false);
                }
                gemv_cm(&mut r, cz, fx[k].as_slice(), false);
                let q = self.qk(k);
                for i in 0..nz {
                    r[i] = 2.0 * q[i] * (r[i] + lin.z[k][i] - refs.z[k][i]);
                    w[(i, i)] = q[i];
                }
                gemv_t_cm(&mut g.as_mut_slice()[..cols], &m, &r, 1.0);
                add_congruence_upper(
                    h.as_mut_slice(),
                    n,
                    &m,
                    nz,
                    cols,
                    w.as_slice(),
                    2.0,
                    &mut wm,
                );
            }
        }
        for c in 0..n {
            for r in 0..c {
                h[(c, r)] = h[(r, c)];
            }
        }
        // The QP objective is J less a constant (P = 2 W, q = 2 W res): the L1 penalty enters as
        // rho.
        for e in nv..n {
            g[e] = self.rho;
        }
        // Rows (entries, bounds): input bounds, soft rows, slack signs.
        let mut entries: Vec<(usize, usize, f64)> = Vec::new();
        let (mut lo, mut hi) = (Vec::new(), Vec::new());
        for j in 0..nc {
            for i in 0..nu {
                let (l, u) = (
                    self.move_lo[j][i] - it.u[j][i],
                    self.move_hi[j][i] - it.u[j][i],
                );
                if l.is_finite() || u.is_finite() {
                    entries.push((lo.len(), j * nu + i, 1.0));
                    lo.push(l);
                    hi.push(u);
                }
            }
        }
        for k in (1..=np).filter(|_| ns > 0) {
            let csk = &lin.cs[k] * &sx[k];
            let off = &lin.s[k] + &lin.cs[k] * &fx[k];
            for s in 0..ns {
                let e = nv + (k - 1) * ns + s;
                for (bound, sign) in [(self.soft_hi[s], -1.0), (self.soft_lo[s], 1.0)] {
                    if !bound.is_finite() {
                        continue;
                    }
                    let row = lo.len();
                    entries.extend((0..nv).map(|c| (row, c, csk[(s, c)])));
                    entries.push((row, e, sign));
                    if sign < 0.0 {
                        lo.push(f64::NEG_INFINITY);
                        hi.push(bound - off[s]);
                    } else {
                        lo.push(bound - off[s]);
                        hi.push(f64::INFINITY);
                    }
                }
            }
        }
        for e in nv..n {
            entries.push((lo.len(), e, 1.0));
            lo.push(0.0);
            hi.push(f64::INFINITY);
        }
        let mut qp = DenseQp::zeros(n, lo.len());
        qp.h = h;
        qp.c = g;
        for (r, c, v) in entries {
            qp.g[(r, c)] = v;
        }
        qp.lo = DVector::from_vec(lo);
        qp.hi = DVector::from_vec(hi);
        let (x, iterations) = self.solve_dense(&qp)?;
        let v = x.rows(0, nv).into_owned();
        let du = (0..nc).map(|j| v.rows(j * nu, nu).into_owned()).collect();
        let dx = (0..=np).map(|k| &sx[k] * &v + &fx[k]).collect();
        let eps_max = x.rows(nv, n - nv).iter().fold(0.0_f64, |m, &v| m.max(v));
        Ok(Step {
            du,
            dx,
            eps_max,
            iterations,
        })
    }

    /// Solves the condensed QP with the configured dense solver: the active set (its factor
    /// refactored per QP, the last working set tried first), else the interior point with
    /// Clarabel as its fallback and the active-set polish of the result.
    fn solve_dense(&mut self, qp: &DenseQp) -> Result<(DVector<f64>, u32), String> {
        let cap = self.qp.settings().max_iter;
        let exact = match self.dense_solver {
            DenseSolver::ActiveSet | DenseSolver::Riccati => {
                let aset = match self.aset.as_mut() {
                    Some(a) => a.refactor(&qp.h).then_some(a),
                    None => {
                        self.aset = ActiveSet::new(&qp.h);
                        self.aset.as_mut()
                    }
                };
                aset.and_then(|a| {
                    let sol = crate::solve::active_set::solve_dense(a, qp, cap).ok();
                    let last = a.active_sides().to_vec();
                    a.set_preferred(&last);
                    sol
                })
            }
            _ => None,
        };
        if let Some(sol) = exact {
            check_solution(&sol)?;
            return Ok((DVector::from_column_slice(&sol.x), sol.iterations));
        }
        let sol = match self.dense_solver {
            DenseSolver::Clarabel => solve_with_clarabel(qp, &mut self.qp),
            DenseSolver::InteriorPoint | DenseSolver::ActiveSet | DenseSolver::Riccati => {
                let sol = self.dense.solve(qp);
                if matches!(sol.status, QpStatus::MaxIterations | QpStatus::Failed(_)) {
                    self.dense_fallbacks += 1;
                    solve_with_clarabel(qp, &mut self.qp)
                } else {
                    sol
                }
            }
        };
        check_solution(&sol)?;
        let x = match polish(qp, &sol.x, &sol.z) {
            Some(x) => {
                self.polished += 1;
                x
            }
            None => DVector::from_column_slice(&sol.x),
        };
        Ok((x, sol.iterations))
    }
}
