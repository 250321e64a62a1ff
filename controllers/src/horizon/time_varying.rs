//! The condensing of a time-varying horizon problem: with the linearised dynamics
//! `dx_{k+1} = A_k dx_k + B_k dU_j(k) + c_k`, `dx_0 = 0` and move blocking `j(k)`, the states as
//! affine functions of the free moves, `dx_k = S_k dU + f_k`, through
//! `S_{k+1} = A_k S_k + B_k E_j(k)`, `f_{k+1} = A_k f_k + c_k`; and the condensed QP of a horizon
//! problem on per-stage models or with a weight schedule.

use super::kernels::{add_congruence_upper, gemv_cm};
use super::StageModels;
use nalgebra::{DMatrix, DVector};

/// The move responses of `models` with `nc` free moves under the feedback `k` (nu x nx, zero
/// for plain condensing): `Su_j = -K Sx_j + E_j` (j < Nc), `Sx_0 = 0`,
/// `Sx_{t+1} = A_t Sx_t + B_t Su_min(t, Nc-1)`, into `sx` (Np + 1 of nx x `Nc nu`) and `su`
/// (Nc of nu x `Nc nu`). `Sx_t` is zero beyond its first `min(t, Nc)` column blocks and `Su_j`
/// beyond its first `j + 1`: only those are computed (the rest set to zero).
pub(crate) fn move_responses(
    models: &StageModels,
    k: &DMatrix<f64>,
    nc: usize,
    sx: &mut [DMatrix<f64>],
    su: &mut [DMatrix<f64>],
) {
    let np = sx.len() - 1;
    let (nu, nx) = k.shape();
    let feedback = k.iter().any(|&v| v != 0.0);
    sx[0].fill(0.0);
    for t in 0..np {
        if t < nc {
            let s = su[t].as_mut_slice();
            s.fill(0.0);
            if feedback {
                let prev = sx[t].as_slice();
                for (out, col) in s
                    .chunks_exact_mut(nu)
                    .zip(prev.chunks_exact(nx))
                    .take(t * nu)
                {
                    gemv_cm(out, k.as_slice(), col, false);
                    out.iter_mut().for_each(|v| *v = -*v);
                }
            }
            for i in 0..nu {
                s[(t * nu + i) * nu + i] += 1.0;
            }
        }
        let m = models.at(t);
        let (a, b) = (m.a.as_slice(), m.b.as_slice());
        let cols = (t + 1).min(nc) * nu;
        let u = su[t.min(nc - 1)].as_slice();
        let (head, tail) = sx.split_at_mut(t + 1);
        let (prev, next) = (head[t].as_slice(), tail[0].as_mut_slice());
        for col in 0..cols {
            let out = &mut next[col * nx..(col + 1) * nx];
            gemv_cm(out, a, &prev[col * nx..(col + 1) * nx], false);
            gemv_cm(out, b, &u[col * nu..(col + 1) * nu], true);
        }
        next[cols * nx..].fill(0.0);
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
    // The upper triangle of H / 2, over the non-zero columns of each map.
    let ld = c.qp.h.nrows();
    let h = c.qp.h.as_mut_slice();
    for col in 0..nv {
        h[col * ld..col * ld + nv].fill(0.0);
    }
    let mut wm = vec![0.0; nx.max(nu) * nv];
    for t in 1..=np {
        let w = match (&p.terminal, t == np) {
            (Some(pt), true) => pt,
            _ => weight_x,
        };
        let cols = t.min(nc) * nu;
        let (m, s) = (c.sx[t].as_slice(), p.stage_scale(t));
        add_congruence_upper(h, ld, m, nx, cols, w.as_slice(), s, &mut wm);
    }
    if c.k.iter().all(|&v| v == 0.0) {
        // Plain condensing: Su_j = E_j, so the input terms are R's and R_du's blocks.
        add_input_blocks(h, ld, p, nc, np);
    } else {
        add_input_congruences(h, ld, &c.su, p, &mut wm);
    }
    for col in 0..nv {
        for row in 0..=col {
            let v = 2.0 * h[col * ld + row];
            h[col * ld + row] = v;
            h[row * ld + col] = v;
        }
    }
}

/// The upper triangle of `sum_j m_j E_j' R E_j + sum_j D_j' R_du D_j` (`D_j = E_j - E_{j-1}`)
/// added to `h` (leading dimension `ld`): the input terms of [`build_condensed_tv`] when
/// `Su_j = E_j`.
fn add_input_blocks(h: &mut [f64], ld: usize, p: &super::MpcProblem, nc: usize, np: usize) {
    let nu = p.nu();
    let mut add = |bi: usize, bj: usize, w: &DMatrix<f64>, s: f64| {
        for c in 0..nu {
            for r in 0..nu {
                let (row, col) = (bi * nu + r, bj * nu + c);
                if row <= col {
                    h[col * ld + row] += s * w[(r, c)];
                }
            }
        }
    };
    let has_rdu = p.r_du.iter().any(|&v| v != 0.0);
    for j in 0..nc {
        let mult = if j + 1 == nc {
            (np - nc + 1) as f64
        } else {
            1.0
        };
        add(j, j, &p.r, mult);
        if has_rdu {
            add(j, j, &p.r_du, 1.0);
            if j > 0 {
                add(j - 1, j - 1, &p.r_du, 1.0);
                add(j - 1, j, &p.r_du, -1.0);
            }
        }
    }
}

/// The input terms of [`build_condensed_tv`] (upper triangle) from the maps `Su_j` under a
/// feedback `K`.
fn add_input_congruences(
    h: &mut [f64],
    ld: usize,
    su_all: &[DMatrix<f64>],
    p: &super::MpcProblem,
    wm: &mut [f64],
) {
    let (nu, np, nc) = (p.nu(), p.np, p.nc);
    let has_rdu = p.r_du.iter().any(|&v| v != 0.0);
    let mut d = vec![0.0; nu * nc * nu];
    for j in 0..nc {
        let mult = if j + 1 == nc {
            (np - nc + 1) as f64
        } else {
            1.0
        };
        let cols = (j + 1) * nu;
        let su = su_all[j].as_slice();
        add_congruence_upper(h, ld, su, nu, cols, p.r.as_slice(), mult, wm);
        if has_rdu {
            d[..cols * nu].copy_from_slice(&su[..cols * nu]);
            if j > 0 {
                let prev = su_all[j - 1].as_slice();
                for (dv, pv) in d.iter_mut().zip(&prev[..j * nu * nu]) {
                    *dv -= pv;
                }
            }
            add_congruence_upper(h, ld, &d, nu, cols, p.r_du.as_slice(), 1.0, wm);
        }
    }
}
