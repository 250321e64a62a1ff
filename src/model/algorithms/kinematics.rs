//! Kinematics: joint placements, world poses, twists; frame poses, velocities, accelerations
//! and Jacobians; centre of mass and momentum.

use super::*;
use crate::model::build::{BodyJoint, Model, RootJoint};
use crate::model::spatial::{m3, mv3, v3, Force, Motion, Se3};
use crate::model::{check_len, ModelError, Scalar};
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3, Vector6};

/// Joint placements, world poses and the root's motion subspace from `q`.
pub(super) fn kinematics_pos<T: Scalar>(model: &Model, data: &mut Data<T>, q: &[T]) {
    let z = T::zero();
    let one = T::one();
    // root
    let root = match model.root {
        RootJoint::Fixed => Se3::identity(),
        RootJoint::Floating => {
            let r = quat_matrix(q[3], q[4], q[5], q[6]);
            Se3 {
                rot: r,
                trans: Vector3::new(q[0], q[1], q[2]),
            }
        }
        RootJoint::Planar => {
            let (s, c) = q[2].sin_cos();
            Se3 {
                rot: Matrix3::new(c, -s, z, s, c, z, z, z, one),
                trans: Vector3::new(q[0], q[1], z),
            }
        }
    };
    match model.root {
        RootJoint::Fixed => {}
        RootJoint::Floating => {
            // columns: base.vx..vz -> (0; R^T e_j); base.wx..wz -> (R^T e_j; 0)
            let rt = root.rot.transpose();
            let mut s = Matrix6::zeros();
            s.fixed_view_mut::<3, 3>(3, 0).copy_from(&rt);
            s.fixed_view_mut::<3, 3>(0, 3).copy_from(&rt);
            data.root_s = s;
        }
        RootJoint::Planar => {
            let rt = root.rot.transpose();
            let mut s = Matrix6::zeros();
            s.fixed_view_mut::<3, 2>(3, 0)
                .copy_from(&rt.fixed_view::<3, 2>(0, 0));
            s[(2, 2)] = one;
            data.root_s = s;
        }
    }
    data.li_m_i[0] = root;
    data.o_m_i[0] = root;
    for i in 1..model.bodies.len() {
        let b = &model.bodies[i];
        let qi = q[b.iq];
        let p = &data.placement[i];
        let m = match b.joint {
            BodyJoint::Revolute { .. } => {
                // P R(axis, q) = P + s P K + (1 - c) P K^2 (Rodrigues)
                let (s, c) = qi.sin_cos();
                let omc = T::one() - c;
                let (pk, pk2) = (&data.pk[i], &data.pk2[i]);
                Se3 {
                    rot: Matrix3::from_fn(|r, k| {
                        p.rot[(r, k)] + pk[(r, k)] * s + pk2[(r, k)] * omc
                    }),
                    trans: p.trans,
                }
            }
            BodyJoint::Prismatic { .. } => Se3 {
                rot: p.rot,
                trans: p.trans + mv3(&p.rot, &(data.axis[i] * qi)),
            },
            BodyJoint::Root(_) => unreachable!("only body 0 has the root joint"),
        };
        data.li_m_i[i] = m;
        let parent = b.parent.unwrap_or(0);
        data.o_m_i[i] = data.o_m_i[parent].compose(&m);
    }
}

/// Twists and velocity-product accelerations from `v` (after [`kinematics_pos`]).
pub(super) fn kinematics_vel<T: Scalar>(model: &Model, data: &mut Data<T>, v: &[T]) {
    let k = model.root.nv();
    let mut v0 = Motion::zero();
    for j in 0..k {
        v0 = v0 + root_col(data, j).scale(v[j]);
    }
    data.v[0] = v0;
    // d/dt (R^T) applied to the world-frame base velocity: c = (0, -w_b x v_b)
    data.c[0] = Motion {
        w: Vector3::zeros(),
        v: -v0.w.cross(&v0.v),
    };
    for i in 1..model.bodies.len() {
        let b = &model.bodies[i];
        let parent = b.parent.unwrap_or(0);
        let vj = joint_s(model, data, i).scale(v[b.iv]);
        let vi = data.li_m_i[i].act_inv_motion(&data.v[parent]) + vj;
        data.v[i] = vi;
        data.c[i] = vi.cross(&vj);
    }
}

