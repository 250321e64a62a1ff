//! Fast exact Jacobians of the continuous dynamics and of the RK4 step, in f64.
//!
//! - The continuous Jacobian at a point comes from implicit differentiation of the equations of
//!   motion `RNEA(q, v, qdd) + D v - S u = 0` (Carpentier & Mansard):
//!   `dqdd/dq = -M^-1 dRNEA/dq`, `dqdd/dv = -M^-1 (dRNEA/dv + D)`, `dqdd/du = M^-1 S`, with the
//!   RNEA partials at fixed `a = qdd` and the mass matrix `M` from one analytical pass over the f64
//!   kinematics of the point ([`derivatives`](super::derivatives)), and `M^-1` applied through an
//!   `L D L^T` factorisation.
//! - `qdot(q, v)` is bilinear (quaternion kinematics) or linear; its Jacobian is written in closed
//!   form (identity blocks and the quaternion-product matrices).
//! - The RK4 step's tangent is propagated analytically: each stage's tangent is the continuous
//!   Jacobian at the stage point applied to the stage point's tangent, and the quaternion
//!   normalisation is differentiated in closed form. The values are the very f64 operations of
//!   [`discrete_step`](super::discrete_step), so `value` equals the step bit for bit.
//! - The tangent rows leave out the root's translation columns ([`implicit_cols`]): nothing
//!   depends on the root position, so these columns are `[I; 0]` in the step's tangent and zero in
//!   every rate; they are written straight into `A` when the rows are copied out.
//! - The rows are `C` chunks of 4 columns, `C` fixed per model: [`JacobianWork`] holds the
//!   workspace for the model's `C`, allocated once and reused by every call.
//!
//! The result is the derivative of the same function as the dual-number path
//! ([`step_jacobians_dual`](super::step_jacobians_dual)); the tests check that both agree.

use super::algorithms::forward_dynamics_scratch;
use super::build::{Model, RootJoint};
use super::derivatives::RneaDerivWork;
use super::jacobians::StateJacobians;
use super::state::config_rate;
use super::{ModelError, StateWork};
use nalgebra::DMatrix;

/// An RK4 step over `dt` in `substeps` substeps.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Rk4 {
    pub(crate) dt: f64,
    pub(crate) substeps: usize,
}

/// Which `q` entries the RNEA depends on (all but the root's translation).
fn q_dirs(model: &Model) -> std::ops::Range<usize> {
    let start = match model.root {
        RootJoint::Fixed => 0,
        RootJoint::Floating => 3,
        RootJoint::Planar => 2,
    };
    start..model.nq
}

/// The leading columns `(x, u)` the tangent rows leave out: the root's translation coordinates.
/// Nothing depends on them (see [`q_dirs`]), so their columns are `[I; 0]` in the tangent of a
/// stage point and of the step (the translation moves itself only) and zero in every rate `K`.
/// Row column `j` is the column `j + implicit_cols` of `(x, u)`.
#[inline(always)]
fn implicit_cols(model: &Model) -> usize {
    q_dirs(model).start
}

/// A row of a tangent matrix: `4 C` entries (the columns `x, u` padded with zeros), in `C`
/// chunks of 4 so that row combinations stay in vector registers.
type Row<const C: usize> = [[f64; 4]; C];

#[inline(always)]
fn zero_row<const C: usize>() -> Row<C> {
    [[0.0; 4]; C]
}

/// `acc += a x`; with `F`, by fused multiply-adds (the AVX2 + FMA path: the tangent only, never
/// the value of the step, goes through these).
#[inline(always)]
fn axpy<const C: usize, const F: bool>(acc: &mut Row<C>, a: f64, x: &Row<C>) {
    for k in 0..C {
        for l in 0..4 {
            acc[k][l] = if F {
                a.mul_add(x[k][l], acc[k][l])
            } else {
                acc[k][l] + a * x[k][l]
            };
        }
    }
}

/// `x * a`.
#[inline(always)]
fn scaled<const C: usize>(x: &Row<C>, a: f64) -> Row<C> {
    let mut o = *x;
    for k in 0..C {
        for l in 0..4 {
            o[k][l] *= a;
        }
    }
    o
}

