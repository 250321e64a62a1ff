//! Analytical derivatives of the inverse dynamics in f64 (Carpentier & Mansard, "Analytical
//! derivatives of rigid body dynamics algorithms", RSS 2018; Pinocchio's
//! `computeRNEADerivatives`), with the mass matrix from the same composite inertias.
//!
//! Everything is expressed in the root body's frame at the instant (frame `r`, taken as inertial
//! for the derivation): the joint coordinates move no frame above the root, so for a 1-DOF joint
//! `j` with motion column `S_j` (frame `r`) and a body `i` below it
//! - `dV_i/dq_j = V_p x S_j - V_i x S_j`, `dA_i/dq_j = dAdq_j - A_i x S_j - V_i x (V_p x S_j)`,
//!   with `p` the parent of `j` and `dAdq_j = A_p x S_j + V_p x (V_p x S_j)`;
//! - `dV_i/dv_j = S_j`, `dA_i/dv_j = 2 V_p x S_j - V_i x S_j`;
//!
//! and with the body inertia `I_i`, its momentum `h_i = I_i V_i`, its force
//! `f_i = I_i A_i + V_i x* h_i` and `B_i X = V_i x* (I_i X) - I_i (V_i x X) + X x* h_i`, the
//! subtree sums `Ic_k`, `Bc_k`, `Fc_k` give
//! - rows `k` below `j` (or `k = j`): `dtau_k = (Ic_k S_k) . alpha + (Bc_k^T S_k) . beta`,
//! - rows `k` above `j`: `dtau_k = S_k . (Ic_j alpha + Bc_j beta [+ S_j x* Fc_j for q])`,
//!
//! for `(alpha, beta) = (dAdq_j, V_p x S_j)` (column `q_j`) and `(2 V_p x S_j, S_j)` (column
//! `v_j`). `B_i` is the inertia's rate `V x* I - I V x` (a rigid-body inertia with zero mass: first
//! moment rate `m v + w x h`, rotational rate `[w] I - I [w] + 2 (h.v) 1 - v h^T - h v^T`) plus the
//! cross-product matrix of the momentum, so its subtree sum is a sum of these.
//!
//! The root joint's velocity columns are the same with `beta = S_0 e_m` and
//! `alpha = dc_0 + V_0 x beta` (`c_0 = (0, -w x v)` the root's velocity-product acceleration in its
//! own frame). The root position does not enter. Its orientation enters only through `S_0`, so a
//! world rotation `delta` of the root at fixed world-frame `v`, `a` and gravity acts like the
//! velocity change `v x delta`, the acceleration change `(a - g) x delta` and the output rotation
//! `delta x tau` (on the root rows): three more root-type columns, mapped to the quaternion
//! coordinates by `delta = 2 Im(dq q*) / |q|^2` (a planar root: one column about z).
//!
//! The mass matrix is `M_kj = (Ic_k S_k) . S_j` for `j` at or above `k` (root block `S_0^T Ic_0
//! S_0`). The tests check all of it against dual numbers through [`rnea`](super::rnea) on every
//! asset and root joint.

mod algebra;

use super::build::{BodyJoint, Model, RootJoint};
use super::{check_len, rnea, Data, ModelError};
use algebra::*;
use nalgebra::{DMatrix, DVector};

/// Workspace of the analytical derivatives for one model (no allocation once built).
#[derive(Clone, Debug)]
pub(crate) struct RneaDerivWork {
    model_id: u64,
    nb: usize,
    parent: Vec<usize>,
    iq: Vec<usize>,
    iv: Vec<usize>,
    /// Joint motion column in the body frame.
    local_s: Vec<Mo>,
    /// Body inertias about the body frame origin, body axes.
    local_i: Vec<Oi>,
    /// `anc[j * nb + k]`: body `j` is body `k` or one of its ancestors.
    anc: Vec<bool>,
    rot: Vec<M3>,
    trans: Vec<V3>,
    s: Vec<Mo>,
    vel: Vec<Mo>,
    acc: Vec<Mo>,
    dvdq: Vec<Mo>,
    dadq: Vec<Mo>,
    ic: Vec<Oi>,
    bc: Vec<Bm>,
    fc: Vec<Fo>,
    /// `Ic_k S_k` and `Bc_k^T S_k`.
    is: Vec<Fo>,
    bs: Vec<Fo>,
    nv: usize,
}

