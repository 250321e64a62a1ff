//! The condensing of a time-varying horizon problem: with the linearised dynamics
//! `dx_{k+1} = A_k dx_k + B_k dU_j(k) + c_k`, `dx_0 = 0` and move blocking `j(k)`, the states as
//! affine functions of the free moves, `dx_k = S_k dU + f_k`, through
//! `S_{k+1} = A_k S_k + B_k E_j(k)`, `f_{k+1} = A_k f_k + c_k`; and the condensed QP of a horizon
//! problem on per-stage models or with a weight schedule.

use super::StageModels;
use nalgebra::{DMatrix, DVector};

/// The move responses of `models` with `nc` free moves under the feedback `k` (nu x nx, zero
/// for plain condensing): `Su_j = -K Sx_j + E_j` (j < Nc), `Sx_0 = 0`,
/// `Sx_{t+1} = A_t Sx_t + B_t Su_min(t, Nc-1)`, into `sx` (Np + 1 of nx x `Nc nu`) and `su`
/// (Nc of nu x `Nc nu`).
pub(crate) fn move_responses(
    models: &StageModels,
    k: &DMatrix<f64>,
    nc: usize,
    sx: &mut [DMatrix<f64>],
    su: &mut [DMatrix<f64>],
) {
    let np = sx.len() - 1;
    let nu = k.nrows();
    sx[0].fill(0.0);
    for t in 0..np {
        if t < nc {
            su[t].gemm(-1.0, k, &sx[t], 0.0);
            for i in 0..nu {
                su[t][(i, t * nu + i)] += 1.0;
            }
        }
        let m = models.at(t);
        let (head, tail) = sx.split_at_mut(t + 1);
        tail[0].gemm(1.0, &m.a, &head[t], 0.0);
        tail[0].gemm(1.0, &m.b, &su[t.min(nc - 1)], 1.0);
    }
}

/// The free response without moves from `f_0 = 0`: `f_{t+1} = A_t f_t + e_t` (the defects of a
/// linearisation along a trajectory), into `fx` (Np + 1 vectors).
pub(crate) fn free_response(models: &StageModels, fx: &mut [DVector<f64>]) {
    fx[0].fill(0.0);
    for t in 0..fx.len() - 1 {
        let m = models.at(t);
        let (head, tail) = fx.split_at_mut(t + 1);
        tail[0].gemv(1.0, &m.a, &head[t], 0.0);
        tail[0] += &m.e;
    }
}

/// Adds one stage's condensed tracking cost `2 s M' W M` to `h` and `2 s M' W r` to `g`, with
/// `M = C Sx` (nz x nv) and `r` the stage's residual at zero moves; `wm` is a workspace
/// (nz x nv).
pub(crate) fn add_stage_cost(
    h: &mut DMatrix<f64>,
    g: &mut DVector<f64>,
    m: &DMatrix<f64>,
    w: &DMatrix<f64>,
    r: &DVector<f64>,
    s: f64,
    wm: &mut DMatrix<f64>,
) {
    wm.gemm(1.0, w, m, 0.0);
    h.gemm_tr(2.0 * s, m, wm, 1.0);
    g.gemv_tr(2.0 * s, wm, r, 1.0);
}

/// The maps and the moves' Hessian of the condensed QP for per-stage models and a weight
/// schedule, into `c` (see [`super::condensed::build_condensed`]).
///
/// With `U_j = -K x_j + v_j` (`j < Nc`, `K = 0` unless prestabilised) the move responses follow
/// `Su_j = -K Sx_j + E_j`, `Sx_{t+1} = A_t Sx_t + B_t Su_min(t, Nc-1)`, and the Hessian is the
/// product form `2 (sum_t s_t Sx_t' W_t Sx_t + sum_j m_j Su_j' R Su_j + sum_j D_j' R_du D_j)`
/// with `W_t` the stage weight (`P` at `Np` when set), `s_t` the schedule, `m_j` the samples
/// move `j` is held for and `D_j = Su_j - Su_{j-1}`.
pub(crate) fn build_condensed_tv(
    c: &mut super::condensed::Condensed,
    p: &super::MpcProblem,
    models: &StageModels,
    weight_x: &DMatrix<f64>,
    prestabilised: bool,
) {
    let (nx, nu, np, nc) = (p.nx(), p.nu(), p.np, p.nc);
    let nv = nc * nu;
    c.k = if prestabilised {
        super::condensed::prestabilising_gain(p, models.first(), weight_x)
    } else {
        DMatrix::zeros(nu, nx)
    };
    move_responses(models, &c.k, nc, &mut c.sx, &mut c.su);
    let mut hv = DMatrix::<f64>::zeros(nv, nv);
    let mut ws = DMatrix::<f64>::zeros(nx, nv);
    for t in 1..=np {
        let w = match (&p.terminal, t == np) {
            (Some(pt), true) => pt,
            _ => weight_x,
        };
        ws.gemm(1.0, w, &c.sx[t], 0.0);
        hv.gemm_tr(p.stage_scale(t), &c.sx[t], &ws, 1.0);
    }
    let mut wu = DMatrix::<f64>::zeros(nu, nv);
    let mut d = DMatrix::<f64>::zeros(nu, nv);
    for j in 0..nc {
        let mult = if j + 1 == nc {
            (np - nc + 1) as f64
        } else {
            1.0
        };
        wu.gemm(1.0, &p.r, &c.su[j], 0.0);
        hv.gemm_tr(mult, &c.su[j], &wu, 1.0);
        d.copy_from(&c.su[j]);
        if j > 0 {
            d -= &c.su[j - 1];
        }
        wu.gemm(1.0, &p.r_du, &d, 0.0);
        hv.gemm_tr(1.0, &d, &wu, 1.0);
    }
    for col in 0..nv {
        for row in 0..=col {
            let v = hv[(row, col)] + hv[(col, row)];
            c.qp.h[(row, col)] = v;
            c.qp.h[(col, row)] = v;
        }
    }
}
