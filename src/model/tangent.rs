//! Fast exact Jacobians of the continuous dynamics and of the RK4 step.
//!
//! Design (issue 3, "RK4 step with exact A, B <= 20 us"):
//! - The continuous Jacobian at a point comes from implicit differentiation of the equations of
//!   motion `RNEA(q, v, qdd) + D v - S u = 0` (Carpentier-Mansard):
//!   `dqdd/dq = -M^-1 dRNEA/dq`, `dqdd/dv = -M^-1 (dRNEA/dv + D)`, `dqdd/du = M^-1 S`, with `M`
//!   from CRBA (f64, Cholesky) and the RNEA partials at fixed `a = qdd` from ONE forward-mode pass of
//!   a dedicated RNEA over [`DualN`] (a dual number with an inline `[f64; N]` tangent, no `Option`,
//!   no heap), seeding every `q` and `v` direction at once. Model constants (placements, axes,
//!   inertias, gravity) stay `f64`, so most products are `f64 x dual` (N + 1 multiplications).
//!   The root's translation coordinates are not seeded: the dynamics is expressed in body frames and
//!   the world's acceleration `(0, -g)` has no angular part, so RNEA does not depend on them
//!   (structurally zero columns, as in the generic path).
//! - `qdot(q, v)` is bilinear (quaternion kinematics) or linear; its Jacobian is written in closed
//!   form (identity blocks and the quaternion-product matrices).
//! - The RK4 step's tangent is propagated analytically: each stage's tangent is the continuous
//!   Jacobian at the stage point applied to the stage point's tangent, and the quaternion
//!   normalisation is differentiated in closed form. The values are the very f64 operations of
//!   [`discrete_step`](super::discrete_step), so `value` equals the step bit for bit.
//!
//! The result is the derivative of the same function as the dual-number path
//! ([`step_jacobians_dual`](super::step_jacobians_dual)); tests check both agree to 1e-9.

use super::algorithms::forward_dynamics_scratch;
use super::build::{BodyJoint, Model, RootJoint};
use super::derivatives::{RneaDerivWork, RneaPartials};
use super::state::config_rate;
use super::{check_len, ModelError, StateWork};
use nalgebra::{DMatrix, DVector};
use std::cell::RefCell;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A forward-mode dual number with `N` directions stored inline: `re + sum_k eps[k] e_k`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualN<const N: usize> {
    /// Value.
    pub re: f64,
    /// Directional derivatives.
    pub eps: [f64; N],
}

impl<const N: usize> DualN<N> {
    /// A constant.
    #[inline(always)]
    pub fn cst(re: f64) -> Self {
        DualN { re, eps: [0.0; N] }
    }
    /// The variable `re` seeded along direction `k` (`k >= N`: a constant).
    #[inline]
    pub fn var(re: f64, k: usize) -> Self {
        let mut d = Self::cst(re);
        if k < N {
            d.eps[k] = 1.0;
        }
        d
    }
}

impl<const N: usize> Add for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut eps = self.eps;
        for k in 0..N {
            eps[k] += o.eps[k];
        }
        DualN {
            re: self.re + o.re,
            eps,
        }
    }
}

impl<const N: usize> Sub for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let mut eps = self.eps;
        for k in 0..N {
            eps[k] -= o.eps[k];
        }
        DualN {
            re: self.re - o.re,
            eps,
        }
    }
}

impl<const N: usize> Mul for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut eps = [0.0; N];
        for k in 0..N {
            eps[k] = self.eps[k] * o.re + self.re * o.eps[k];
        }
        DualN {
            re: self.re * o.re,
            eps,
        }
    }
}

impl<const N: usize> Mul<f64> for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        let mut eps = self.eps;
        for k in 0..N {
            eps[k] *= o;
        }
        DualN {
            re: self.re * o,
            eps,
        }
    }
}

impl<const N: usize> Add<f64> for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        DualN {
            re: self.re + o,
            eps: self.eps,
        }
    }
}

impl<const N: usize> Div for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.re;
        let re = self.re * inv;
        let mut eps = [0.0; N];
        for k in 0..N {
            eps[k] = (self.eps[k] - re * o.eps[k]) * inv;
        }
        DualN { re, eps }
    }
}

impl<const N: usize> Neg for DualN<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut eps = self.eps;
        for k in 0..N {
            eps[k] = -eps[k];
        }
        DualN { re: -self.re, eps }
    }
}

/// The number type the tangent kernel runs on (`f64` for checks, [`DualN`] for derivatives).
pub(crate) trait Tn:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Mul<f64, Output = Self>
    + Add<f64, Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn c(x: f64) -> Self;
    fn sin_cos(self) -> (Self, Self);
    /// The value.
    fn val(&self) -> f64;
    /// Adds `d` to the derivative along direction `k` (no-op for `f64`).
    fn add_eps(&mut self, k: usize, d: f64);
}