impl RneaDerivWork {
    pub(crate) fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let mut anc = vec![false; nb * nb];
        for k in 0..nb {
            let mut j = k;
            loop {
                anc[j * nb + k] = true;
                match model.bodies[j].parent {
                    Some(p) => j = p,
                    None => break,
                }
            }
        }
        let local_s = model
            .bodies
            .iter()
            .map(|b| match b.joint {
                BodyJoint::Revolute { axis } => Mo {
                    w: v3f(&axis),
                    v: [0.0; 3],
                },
                BodyJoint::Prismatic { axis } => Mo {
                    w: [0.0; 3],
                    v: v3f(&axis),
                },
                BodyJoint::Root(_) => Mo::default(),
            })
            .collect();
        let local_i = model
            .bodies
            .iter()
            .map(|b| {
                let x = &b.inertia;
                let c = v3f(&x.com);
                let ic = m3f(&x.i_com);
                let mut i = ic;
                // I_o = I_c + m (|c|^2 1 - c c^T)
                let cc = dot(&c, &c);
                for r in 0..3 {
                    for k in 0..3 {
                        i[r][k] -= x.mass * c[r] * c[k];
                    }
                    i[r][r] += x.mass * cc;
                }
                Oi {
                    m: x.mass,
                    h: scale(&c, x.mass),
                    i,
                }
            })
            .collect();
        let z = Mo::default();
        RneaDerivWork {
            model_id: model.id,
            nb,
            parent: model.bodies.iter().map(|b| b.parent.unwrap_or(0)).collect(),
            iq: model.bodies.iter().map(|b| b.iq).collect(),
            iv: model.bodies.iter().map(|b| b.iv).collect(),
            local_s,
            local_i,
            anc,
            rot: vec![[[0.0; 3]; 3]; nb],
            trans: vec![[0.0; 3]; nb],
            s: vec![z; nb],
            vel: vec![z; nb],
            acc: vec![z; nb],
            dvdq: vec![z; nb],
            dadq: vec![z; nb],
            ic: vec![Oi::default(); nb],
            bc: vec![Bm::default(); nb],
            fc: vec![Fo::default(); nb],
            is: vec![Fo::default(); nb],
            bs: vec![Fo::default(); nb],
            nv: model.nv,
        }
    }

    pub(crate) fn fits(&self, model: &Model) -> bool {
        self.model_id == model.id && self.nb == model.bodies.len() && self.nv == model.nv
    }

    #[inline(always)]
    fn anc(&self, j: usize, k: usize) -> bool {
        self.anc[j * self.nb + k]
    }

    /// The root's motion columns applied to root velocity coordinates `x` (world frame).
    #[inline(always)]
    fn root_s(&self, model: &Model, x: &[f64]) -> Mo {
        let r = &self.rot[0];
        match model.root {
            RootJoint::Fixed => Mo::default(),
            RootJoint::Floating => Mo {
                w: mtv(r, &[x[3], x[4], x[5]]),
                v: mtv(r, &[x[0], x[1], x[2]]),
            },
            RootJoint::Planar => Mo {
                w: [0.0, 0.0, x[2]],
                v: mtv(r, &[x[0], x[1], 0.0]),
            },
        }
    }

    /// `S_0^T f` (the root rows), written to `out[..root.nv()]`.
    #[inline(always)]
    fn root_st(&self, model: &Model, f: &Fo, out: &mut [f64]) {
        let r = &self.rot[0];
        match model.root {
            RootJoint::Fixed => {}
            RootJoint::Floating => {
                out[..3].copy_from_slice(&mv(r, &f.f));
                out[3..6].copy_from_slice(&mv(r, &f.n));
            }
            RootJoint::Planar => {
                let ff = mv(r, &f.f);
                out[0] = ff[0];
                out[1] = ff[1];
                out[2] = f.n[2];
            }
        }
    }

    /// The floating root's 6x6 blocks of `dRNEA/dv` and `M` in closed form. In the root frame,
    /// with `Ic_0 = (m, h, I)`, `Bc_0 = (dh, di, (n, f))` and the root twist `(w, v)`: the linear
    /// columns give `((dh - f) x xv, 0)` and the mass `(h x xv, m xv)`; the angular columns
    /// `(I [w] + 2 [h][v] + di - [n], 2 m [v] - [h][w] - [f] - [dh]) xw` and the mass
    /// `(I xw, -h x xw)`; the world-frame coordinates rotate each 3x3 block by `R . R^T`.
    #[inline(always)]
    fn floating_root_block(
        &self,
        g: &mut [f64],
        stride: usize,
        off_v: usize,
        mass: &mut [f64],
        nv: usize,
    ) {
        let r = &self.rot[0];
        let (w, v) = (&self.vel[0].w, &self.vel[0].v);
        let y = &self.ic[0];
        let b = &self.bc[0];
        let skew = |x: &V3| [[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]];
        // [a][b] = b a^T - (a . b) 1
        let skew2 = |a: &V3, c: &V3| {
            let d = dot(a, c);
            let mut o = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    o[i][j] = c[i] * a[j];
                }
                o[i][i] -= d;
            }
            o
        };
        // R Y R^T
        let rot = |m: &M3| {
            let rm = mm(r, m);
            let mut o = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    o[i][j] = rm[i][0] * r[j][0] + rm[i][1] * r[j][1] + rm[i][2] * r[j][2];
                }
            }
            o
        };
        let (sw, sn, sf, sdh) = (skew(w), skew(&b.mom.n), skew(&b.mom.f), skew(&b.dh));
        let iw = mm(&y.i, &sw);
        let hv = skew2(&y.h, v);
        let hw = skew2(&y.h, w);
        let mut ynw = [[0.0; 3]; 3];
        let mut yfw = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                ynw[i][j] = iw[i][j] + 2.0 * hv[i][j] + b.di[i][j] - sn[i][j];
            }
            yfw[i] = [
                -hw[i][0] - sf[i][0] - sdh[i][0],
                -hw[i][1] - sf[i][1] - sdh[i][1],
                -hw[i][2] - sf[i][2] - sdh[i][2],
            ];
        }
        let mv2 = 2.0 * y.m;
        yfw[0][1] -= mv2 * v[2];
        yfw[0][2] += mv2 * v[1];
        yfw[1][0] += mv2 * v[2];
        yfw[1][2] -= mv2 * v[0];
        yfw[2][0] -= mv2 * v[1];
        yfw[2][1] += mv2 * v[0];
        let (gnw, gfw) = (rot(&ynw), rot(&yfw));
        let gnv = skew(&mv(r, &sub(&b.dh, &b.mom.f)));
        let mh = skew(&mv(r, &y.h));
        let mi = rot(&y.i);
        for i in 0..3 {
            for j in 0..3 {
                // rows: force (0..3), moment (3..6); columns: linear (0..3), angular (3..6)
                g[i * stride + off_v + j] = 0.0;
                g[i * stride + off_v + 3 + j] = gfw[i][j];
                g[(3 + i) * stride + off_v + j] = gnv[i][j];
                g[(3 + i) * stride + off_v + 3 + j] = gnw[i][j];
                mass[i * nv + j] = if i == j { y.m } else { 0.0 };
                mass[i * nv + 3 + j] = -mh[i][j];
                mass[(3 + i) * nv + j] = mh[i][j];
                mass[(3 + i) * nv + 3 + j] = mi[i][j];
            }
        }
    }

    /// The kinematic and composite passes, from the poses in `data.li_m_i` and the root's twist
    /// and acceleration (offset by `-g`) in `data.v[0]`, `data.a[0]`, all for `(q, v, a)`.
    #[inline(always)]
    fn passes(&mut self, data: &Data<f64>, v: &[f64], a: &[f64]) {
        let nb = self.nb;
        self.rot[0] = m3f(&data.li_m_i[0].rot);
        self.trans[0] = [0.0; 3];
        let v0 = &data.v[0];
        let a0 = &data.a[0];
        self.vel[0] = Mo {
            w: v3f(&v0.w),
            v: v3f(&v0.v),
        };
        self.acc[0] = Mo {
            w: v3f(&a0.w),
            v: v3f(&a0.v),
        };
        for i in 0..nb {
            let yi = if i == 0 {
                self.local_i[0]
            } else {
                let p = self.parent[i];
                let x = &data.li_m_i[i];
                let (xr, xt) = (m3f(&x.rot), v3f(&x.trans));
                // pose in the root frame: (R_p, t_p) (xr, xt); the root's own is the identity
                let (rot, trans) = if p == 0 {
                    (xr, xt)
                } else {
                    let rp = &self.rot[p];
                    (mm(rp, &xr), add(&mv(rp, &xt), &self.trans[p]))
                };
                let ls = &self.local_s[i];
                // revolute (axis, 0) -> (R axis, t x R axis); prismatic (0, axis) -> (0, R axis)
                let s = if ls.w == [0.0; 3] {
                    Mo {
                        w: [0.0; 3],
                        v: mv(&rot, &ls.v),
                    }
                } else {
                    let sw = mv(&rot, &ls.w);
                    Mo {
                        w: sw,
                        v: cross(&trans, &sw),
                    }
                };
                let (vp, ap) = (self.vel[p], self.acc[p]);
                let (qd, qdd) = (v[self.iv[i]], a[self.iv[i]]);
                let vel = vp.add(&s.scale(qd));
                let dvdq = vp.cross(&s);
                self.acc[i] = ap.add(&s.scale(qdd)).add(&dvdq.scale(qd));
                self.dadq[i] = ap.cross(&s).add(&vp.cross(&dvdq));
                self.dvdq[i] = dvdq;
                self.vel[i] = vel;
                self.s[i] = s;
                let yi = self.local_i[i].act(&rot, &trans);
                self.rot[i] = rot;
                self.trans[i] = trans;
                yi
            };
            let vel = self.vel[i];
            let mom = yi.mul(&vel);
            self.fc[i] = yi.mul(&self.acc[i]).add(&vel.cross_force(&mom));
            self.bc[i] = Bm::of(&yi, &vel, &mom);
            self.ic[i] = yi;
        }
        for i in (1..nb).rev() {
            let p = self.parent[i];
            let (y, b, f) = (self.ic[i], self.bc[i], self.fc[i]);
            self.ic[p].add_assign(&y);
            self.bc[p].add_assign(&b);
            self.fc[p] = self.fc[p].add(&f);
        }
        for k in 1..nb {
            self.is[k] = self.ic[k].mul(&self.s[k]);
            self.bs[k] = self.bc[k].tmul(&self.s[k]);
        }
    }

    /// `dRNEA/dq` (nv x nq) and `dRNEA/dv` (nv x nv) at `(q, v, a)` into `g` (row-major with
    /// stride `stride`, columns `0..nq` and `off_v..off_v + nv`), the mass matrix into `mass`
    /// (nv x nv row-major) and, if given, `RNEA(q, v, a)` (without damping) into `tau`. The
    /// kinematics of `(q, v, a)` must be in `data` (`li_m_i`, root twist `v[0]`, root acceleration
    /// `a[0]` offset by `-g`), as [`rnea`] or the forward dynamics leave them (the latter with
    /// `a = qdd`).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn compute(
        &mut self,
        model: &Model,
        data: &Data<f64>,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        g: &mut [f64],
        stride: usize,
        off_v: usize,
        mass: &mut [f64],
        tau: Option<&mut [f64]>,
    ) {
        let (nq, nv, nb) = (model.nq, model.nv, self.nb);
        let k0 = model.root.nv();
        self.passes(data, v, a);
        for r in 0..nv {
            g[r * stride..r * stride + nq].fill(0.0);
            g[r * stride + off_v..r * stride + off_v + nv].fill(0.0);
        }
        self.joint_columns(model, g, stride, off_v);
        self.mass_joint_rows(model, mass);
        self.root_columns(model, g, stride, off_v, mass);
        self.joint_rows_root_columns(model, g, stride, off_v);
        // RNEA's value: S^T Fc
        let mut tau0 = [0.0; 6];
        self.root_st(model, &self.fc[0], &mut tau0);
        let point = Point { q, v, a, tau0 };
        self.orientation_columns(model, &point, g, stride, off_v, mass);
        if let Some(t) = tau {
            t[..k0].copy_from_slice(&tau0[..k0]);
            for k in 1..nb {
                t[self.iv[k]] = self.s[k].dot(&self.fc[k]);
            }
        }
    }

    /// The columns of the joints' `q` and `v` in `g` (stride `stride`, `v` columns from `off_v`).
    #[inline(always)]
    fn joint_columns(&self, model: &Model, g: &mut [f64], stride: usize, off_v: usize) {
        let (nb, k0) = (self.nb, model.root.nv());
        let mut root = [0.0; 6];
        // joint columns
        for j in 1..nb {
            let (cq, cv) = (self.iq[j], off_v + self.iv[j]);
            let sj = self.s[j];
            let (ic, bc) = (self.ic[j], self.bc[j]);
            for pass in 0..2 {
                let (alpha, beta, col) = if pass == 0 {
                    (self.dadq[j], self.dvdq[j], cq)
                } else {
                    (self.dvdq[j].scale(2.0), sj, cv)
                };
                let mut fd = ic.mul(&alpha).add(&bc.mul(&beta));
                if pass == 0 {
                    fd = fd.add(&sj.cross_force(&self.fc[j]));
                }
                for k in 1..nb {
                    let val = if self.anc(j, k) {
                        alpha.dot(&self.is[k]) + beta.dot(&self.bs[k])
                    } else if self.anc(k, j) {
                        self.s[k].dot(&fd)
                    } else {
                        continue;
                    };
                    g[self.iv[k] * stride + col] = val;
                }
                self.root_st(model, &fd, &mut root);
                for r in 0..k0 {
                    g[r * stride + col] = root[r];
                }
            }
        }
    }

    /// The joint rows of the mass matrix (`nv x nv` row-major), and their transposes.
    #[inline(always)]
    fn mass_joint_rows(&self, model: &Model, mass: &mut [f64]) {
        let (nv, nb, k0) = (model.nv, self.nb, model.root.nv());
        let mut root = [0.0; 6];
        // the mass matrix: M_kj = (Ic_k S_k) . S_j for j at or above k
        for k in 1..nb {
            let ck = self.iv[k];
            let isk = self.is[k];
            let mut j = k;
            while j != 0 {
                let x = self.s[j].dot(&isk);
                let cj = self.iv[j];
                mass[ck * nv + cj] = x;
                mass[cj * nv + ck] = x;
                j = self.parent[j];
            }
            self.root_st(model, &isk, &mut root);
            for c in 0..k0 {
                mass[ck * nv + c] = root[c];
                mass[c * nv + ck] = root[c];
            }
        }
    }

    /// The root's velocity columns of `g` and its columns of the mass matrix.
    #[inline(always)]
    fn root_columns(
        &self,
        model: &Model,
        g: &mut [f64],
        stride: usize,
        off_v: usize,
        mass: &mut [f64],
    ) {
        let (nv, k0) = (model.nv, model.root.nv());
        let mut root = [0.0; 6];
        // root columns of the velocity and the mass matrix: beta = S_0 e_m, alpha = D beta with
        // D x = (w0 x x.w, 2 v0 x x.w)
        let (w0, v0) = (self.vel[0].w, self.vel[0].v);
        if model.root == RootJoint::Floating {
            self.floating_root_block(g, stride, off_v, mass, nv);
        } else {
            for m in 0..k0 {
                let mut e = [0.0; 6];
                e[m] = 1.0;
                let beta = self.root_s(model, &e);
                let mut fd = self.bc[0].mul(&beta);
                if beta.w != [0.0; 3] {
                    let alpha = Mo {
                        w: cross(&w0, &beta.w),
                        v: scale(&cross(&v0, &beta.w), 2.0),
                    };
                    fd = fd.add(&self.ic[0].mul(&alpha));
                }
                self.root_st(model, &fd, &mut root);
                for r in 0..k0 {
                    g[r * stride + off_v + m] = root[r];
                }
                let fm = self.ic[0].mul(&beta);
                self.root_st(model, &fm, &mut root);
                for r in 0..k0 {
                    mass[r * nv + m] = root[r];
                }
            }
        }
    }

    /// The joint rows of the root's velocity columns of `g`.
    #[inline(always)]
    fn joint_rows_root_columns(&self, model: &Model, g: &mut [f64], stride: usize, off_v: usize) {
        let (nb, k0) = (self.nb, model.root.nv());
        let (w0, v0) = (self.vel[0].w, self.vel[0].v);
        let mut root = [0.0; 6];
        // joint rows: alpha . is_k + beta . bs_k = S_0^T (D^T is_k + bs_k), with
        // D^T f = (f.n x w0 + 2 f.f x v0, 0)
        for k in 1..nb {
            let (isk, bsk) = (self.is[k], self.bs[k]);
            let f = Fo {
                n: add(
                    &bsk.n,
                    &add(&cross(&isk.n, &w0), &scale(&cross(&isk.f, &v0), 2.0)),
                ),
                f: bsk.f,
            };
            self.root_st(model, &f, &mut root);
            let row = self.iv[k] * stride + off_v;
            g[row..row + k0].copy_from_slice(&root[..k0]);
        }
    }

    /// The root orientation's `q` columns of `g` (quaternion or yaw), from the velocity columns
    /// and the mass matrix already in place.
    #[inline(always)]
    fn orientation_columns(
        &self,
        model: &Model,
        point: &Point,
        g: &mut [f64],
        stride: usize,
        off_v: usize,
        mass: &[f64],
    ) {
        let Point { q, v, a, tau0 } = *point;
        let nv = model.nv;
        // root orientation: a world rotation delta acts as the velocity change v x delta, the
        // acceleration change (a - g) x delta (through dtau/dv and M) and delta x tau on the root
        // rows
        let gr = v3f(&model.gravity);
        match model.root {
            RootJoint::Fixed => {}
            RootJoint::Floating => {
                let vl = [v[0], v[1], v[2]];
                let w = [v[3], v[4], v[5]];
                let al = sub(&[a[0], a[1], a[2]], &gr);
                let aw = [a[3], a[4], a[5]];
                let (tf, tn) = ([tau0[0], tau0[1], tau0[2]], [tau0[3], tau0[4], tau0[5]]);
                let (qw, rv) = (q[3], [q[4], q[5], q[6]]);
                let s = 2.0 / (qw * qw + dot(&rv, &rv));
                for r in 0..nv {
                    let dv = &g[r * stride + off_v..r * stride + off_v + 6];
                    let mr = &mass[r * nv..r * nv + 6];
                    // dtau_r/ddelta = sum_c dtau_r/dv_c (v x e_m)_c + M_rc ((a - g) x e_m)_c
                    //               = dv x v + M x (a - g) (per 3-part), less (tau x e_m)_r
                    let (dl, da) = ([dv[0], dv[1], dv[2]], [dv[3], dv[4], dv[5]]);
                    let (ml, ma) = ([mr[0], mr[1], mr[2]], [mr[3], mr[4], mr[5]]);
                    let mut x = add(
                        &add(&cross(&dl, &vl), &cross(&da, &w)),
                        &add(&cross(&ml, &al), &cross(&ma, &aw)),
                    );
                    if r < 6 {
                        // e_r . (tau x e_m) = (e_r x tau)_m
                        let t = if r < 3 { &tf } else { &tn };
                        let mut e = [0.0; 3];
                        e[r % 3] = 1.0;
                        x = sub(&x, &cross(&e, t));
                    }
                    // delta = 2 / |q|^2 (w u - a r + r x u) for dq = (a, u), q = (w, r): the
                    // quaternion columns are s (-x . r, w x + x x r)
                    let xr = cross(&x, &rv);
                    let row = &mut g[r * stride + 3..r * stride + 7];
                    row[0] = -s * dot(&x, &rv);
                    for c in 0..3 {
                        row[1 + c] = s * (qw * x[c] + xr[c]);
                    }
                }
            }
            RootJoint::Planar => {
                let (al0, al1) = (a[0] - gr[0], a[1] - gr[1]);
                for r in 0..nv {
                    let dv = &g[r * stride + off_v..r * stride + off_v + 2];
                    let mr = &mass[r * nv..r * nv + 2];
                    let mut x = dv[0] * v[1] - dv[1] * v[0] + mr[0] * al1 - mr[1] * al0;
                    // delta x tau = (-tau_y, tau_x) on the force rows
                    if r == 0 {
                        x -= tau0[1];
                    } else if r == 1 {
                        x += tau0[0];
                    }
                    g[r * stride + 2] = x;
                }
            }
        }
    }
}