/// Workspace of the fast Jacobians for rows of `C` chunks.
struct Work<const C: usize> {
    model_id: u64,
    nb: usize,
    f64w: StateWork<f64>,
    deriv: RneaDerivWork,
    /// M, then its `L D L^T` factors (row-major, unit lower `L` below the diagonal), the pivots
    /// `D` and their reciprocals.
    chol: Vec<f64>,
    d: Vec<f64>,
    dinv: Vec<f64>,
    /// `[dRNEA/dq, dRNEA/dv + D, -S]` of a stage: nv x nz (row-major).
    g: Vec<f64>,
    /// Tangent of the stage point (nx rows), its rate `K`, the running tangent, sum of stages.
    t: Vec<Row<C>>,
    k: Vec<Row<C>>,
    p: Vec<Row<C>>,
    acc: Vec<Row<C>>,
    /// f64 vectors: stage point, stage rates k1..k4, scratch.
    x: Vec<f64>,
    xs: Vec<f64>,
    ks: [Vec<f64>; 4],
    tau: Vec<f64>,
}

impl<const C: usize> Work<C> {
    fn new(model: &Model) -> Self {
        let (nq, nv, nu) = (model.nq, model.nv, model.nu);
        let nx = nq + nv;
        let nz = nx + nu;
        let rows = || vec![zero_row::<C>(); nx];
        Work {
            model_id: model.id,
            nb: model.bodies.len(),
            f64w: StateWork::new(model),
            deriv: RneaDerivWork::new(model),
            chol: vec![0.0; nv * nv],
            d: vec![0.0; nv],
            dinv: vec![0.0; nv],
            g: vec![0.0; nv * nz],
            t: rows(),
            k: rows(),
            p: rows(),
            acc: rows(),
            x: vec![0.0; nx],
            xs: vec![0.0; nx],
            ks: [vec![0.0; nx], vec![0.0; nx], vec![0.0; nx], vec![0.0; nx]],
            tau: vec![0.0; nv],
        }
    }
    fn fits(&self, model: &Model) -> bool {
        self.model_id == model.id
            && self.nb == model.bodies.len()
            && self.x.len() == model.nq + model.nv
            && self.g.len() == model.nv * (model.nq + model.nv + model.nu)
            && self.deriv.fits(model)
    }
}

/// In-place `L D L^T` factorisation (row-major n x n): the strictly lower part of `a` gets the unit
/// lower factor `L`, `d` the pivots and `dinv` their reciprocals (`t`: scratch of n); `false` if
/// not positive definite (a pivot not positive).
#[inline(always)]
fn ldlt(a: &mut [f64], n: usize, d: &mut [f64], dinv: &mut [f64], t: &mut [f64]) -> bool {
    let a = &mut a[..n * n];
    let (d, dinv, t) = (&mut d[..n], &mut dinv[..n], &mut t[..n]);
    for j in 0..n {
        let (head, tail) = a.split_at_mut(j * n + n);
        let rj = &head[j * n..];
        let mut dj = rj[j];
        for p in 0..j {
            t[p] = rj[p] * d[p];
            dj -= rj[p] * t[p];
        }
        if dj.is_nan() || dj <= 0.0 {
            return false;
        }
        let inv = 1.0 / dj;
        d[j] = dj;
        dinv[j] = inv;
        let tj = &t[..j];
        for ri in tail.chunks_exact_mut(n) {
            let mut s = ri[j];
            for (x, y) in ri[..j].iter().zip(tj) {
                s -= x * y;
            }
            ri[j] = s * inv;
        }
    }
    true
}

/// Solves `L D L^T X = B` in place for the rows `B` (n rows), after [`ldlt`].
#[inline(always)]
fn ldlt_solve_rows<const C: usize, const F: bool>(
    l: &[f64],
    dinv: &[f64],
    n: usize,
    b: &mut [Row<C>],
) {
    let (l, dinv, b) = (&l[..n * n], &dinv[..n], &mut b[..n]);
    for i in 1..n {
        let (head, tail) = b.split_at_mut(i);
        let mut x = tail[0];
        for (bp, &lip) in head.iter().zip(&l[i * n..i * n + i]) {
            if lip != 0.0 {
                axpy::<C, F>(&mut x, -lip, bp);
            }
        }
        tail[0] = x;
    }
    for i in (0..n).rev() {
        let (head, tail) = b.split_at_mut(i + 1);
        let mut x = scaled(&head[i], dinv[i]);
        for (bp, &lpi) in tail.iter().zip(l[i..].iter().step_by(n).skip(i + 1)) {
            if lpi != 0.0 {
                axpy::<C, F>(&mut x, -lpi, bp);
            }
        }
        head[i] = x;
    }
}

