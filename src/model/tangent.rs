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
//! - The tangent rows leave out the root's translation columns ([`implicit_cols`]): nothing
//!   depends on the root position, so these columns are `[I; 0]` in the step's tangent and zero in
//!   every rate; they are written straight into `A` when the rows are copied out (the floating
//!   satellite's 19 columns become 16, four 4-wide chunks instead of five).
//!
//! Figures (`cargo bench --bench model -- rk4_step_with_exact_ab`, criterion median, 2-core VM
//! with heavy hypervisor steal and another build running; the previous version measured back to
//! back on the same load): satellite_floating 16.2 us (was 18.8 us; 23-27 us under heavier
//! load), satellite_planar 11.6 us (was 12.3 us). Per call (valgrind cachegrind, the VM has no
//! hardware counters): 89.8k instructions floating (was 105.6k), 62.7k planar (was 68.2k).
//!
//! The result is the derivative of the same function as the dual-number path
//! ([`step_jacobians_dual`](super::step_jacobians_dual)); tests check both agree to 1e-9.

use super::algorithms::forward_dynamics_scratch;
use super::build::{BodyJoint, Model, RootJoint};
use super::derivatives::{RneaDerivWork, RneaPartials};
use super::state::config_rate;
use super::{check_len, ModelError, StateWork};
use nalgebra::{DMatrix, DVector};
use std::any::Any;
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

/// Workspace of the fast Jacobians (cached per thread, rebuilt when the model's sizes change).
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

thread_local! {
    static CACHE: RefCell<Vec<Box<dyn Any>>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` on this thread's cached workspace for `model`.
fn with_work<const C: usize, R>(model: &Model, f: impl FnOnce(&mut Work<C>) -> R) -> R {
    let taken = CACHE.with(|c| {
        let mut c = c.borrow_mut();
        let pos = c
            .iter()
            .position(|w| w.downcast_ref::<Work<C>>().is_some_and(|w| w.fits(model)));
        pos.map(|i| c.swap_remove(i))
    });
    let mut boxed: Box<dyn Any> = taken.unwrap_or_else(|| Box::new(Work::<C>::new(model)));
    let r = f(boxed.downcast_mut::<Work<C>>().expect("type checked"));
    CACHE.with(|c| {
        let mut c = c.borrow_mut();
        if c.len() >= 8 {
            c.remove(0);
        }
        c.push(boxed);
    });
    r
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
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    w.xs.copy_from_slice(x);
    f_point(model, w, u, 0)?;
    stage_tangent::<C, F>(model, w, 0, TSrc::Identity)?;
    value.copy_from_slice(&w.ks[0]);
    rows_to_ab(model, &w.k, false, a, b);
    Ok(())
}

/// The RK4 step over `dt` in `substeps` substeps, its value and `[A B]`.
///
/// The tangent `P` of the step starts at `[I 0]`; stage `s` has the tangent `T_s = P + c_s K_{s-1}`
/// and the rate `K_s = J(x_s) T_s`, and `P += h/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`, then the quaternion
/// normalisation's derivative.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rk4_impl<const C: usize, const F: bool>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    let nx = model.nq + model.nv;
    let c0 = implicit_cols(model);
    let h = dt / substeps as f64;
    w.x.copy_from_slice(x);
    for i in 0..nx {
        let mut o = zero_row::<C>();
        if i >= c0 {
            o[(i - c0) / 4][(i - c0) % 4] = 1.0;
        }
        w.p[i] = o;
    }
    let coef = [0.5 * h, 0.5 * h, h];
    for s in 0..substeps {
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
    value.copy_from_slice(&w.x);
    rows_to_ab(model, &w.p, true, a, b);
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
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    with_work::<C, _>(model, |w| {
        #[cfg(target_arch = "x86_64")]
        if avx2_fma() {
            // SAFETY: the CPU supports the features the function is compiled for.
            return unsafe { continuous_avx2::<C>(model, w, x, u, value, a, b) };
        }
        continuous_impl::<C, false>(model, w, x, u, value, a, b)
    })
}

#[allow(clippy::too_many_arguments)]
fn rk4_n<const C: usize>(
    model: &Model,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    with_work::<C, _>(model, |w| {
        #[cfg(target_arch = "x86_64")]
        if avx2_fma() {
            // SAFETY: the CPU supports the features the function is compiled for.
            return unsafe { rk4_avx2::<C>(model, w, x, u, dt, substeps, value, a, b) };
        }
        rk4_impl::<C, false>(model, w, x, u, dt, substeps, value, a, b)
    })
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
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    continuous_impl::<C, true>(model, w, x, u, value, a, b)
}

/// [`rk4_impl`] compiled for AVX2 + FMA (the value identical, as [`continuous_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn rk4_avx2<const C: usize>(
    model: &Model,
    w: &mut Work<C>,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Result<(), ModelError> {
    rk4_impl::<C, true>(model, w, x, u, dt, substeps, value, a, b)
}

/// Calls `$f::<C>` with the chunk count `C` of the tangent rows (`4 C >= nz` less the implicit
/// columns); `None` beyond 64 columns.
macro_rules! dispatch {
    ($model:expr, $f:ident ( $($arg:expr),* )) => {{
        match ($model.nq + $model.nv + $model.nu - implicit_cols($model)).div_ceil(4) {
            0..=1 => Some($f::<1>($model, $($arg),*)),
            2 => Some($f::<2>($model, $($arg),*)),
            3 => Some($f::<3>($model, $($arg),*)),
            4 => Some($f::<4>($model, $($arg),*)),
            5 => Some($f::<5>($model, $($arg),*)),
            6 => Some($f::<6>($model, $($arg),*)),
            7..=8 => Some($f::<8>($model, $($arg),*)),
            9..=12 => Some($f::<12>($model, $($arg),*)),
            13..=16 => Some($f::<16>($model, $($arg),*)),
            _ => None,
        }
    }};
}

/// Fast continuous Jacobian; `None` beyond 64 columns `(x, u)` besides the root's translation.
pub(crate) fn fast_continuous(
    model: &Model,
    x: &[f64],
    u: &[f64],
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Option<Result<(), ModelError>> {
    dispatch!(model, continuous_n(x, u, value, a, b))
}

/// Fast RK4 step Jacobian; `None` beyond 64 columns `(x, u)` besides the root's translation.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fast_rk4(
    model: &Model,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
    value: &mut [f64],
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) -> Option<Result<(), ModelError>> {
    dispatch!(model, rk4_n(x, u, dt, substeps, value, a, b))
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
