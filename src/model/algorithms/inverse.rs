//! Inverse dynamics (RNEA), the bias forces and the mass matrix (CRBA).

use super::*;
use crate::model::build::Model;
use crate::model::spatial::{Force, Motion};
use crate::model::{check_len, ModelError, Scalar};
use nalgebra::DMatrix;

/// Recursive Newton-Euler: `tau = M(q) a + C(q, v) v + g(q) - sum J_i^T fext_i` (nv).
///
/// `q`: nq, `v`, `a`, `tau`: nv. `fext`, if given, has one wrench per body, in that body's frame
/// (moment about the body frame origin), applied to the body. Passive joint forces (damping) are not
/// included. Leaves twists, accelerations and joint forces in `data`.
pub fn rnea<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: &[T],
    a: &[T],
    fext: Option<&[Force<T>]>,
    tau: &mut [T],
) -> Result<(), ModelError> {
    check_len("a", model.nv, a.len())?;
    check_len("tau", model.nv, tau.len())?;
    if let Some(f) = fext {
        check_len("fext (one wrench per body)", model.bodies.len(), f.len())?;
    }
    forward_kinematics(model, data, q, Some(v))?;
    rnea_inner(model, data, a, fext, Some(gravity_accel(data)), tau);
    Ok(())
}

/// RNEA after the kinematics; `a_world` is the world's spatial acceleration (`-g` for gravity).
pub(super) fn rnea_inner<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    a: &[T],
    fext: Option<&[Force<T>]>,
    a_world: Option<Motion<T>>,
    tau: &mut [T],
) {
    let k = model.root.nv();
    let aw = a_world.unwrap_or_else(Motion::zero);
    let mut a0 = data.li_m_i[0].act_inv_motion(&aw) + data.c[0];
    for j in 0..k {
        a0 = a0 + root_col(data, j).scale(a[j]);
    }
    data.a[0] = a0;
    for i in 1..model.bodies.len() {
        let b = &model.bodies[i];
        let parent = b.parent.unwrap_or(0);
        let ai = data.li_m_i[i].act_inv_motion(&data.a[parent])
            + joint_s(model, data, i).scale(a[b.iv])
            + data.c[i];
        data.a[i] = ai;
    }
    for i in 0..model.bodies.len() {
        let inertia = &data.inertia[i];
        let mut f =
            inertia.mul_motion(&data.a[i]) + data.v[i].cross_force(&inertia.mul_motion(&data.v[i]));
        if let Some(fe) = fext {
            f = f - fe[i];
        }
        data.f[i] = f;
    }
    for i in (1..model.bodies.len()).rev() {
        let b = &model.bodies[i];
        tau[b.iv] = joint_s(model, data, i).dot(&data.f[i]);
        let parent = b.parent.unwrap_or(0);
        let fp = data.li_m_i[i].act_force(&data.f[i]);
        data.f[parent] = data.f[parent] + fp;
    }
    for j in 0..k {
        tau[j] = root_col(data, j).dot(&data.f[0]);
    }
}

/// Bias `h(q, v) = C(q, v) v + g(q)` (nv): RNEA at zero acceleration, without damping.
pub fn bias<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: &[T],
    h: &mut [T],
) -> Result<(), ModelError> {
    let zeros = vec![T::zero(); model.nv];
    rnea(model, data, q, v, &zeros, None, h)
}

/// Composite rigid-body algorithm: the joint-space mass matrix `M(q)` (nv x nv, symmetric), written
/// to `m`. Leaves the body poses in `data`.
pub fn crba<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    m: &mut DMatrix<T>,
) -> Result<(), ModelError> {
    data.check(model)?;
    check_len("q", model.nq, q.len())?;
    if m.nrows() != model.nv || m.ncols() != model.nv {
        return Err(ModelError::Dimension {
            what: format!("mass matrix ({}x{} given)", m.nrows(), m.ncols()),
            expected: model.nv * model.nv,
            got: m.len(),
        });
    }
    kinematics_pos(model, data, q);
    crba_inner(model, data, m);
    Ok(())
}

/// CRBA after the position kinematics (Pinocchio's `crba` with `Ycrb`): composite inertias in
/// origin form, then one force column `F = Ic_i S_i` per 1-DOF joint carried to the root, and the
/// root block `S_0^T Ic_0 S_0`.
pub(crate) fn crba_inner<T: Scalar>(model: &Model, data: &mut Data<T>, m: &mut DMatrix<T>) {
    let nb = model.bodies.len();
    let k = model.root.nv();
    data.ycrb.copy_from_slice(&data.inertia_o);
    for i in (1..nb).rev() {
        let parent = model.bodies[i].parent.unwrap_or(0);
        let y = data.ycrb[i].act(&data.li_m_i[i]);
        data.ycrb[parent].add_assign(&y);
    }
    m.fill(T::zero());
    for i in (1..nb).rev() {
        let ci = model.bodies[i].iv;
        let mut f = data.ycrb[i].mul_axis(&data.axis[i], is_prismatic(model, i));
        m[(ci, ci)] = joint_dot(model, data, i, &f);
        let mut j = i;
        loop {
            f = data.li_m_i[j].act_force(&f);
            j = model.bodies[j].parent.unwrap_or(0);
            if j == 0 {
                break;
            }
            let rj = model.bodies[j].iv;
            let val = joint_dot(model, data, j, &f);
            m[(rj, ci)] = val;
            m[(ci, rj)] = val;
        }
        for r in 0..k {
            let val = root_col(data, r).dot(&f);
            m[(r, ci)] = val;
            m[(ci, r)] = val;
        }
    }
    for c in 0..k {
        let f = data.ycrb[0].mul_motion(&root_col(data, c));
        for r in 0..=c {
            let val = root_col(data, r).dot(&f);
            m[(r, c)] = val;
            m[(c, r)] = val;
        }
    }
}