/// The `q` rows of `K = J(xs) T`: the rate `qdot(q, v)` ([`config_rate`]) is `v` for the joints
/// and a root's position (rows of `T`), and for a floating root's quaternion `1/2 (0, w) * q`,
/// bilinear: `dqdot = 1/2 Omega(w) dq + 1/2 Q(q) dw`. With `t = None`, `T = [I 0]`.
#[inline(always)]
fn q_rows<const C: usize, const F: bool>(
    model: &Model,
    q: &[f64],
    v: &[f64],
    t: Option<&[Row<C>]>,
    kq: &mut [Row<C>],
) {
    let nq = model.nq;
    let c0 = implicit_cols(model);
    let (rq, rv) = (model.root.nq(), model.root.nv());
    let unit = |c: usize| {
        let mut o = zero_row::<C>();
        o[(c - c0) / 4][(c - c0) % 4] = 1.0;
        o
    };
    let trow = |c: usize| match t {
        Some(t) => t[c],
        None => unit(c),
    };
    // joints: qdot = v
    for j in 0..model.nv - rv {
        kq[rq + j] = trow(nq + rv + j);
    }
    match model.root {
        RootJoint::Fixed => {}
        RootJoint::Planar => {
            for j in 0..3 {
                kq[j] = trow(nq + j);
            }
        }
        RootJoint::Floating => {
            for j in 0..3 {
                kq[j] = trow(nq + j);
            }
            let h = 0.5;
            let (ox, oy, oz) = (v[3] * h, v[4] * h, v[5] * h);
            let dq = [
                [0.0, -ox, -oy, -oz],
                [ox, 0.0, -oz, oy],
                [oy, oz, 0.0, -ox],
                [oz, -oy, ox, 0.0],
            ];
            let (qw, qx, qy, qz) = (q[3] * h, q[4] * h, q[5] * h, q[6] * h);
            let dw = [[-qx, -qy, -qz], [qw, qz, -qy], [-qz, qw, qx], [qy, -qx, qw]];
            for r in 0..4 {
                kq[3 + r] = match t {
                    Some(t) => {
                        let mut o = zero_row::<C>();
                        for c in 0..4 {
                            if dq[r][c] != 0.0 {
                                axpy::<C, F>(&mut o, dq[r][c], &t[3 + c]);
                            }
                        }
                        for c in 0..3 {
                            axpy::<C, F>(&mut o, dw[r][c], &t[nq + 3 + c]);
                        }
                        o
                    }
                    None => {
                        let mut o = zero_row::<C>();
                        for c in 0..4 {
                            o[(3 + c - c0) / 4][(3 + c - c0) % 4] = dq[r][c];
                        }
                        for c in 0..3 {
                            o[(nq + 3 + c - c0) / 4][(nq + 3 + c - c0) % 4] = dw[r][c];
                        }
                        o
                    }
                };
            }
        }
    }
}

/// Where the tangent `T` of a stage point is: `[I 0]`, `w.t` or `w.p`.
#[derive(Clone, Copy, PartialEq)]
enum TSrc {
    Identity,
    T,
    P,
}

