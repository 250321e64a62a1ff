//! The condensed form of a horizon problem: states eliminated through the move responses
//! (optionally prestabilised by a feedback `K`), a dense QP in the moves and the slacks.

use super::kernels::{gemv_cm, gemv_t_cm, move_hessian};
use super::problem::{DiscreteModel, MpcInput, MpcProblem, StageModels};
use crate::solve::dense_qp::DenseQp;
use nalgebra::{DMatrix, DVector};

/// A row of the condensed QPs (`G` row fixed, bounds refreshed per solve).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Row {
    /// `u_min <= U_j[i] <= u_max`.
    U(usize, usize),
    /// `du_min <= U_j[i] - U_{j-1}[i] <= du_max`.
    Du(usize, usize),
    /// `Cs x_k - eps <= hi` for soft row `s` (`k` in 1..=Np).
    SoftHi(usize, usize),
    /// `Cs x_k + eps >= lo`.
    SoftLo(usize, usize),
    /// `eps >= 0` (column).
    Slack(usize),
}

/// The condensed maps `x_k = Sx_k v + fx_k`, `U_j = Su_j v + fu_j` and the fixed parts of the
/// dense QP, for one model and terminal weight; `fx`, `fu` hold the free response of the last
/// refresh. The buffers (sized by the problem, which does not change) are reused by the next
/// build after a model change.
#[derive(Debug, Clone)]
pub(crate) struct Condensed {
    /// Feedback of the change of variables (zero for [`Formulation::Condensed`]).
    pub(crate) k: DMatrix<f64>,
    /// `Sx_k`, k = 0..=Np (nx x nv).
    pub(crate) sx: Vec<DMatrix<f64>>,
    /// `Su_j`, j = 0..Nc (nu x nv).
    pub(crate) su: Vec<DMatrix<f64>>,
    pub(crate) rows: Vec<Row>,
    /// `H` and `G` fixed; `c`, `lo`, `hi` refreshed per solve.
    pub(crate) qp: DenseQp,
    /// Free response `fx_k`, k = 0..=Np.
    pub(crate) fx: Vec<DVector<f64>>,
    /// Free input `fu_j`, j = 0..Nc.
    pub(crate) fu: Vec<DVector<f64>>,
}

/// The gain `K` of [`Formulation::Prestabilised`] (rules in [`LinearMpc`]'s doc).
pub(crate) fn prestabilising_gain(
    p: &MpcProblem,
    m: &DiscreteModel,
    weight_x: &DMatrix<f64>,
) -> DMatrix<f64> {
    let (nx, nu) = (p.nx(), p.nu());
    let spd = |r: &DMatrix<f64>| r.clone().cholesky().is_some();
    let rk = if spd(&p.r) {
        p.r.clone()
    } else if spd(&(&p.r + &p.r_du)) {
        &p.r + &p.r_du
    } else {
        &p.r + &p.r_du + DMatrix::identity(nu, nu) * 1e-9
    };
    let gain = |pm: &DMatrix<f64>| {
        let btp = m.b.transpose() * pm;
        (&rk + &btp * &m.b)
            .cholesky()
            .map(|c| c.solve(&(btp * &m.a)))
    };
    // Contractive enough: |(A - B K)^64| small (a cheap stand-in for the spectral radius).
    let stable = |k: &DMatrix<f64>| {
        let mut pw = &m.a - &m.b * k;
        for _ in 0..6 {
            pw = &pw * &pw;
        }
        let n = pw.norm();
        n.is_finite() && n < 1e2
    };
    if let Some(k) = p.terminal.as_ref().and_then(gain) {
        if stable(&k) {
            return k;
        }
    }
    let q = weight_x + DMatrix::identity(nx, nx) * 1e-9;
    match crate::solve::riccati::dare(&m.a, &m.b, &q, &rk)
        .ok()
        .and_then(|pm| gain(&pm))
    {
        Some(k) if stable(&k) => k,
        _ => DMatrix::zeros(nu, nx),
    }
}

