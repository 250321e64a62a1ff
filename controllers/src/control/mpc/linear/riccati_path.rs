//! `qp.dense_solver = "riccati"`: the horizon problem on its sparse form by the Riccati active
//! set ([`BoxLq`]) when input bounds are its only hard constraints; the QP's data written into
//! the kept workspace, nothing condensed.

use super::{LinearMpc, MpcPlan};
use crate::horizon::kernels::gemv_cm;
use crate::horizon::{MpcInput, MpcProblem};
use crate::solve::box_lq::BoxLq;
use crate::solve::qp::QpStatus;
use nalgebra::DVector;

/// Whether `p` is a box-constrained LQ problem: every move free (`nc = np`), no `R_du`, no rate
/// bounds, no soft rows.
pub(super) fn fits(p: &MpcProblem) -> bool {
    p.nc == p.np
        && p.r_du.iter().all(|&v| v == 0.0)
        && p.du_min.iter().all(|v| *v == f64::NEG_INFINITY)
        && p.du_max.iter().all(|v| *v == f64::INFINITY)
        && p.ns() == 0
}

/// Copies a column-major matrix scaled by `s` into `out`.
fn scaled(out: &mut [f64], m: &[f64], s: f64) {
    for (o, v) in out.iter_mut().zip(m) {
        *o = s * v;
    }
}

impl LinearMpc {
    /// The plan by the Riccati path, or `None` when it fails (the caller condenses instead).
    /// The cost `J` of [`crate::horizon`] is written as the LQ objective with `Q_k = 2 s_k Cz' Q
    /// Cz`, `q_k = 2 s_k Cz' Q (z_off - r_k)` (the terminal `2 s_N P`, `-2 s_N P x_T`), `R_k =
    /// 2 R`, `r_k = -2 R u_ref,k`: the same minimiser; the objective reported is `J` less its
    /// constant.
    pub(super) fn solve_riccati(&mut self, inp: &MpcInput) -> Option<MpcPlan> {
        let p = &self.prob;
        let (nx, nu, nz, np) = (p.nx(), p.nu(), p.nz(), p.np);
        let lq = self.lq.get_or_insert_with(|| BoxLq::new(nx, nu, np));
        let (bxx, buu) = (nx * nx, nu * nu);
        for k in 0..np {
            let m = self.models.at(k);
            lq.a_mut(k).copy_from_slice(m.a.as_slice());
            lq.b_mut(k).copy_from_slice(m.b.as_slice());
            lq.e[k * nx..(k + 1) * nx].copy_from_slice(m.e.as_slice());
            scaled(&mut lq.r[k * buu..(k + 1) * buu], p.r.as_slice(), 2.0);
            let goal = if inp.u_ref.is_empty() {
                &inp.u_target
            } else {
                &inp.u_ref[k]
            };
            let rv = &mut lq.rv[k * nu..(k + 1) * nu];
            gemv_cm(rv, p.r.as_slice(), goal.as_slice(), false);
            rv.iter_mut().for_each(|v| *v *= -2.0);
            lq.lo[k * nu..(k + 1) * nu].copy_from_slice(p.u_min.as_slice());
            lq.hi[k * nu..(k + 1) * nu].copy_from_slice(p.u_max.as_slice());
        }
        let mut dz = vec![0.0; nz];
        for k in 1..=np {
            let s = 2.0 * p.stage_scale(k);
            let qv = &mut lq.qv[k * nx..(k + 1) * nx];
            match (&p.terminal, k == np) {
                (Some(pt), true) => {
                    scaled(&mut lq.q[k * bxx..(k + 1) * bxx], pt.as_slice(), s);
                    gemv_cm(qv, pt.as_slice(), inp.x_target.as_slice(), false);
                    qv.iter_mut().for_each(|v| *v *= -s);
                }
                _ => {
                    scaled(
                        &mut lq.q[k * bxx..(k + 1) * bxx],
                        self.weight_x.as_slice(),
                        s,
                    );
                    for (d, (o, r)) in dz.iter_mut().zip(inp.z_off.iter().zip(&inp.z_ref[k - 1])) {
                        *d = o - r;
                    }
                    gemv_cm(qv, self.cqt.as_slice(), &dz, false);
                    qv.iter_mut().for_each(|v| *v *= s);
                }
            }
        }
        lq.x0.copy_from_slice(inp.x0.as_slice());
        // Warm start: the last solution one sample on.
        lq.shift();
        let solved = lq.solve(self.qp.settings().max_iter);
        let Ok(iterations) = solved else {
            lq.cold_start();
            return None;
        };
        let (u, x) = (lq.u(), lq.x());
        let plan = MpcPlan {
            status: QpStatus::Solved,
            u: (0..np)
                .map(|k| DVector::from_fn(nu, |i, _| u[k * nu + i].clamp(p.u_min[i], p.u_max[i])))
                .collect(),
            x: (0..=np)
                .map(|k| DVector::from_column_slice(&x[k * nx..(k + 1) * nx]))
                .collect(),
            slack_max: 0.0,
            iterations,
            objective: lq.objective(),
            solver: "riccati",
        };
        Some(plan)
    }
}
