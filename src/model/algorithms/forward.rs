//! Forward dynamics: the articulated-body algorithm (ABA) and the efforts of the actuators and
//! the damping.

use super::*;
use crate::model::build::{Model, RootJoint};
use crate::model::spatial::{mat6_mul_motion, mm3, mtv3, mv3, Force, Motion};
use crate::model::{check_len, ModelError, Scalar};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// `I S_i` for the 1-DOF joint of body `i` and a symmetric 6x6 `I`: three of its columns.
#[inline]
fn inertia6_mul_axis<T: Scalar>(
    model: &Model,
    data: &Data<T>,
    i: usize,
    ia: &Matrix6<T>,
) -> Force<T> {
    let off = if is_prismatic(model, i) { 3 } else { 0 };
    let a = &data.axis[i];
    let col = |r: usize| ia[(r, off)] * a.x + ia[(r, off + 1)] * a.y + ia[(r, off + 2)] * a.z;
    Force {
        n: Vector3::new(col(0), col(1), col(2)),
        f: Vector3::new(col(3), col(4), col(5)),
    }
}

/// `I - u u^T / d` for a symmetric `I` (`dinv = 1 / d`): the articulated inertia a 1-DOF joint
/// passes to its parent.
#[inline]
fn rank1_downdate<T: Scalar>(ia: &Matrix6<T>, u: &Force<T>, dinv: T) -> Matrix6<T> {
    let uv = u.to_vector();
    let ud = uv * dinv;
    let mut out = *ia;
    for c in 0..6 {
        for r in c..6 {
            let x = ia[(r, c)] - uv[r] * ud[c];
            out[(r, c)] = x;
            out[(c, r)] = x;
        }
    }
    out
}

/// Articulated-body algorithm (O(n) forward dynamics): the acceleration `qdd` (nv) solving
/// `M(q) qdd + C(q, v) v + g(q) = tau + sum J_i^T fext_i`.
///
/// `q`: nq, `v`, `tau`, `qdd`: nv; `fext` as in [`rnea`]. Damping is not added here (see
/// [`forward_dynamics`]). Leaves twists and accelerations (offset by `-g`) in `data`.
pub fn aba<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: &[T],
    tau: &[T],
    fext: Option<&[Force<T>]>,
    qdd: &mut [T],
) -> Result<(), ModelError> {
    check_len("tau", model.nv, tau.len())?;
    check_len("qdd", model.nv, qdd.len())?;
    if let Some(f) = fext {
        check_len("fext (one wrench per body)", model.bodies.len(), f.len())?;
    }
    forward_kinematics(model, data, q, Some(v))?;
    aba_inner(model, data, tau, fext, qdd)
}

/// ABA after the kinematics (Featherstone; Pinocchio's `aba`): a backward pass of articulated
/// inertias with the 1-DOF joints' rank-1 updates, the root solve, and a forward pass of
/// accelerations. `qdd` gets the accelerations, `data.a` the body accelerations (offset by `-g`).
fn aba_inner<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    tau: &[T],
    fext: Option<&[Force<T>]>,
    qdd: &mut [T],
) -> Result<(), ModelError> {
    let nb = model.bodies.len();
    for i in 0..nb {
        data.ia[i] = data.inertia6[i];
        let inertia = &data.inertia[i];
        let mut p = data.v[i].cross_force(&inertia.mul_motion(&data.v[i]));
        if let Some(fe) = fext {
            p = p - fe[i];
        }
        data.pa[i] = p;
    }
    for i in (1..nb).rev() {
        aba_backward_joint(model, data, tau, i)?;
    }
    let aw = gravity_accel(data);
    let a0 = data.li_m_i[0].act_inv_motion(&aw);
    data.a[0] = match model.root {
        RootJoint::Fixed => a0,
        RootJoint::Floating => aba_root_floating(data, tau, a0 + data.c[0], qdd)?,
        RootJoint::Planar => aba_root_general(model, data, tau, a0 + data.c[0], qdd)?,
    };
    for i in 1..nb {
        let b = &model.bodies[i];
        let parent = b.parent.unwrap_or(0);
        let ap = data.li_m_i[i].act_inv_motion(&data.a[parent]) + data.c[i];
        let ui = &data.u[i];
        let acc = (data.uu[i] - (ui.n.dot(&ap.w) + ui.f.dot(&ap.v))) * data.dinv[i];
        qdd[b.iv] = acc;
        data.a[i] = ap + joint_s(model, data, i).scale(acc);
    }
    Ok(())
}