impl Tn for f64 {
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sin_cos(self) -> (f64, f64) {
        f64::sin_cos(self)
    }
    #[inline(always)]
    fn val(&self) -> f64 {
        *self
    }
    #[inline(always)]
    fn add_eps(&mut self, _k: usize, _d: f64) {}
}

impl<const N: usize> Tn for DualN<N> {
    #[inline(always)]
    fn c(x: f64) -> Self {
        DualN::cst(x)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (
            DualN {
                re: s,
                eps: (self * c).eps,
            },
            DualN {
                re: c,
                eps: (self * -s).eps,
            },
        )
    }
    #[inline(always)]
    fn val(&self) -> f64 {
        self.re
    }
    #[inline(always)]
    fn add_eps(&mut self, k: usize, d: f64) {
        if k < N {
            self.eps[k] += d;
        }
    }
}

type V3<T> = [T; 3];
/// Row-major 3x3.
type M3<T> = [[T; 3]; 3];

#[inline(always)]
fn add3<T: Tn>(a: &V3<T>, b: &V3<T>) -> V3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
fn sub3<T: Tn>(a: &V3<T>, b: &V3<T>) -> V3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
fn cross<T: Tn>(a: &V3<T>, b: &V3<T>) -> V3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// `a x b` with a constant `a`.
#[inline(always)]
fn ccross<T: Tn>(a: &V3<f64>, b: &V3<T>) -> V3<T> {
    [
        b[2] * a[1] - b[1] * a[2],
        b[0] * a[2] - b[2] * a[0],
        b[1] * a[0] - b[0] * a[1],
    ]
}
#[inline(always)]
fn dot<T: Tn>(a: &V3<T>, b: &V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
fn cdot<T: Tn>(a: &V3<f64>, b: &V3<T>) -> T {
    b[0] * a[0] + b[1] * a[1] + b[2] * a[2]
}
/// `m v`.
#[inline(always)]
fn mv<T: Tn>(m: &M3<T>, v: &V3<T>) -> V3<T> {
    [dot(&m[0], v), dot(&m[1], v), dot(&m[2], v)]
}
/// `m^T v`.
#[inline(always)]
fn mtv<T: Tn>(m: &M3<T>, v: &V3<T>) -> V3<T> {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}
/// `m v` with a constant `m`.
#[inline(always)]
fn cmv<T: Tn>(m: &M3<f64>, v: &V3<T>) -> V3<T> {
    [cdot(&m[0], v), cdot(&m[1], v), cdot(&m[2], v)]
}

fn m3f(m: &nalgebra::Matrix3<f64>) -> M3<f64> {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}
fn v3f(v: &nalgebra::Vector3<f64>) -> V3<f64> {
    [v.x, v.y, v.z]
}

/// The pose of a body in its parent (`rot`, `trans`, f64) and its derivative (`drot`, `dtrans`)
/// with respect to the joint coordinate, whose dual direction is `dir`.
#[derive(Clone, Copy, Default)]
struct JointX {
    rot: M3<f64>,
    trans: V3<f64>,
    drot: M3<f64>,
    dtrans: V3<f64>,
    dir: usize,
}

#[inline(always)]
fn fmv(m: &M3<f64>, v: &V3<f64>) -> V3<f64> {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}
#[inline(always)]
fn fmtv(m: &M3<f64>, v: &V3<f64>) -> V3<f64> {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}
#[inline(always)]
fn fcross(a: &V3<f64>, b: &V3<f64>) -> V3<f64> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// `m^T v` with a constant `m`.
#[inline(always)]
fn cmtv<T: Tn>(m: &M3<f64>, v: &V3<T>) -> V3<T> {
    [
        v[0] * m[0][0] + v[1] * m[1][0] + v[2] * m[2][0],
        v[0] * m[0][1] + v[1] * m[1][1] + v[2] * m[2][1],
        v[0] * m[0][2] + v[1] * m[1][2] + v[2] * m[2][2],
    ]
}
#[inline(always)]
fn re3<T: Tn>(v: &V3<T>) -> V3<f64> {
    [v[0].val(), v[1].val(), v[2].val()]
}

impl JointX {
    /// A motion `(w, v)` of the parent, in the body: `(R^T w, R^T (v - t x w))`.
    #[inline(always)]
    fn inv_motion<T: Tn>(&self, w: &V3<T>, v: &V3<T>) -> (V3<T>, V3<T>) {
        let d = sub3(v, &ccross(&self.trans, w));
        let mut ow = cmtv(&self.rot, w);
        let mut ov = cmtv(&self.rot, &d);
        let (wr, dr) = (re3(w), re3(&d));
        let dw = fmtv(&self.drot, &wr);
        let tw = fcross(&self.dtrans, &wr);
        let dv1 = fmtv(&self.drot, &dr);
        let dv2 = fmtv(&self.rot, &tw);
        for j in 0..3 {
            ow[j].add_eps(self.dir, dw[j]);
            ov[j].add_eps(self.dir, dv1[j] - dv2[j]);
        }
        (ow, ov)
    }
    /// A force `(n, f)` of the body, in the parent: `(R n + t x R f, R f)`.
    #[inline(always)]
    fn force<T: Tn>(&self, n: &V3<T>, f: &V3<T>) -> (V3<T>, V3<T>) {
        let mut of = cmv(&self.rot, f);
        let mut on = add3(&cmv(&self.rot, n), &ccross(&self.trans, &of));
        let (nr, fr) = (re3(n), re3(f));
        let df = fmv(&self.drot, &fr);
        let ofr = re3(&of);
        let dn1 = fmv(&self.drot, &nr);
        let dn2 = fcross(&self.dtrans, &ofr);
        let dn3 = fcross(&self.trans, &df);
        for j in 0..3 {
            of[j].add_eps(self.dir, df[j]);
            on[j].add_eps(self.dir, dn1[j] + dn2[j] + dn3[j]);
        }
        (on, of)
    }
}

/// Momentum `I (w, v)` of a body with mass `m`, centre of mass `com`, inertia `ic` about it.
#[inline(always)]
fn inertia_mul<T: Tn>(
    m: f64,
    com: &V3<f64>,
    ic: &M3<f64>,
    w: &V3<T>,
    lv: &V3<T>,
) -> (V3<T>, V3<T>) {
    let d = sub3(lv, &ccross(com, w));
    let lin = [d[0] * m, d[1] * m, d[2] * m];
    (add3(&cmv(ic, w), &ccross(com, &lin)), lin)
}

/// Per-body scratch of the tangent RNEA.
struct RneaBuf<T> {
    /// Root rotation.
    rot0: M3<T>,
    /// Joint transforms in f64 with their derivative along the joint's own coordinate.
    jx: Vec<JointX>,
    /// Twist `(w, v)`.
    vw: Vec<V3<T>>,
    vv: Vec<V3<T>>,
    aw: Vec<V3<T>>,
    av: Vec<V3<T>>,
    fn_: Vec<V3<T>>,
    ff: Vec<V3<T>>,
    q: Vec<T>,
    v: Vec<T>,
    tau: Vec<T>,
}

impl<T: Tn> RneaBuf<T> {
    fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let z = T::c(0.0);
        let v = [z; 3];
        RneaBuf {
            rot0: [v; 3],
            jx: vec![JointX::default(); nb],
            vw: vec![v; nb],
            vv: vec![v; nb],
            aw: vec![v; nb],
            av: vec![v; nb],
            fn_: vec![v; nb],
            ff: vec![v; nb],
            q: vec![z; model.nq],
            v: vec![z; model.nv],
            tau: vec![z; model.nv],
        }
    }
}