/// Forward kinematics: after the call `data.li_m_i`, `data.o_m_i` hold every body's pose and,
/// when `v` is given, `data.v` its twist (body frame). `q`: nq, `v`: nv.
pub fn forward_kinematics<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: Option<&[T]>,
) -> Result<(), ModelError> {
    data.check(model)?;
    check_len("q", model.nq, q.len())?;
    kinematics_pos(model, data, q);
    if let Some(v) = v {
        check_len("v", model.nv, v.len())?;
        kinematics_vel(model, data, v);
    }
    Ok(())
}
/// World pose of a frame (after [`forward_kinematics`]).
pub fn frame_pose<T: Scalar>(model: &Model, data: &Data<T>, frame: usize) -> Se3<T> {
    let fr = &model.frames[frame];
    data.o_m_i[fr.body].compose(&Se3 {
        rot: m3(&fr.placement.rot),
        trans: v3(&fr.placement.trans),
    })
}

/// Velocity of a frame (after [`forward_kinematics`] with `v`): `(angular, linear)` in world axes,
/// the linear part being the velocity of the frame origin.
pub fn frame_velocity<T: Scalar>(model: &Model, data: &Data<T>, frame: usize) -> Motion<T> {
    let fr = &model.frames[frame];
    let p = frame_pose(model, data, frame).trans;
    let mw = data.o_m_i[fr.body].act_motion(&data.v[fr.body]);
    Motion {
        w: mw.w,
        v: mw.v + mw.w.cross(&p),
    }
}

/// Frame Jacobian (6 x nv, angular rows first, world axes, at the frame origin): `[w; v_origin] =
/// J(q) v`. Rows 3..6 are the point Jacobian of the frame origin. Computes the kinematics.
pub fn frame_jacobian<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    frame: usize,
    jac: &mut DMatrix<T>,
) -> Result<(), ModelError> {
    forward_kinematics(model, data, q, None)?;
    frame_check(model, frame)?;
    if jac.nrows() != 6 || jac.ncols() != model.nv {
        return Err(ModelError::Dimension {
            what: "frame Jacobian (6 x nv)".into(),
            expected: 6 * model.nv,
            got: jac.len(),
        });
    }
    let p = frame_pose(model, data, frame).trans;
    jacobian_at(model, data, model.frames[frame].body, &p, jac);
    Ok(())
}

/// Jacobian of the velocity of the point `point` (in the frame's coordinates) fixed to `frame`:
/// 3 x nv, world axes. Computes the kinematics.
pub fn point_jacobian<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    frame: usize,
    point: &Vector3<T>,
    jac: &mut DMatrix<T>,
) -> Result<(), ModelError> {
    forward_kinematics(model, data, q, None)?;
    frame_check(model, frame)?;
    if jac.nrows() != 3 || jac.ncols() != model.nv {
        return Err(ModelError::Dimension {
            what: "point Jacobian (3 x nv)".into(),
            expected: 3 * model.nv,
            got: jac.len(),
        });
    }
    let p = frame_pose(model, data, frame).act_point(point);
    let mut full = DMatrix::zeros(6, model.nv);
    jacobian_at(model, data, model.frames[frame].body, &p, &mut full);
    jac.copy_from(&full.rows(3, 3));
    Ok(())
}

