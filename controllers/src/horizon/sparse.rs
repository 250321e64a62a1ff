//! The sparse (multiple-shooting) form of a horizon problem: moves, states and slacks as
//! variables, the model as equality rows, a block-diagonal Hessian.

use super::problem::{MpcInput, MpcProblem, StageModels};
use crate::solve::qp::QpBuilder;
use nalgebra::{DMatrix, DVector};

/// Hessian/linear terms in U shared by both formulations (R on u - u_T, R_du on increments).
pub(crate) fn input_terms(p: &MpcProblem, b: &mut QpBuilder, inp: &MpcInput, with_hessian: bool) {
    let nu = p.nu();
    for j in 0..p.nc {
        let w = if j + 1 == p.nc {
            (p.np - p.nc + 1) as f64
        } else {
            1.0
        };
        let g = -(&p.r * inp.u_goal(j, p.nc, p.np)) * w;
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

/// Where the variables of the sparse form sit: the moves `U` (`nc nu`), then the states
/// `x_1..x_Np` (`nx` each), then the slacks (`ns` per sample).
#[derive(Clone, Copy, Debug)]
pub(crate) struct SparseLayout {
    pub nx: usize,
    pub nu: usize,
    pub nc: usize,
    pub np: usize,
    pub ns: usize,
}

impl SparseLayout {
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.slack0() + self.np * self.ns
    }

    /// First variable of the move block `j`.
    pub fn u(&self, j: usize) -> usize {
        j * self.nu
    }

    /// First variable of `x_k`, k = 1..=Np.
    pub fn x(&self, k: usize) -> usize {
        self.nc * self.nu + (k - 1) * self.nx
    }

    /// First slack variable.
    pub fn slack0(&self) -> usize {
        self.nc * self.nu + self.np * self.nx
    }

    /// Slack `s` of sample `k`, k = 1..=Np.
    pub fn slack(&self, k: usize, s: usize) -> usize {
        self.slack0() + (k - 1) * self.ns + s
    }

    /// The move block applied on the step from sample `k` to `k + 1`.
    pub fn block(&self, k: usize) -> usize {
        k.min(self.nc - 1)
    }
}

/// The cost `scale (x_k' W x_k / 2 + g' x_k)` of sample `k` (upper triangle of `W`).
pub(crate) fn state_cost(
    b: &mut QpBuilder,
    l: &SparseLayout,
    k: usize,
    w: &DMatrix<f64>,
    g: &DVector<f64>,
    scale: f64,
) {
    let at = l.x(k);
    for c in 0..l.nx {
        b.lin(at + c, scale * g[c]);
        for r in 0..=c {
            b.hess(at + r, at + c, scale * w[(r, c)]);
        }
    }
}

/// The model as equality rows `x_k - A_{k-1} x_{k-1} - B_{k-1} U_b(k-1) = e_{k-1}`, k = 1..=Np,
/// with `x_0` fixed: its term `A_0 x_0` (`ax0`) moves to the right-hand side of the first row.
pub(crate) fn dynamics_rows(
    b: &mut QpBuilder,
    l: &SparseLayout,
    models: &StageModels,
    ax0: Option<&DVector<f64>>,
) {
    for k in 1..=l.np {
        let j = l.block(k - 1);
        let model = models.at(k - 1);
        let (a, bm) = (&model.a, &model.b);
        for i in 0..l.nx {
            let mut row = vec![(l.x(k) + i, 1.0)];
            if k > 1 {
                row.extend((0..l.nx).map(|c| (l.x(k - 1) + c, -a[(i, c)])));
            }
            row.extend((0..l.nu).map(|c| (l.u(j) + c, -bm[(i, c)])));
            let rhs = model.e[i] + ax0.filter(|_| k == 1).map_or(0.0, |v| v[i]);
            b.eq(row, rhs);
        }
    }
}

/// Soft bounds `lo_s - eps <= C x_k + off_s <= hi_s + eps` of sample `k` as two rows each:
/// `C x_k - eps <= hi - off` and `-C x_k - eps <= off - lo`.
pub(crate) fn soft_rows(
    b: &mut QpBuilder,
    l: &SparseLayout,
    k: usize,
    c: &DMatrix<f64>,
    hi_minus_off: impl Fn(usize) -> f64,
    off_minus_lo: impl Fn(usize) -> f64,
) {
    for s in 0..l.ns {
        let e = l.slack(k, s);
        let row: Vec<(usize, f64)> = (0..l.nx)
            .map(|i| (l.x(k) + i, c[(s, i)]))
            .chain([(e, -1.0)])
            .collect();
        let neg: Vec<(usize, f64)> = row
            .iter()
            .map(|&(j, v)| if j == e { (j, v) } else { (j, -v) })
            .collect();
        b.le(row, hi_minus_off(s));
        b.le(neg, off_minus_lo(s));
    }
}

/// The slacks' cost `l1 eps + l2 eps^2` and `eps >= 0`.
pub(crate) fn slack_terms(b: &mut QpBuilder, l: &SparseLayout, l1: f64, l2: f64) {
    for e in l.slack0()..l.len() {
        b.lin(e, l1);
        b.hess(e, e, 2.0 * l2);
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
    let l = SparseLayout {
        nx: p.nx(),
        nu: p.nu(),
        nc: p.nc,
        np: p.np,
        ns: p.ns(),
    };
    let mut b = if values_only {
        QpBuilder::vectors(l.len())
    } else {
        QpBuilder::new(l.len())
    };
    input_terms(p, &mut b, inp, true);
    for k in 1..=p.np {
        let (w, g) = match (&p.terminal, k == p.np) {
            (Some(pt), true) => (pt, -(pt * &inp.x_target)),
            _ => (weight_x, cqt * (&inp.z_off - &inp.z_ref[k - 1])),
        };
        state_cost(&mut b, &l, k, w, &g, 2.0 * p.stage_scale(k));
    }
    dynamics_rows(&mut b, &l, models, Some(&(&models.first().a * &inp.x0)));
    input_rows(p, &mut b, inp);
    for k in 1..=p.np {
        soft_rows(
            &mut b,
            &l,
            k,
            &p.soft_c,
            |s| p.soft_hi[s] - inp.soft_off[s],
            |s| inp.soft_off[s] - p.soft_lo[s],
        );
    }
    slack_terms(&mut b, &l, p.slack_l1, p.slack_l2);
    b
}