impl Condensed {
    /// Zero buffers for `p`, its rows, and the parts of `H` and `G` no model changes (the slack
    /// columns).
    pub(crate) fn new(p: &MpcProblem) -> Self {
        let (nx, nu, ns, np, nc) = (p.nx(), p.nu(), p.ns(), p.np, p.nc);
        let nv = nc * nu;
        let n = nv + np * ns;
        let mut rows = Vec::new();
        let finite = |a: f64, b: f64| a.is_finite() || b.is_finite();
        for j in 0..nc {
            for i in 0..nu {
                if finite(p.u_min[i], p.u_max[i]) {
                    rows.push(Row::U(j, i));
                }
            }
            for i in 0..nu {
                if finite(p.du_min[i], p.du_max[i]) {
                    rows.push(Row::Du(j, i));
                }
            }
        }
        for t in 1..=np {
            for s in 0..ns {
                if p.soft_hi[s].is_finite() {
                    rows.push(Row::SoftHi(t, s));
                }
                if p.soft_lo[s].is_finite() {
                    rows.push(Row::SoftLo(t, s));
                }
            }
        }
        rows.extend((0..np * ns).map(Row::Slack));
        let mut qp = DenseQp::zeros(n, rows.len());
        for e in nv..n {
            qp.h[(e, e)] = 2.0 * p.slack_l2;
        }
        for (r, row) in rows.iter().enumerate() {
            match *row {
                Row::SoftHi(t, s) => qp.g[(r, nv + (t - 1) * ns + s)] = -1.0,
                Row::SoftLo(t, s) => qp.g[(r, nv + (t - 1) * ns + s)] = 1.0,
                Row::Slack(e) => {
                    qp.g[(r, nv + e)] = 1.0;
                    qp.lo[r] = 0.0;
                }
                Row::U(..) | Row::Du(..) => {}
            }
        }
        Condensed {
            k: DMatrix::zeros(nu, nx),
            sx: vec![DMatrix::zeros(nx, nv); np + 1],
            su: vec![DMatrix::zeros(nu, nv); nc],
            rows,
            qp,
            fx: vec![DVector::zeros(nx); np + 1],
            fu: vec![DVector::zeros(nu); nc],
        }
    }
}

/// Builds the maps and the model-dependent matrices of the condensed QP (see [`Condensed`]) into
/// `c` (buffers of [`Condensed::new`] for the same problem): decision variables `v` (`Nc nu`),
/// then the slacks (`Np ns`). One model and no weight schedule take the Toeplitz path below;
/// per-stage models or a schedule the time-varying recursion of
/// [`super::time_varying::build_condensed_tv`] (same QP; `K` from the first stage's model).
pub(crate) fn build_condensed(
    c: &mut Condensed,
    p: &MpcProblem,
    models: &StageModels,
    weight_x: &DMatrix<f64>,
    prestabilised: bool,
) {
    match models {
        StageModels::Constant(m) if !p.has_schedule() => {
            build_invariant(c, p, m, weight_x, prestabilised)
        }
        _ => super::time_varying::build_condensed_tv(c, p, models, weight_x, prestabilised),
    }
    fill_rows(c, p);
}

