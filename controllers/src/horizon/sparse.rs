//! The sparse (multiple-shooting) form of a horizon problem: moves, states and slacks as
//! variables, the model as equality rows, a block-diagonal Hessian.

use super::problem::{MpcInput, MpcProblem, StageModels};
use crate::solve::qp::QpBuilder;
use nalgebra::DMatrix;

/// Hessian/linear terms in U shared by both formulations (R on u - u_T, R_du on increments).
pub(crate) fn input_terms(p: &MpcProblem, b: &mut QpBuilder, inp: &MpcInput, with_hessian: bool) {
    let nu = p.nu();
    for j in 0..p.nc {
        let w = if j + 1 == p.nc {
            (p.np - p.nc + 1) as f64
        } else {
            1.0
        };
        let g = -(&p.r * &inp.u_target) * w;
        for i in 0..nu {
            b.lin(j * nu + i, 2.0 * g[i]);
            if with_hessian {
                for l in i..nu {
                    b.hess(j * nu + i, j * nu + l, 2.0 * w * p.r[(i, l)]);
                }
            }
        }
    }
    if p.r_du.iter().any(|&v| v != 0.0) {
        let g0 = -(&p.r_du * &inp.u_prev);
        for i in 0..nu {
            b.lin(i, 2.0 * g0[i]);
        }
        if with_hessian {
            for j in 0..p.nc {
                for i in 0..nu {
                    for l in 0..nu {
                        let v = 2.0 * p.r_du[(i, l)];
                        if l >= i {
                            b.hess(j * nu + i, j * nu + l, v);
                            if j > 0 {
                                b.hess((j - 1) * nu + i, (j - 1) * nu + l, v);
                            }
                        }
                        if j > 0 {
                            b.hess((j - 1) * nu + i, j * nu + l, -v);
                        }
                    }
                }
            }
        }
    }
}

/// Input bound and rate rows on U.
pub(crate) fn input_rows(p: &MpcProblem, b: &mut QpBuilder, inp: &MpcInput) {
    let nu = p.nu();
    for j in 0..p.nc {
        for i in 0..nu {
            let v = j * nu + i;
            b.le(vec![(v, 1.0)], p.u_max[i]);
            b.le(vec![(v, -1.0)], -p.u_min[i]);
        }
    }
    for j in 0..p.nc {
        for i in 0..nu {
            let v = j * nu + i;
            if j == 0 {
                b.le(vec![(v, 1.0)], p.du_max[i] + inp.u_prev[i]);
                b.le(vec![(v, -1.0)], -p.du_min[i] - inp.u_prev[i]);
            } else {
                b.le(vec![(v, 1.0), (v - nu, -1.0)], p.du_max[i]);
                b.le(vec![(v, -1.0), (v - nu, 1.0)], -p.du_min[i]);
            }
        }
    }
}

pub(crate) fn slack_terms(p: &MpcProblem, b: &mut QpBuilder, eps0: usize) {
    for e in eps0..eps0 + p.np * p.ns() {
        b.lin(e, p.slack_l1);
        b.hess(e, e, 2.0 * p.slack_l2);
        b.le(vec![(e, -1.0)], 0.0);
    }
}

/// The sparse (multiple-shooting) QP of `p` on `models` for `inp`: decision variables `U`
/// (`Nc nu`), `x_1..x_Np`, the slacks; `weight_x = Cz' Q Cz`, `cqt = Cz' Q` (scaled per sample
/// by the weight schedule). With `values_only`
/// only the vectors are assembled (the matrices of the same model are kept by the caller).
pub(crate) fn assemble_sparse(
    p: &MpcProblem,
    models: &StageModels,
    weight_x: &DMatrix<f64>,
    cqt: &DMatrix<f64>,
    inp: &MpcInput,
    values_only: bool,
) -> QpBuilder {
    let (nx, nu, ns, np) = (p.nx(), p.nu(), p.ns(), p.np);
    let n_u = p.nc * nu;
    let xi = |k: usize| n_u + (k - 1) * nx; // x_k, k = 1..np
    let eps0 = n_u + np * nx;
    let mut b = if values_only {
        QpBuilder::vectors(eps0 + np * ns)
    } else {
        QpBuilder::new(eps0 + np * ns)
    };
    input_terms(p, &mut b, inp, true);
    for k in 1..=np {
        let (w, g) = match (&p.terminal, k == np) {
            (Some(pt), true) => (pt, -(pt * &inp.x_target)),
            _ => (weight_x, cqt * (&inp.z_off - &inp.z_ref[k - 1])),
        };
        let scale = 2.0 * p.stage_scale(k);
        for c in 0..nx {
            b.lin(xi(k) + c, scale * g[c]);
            for r in 0..=c {
                b.hess(xi(k) + r, xi(k) + c, scale * w[(r, c)]);
            }
        }
    }
    // Dynamics: x_k - A_{k-1} x_{k-1} - B_{k-1} U_b(k-1) = e_{k-1} (+ A_0 x0 for k = 1).
    let ax0 = &models.first().a * &inp.x0;
    for k in 1..=np {
        let j = (k - 1).min(p.nc - 1);
        let model = models.at(k - 1);
        let (a, bm) = (&model.a, &model.b);
        for i in 0..nx {
            let mut row = vec![(xi(k) + i, 1.0)];
            if k > 1 {
                row.extend((0..nx).map(|l| (xi(k - 1) + l, -a[(i, l)])));
            }
            row.extend((0..nu).map(|l| (j * nu + l, -bm[(i, l)])));
            let rhs = model.e[i] + if k == 1 { ax0[i] } else { 0.0 };
            b.eq(row, rhs);
        }
    }
    input_rows(p, &mut b, inp);
    for k in 1..=np {
        for s in 0..ns {
            let e = eps0 + (k - 1) * ns + s;
            let row: Vec<(usize, f64)> = (0..nx)
                .map(|l| (xi(k) + l, p.soft_c[(s, l)]))
                .chain([(e, -1.0)])
                .collect();
            b.le(row.clone(), p.soft_hi[s] - inp.soft_off[s]);
            let neg: Vec<(usize, f64)> = row
                .iter()
                .map(|&(j, v)| if j == e { (j, v) } else { (j, -v) })
                .collect();
            b.le(neg, inp.soft_off[s] - p.soft_lo[s]);
        }
    }
    slack_terms(p, &mut b, eps0);
    b
}
