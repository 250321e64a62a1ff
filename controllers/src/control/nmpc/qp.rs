//! The QP of one SQP iteration of `nmpc`, posed sparse (Clarabel) or condensed (dense interior
//! point with its polish, or Clarabel).

use super::*;
use crate::horizon::sparse::{dynamics_rows, slack_terms, soft_rows, state_cost, SparseLayout};
use crate::horizon::time_varying::{add_stage_cost, free_response, move_responses};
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
        let (hu, gu) = self.input_terms(it, refs, u_prev);
        for (i, j, v) in hu {
            h[(i, j)] += v;
            if i != j {
                h[(j, i)] += v;
            }
        }
        g.rows_mut(0, nv).copy_from(&gu);
        {
            let mut hv = DMatrix::<f64>::zeros(nv, nv);
            let mut gv = DVector::<f64>::zeros(nv);
            let mut wm = DMatrix::zeros(nz, nv);
            for k in 1..=np {
                let m = &lin.cz[k] * &sx[k];
                let r = &lin.z[k] - &refs.z[k] + &lin.cz[k] * &fx[k];
                let w = DMatrix::from_diagonal(self.qk(k));
                add_stage_cost(&mut hv, &mut gv, &m, &w, &r, 1.0, &mut wm);
            }
            let mut hview = h.view_mut((0, 0), (nv, nv));
            hview += hv;
            let mut gview = g.rows_mut(0, nv);
            gview += gv;
        }
        // Symmetrise against round-off.
        for c in 0..n {
            for r in 0..c {
                let v = 0.5 * (h[(r, c)] + h[(c, r)]);
                h[(r, c)] = v;
                h[(c, r)] = v;
            }
        }
        // The QP objective is J less a constant (P = 2 W, q = 2 W res): the L1 penalty enters as
        // rho.
        for e in nv..n {
            g[e] = self.rho;
        }
        // Rows: input bounds, soft rows, slack signs.
        let mut rows: Vec<(DVector<f64>, f64, f64)> = Vec::new();
        for j in 0..nc {
            for i in 0..nu {
                let mut gr = DVector::zeros(n);
                gr[j * nu + i] = 1.0;
                rows.push((
                    gr,
                    self.move_lo[j][i] - it.u[j][i],
                    self.move_hi[j][i] - it.u[j][i],
                ));
            }
        }
        for k in 1..=np {
            if ns == 0 {
                break;
            }
            let csk = &lin.cs[k] * &sx[k];
            let off = &lin.s[k] + &lin.cs[k] * &fx[k];
            for s in 0..ns {
                let e = nv + (k - 1) * ns + s;
                if self.soft_hi[s].is_finite() {
                    let mut gr = DVector::zeros(n);
                    gr.rows_mut(0, nv).copy_from(&csk.row(s).transpose());
                    gr[e] = -1.0;
                    rows.push((gr, f64::NEG_INFINITY, self.soft_hi[s] - off[s]));
                }
                if self.soft_lo[s].is_finite() {
                    let mut gr = DVector::zeros(n);
                    gr.rows_mut(0, nv).copy_from(&csk.row(s).transpose());
                    gr[e] = 1.0;
                    rows.push((gr, self.soft_lo[s] - off[s], f64::INFINITY));
                }
            }
        }
        for e in nv..n {
            let mut gr = DVector::zeros(n);
            gr[e] = 1.0;
            rows.push((gr, 0.0, f64::INFINITY));
        }
        rows.retain(|r| r.1.is_finite() || r.2.is_finite());
        let mut qp = DenseQp::zeros(n, rows.len());
        qp.h = h;
        qp.c = g;
        for (i, (gr, lo, hi)) in rows.into_iter().enumerate() {
            qp.g.row_mut(i).copy_from(&gr.transpose());
            qp.lo[i] = lo;
            qp.hi[i] = hi;
        }
        // The Hessian changes with every linearisation: the active set factors it per QP.
        let exact = match self.dense_solver {
            DenseSolver::ActiveSet => ActiveSet::new(&qp.h)
                .and_then(|mut a| crate::solve::active_set::solve_dense(&mut a, &qp).ok()),
            _ => None,
        };
        let (x, iterations) = if let Some(sol) = exact {
            check_solution(&sol)?;
            (DVector::from_column_slice(&sol.x), sol.iterations)
        } else {
            let sol = match self.dense_solver {
                DenseSolver::Clarabel => solve_with_clarabel(&qp, &mut self.qp),
                DenseSolver::InteriorPoint | DenseSolver::ActiveSet => {
                    let sol = self.dense.solve(&qp);
                    if matches!(sol.status, QpStatus::MaxIterations | QpStatus::Failed(_)) {
                        self.dense_fallbacks += 1;
                        solve_with_clarabel(&qp, &mut self.qp)
                    } else {
                        sol
                    }
                }
            };
            check_solution(&sol)?;
            let x = match polish(&qp, &sol.x, &sol.z) {
                Some(x) => {
                    self.polished += 1;
                    x
                }
                None => DVector::from_column_slice(&sol.x),
            };
            (x, sol.iterations)
        };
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
}