/// The condensing of one time-invariant model without a weight schedule.
///
/// With `U_t = -K x_t + v_t` (`t < Nc`) on a time-invariant model the move responses are
/// Toeplitz: column block `s` of `Sx_t` is `W_x(t-1-s)` (`t <= Nc`) and that of `Su_t` is
/// `W_u(t-s)`, with `[W_x(k); W_u(k)] = F^k [B; I]`, `F = [[A - BK, 0], [-K, 0]]` (the
/// transition of `[x; U_prev]` under the moves); held moves after `Nc` give
/// `Sx_{t+1} = A Sx_t + B Su_{Nc-1}`. The Hessian comes from [`move_hessian`].
fn build_invariant(
    c: &mut Condensed,
    p: &MpcProblem,
    m: &DiscreteModel,
    weight_x: &DMatrix<f64>,
    prestabilised: bool,
) {
    let (nx, nu, np, nc) = (p.nx(), p.nu(), p.np, p.nc);
    let nv = nc * nu;
    c.k = if prestabilised {
        prestabilising_gain(p, m, weight_x)
    } else {
        DMatrix::zeros(nu, nx)
    };
    let acl = &m.a - &m.b * &c.k;
    // W_x(k), W_u(k), k = 0..Nc, as column blocks k.
    let mut wx = DMatrix::<f64>::zeros(nx, nv);
    let mut wu = DMatrix::<f64>::zeros(nu, nv);
    wx.columns_mut(0, nu).copy_from(&m.b);
    wu.columns_mut(0, nu).fill_with_identity();
    {
        let (wxs, wus) = (wx.as_mut_slice(), wu.as_mut_slice());
        for k in 1..nc {
            for j in 0..nu {
                // Column k nu + j from column (k - 1) nu + j.
                let (done, rest) = wxs.split_at_mut((k * nu + j) * nx);
                let prev = &done[((k - 1) * nu + j) * nx..((k - 1) * nu + j + 1) * nx];
                gemv_cm(&mut rest[..nx], acl.as_slice(), prev, false);
                let ucol = &mut wus[(k * nu + j) * nu..(k * nu + j + 1) * nu];
                gemv_cm(ucol, c.k.as_slice(), prev, false);
                ucol.iter_mut().for_each(|v| *v = -*v);
            }
        }
    }
    // Column-major storage: column block s of an r-row matrix is the slice [s r nu, (s + 1) r nu).
    let (bx, bu) = (nx * nu, nu * nu);
    let (wxs, wus) = (wx.as_slice(), wu.as_slice());
    c.sx[0].fill(0.0);
    for t in 1..=np.min(nc) {
        let d = c.sx[t].as_mut_slice();
        for s in 0..t {
            let k = t - 1 - s;
            d[s * bx..(s + 1) * bx].copy_from_slice(&wxs[k * bx..(k + 1) * bx]);
        }
        d[t * bx..].fill(0.0);
    }
    for (t, sut) in c.su.iter_mut().enumerate() {
        let d = sut.as_mut_slice();
        for s in 0..=t {
            let k = t - s;
            d[s * bu..(s + 1) * bu].copy_from_slice(&wus[k * bu..(k + 1) * bu]);
        }
        d[(t + 1) * bu..].fill(0.0);
    }
    for t in nc..np {
        let (head, tail) = c.sx.split_at_mut(t + 1);
        tail[0].gemm(1.0, &m.a, &head[t], 0.0);
        tail[0].gemm(1.0, &m.b, &c.su[nc - 1], 1.0);
    }
    move_hessian(p, m, &c.k, &acl, weight_x, &wx, &wu, &mut c.qp.h);
}

/// The constraint rows of the moves from the maps `c.sx`, `c.su` (the slack columns were set by
/// [`Condensed::new`]).
pub(crate) fn fill_rows(c: &mut Condensed, p: &MpcProblem) {
    let (nx, nu, nv) = (p.nx(), p.nu(), p.nc * p.nu());
    let (sx, su) = (&c.sx, &c.su);
    let mrows = c.rows.len();
    let g = c.qp.g.as_mut_slice();
    for (r, row) in c.rows.iter().enumerate() {
        match *row {
            Row::U(j, i) => {
                let sj = su[j].as_slice();
                for col in 0..nv {
                    g[col * mrows + r] = sj[col * nu + i];
                }
            }
            Row::Du(j, i) => {
                let sj = su[j].as_slice();
                for col in 0..nv {
                    g[col * mrows + r] = sj[col * nu + i];
                }
                if j > 0 {
                    let sp = su[j - 1].as_slice();
                    for col in 0..nv {
                        g[col * mrows + r] -= sp[col * nu + i];
                    }
                }
            }
            Row::SoftHi(t, s) | Row::SoftLo(t, s) => {
                // Row s of Cs Sx_t.
                let st = sx[t].as_slice();
                for col in 0..nv {
                    let mut v = 0.0;
                    for l in 0..nx {
                        v += p.soft_c[(s, l)] * st[col * nx + l];
                    }
                    g[col * mrows + r] = v;
                }
            }
            Row::Slack(_) => {}
        }
    }
}