/// ABA's backward step at the 1-DOF joint of body `i`: `U = I_a S`, `D = S^T U`,
/// `u = tau - S^T p_a`, then `I_a - U U^T / D` and `p_a + I_a' c + U u / D` go to the parent.
#[inline]
fn aba_backward_joint<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    tau: &[T],
    i: usize,
) -> Result<(), ModelError> {
    let b = &model.bodies[i];
    let u = inertia6_mul_axis(model, data, i, &data.ia[i]);
    let d = joint_dot(model, data, i, &u);
    if d.re().is_nan() || d.re() <= 0.0 {
        return Err(ModelError::Singular(format!(
            "joint '{}' moves no mass (articulated inertia {})",
            b.joint_name,
            d.re()
        )));
    }
    let dinv = T::one() / d;
    let uu = tau[b.iv] - joint_dot(model, data, i, &data.pa[i]);
    data.u[i] = u;
    data.dinv[i] = dinv;
    data.uu[i] = uu;
    let parent = b.parent.unwrap_or(0);
    if parent == 0 && model.root == RootJoint::Fixed {
        return Ok(());
    }
    let ia = rank1_downdate(&data.ia[i], &u, dinv);
    let ud = uu * dinv;
    let pa = data.pa[i]
        + mat6_mul_motion(&ia, &data.c[i])
        + Force {
            n: u.n * ud,
            f: u.f * ud,
        };
    let x = data.li_m_i[i];
    x.add_act_inertia6(&ia, &mut data.ia[parent]);
    data.pa[parent] = data.pa[parent] + x.act_force(&pa);
    Ok(())
}

/// The inverse of a symmetric positive definite 3x3 `a` (by cofactors), `None` if a leading
/// principal minor is not positive.
#[inline]
fn spd3_inverse<T: Scalar>(a: &Matrix3<T>) -> Option<Matrix3<T>> {
    let c00 = a[(1, 1)] * a[(2, 2)] - a[(1, 2)] * a[(1, 2)];
    let c01 = a[(0, 2)] * a[(1, 2)] - a[(0, 1)] * a[(2, 2)];
    let c02 = a[(0, 1)] * a[(1, 2)] - a[(0, 2)] * a[(1, 1)];
    let c11 = a[(0, 0)] * a[(2, 2)] - a[(0, 2)] * a[(0, 2)];
    let c12 = a[(0, 1)] * a[(0, 2)] - a[(0, 0)] * a[(1, 2)];
    let c22 = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(0, 1)];
    let det = a[(0, 0)] * c00 + a[(0, 1)] * c01 + a[(0, 2)] * c02;
    let pd = |x: T| !x.re().is_nan() && x.re() > 0.0;
    if !(pd(a[(0, 0)]) && pd(c22) && pd(det)) {
        return None;
    }
    let inv = T::one() / det;
    let (i00, i01, i02) = (c00 * inv, c01 * inv, c02 * inv);
    let (i11, i12, i22) = (c11 * inv, c12 * inv, c22 * inv);
    Some(Matrix3::new(i00, i01, i02, i01, i11, i12, i02, i12, i22))
}

/// The floating root's solve. Its motion subspace `S` (body frame, world-frame coordinates) is
/// square and orthogonal (`S^-1 = S^T`), so ABA's root equation `I_a (a0 + S qdd0) + p_a = S tau0`
/// is solved for the body acceleration `a = I_a^-1 (S tau0 - p_a)` and `qdd0 = S^T (a - a0)`.
/// `a0` is the acceleration at `qdd0 = 0`. With `I_a = [[A, B], [B^T, C]]` the solve is by blocks:
/// `a.v = C^-1 (r.f - B^T a.w)`, `(A - B C^-1 B^T) a.w = r.n - B C^-1 r.f` (two 3x3 inverses, no
/// square roots). Returns `a`.
fn aba_root_floating<T: Scalar>(
    data: &Data<T>,
    tau: &[T],
    a0: Motion<T>,
    qdd: &mut [T],
) -> Result<Motion<T>, ModelError> {
    let r = &data.li_m_i[0].rot;
    let s_tau = Force {
        n: mtv3(r, &Vector3::new(tau[3], tau[4], tau[5])),
        f: mtv3(r, &Vector3::new(tau[0], tau[1], tau[2])),
    };
    let rhs = s_tau - data.pa[0];
    let ia = &data.ia[0];
    let blk = |r0: usize, c0: usize| Matrix3::from_fn(|i, j| ia[(r0 + i, c0 + j)]);
    let (ba, bb, bc) = (blk(0, 0), blk(0, 3), blk(3, 3));
    let singular = || {
        ModelError::Singular("the root body's articulated inertia is not positive definite".into())
    };
    let ci = spd3_inverse(&bc).ok_or_else(singular)?;
    let e = mm3(&bb, &ci);
    // Schur complement A - E B^T (symmetric)
    let schur = Matrix3::from_fn(|i, j| {
        ba[(i, j)] - (e[(i, 0)] * bb[(j, 0)] + e[(i, 1)] * bb[(j, 1)] + e[(i, 2)] * bb[(j, 2)])
    });
    let si = spd3_inverse(&schur).ok_or_else(singular)?;
    let aw = mv3(&si, &(rhs.n - mv3(&e, &rhs.f)));
    let av = mv3(&ci, &(rhs.f - mtv3(&bb, &aw)));
    let a = Motion { w: aw, v: av };
    let da = a - a0;
    let lin = mv3(r, &da.v);
    let ang = mv3(r, &da.w);
    qdd[..3].copy_from_slice(lin.as_slice());
    qdd[3..6].copy_from_slice(ang.as_slice());
    Ok(a)
}