/// The point `(q, v, a)` of the derivatives and the root rows of `RNEA` there.
#[derive(Clone, Copy)]
struct Point<'a> {
    q: &'a [f64],
    v: &'a [f64],
    a: &'a [f64],
    tau0: [f64; 6],
}

/// The partial derivatives of the inverse dynamics at a point.
#[derive(Debug, Clone, PartialEq)]
pub struct RneaPartials {
    /// `RNEA(q, v, a)` (nv), without damping or external forces.
    pub tau: DVector<f64>,
    /// `dtau/dq` (nv x nq), in the raw coordinates (quaternion entries included: the rotation is
    /// that of the normalised quaternion).
    pub dq: DMatrix<f64>,
    /// `dtau/dv` (nv x nv).
    pub dv: DMatrix<f64>,
    /// `dtau/da = M(q)` (nv x nv).
    pub mass: DMatrix<f64>,
}

/// The partial derivatives of [`rnea`] (no external forces) at `(q, v, a)` by the analytical
/// algorithm (see the module docs), with the mass matrix from the same pass. `q`: nq, `v`, `a`: nv.
/// Allocates its workspace (the RK4 Jacobians use the same pass without allocating).
pub fn rnea_derivatives(
    model: &Model,
    q: &[f64],
    v: &[f64],
    a: &[f64],
) -> Result<RneaPartials, ModelError> {
    let (nq, nv) = (model.nq, model.nv);
    check_len("q", nq, q.len())?;
    check_len("v", nv, v.len())?;
    check_len("a", nv, a.len())?;
    let mut data = Data::<f64>::new(model);
    let mut tau = vec![0.0; nv];
    rnea(model, &mut data, q, v, a, None, &mut tau)?;
    let mut w = RneaDerivWork::new(model);
    let nz = nq + nv;
    let mut g = vec![0.0; nv * nz];
    let mut m = vec![0.0; nv * nv];
    w.compute(
        model,
        &data,
        q,
        v,
        a,
        &mut g,
        nz,
        nq,
        &mut m,
        Some(&mut tau),
    );
    Ok(RneaPartials {
        tau: DVector::from_vec(tau),
        dq: DMatrix::from_fn(nv, nq, |r, c| g[r * nz + c]),
        dv: DMatrix::from_fn(nv, nv, |r, c| g[r * nz + nq + c]),
        mass: DMatrix::from_row_slice(nv, nv, &m),
    })
}