/// Free response `fx_k` (k = 0..=Np), `fu_j` (j < Nc) of the input into `c.fx`, `c.fu`, and
/// the linear term and row bounds of the condensed QP from them.
pub(crate) fn refresh_condensed(
    c: &mut Condensed,
    p: &MpcProblem,
    models: &StageModels,
    cqt: &DMatrix<f64>,
    inp: &MpcInput,
) {
    let (nx, nu, nz, ns, np, nc) = (p.nx(), p.nu(), p.nz(), p.ns(), p.np, p.nc);
    let nv = nc * nu;
    let Condensed {
        k,
        sx,
        su,
        rows,
        qp,
        fx,
        fu,
    } = c;
    let ks = k.as_slice();
    let sub = |out: &mut [f64], x: &[f64], y: &[f64]| {
        for (o, (xv, yv)) in out.iter_mut().zip(x.iter().zip(y)) {
            *o = xv - yv;
        }
    };
    let mut dx = vec![0.0; nx];
    let mut du = vec![0.0; nu];
    fx[0].copy_from(&inp.x0);
    for t in 0..np {
        if t < nc {
            // fu_t = u_T - K (fx_t - x_T).
            sub(&mut dx, fx[t].as_slice(), inp.x_target.as_slice());
            gemv_cm(&mut du, ks, &dx, false);
            sub(fu[t].as_mut_slice(), inp.u_target.as_slice(), &du);
        }
        let m = models.at(t);
        let (a, b, e) = (m.a.as_slice(), m.b.as_slice(), m.e.as_slice());
        let (head, tail) = fx.split_at_mut(t + 1);
        let next = tail[0].as_mut_slice();
        gemv_cm(next, a, head[t].as_slice(), false);
        gemv_cm(next, b, fu[t.min(nc - 1)].as_slice(), true);
        for (nv, ev) in next.iter_mut().zip(e) {
            *nv += ev;
        }
    }
    // Linear term (factor 2).
    let g = qp.c.as_mut_slice();
    g[..nv].fill(0.0);
    let mut grad = vec![0.0; nx];
    let mut z = vec![0.0; nz];
    for (t, f) in fx.iter().enumerate().skip(1) {
        match (&p.terminal, t == np) {
            (Some(pt), true) => {
                sub(&mut dx, f.as_slice(), inp.x_target.as_slice());
                gemv_cm(&mut grad, pt.as_slice(), &dx, false);
            }
            _ => {
                gemv_cm(&mut z, p.cz.as_slice(), f.as_slice(), false);
                for (zv, (o, r)) in z
                    .iter_mut()
                    .zip(inp.z_off.iter().zip(inp.z_ref[t - 1].iter()))
                {
                    *zv = *zv + o - r;
                }
                gemv_cm(&mut grad, cqt.as_slice(), &z, false);
            }
        }
        // Sx_t is zero beyond its first min(t, Nc) blocks.
        let cols = t.min(nc) * nu;
        gemv_t_cm(&mut g[..cols], sx[t].as_slice(), &grad, p.stage_scale(t));
    }
    let has_rdu = p.r_du.iter().any(|&v| v != 0.0);
    let mut w = vec![0.0; nu];
    for j in 0..nc {
        let mult = if j + 1 == nc {
            (np - nc + 1) as f64
        } else {
            1.0
        };
        let cols = (j + 1) * nu;
        sub(&mut du, fu[j].as_slice(), inp.u_goal(j, nc, np).as_slice());
        gemv_cm(&mut w, p.r.as_slice(), &du, false);
        gemv_t_cm(&mut g[..cols], su[j].as_slice(), &w, mult);
        if has_rdu {
            let prev = if j == 0 { &inp.u_prev } else { &fu[j - 1] };
            sub(&mut du, fu[j].as_slice(), prev.as_slice());
            gemv_cm(&mut w, p.r_du.as_slice(), &du, false);
            gemv_t_cm(&mut g[..cols], su[j].as_slice(), &w, 1.0);
            if j > 0 {
                gemv_t_cm(&mut g[..j * nu], su[j - 1].as_slice(), &w, -1.0);
            }
        }
    }
    g[..nv].iter_mut().for_each(|v| *v *= 2.0);
    for v in &mut g[nv..nv + np * ns] {
        *v = p.slack_l1;
    }
    let sval: Vec<DVector<f64>> = if ns > 0 {
        fx.iter().map(|x| &p.soft_c * x + &inp.soft_off).collect()
    } else {
        Vec::new()
    };
    for (r, row) in rows.iter().enumerate() {
        let (lo, hi) = match *row {
            Row::U(j, i) => (p.u_min[i] - fu[j][i], p.u_max[i] - fu[j][i]),
            Row::Du(j, i) => {
                let d = fu[j][i] - if j == 0 { inp.u_prev[i] } else { fu[j - 1][i] };
                (p.du_min[i] - d, p.du_max[i] - d)
            }
            Row::SoftHi(t, s) => (f64::NEG_INFINITY, p.soft_hi[s] - sval[t][s]),
            Row::SoftLo(t, s) => (p.soft_lo[s] - sval[t][s], f64::INFINITY),
            Row::Slack(_) => (0.0, f64::INFINITY),
        };
        qp.lo[r] = lo;
        qp.hi[r] = hi;
    }
}