/// Inverse dynamics (no damping, no external forces) at `(q, v)` with a constant `a`, written for
/// speed; `q`, `v` are in `buf.q`, `buf.v`, the result goes to `buf.tau`. Same equations and
/// conventions as [`rnea`](super::rnea).
#[inline(always)]
fn rnea_kernel<T: Tn>(model: &Model, buf: &mut RneaBuf<T>, a: &[f64]) {
    let q = &buf.q;
    let v = &buf.v;
    let z = T::c(0.0);
    let one = T::c(1.0);
    let ng = [-model.gravity.x, -model.gravity.y, -model.gravity.z];
    let qstart = q_dirs(model).start;
    // root: rotation, twist, acceleration (offset by -g), all in the root body frame
    let (rot0, w0, v0, aw0, av0) = match model.root {
        RootJoint::Fixed => {
            let r = [[one, z, z], [z, one, z], [z, z, one]];
            let zv = [z; 3];
            (r, zv, zv, zv, [T::c(ng[0]), T::c(ng[1]), T::c(ng[2])])
        }
        RootJoint::Floating => {
            let (w, x, y, zq) = (q[3], q[4], q[5], q[6]);
            let s = T::c(2.0) / (w * w + x * x + y * y + zq * zq);
            let r = [
                [
                    one - s * (y * y + zq * zq),
                    s * (x * y - w * zq),
                    s * (x * zq + w * y),
                ],
                [
                    s * (x * y + w * zq),
                    one - s * (x * x + zq * zq),
                    s * (y * zq - w * x),
                ],
                [
                    s * (x * zq - w * y),
                    s * (y * zq + w * x),
                    one - s * (x * x + y * y),
                ],
            ];
            let w0 = mtv(&r, &[v[3], v[4], v[5]]);
            let v0 = mtv(&r, &[v[0], v[1], v[2]]);
            let c0 = cross(&w0, &v0);
            let aw0 = mtv(&r, &[T::c(a[3]), T::c(a[4]), T::c(a[5])]);
            let lin = [T::c(a[0]) + ng[0], T::c(a[1]) + ng[1], T::c(a[2]) + ng[2]];
            let av0 = sub3(&mtv(&r, &lin), &c0);
            (r, w0, v0, aw0, av0)
        }
        RootJoint::Planar => {
            let (s, c) = q[2].sin_cos();
            let r = [[c, -s, z], [s, c, z], [z, z, one]];
            let w0 = [z, z, v[2]];
            let v0 = mtv(&r, &[v[0], v[1], z]);
            let c0 = cross(&w0, &v0);
            let aw0 = [z, z, T::c(a[2])];
            let lin = [T::c(a[0]) + ng[0], T::c(a[1]) + ng[1], T::c(ng[2])];
            let av0 = sub3(&mtv(&r, &lin), &c0);
            (r, w0, v0, aw0, av0)
        }
    };
    buf.rot0 = rot0;
    buf.vw[0] = w0;
    buf.vv[0] = v0;
    buf.aw[0] = aw0;
    buf.av[0] = av0;
    let nb = model.bodies.len();
    for i in 0..nb {
        let b = &model.bodies[i];
        if i > 0 {
            let p = b.parent.unwrap_or(0);
            let prot = m3f(&b.placement.rot);
            let ptr = v3f(&b.placement.trans);
            let (axis, revolute) = match b.joint {
                BodyJoint::Revolute { axis } => (v3f(&axis), true),
                BodyJoint::Prismatic { axis } => (v3f(&axis), false),
                BodyJoint::Root(_) => unreachable!("only body 0 has the root joint"),
            };
            let (qi, vi, ai) = (q[b.iq].val(), v[b.iv], a[b.iv]);
            let dir = b.iq - qstart;
            let jx = if revolute {
                // R = P (I + s K + (1 - c) K^2), dR/dq = P (c K + s K^2), K = [axis]x
                let (s, c) = qi.sin_cos();
                let k = [
                    [0.0, -axis[2], axis[1]],
                    [axis[2], 0.0, -axis[0]],
                    [-axis[1], axis[0], 0.0],
                ];
                let mut k2 = [[0.0; 3]; 3];
                for r in 0..3 {
                    for cc in 0..3 {
                        k2[r][cc] = k[r][0] * k[0][cc] + k[r][1] * k[1][cc] + k[r][2] * k[2][cc];
                    }
                }
                let mut rj = [[0.0; 3]; 3];
                let mut drj = [[0.0; 3]; 3];
                for r in 0..3 {
                    for cc in 0..3 {
                        let id = if r == cc { 1.0 } else { 0.0 };
                        rj[r][cc] = id + s * k[r][cc] + (1.0 - c) * k2[r][cc];
                        drj[r][cc] = c * k[r][cc] + s * k2[r][cc];
                    }
                }
                let mut rot = [[0.0; 3]; 3];
                let mut drot = [[0.0; 3]; 3];
                for r in 0..3 {
                    for cc in 0..3 {
                        rot[r][cc] = prot[r][0] * rj[0][cc]
                            + prot[r][1] * rj[1][cc]
                            + prot[r][2] * rj[2][cc];
                        drot[r][cc] = prot[r][0] * drj[0][cc]
                            + prot[r][1] * drj[1][cc]
                            + prot[r][2] * drj[2][cc];
                    }
                }
                JointX {
                    rot,
                    trans: ptr,
                    drot,
                    dtrans: [0.0; 3],
                    dir,
                }
            } else {
                let pa = fmv(&prot, &axis);
                JointX {
                    rot: prot,
                    trans: [
                        ptr[0] + pa[0] * qi,
                        ptr[1] + pa[1] * qi,
                        ptr[2] + pa[2] * qi,
                    ],
                    drot: [[0.0; 3]; 3],
                    dtrans: pa,
                    dir,
                }
            };
            // X^-1 applied to the parent's twist and acceleration
            let (mut w, mut lv) = jx.inv_motion(&buf.vw[p], &buf.vv[p]);
            let (mut aw, mut av) = jx.inv_motion(&buf.aw[p], &buf.av[p]);
            let jv = [vi * axis[0], vi * axis[1], vi * axis[2]];
            if revolute {
                w = add3(&w, &jv);
                // c = v x vj, vj = (axis vi, 0)
                let cw = cross(&w, &jv);
                let cv = cross(&lv, &jv);
                aw = add3(
                    &add3(&aw, &cw),
                    &[T::c(ai * axis[0]), T::c(ai * axis[1]), T::c(ai * axis[2])],
                );
                av = add3(&av, &cv);
            } else {
                lv = add3(&lv, &jv);
                // vj = (0, axis vi): c = (0, w x vj)
                let cv = cross(&w, &jv);
                av = add3(
                    &add3(&av, &cv),
                    &[T::c(ai * axis[0]), T::c(ai * axis[1]), T::c(ai * axis[2])],
                );
            }
            buf.jx[i] = jx;
            buf.vw[i] = w;
            buf.vv[i] = lv;
            buf.aw[i] = aw;
            buf.av[i] = av;
        }
        // f = I a + v x* (I v)
        let inr = &b.inertia;
        let (m, com, ic) = (inr.mass, v3f(&inr.com), m3f(&inr.i_com));
        let (w, lv) = (buf.vw[i], buf.vv[i]);
        let (hn, hf) = inertia_mul(m, &com, &ic, &w, &lv);
        let (an, af) = inertia_mul(m, &com, &ic, &buf.aw[i], &buf.av[i]);
        buf.fn_[i] = add3(&an, &add3(&cross(&w, &hn), &cross(&lv, &hf)));
        buf.ff[i] = add3(&af, &cross(&w, &hf));
    }
    for i in (1..nb).rev() {
        let b = &model.bodies[i];
        let (fnn, ff) = (buf.fn_[i], buf.ff[i]);
        buf.tau[b.iv] = match b.joint {
            BodyJoint::Prismatic { axis } => cdot(&v3f(&axis), &ff),
            BodyJoint::Revolute { axis } => cdot(&v3f(&axis), &fnn),
            BodyJoint::Root(_) => unreachable!(),
        };
        let p = b.parent.unwrap_or(0);
        let (pn, pf) = buf.jx[i].force(&fnn, &ff);
        buf.fn_[p] = add3(&buf.fn_[p], &pn);
        buf.ff[p] = add3(&buf.ff[p], &pf);
    }
    let r = &buf.rot0;
    match model.root {
        RootJoint::Fixed => {}
        RootJoint::Floating => {
            let f = mv(r, &buf.ff[0]);
            let n = mv(r, &buf.fn_[0]);
            buf.tau[..3].copy_from_slice(&f);
            buf.tau[3..6].copy_from_slice(&n);
        }
        RootJoint::Planar => {
            let f = mv(r, &buf.ff[0]);
            buf.tau[0] = f[0];
            buf.tau[1] = f[1];
            buf.tau[2] = buf.fn_[0][2];
        }
    }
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

/// Number of dual directions the reference pass needs.
fn n_dirs(model: &Model) -> usize {
    q_dirs(model).len() + model.nv
}

/// Workspace of the fast Jacobians (cached per thread, rebuilt when the model's sizes change).
struct Work {
    model_id: u64,
    nb: usize,
    f64w: StateWork<f64>,
    deriv: RneaDerivWork,
    /// M, then its Cholesky factor (row-major, lower).
    chol: Vec<f64>,
    /// dRNEA/d(x, u) of a stage plus the damping and actuation terms: nv x nz (row-major).
    g: Vec<f64>,
    /// qdot Jacobians (nq x nq and nq x nv, row-major).
    cq: Vec<f64>,
    cv: Vec<f64>,
    /// Stage tangent of the point (nx x nz), its derivative, the running tangent, sum of stages.
    t: Vec<f64>,
    k: Vec<f64>,
    p: Vec<f64>,
    acc: Vec<f64>,
    /// f64 vectors: stage point, stage rates k1..k4, scratch.
    x: Vec<f64>,
    xs: Vec<f64>,
    ks: [Vec<f64>; 4],
    tau: Vec<f64>,
}

impl Work {
    fn new(model: &Model) -> Self {
        let (nq, nv, nu) = (model.nq, model.nv, model.nu);
        let nx = nq + nv;
        let nz = nx + nu;
        Work {
            model_id: model.id,
            nb: model.bodies.len(),
            f64w: StateWork::new(model),
            deriv: RneaDerivWork::new(model),
            chol: vec![0.0; nv * nv],
            g: vec![0.0; nv * nz],
            cq: vec![0.0; nq * nq],
            cv: vec![0.0; nq * nv],
            t: vec![0.0; nx * nz],
            k: vec![0.0; nx * nz],
            p: vec![0.0; nx * nz],
            acc: vec![0.0; nx * nz],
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

thread_local! {
    static CACHE: RefCell<Vec<Work>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` on this thread's cached workspace for `model`.
fn with_work<R>(model: &Model, f: impl FnOnce(&mut Work) -> R) -> R {
    let taken = CACHE.with(|c| {
        let mut c = c.borrow_mut();
        let pos = c.iter().position(|w| w.fits(model));
        pos.map(|i| c.swap_remove(i))
    });
    let mut work = taken.unwrap_or_else(|| Work::new(model));
    let r = f(&mut work);
    CACHE.with(|c| {
        let mut c = c.borrow_mut();
        if c.len() >= 8 {
            c.remove(0);
        }
        c.push(work);
    });
    r
}

/// In-place Cholesky (row-major n x n, lower); `false` if not positive definite.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for p in 0..j {
            d -= a[j * n + p] * a[j * n + p];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for p in 0..j {
                s -= a[i * n + p] * a[j * n + p];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solves `L L^T X = B` in place for `B` (n x m, row-major).
#[inline(always)]
fn cholesky_solve_rows(l: &[f64], n: usize, b: &mut [f64], m: usize) {
    for i in 0..n {
        for p in 0..i {
            let lip = l[i * n + p];
            if lip != 0.0 {
                let (head, tail) = b.split_at_mut(i * m);
                let src = &head[p * m..p * m + m];
                for (x, s) in tail[..m].iter_mut().zip(src) {
                    *x -= lip * s;
                }
            }
        }
        let inv = 1.0 / l[i * n + i];
        for x in &mut b[i * m..i * m + m] {
            *x *= inv;
        }
    }
    for i in (0..n).rev() {
        for p in i + 1..n {
            let lpi = l[p * n + i];
            if lpi != 0.0 {
                let (head, tail) = b.split_at_mut(p * m);
                for (x, s) in head[i * m..i * m + m].iter_mut().zip(&tail[..m]) {
                    *x -= lpi * s;
                }
            }
        }
        let inv = 1.0 / l[i * n + i];
        for x in &mut b[i * m..i * m + m] {
            *x *= inv;
        }
    }
}

/// The Jacobians of `qdot(q, v)` ([`config_rate`]): `cq = dqdot/dq` (nq x nq) and
/// `cv = dqdot/dv` (nq x nv), row-major. Joint and root position rates are `v` (identity blocks);
/// a floating root's quaternion rate `1/2 (0, w) * q` is bilinear, so its blocks are the
/// quaternion-product matrices `1/2 Omega(w)` and `1/2 Q(q)`.
fn config_rate_jacobians(model: &Model, q: &[f64], v: &[f64], cq: &mut [f64], cv: &mut [f64]) {
    let (nq, nv) = (model.nq, model.nv);
    let (kq, kv) = (model.root.nq(), model.root.nv());
    cq.fill(0.0);
    cv.fill(0.0);
    for j in 0..nv - kv {
        cv[(kq + j) * nv + kv + j] = 1.0;
    }
    match model.root {
        RootJoint::Fixed => {}
        RootJoint::Planar => {
            for j in 0..3 {
                cv[j * nv + j] = 1.0;
            }
        }
        RootJoint::Floating => {
            for j in 0..3 {
                cv[j * nv + j] = 1.0;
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
                cq[(3 + r) * nq + 3..(3 + r) * nq + 7].copy_from_slice(&dq[r]);
                cv[(3 + r) * nv + 3..(3 + r) * nv + 6].copy_from_slice(&dw[r]);
            }
        }
    }
}

/// At the stage point `w.xs` with `qdd = w.ks[stage][nq..]` (already computed by the f64 forward
/// dynamics, which left the kinematics of the point in `w.f64w.data`): writes
/// `K = J(xs) [T; E_u]` (nx x nz) to `w.k`, where `T = w.t` is the tangent of the point (when
/// `identity_t`, `T = [I 0]` and `K` is the Jacobian `[A B]` itself).
#[inline(always)]
fn stage_tangent_impl(
    model: &Model,
    w: &mut Work,
    stage: usize,
    identity_t: bool,
) -> Result<(), ModelError> {
    let (nq, nv, nu) = (model.nq, model.nv, model.nu);
    let nx = nq + nv;
    let nz = nx + nu;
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
        Some(&mut w.chol),
        None,
    );
    if !cholesky(&mut w.chol, nv) {
        return Err(ModelError::Singular(
            "the mass matrix is not positive definite".into(),
        ));
    }
    // G = [dRNEA/dq, dRNEA/dv + D, -S] (nv x nz)
    for r in 0..nv {
        let row = &mut w.g[r * nz..(r + 1) * nz];
        row[nq + r] += model.damping[r];
        row[nx..].fill(0.0);
    }
    for (k, &j) in model.actuated_v.iter().enumerate() {
        w.g[j * nz + nx + k] -= 1.0;
    }
    let (q, v) = w.xs.split_at(nq);
    config_rate_jacobians(model, q, v, &mut w.cq, &mut w.cv);
    // K rows of q: Cq T_q + Cv T_v (T_q, T_v: rows of T)
    let (kq, kv) = w.k.split_at_mut(nq * nz);
    if identity_t {
        for r in 0..nq {
            let row = &mut kq[r * nz..(r + 1) * nz];
            row[..nq].copy_from_slice(&w.cq[r * nq..(r + 1) * nq]);
            row[nq..nx].copy_from_slice(&w.cv[r * nv..(r + 1) * nv]);
            row[nx..].fill(0.0);
        }
    } else {
        kq.fill(0.0);
        for r in 0..nq {
            let row = &mut kq[r * nz..(r + 1) * nz];
            for c in 0..nq {
                let a = w.cq[r * nq + c];
                if a != 0.0 {
                    for (x, t) in row.iter_mut().zip(&w.t[c * nz..(c + 1) * nz]) {
                        *x += a * t;
                    }
                }
            }
            for c in 0..nv {
                let a = w.cv[r * nv + c];
                if a != 0.0 {
                    for (x, t) in row.iter_mut().zip(&w.t[(nq + c) * nz..(nq + c + 1) * nz]) {
                        *x += a * t;
                    }
                }
            }
        }
    }
    // K rows of v: -M^-1 (G_x T + G_u E_u)
    if identity_t {
        for (x, g) in kv.iter_mut().zip(&w.g) {
            *x = -g;
        }
    } else {
        for r in 0..nv {
            let grow = &w.g[r * nz..(r + 1) * nz];
            let row = &mut kv[r * nz..(r + 1) * nz];
            row.fill(0.0);
            for c in 0..nx {
                let a = grow[c];
                if a != 0.0 {
                    for (x, t) in row.iter_mut().zip(&w.t[c * nz..(c + 1) * nz]) {
                        *x -= a * t;
                    }
                }
            }
            for k in 0..nu {
                row[nx + k] -= grow[nx + k];
            }
        }
    }
    cholesky_solve_rows(&w.chol, nv, kv, nz);
    Ok(())
}

/// [`stage_tangent_impl`], compiled for AVX2 + FMA when the CPU has them (the same operations in
/// the same order: results are identical, only the vector width changes).
fn stage_tangent(
    model: &Model,
    w: &mut Work,
    stage: usize,
    identity_t: bool,
) -> Result<(), ModelError> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports the features the function is compiled for.
            return unsafe { stage_tangent_avx2(model, w, stage, identity_t) };
        }
    }
    stage_tangent_impl(model, w, stage, identity_t)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn stage_tangent_avx2(
    model: &Model,
    w: &mut Work,
    stage: usize,
    identity_t: bool,
) -> Result<(), ModelError> {
    stage_tangent_impl(model, w, stage, identity_t)
}

fn normalize_quaternion_tangent(model: &Model, x: &mut [f64], p: &mut [f64], nz: usize) {
    if model.root != RootJoint::Floating {
        return;
    }
    let n = (x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6]).sqrt();
    let qn = [x[3] / n, x[4] / n, x[5] / n, x[6] / n];
    // d(q/|q|) = (dq - qn (qn . dq)) / |q|
    for c in 0..nz {
        let d = [p[3 * nz + c], p[4 * nz + c], p[5 * nz + c], p[6 * nz + c]];
        let s = qn[0] * d[0] + qn[1] * d[1] + qn[2] * d[2] + qn[3] * d[3];
        for k in 0..4 {
            p[(3 + k) * nz + c] = (d[k] - qn[k] * s) / n;
        }
    }
    for qi in &mut x[3..7] {
        *qi /= n;
    }
}

fn f_point(model: &Model, w: &mut Work, u: &[f64], stage: usize) -> Result<(), ModelError> {
    let nq = model.nq;
    let (q, v) = w.xs.split_at(nq);
    let k = &mut w.ks[stage];
    let (qd, vd) = k.split_at_mut(nq);
    config_rate(model, q, v, qd);
    forward_dynamics_scratch(model, &mut w.f64w.data, q, v, u, &mut w.tau, vd)
}

/// `[A B]` (row-major nx x nz) and `f(x, u)` of the continuous dynamics.
fn continuous_n(
    model: &Model,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    jac: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    with_work(model, |w| {
        let nz = model.nq + model.nv + model.nu;
        w.xs.copy_from_slice(x);
        f_point(model, w, u, 0)?;
        stage_tangent(model, w, 0, true)?;
        value.copy_from_slice(&w.ks[0]);
        for r in 0..value.len() {
            for c in 0..nz {
                jac[(r, c)] = w.k[r * nz + c];
            }
        }
        Ok(())
    })
}

/// The RK4 step over `dt` in `substeps` substeps, its value and `[A B]`.
fn rk4_n(
    model: &Model,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
    value: &mut [f64],
    jac: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    with_work(model, |w| {
        let nx = model.nq + model.nv;
        let nz = nx + model.nu;
        let h = dt / substeps as f64;
        w.x.copy_from_slice(x);
        w.p.fill(0.0);
        for i in 0..nx {
            w.p[i * nz + i] = 1.0;
        }
        for s in 0..substeps {
            let coef = [0.5 * h, 0.5 * h, h];
            for stage in 0..4 {
                if stage == 0 {
                    w.xs.copy_from_slice(&w.x);
                    w.t.copy_from_slice(&w.p);
                } else {
                    let c = coef[stage - 1];
                    for i in 0..nx {
                        w.xs[i] = w.x[i] + w.ks[stage - 1][i] * c;
                    }
                    for (t, (p, k)) in w.t.iter_mut().zip(w.p.iter().zip(&w.k)) {
                        *t = p + k * c;
                    }
                }
                f_point(model, w, u, stage)?;
                stage_tangent(model, w, stage, s == 0 && stage == 0)?;
                let wgt = if stage == 1 || stage == 2 { 2.0 } else { 1.0 };
                if stage == 0 {
                    w.acc.copy_from_slice(&w.k);
                } else {
                    for (a, k) in w.acc.iter_mut().zip(&w.k) {
                        *a += k * wgt;
                    }
                }
            }
            let [k1, k2, k3, k4] = &w.ks;
            for i in 0..nx {
                w.x[i] += (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * (h / 6.0);
            }
            for (p, a) in w.p.iter_mut().zip(&w.acc) {
                *p += a * (h / 6.0);
            }
            normalize_quaternion_tangent(model, &mut w.x, &mut w.p, nz);
        }
        value.copy_from_slice(&w.x);
        for r in 0..nx {
            for c in 0..nz {
                jac[(r, c)] = w.p[r * nz + c];
            }
        }
        Ok(())
    })
}

/// Fast continuous Jacobian (always available: the analytical pass has no size limit).
pub(crate) fn fast_continuous(
    model: &Model,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    jac: &mut DMatrix<f64>,
) -> Option<Result<(), ModelError>> {
    Some(continuous_n(model, x, u, value, jac))
}

/// Fast RK4 step Jacobian (always available).
pub(crate) fn fast_rk4(
    model: &Model,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
    value: &mut [f64],
    jac: &mut DMatrix<f64>,
) -> Option<Result<(), ModelError>> {
    Some(rk4_n(model, x, u, dt, substeps, value, jac))
}

/// The tangent RNEA in f64 (for tests: it must equal [`rnea`](super::rnea)).
pub fn rnea_fast_f64(model: &Model, q: &[f64], v: &[f64], a: &[f64], tau: &mut [f64]) {
    let mut buf = RneaBuf::<f64>::new(model);
    buf.q.copy_from_slice(q);
    buf.v.copy_from_slice(v);
    rnea_kernel(model, &mut buf, a);
    tau.copy_from_slice(&buf.tau);
}

fn rnea_dual_n<const N: usize>(
    model: &Model,
    q: &[f64],
    v: &[f64],
    a: &[f64],
) -> Result<RneaPartials, ModelError> {
    let (nq, nv) = (model.nq, model.nv);
    let qd = q_dirs(model);
    let nqd = qd.len();
    let mut buf = RneaBuf::<DualN<N>>::new(model);
    for i in 0..nq {
        buf.q[i] = if qd.contains(&i) {
            DualN::var(q[i], i - qd.start)
        } else {
            DualN::cst(q[i])
        };
    }
    for i in 0..nv {
        buf.v[i] = DualN::var(v[i], nqd + i);
    }
    rnea_kernel(model, &mut buf, a);
    let mut data = super::Data::<f64>::new(model);
    let mut mass = DMatrix::zeros(nv, nv);
    super::crba(model, &mut data, q, &mut mass)?;
    Ok(RneaPartials {
        tau: DVector::from_fn(nv, |r, _| buf.tau[r].re),
        dq: DMatrix::from_fn(nv, nq, |r, c| {
            if qd.contains(&c) {
                buf.tau[r].eps[c - qd.start]
            } else {
                0.0
            }
        }),
        dv: DMatrix::from_fn(nv, nv, |r, c| buf.tau[r].eps[nqd + c]),
        mass,
    })
}

/// The reference for [`rnea_derivatives`](super::rnea_derivatives): one forward-mode pass of the
/// inverse dynamics over [`DualN`] seeding every `q` entry the dynamics can depend on (all but the
/// root's translation) and every `v` entry; the mass matrix from [`crba`](super::crba). Models
/// needing more than 64 directions are refused ([`ModelError::Invalid`]).
pub fn rnea_derivatives_dual(
    model: &Model,
    q: &[f64],
    v: &[f64],
    a: &[f64],
) -> Result<RneaPartials, ModelError> {
    check_len("q", model.nq, q.len())?;
    check_len("v", model.nv, v.len())?;
    check_len("a", model.nv, a.len())?;
    match n_dirs(model) {
        0..=8 => rnea_dual_n::<8>(model, q, v, a),
        9..=16 => rnea_dual_n::<16>(model, q, v, a),
        17..=32 => rnea_dual_n::<32>(model, q, v, a),
        33..=64 => rnea_dual_n::<64>(model, q, v, a),
        n => Err(ModelError::Invalid(format!(
            "rnea_derivatives_dual: {n} directions (at most 64)"
        ))),
    }
}