/// At the stage point `w.xs` with `qdd = w.ks[stage][nq..]` (already computed by the f64 forward
/// dynamics, which left the kinematics of the point in `w.f64w.data`): writes
/// `K = J(xs) [T; E_u]` (nx rows) to `w.k`, where `T` is the tangent of the point (`src`; with
/// `T = [I 0]`, `K` is the Jacobian `[A B]` itself).
#[inline(always)]
fn stage_tangent<const C: usize, const F: bool>(
    model: &Model,
    w: &mut Work<C>,
    stage: usize,
    src: TSrc,
) -> Result<(), ModelError> {
    let (nq, nv) = (model.nq, model.nv);
    let nx = nq + nv;
    let nz = nx + model.nu;
    // dRNEA/dq, dRNEA/dv at fixed a = qdd and M(q): one analytical pass over the f64 kinematics
    // of the point (left in data by the forward dynamics)
    let qdd = &w.ks[stage][nq..];
    let (q, v) = w.xs.split_at(nq);
    w.deriv.compute(
        model,
        &w.f64w.data,
        q,
        v,
        qdd,
        &mut w.g,
        nz,
        nq,
        &mut w.chol,
        None,
    );
    if !ldlt(&mut w.chol, nv, &mut w.d, &mut w.dinv, &mut w.tau) {
        return Err(ModelError::Singular(
            "the mass matrix is not positive definite".into(),
        ));
    }
    // G_x = [dRNEA/dq, dRNEA/dv + D] (nv x nx, stride nz); G_u = -S is applied below
    for r in 0..nv {
        w.g[r * nz + nq + r] += model.damping[r];
    }
    let t: Option<&[Row<C>]> = match src {
        TSrc::Identity => None,
        TSrc::T => Some(&w.t),
        TSrc::P => Some(&w.p),
    };
    let (kq, kv) = w.k.split_at_mut(nq);
    q_rows::<C, F>(model, q, v, t, kq);
    // v rows: -M^-1 (G_x T + G_u E_u) (the accumulator is only indexed by constants, so that it
    // stays in registers); G_x has zero columns on the implicit ones
    let c0 = implicit_cols(model);
    for r in 0..nv {
        let grow = &w.g[r * nz..r * nz + nx];
        let mut o = zero_row::<C>();
        match t {
            Some(t) => {
                for (&a, tc) in grow[c0..].iter().zip(&t[c0..nx]) {
                    if a != 0.0 {
                        axpy::<C, F>(&mut o, -a, tc);
                    }
                }
            }
            None => {
                for c in c0..nx {
                    o[(c - c0) / 4][(c - c0) % 4] = -grow[c];
                }
            }
        }
        kv[r] = o;
    }
    // -G_u E_u = S: +1 on the actuated rows, input columns
    for (k, &j) in model.actuated_v.iter().enumerate() {
        let c = nx + k - c0;
        kv[j][c / 4][c % 4] += 1.0;
    }
    ldlt_solve_rows::<C, F>(&w.chol, &w.dinv, nv, kv);
    Ok(())
}

fn normalize_quaternion_tangent<const C: usize, const F: bool>(
    model: &Model,
    x: &mut [f64],
    p: &mut [Row<C>],
) {
    if model.root != RootJoint::Floating {
        return;
    }
    let n = (x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6]).sqrt();
    let qn = [x[3] / n, x[4] / n, x[5] / n, x[6] / n];
    // d(q/|q|) = (dq - qn (qn . dq)) / |q|
    let mut s = zero_row::<C>();
    for k in 0..4 {
        axpy::<C, F>(&mut s, qn[k], &p[3 + k]);
    }
    for k in 0..4 {
        let mut d = p[3 + k];
        axpy::<C, F>(&mut d, -qn[k], &s);
        p[3 + k] = scaled(&d, 1.0 / n);
    }
    for qi in &mut x[3..7] {
        *qi /= n;
    }
}

fn f_point<const C: usize>(
    model: &Model,
    w: &mut Work<C>,
    u: &[f64],
    stage: usize,
) -> Result<(), ModelError> {
    let nq = model.nq;
    let (q, v) = w.xs.split_at(nq);
    let k = &mut w.ks[stage];
    let (qd, vd) = k.split_at_mut(nq);
    config_rate(model, q, v, qd);
    forward_dynamics_scratch(model, &mut w.f64w.data, q, v, u, &mut w.tau, vd)
}

/// Writes the rows into `a` (the `x` columns) and `b` (the `u` columns), the implicit columns
/// ([`implicit_cols`]) being `[I; 0]` (`ident`) or zero.
#[inline(always)]
fn rows_to_ab<const C: usize>(
    model: &Model,
    rows: &[Row<C>],
    ident: bool,
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) {
    let c0 = implicit_cols(model);
    let nr = a.nrows();
    let nx = a.ncols();
    let nu = b.ncols();
    let (oa, ob) = (a.as_mut_slice(), b.as_mut_slice());
    for c in 0..c0 {
        oa[c * nr..(c + 1) * nr].fill(0.0);
        if ident {
            oa[c * nr + c] = 1.0;
        }
    }
    for (r, row) in rows.iter().enumerate().take(nr) {
        let flat = row.as_flattened();
        for (c, &x) in flat[..nx - c0].iter().enumerate() {
            oa[(c0 + c) * nr + r] = x;
        }
        for (c, &x) in flat[nx - c0..nx - c0 + nu].iter().enumerate() {
            ob[c * nr + r] = x;
        }
    }
}