/// The root solve for a root joint with `k < 6` columns `S` (planar): `U = I_a S`,
/// `D = S^T U` (3x3 inverse; Cholesky for other sizes), `qdd0 = D^-1 (tau0 - S^T p_a - U^T a0)`.
/// Returns `a0 + S qdd0`.
fn aba_root_general<T: Scalar>(
    model: &Model,
    data: &Data<T>,
    tau: &[T],
    a0: Motion<T>,
    qdd: &mut [T],
) -> Result<Motion<T>, ModelError> {
    let k = model.root.nv();
    let mut u = [Force::zero(); 6];
    for c in 0..k {
        u[c] = mat6_mul_motion(&data.ia[0], &root_col(data, c));
    }
    let mut d = Matrix6::zeros();
    for r in 0..k {
        for c in 0..=r {
            let v = root_col(data, r).dot(&u[c]);
            d[(r, c)] = v;
            d[(c, r)] = v;
        }
    }
    let singular = || {
        ModelError::Singular("the root body's articulated inertia is not positive definite".into())
    };
    let mut rhs = Vector6::zeros();
    for j in 0..k {
        rhs[j] = tau[j] - root_col(data, j).dot(&data.pa[0]) - a0.dot(&u[j]);
    }
    if k == 3 {
        // the planar root: one 3x3 inverse (no square roots)
        let di = spd3_inverse(&Matrix3::from_fn(|r, c| d[(r, c)])).ok_or_else(singular)?;
        let x = mv3(&di, &Vector3::new(rhs[0], rhs[1], rhs[2]));
        rhs[0] = x.x;
        rhs[1] = x.y;
        rhs[2] = x.z;
    } else {
        if !cholesky(&mut d, k) {
            return Err(singular());
        }
        cholesky_solve(&d, k, &mut rhs);
    }
    let mut a = a0;
    for j in 0..k {
        qdd[j] = rhs[j];
        a = a + root_col(data, j).scale(rhs[j]);
    }
    Ok(a)
}

/// Forward dynamics with the model's viscous damping and the efforts `u` on the actuated joints
/// (nu; the base and passive joints get none): `qdd = M^-1 (S u - D v - h(q, v))` (nv).
pub fn forward_dynamics<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: &[T],
    u: &[T],
    qdd: &mut [T],
) -> Result<(), ModelError> {
    check_len("u", model.nu, u.len())?;
    check_len("v", model.nv, v.len())?;
    check_len("qdd", model.nv, qdd.len())?;
    let mut tau = vec![T::zero(); model.nv];
    forward_kinematics(model, data, q, Some(v))?;
    generalized_effort(model, v, u, &mut tau);
    aba_inner(model, data, &tau, None, qdd)
}

/// Generalized forces of the efforts and the damping: `tau = S u - D v` (nv).
pub fn generalized_effort<T: Scalar>(model: &Model, v: &[T], u: &[T], tau: &mut [T]) {
    for j in 0..model.nv {
        tau[j] = -(v[j] * model.damping[j]);
    }
    for (k, &j) in model.actuated_v.iter().enumerate() {
        tau[j] += u[k];
    }
}

/// Allocation-free forward dynamics for the hot path: `tau` is a scratch of length nv.
pub(crate) fn forward_dynamics_scratch<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: &[T],
    u: &[T],
    tau: &mut [T],
    qdd: &mut [T],
) -> Result<(), ModelError> {
    generalized_effort(model, v, u, tau);
    kinematics_pos(model, data, q);
    kinematics_vel(model, data, v);
    aba_inner(model, data, tau, None, qdd)
}