fn frame_check(model: &Model, frame: usize) -> Result<(), ModelError> {
    if frame < model.frames.len() {
        Ok(())
    } else {
        Err(ModelError::UnknownFrame {
            name: format!("#{frame}"),
            available: model
                .frames
                .iter()
                .map(|f| f.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
    }
}

/// Jacobian of the world-aligned twist at world point `p` of a point moving with `body`.
fn jacobian_at<T: Scalar>(
    model: &Model,
    data: &Data<T>,
    body: usize,
    p: &Vector3<T>,
    jac: &mut DMatrix<T>,
) {
    jac.fill(T::zero());
    let k = model.root.nv();
    let mut j = body;
    loop {
        let b = &model.bodies[j];
        let n = if j == 0 { k } else { 1 };
        for col in 0..n {
            let s = if j == 0 {
                root_col(data, col)
            } else {
                joint_s(model, data, j)
            };
            let mw = data.o_m_i[j].act_motion(&s);
            let lin = mw.v + mw.w.cross(p);
            for r in 0..3 {
                jac[(r, b.iv + col)] = mw.w[r];
                jac[(r + 3, b.iv + col)] = lin[r];
            }
        }
        match b.parent {
            Some(pb) => j = pb,
            None => break,
        }
    }
}

/// Generalized Jacobian of a frame (6 x nj, `nj = nv - root.nv()` joint coordinates): the
/// momentum-conserving map from joint rates to the
/// frame's twist (`[w; v_origin]`, world axes) of a free-floating robot with zero momentum,
/// `J* = J_m - J_0 H_0^-1 H_0m` (Umetani-Yoshida), with `H_0`, `H_0m` the base rows of `M(q)`.
/// For a fixed root, `J* = J_m`. Computes the kinematics.
pub fn generalized_jacobian<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    frame: usize,
    jac: &mut DMatrix<T>,
) -> Result<(), ModelError> {
    let k = model.root.nv();
    let nj = model.nv - k;
    if jac.nrows() != 6 || jac.ncols() != nj {
        return Err(ModelError::Dimension {
            what: "generalized Jacobian (6 x joint coordinates)".into(),
            expected: 6 * nj,
            got: jac.len(),
        });
    }
    let mut full = DMatrix::zeros(6, model.nv);
    frame_jacobian(model, data, q, frame, &mut full)?;
    jac.copy_from(&full.columns(k, nj));
    if k == 0 {
        return Ok(());
    }
    let mut m = std::mem::replace(&mut data.mass, DMatrix::zeros(0, 0));
    crba_inner(model, data, &mut m);
    let mut h0 = Matrix6::zeros();
    for r in 0..k {
        for c in 0..k {
            h0[(r, c)] = m[(r, c)];
        }
    }
    if !cholesky(&mut h0, k) {
        data.mass = m;
        return Err(ModelError::Singular(
            "the base block of the mass matrix is not positive definite".into(),
        ));
    }
    for col in 0..nj {
        let mut x = Vector6::zeros();
        for r in 0..k {
            x[r] = m[(r, k + col)];
        }
        cholesky_solve(&h0, k, &mut x);
        for r in 0..6 {
            let mut s = T::zero();
            for c in 0..k {
                s += full[(r, c)] * x[c];
            }
            jac[(r, col)] -= s;
        }
    }
    data.mass = m;
    Ok(())
}

/// Centre of mass of the whole robot in the world (after [`forward_kinematics`]); all bodies count,
/// a fixed root's too.
pub fn center_of_mass<T: Scalar>(model: &Model, data: &Data<T>) -> Vector3<T> {
    let mut total = T::zero();
    let mut sum = Vector3::zeros();
    for i in 0..model.bodies.len() {
        let inertia = &data.inertia[i];
        sum += data.o_m_i[i].act_point(&inertia.com) * inertia.mass;
        total += inertia.mass;
    }
    if total.re() > 0.0 {
        sum / total
    } else {
        sum
    }
}

/// Total momentum in world axes about the world origin (after [`forward_kinematics`] with `v`):
/// `f` is the linear momentum, `n` the angular momentum about the origin. The centroidal angular
/// momentum is `n - com x f`.
pub fn momentum<T: Scalar>(model: &Model, data: &Data<T>) -> Force<T> {
    let mut h = Force::zero();
    for i in 0..model.bodies.len() {
        let hi = data.inertia[i].mul_motion(&data.v[i]);
        h = h + data.o_m_i[i].act_force(&hi);
    }
    h
}

/// Frame acceleration `(angular, linear)` in world axes for `(q, v, qdd)` without gravity: the
/// linear part is the classical acceleration of the frame origin. With `qdd = 0` it is `J'(q, v) v`.
pub fn frame_acceleration<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    v: &[T],
    qdd: &[T],
    frame: usize,
) -> Result<Motion<T>, ModelError> {
    check_len("qdd", model.nv, qdd.len())?;
    forward_kinematics(model, data, q, Some(v))?;
    frame_check(model, frame)?;
    let mut scratch = vec![T::zero(); model.nv];
    rnea_inner(model, data, qdd, None, None, &mut scratch);
    let fr = &model.frames[frame];
    let b = fr.body;
    let r = v3::<T>(&fr.placement.trans);
    let (vb, ab) = (data.v[b], data.a[b]);
    let vel_p = vb.v + vb.w.cross(&r);
    let acc_local = ab.v + ab.w.cross(&r) + vb.w.cross(&vel_p);
    let rot = data.o_m_i[b].rot;
    Ok(Motion {
        w: mv3(&rot, &ab.w),
        v: mv3(&rot, &acc_local),
    })
}