/// `[A B]` (nx x nz) and `f(x, u)` of the continuous dynamics.
#[inline(always)]
fn continuous_impl<const C: usize, const F: bool>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    out: &mut StateJacobians,
) -> Result<(), ModelError> {
    w.xs.copy_from_slice(x);
    f_point(model, w, u, 0)?;
    stage_tangent::<C, F>(model, w, 0, TSrc::Identity)?;
    out.value.as_mut_slice().copy_from_slice(&w.ks[0]);
    rows_to_ab(model, &w.k, false, &mut out.a, &mut out.b);
    Ok(())
}

/// The RK4 step over `dt` in `substeps` substeps, its value and `[A B]`.
///
/// The tangent `P` of the step starts at `[I 0]`; stage `s` has the tangent `T_s = P + c_s K_{s-1}`
/// and the rate `K_s = J(x_s) T_s`, and `P += h/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`, then the quaternion
/// normalisation's derivative.
#[inline(always)]
fn rk4_impl<const C: usize, const F: bool>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    step: Rk4,
    out: &mut StateJacobians,
) -> Result<(), ModelError> {
    let nx = model.nq + model.nv;
    let c0 = implicit_cols(model);
    let h = step.dt / step.substeps as f64;
    w.x.copy_from_slice(x);
    for i in 0..nx {
        let mut o = zero_row::<C>();
        if i >= c0 {
            o[(i - c0) / 4][(i - c0) % 4] = 1.0;
        }
        w.p[i] = o;
    }
    let coef = [0.5 * h, 0.5 * h, h];
    for s in 0..step.substeps {
        for stage in 0..4 {
            if stage == 0 {
                w.xs.copy_from_slice(&w.x);
            } else {
                let c = coef[stage - 1];
                for i in 0..nx {
                    w.xs[i] = w.x[i] + w.ks[stage - 1][i] * c;
                }
            }
            f_point(model, w, u, stage)?;
            let src = match (s, stage) {
                (0, 0) => TSrc::Identity,
                (_, 0) => TSrc::P,
                _ => TSrc::T,
            };
            stage_tangent::<C, F>(model, w, stage, src)?;
            // the sum of the stages and the next stage's tangent, in one pass over K
            let wgt = if stage == 1 || stage == 2 { 2.0 } else { 1.0 };
            let next = if stage < 3 { coef[stage] } else { 0.0 };
            let rows = w.k[..nx].iter().zip(&mut w.acc[..nx]);
            for ((k, acc), (p, t)) in rows.zip(w.p[..nx].iter().zip(&mut w.t[..nx])) {
                if stage == 0 {
                    *acc = *k;
                } else {
                    axpy::<C, F>(acc, wgt, k);
                }
                if stage < 3 {
                    let mut x = *p;
                    axpy::<C, F>(&mut x, next, k);
                    *t = x;
                }
            }
        }
        let [k1, k2, k3, k4] = &w.ks;
        for i in 0..nx {
            w.x[i] += (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * (h / 6.0);
        }
        for (p, a) in w.p.iter_mut().zip(&w.acc) {
            axpy::<C, F>(p, h / 6.0, a);
        }
        normalize_quaternion_tangent::<C, F>(model, &mut w.x, &mut w.p);
    }
    out.value.as_mut_slice().copy_from_slice(&w.x);
    rows_to_ab(model, &w.p, true, &mut out.a, &mut out.b);
    Ok(())
}

fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn continuous_n<const C: usize>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    out: &mut StateJacobians,
) -> Result<(), ModelError> {
    if !w.fits(model) {
        return Err(ModelError::DataMismatch);
    }
    #[cfg(target_arch = "x86_64")]
    if avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        return unsafe { continuous_avx2::<C>(model, w, x, u, out) };
    }
    continuous_impl::<C, false>(model, w, x, u, out)
}

fn rk4_n<const C: usize>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    step: Rk4,
    out: &mut StateJacobians,
) -> Result<(), ModelError> {
    if !w.fits(model) {
        return Err(ModelError::DataMismatch);
    }
    #[cfg(target_arch = "x86_64")]
    if avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        return unsafe { rk4_avx2::<C>(model, w, x, u, step, out) };
    }
    rk4_impl::<C, false>(model, w, x, u, step, out)
}

/// [`continuous_impl`] compiled for AVX2 + FMA: the value's operations are the same in the same
/// order (no contraction into fused multiply-adds: identical results); the tangent rows use
/// 4-wide vectors and fused multiply-adds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn continuous_avx2<const C: usize>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    out: &mut StateJacobians,
) -> Result<(), ModelError> {
    continuous_impl::<C, true>(model, w, x, u, out)
}

/// [`rk4_impl`] compiled for AVX2 + FMA (the value identical, as [`continuous_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rk4_avx2<const C: usize>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    step: Rk4,
    out: &mut StateJacobians,
) -> Result<(), ModelError> {
    rk4_impl::<C, true>(model, w, x, u, step, out)
}

/// The workspace of the fast Jacobians for one model: the tangent rows have `C` chunks of 4
/// columns, `C` the smallest of 1-6, 8, 12, 16 covering the model's columns `(x, u)` besides the
/// root's translation. Beyond 64 columns there is no fast path (the callers use dual numbers).
///
/// Build it once per model ([`JacobianWork::new`]) and pass it to every call of
/// [`continuous_jacobians`](super::continuous_jacobians) and
/// [`step_jacobians`](super::step_jacobians); a workspace of another model is refused
/// ([`ModelError::DataMismatch`]).
pub struct JacobianWork(Slot);

/// The enum of workspaces, one variant per chunk count, and its constructor.
macro_rules! slot_enum {
    ($($v:ident => $c:literal),*) => {
        /// A [`Work`] of the model's chunk count.
        enum Slot {
            $($v(Work<$c>),)*
            /// Too many columns for the fast path.
            None,
        }

        impl Slot {
            fn new(model: &Model) -> Slot {
                let cols = model.nq + model.nv + model.nu - implicit_cols(model);
                $(if cols <= 4 * $c {
                    return Slot::$v(Work::new(model));
                })*
                Slot::None
            }
        }
    };
}

slot_enum!(C1 => 1, C2 => 2, C3 => 3, C4 => 4, C5 => 5, C6 => 6, C8 => 8, C12 => 12, C16 => 16);

/// Calls `$f::<C>(model, w, args)` with the workspace `w` of the slot's `C`; `None` without a
/// fast path.
macro_rules! dispatch {
    ($work:expr, $model:expr, $f:ident ( $($arg:expr),* )) => {
        match &mut $work.0 {
            Slot::C1(w) => Some($f::<1>($model, w, $($arg),*)),
            Slot::C2(w) => Some($f::<2>($model, w, $($arg),*)),
            Slot::C3(w) => Some($f::<3>($model, w, $($arg),*)),
            Slot::C4(w) => Some($f::<4>($model, w, $($arg),*)),
            Slot::C5(w) => Some($f::<5>($model, w, $($arg),*)),
            Slot::C6(w) => Some($f::<6>($model, w, $($arg),*)),
            Slot::C8(w) => Some($f::<8>($model, w, $($arg),*)),
            Slot::C12(w) => Some($f::<12>($model, w, $($arg),*)),
            Slot::C16(w) => Some($f::<16>($model, w, $($arg),*)),
            Slot::None => None,
        }
    };
}

impl JacobianWork {
    /// The workspace for `model`.
    pub fn new(model: &Model) -> Self {
        JacobianWork(Slot::new(model))
    }
}

impl std::fmt::Debug for JacobianWork {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("JacobianWork")
    }
}

/// Fast continuous Jacobian into `out`; `None` without a fast path for the model.
pub(crate) fn fast_continuous(
    model: &Model,
    work: &mut JacobianWork,
    x: &[f64],
    u: &[f64],
    out: &mut StateJacobians,
) -> Option<Result<(), ModelError>> {
    dispatch!(work, model, continuous_n(x, u, out))
}

/// Fast RK4 step Jacobian into `out`; `None` without a fast path for the model.
pub(crate) fn fast_rk4(
    model: &Model,
    work: &mut JacobianWork,
    x: &[f64],
    u: &[f64],
    step: Rk4,
    out: &mut StateJacobians,
) -> Option<Result<(), ModelError>> {
    dispatch!(work, model, rk4_n(x, u, step, out))
}
