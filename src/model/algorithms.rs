//! Rigid-body algorithms as free functions over `(model, data, ...)`, generic over the scalar.
//!
//! Every function checks the lengths of its arguments and returns [`ModelError::Dimension`] on a
//! mismatch. Kinematic quantities (poses, twists, accelerations) are left in [`Data`] (documented
//! per function); the main result goes to the caller's output argument.

use super::build::{BodyJoint, Model, RootJoint};
use super::spatial::{
    m3, mat6_mul_motion, mm3, mtv3, mv3, skew, v3, Force, Inertia, Motion, OriginInertia, Se3,
};
use super::{check_len, ModelError, Scalar};
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3, Vector6};

/// Reusable workspace for one [`Model`] and one scalar type (Pinocchio's `Data`).
/// Build it once with [`Data::new`]; every algorithm overwrites what it uses.
#[derive(Debug, Clone)]
pub struct Data<T: Scalar> {
    model_id: u64,
    placement: Vec<Se3<T>>,
    axis: Vec<Vector3<T>>,
    inertia: Vec<Inertia<T>>,
    inertia6: Vec<Matrix6<T>>,
    /// Body inertias about the body frame origin (CRBA's representation).
    inertia_o: Vec<OriginInertia<T>>,
    /// Composite inertias (CRBA), body frame.
    ycrb: Vec<OriginInertia<T>>,
    gravity: Vector3<T>,
    /// Pose of each body in its parent body (the root's: in the world).
    pub li_m_i: Vec<Se3<T>>,
    /// World pose of each body.
    pub o_m_i: Vec<Se3<T>>,
    /// Twist of each body, in its own frame.
    pub v: Vec<Motion<T>>,
    /// Spatial acceleration of each body in its own frame, offset by `-gravity` (RNEA/ABA).
    pub a: Vec<Motion<T>>,
    /// Velocity-product acceleration of each joint, body frame.
    pub c: Vec<Motion<T>>,
    /// Net spatial force transmitted by each joint (RNEA), body frame.
    pub f: Vec<Force<T>>,
    ia: Vec<Matrix6<T>>,
    pa: Vec<Force<T>>,
    u: Vec<Force<T>>,
    dinv: Vec<T>,
    uu: Vec<T>,
    /// Motion subspace of the root joint (body frame), columns `0..root.nv()`.
    root_s: Matrix6<T>,
    /// Mass matrix scratch (nv x nv).
    mass: DMatrix<T>,
    /// Per revolute joint, `P K` and `P K^2` with `P` the joint placement's rotation and `K` the
    /// axis' skew matrix: the joint rotation is `P (I + s K + (1 - c) K^2)`.
    pk: Vec<Matrix3<T>>,
    pk2: Vec<Matrix3<T>>,
}

impl<T: Scalar> Data<T> {
    /// A workspace for `model`.
    pub fn new(model: &Model) -> Data<T> {
        let nb = model.bodies.len();
        let axis = model
            .bodies
            .iter()
            .map(|b| match b.joint {
                BodyJoint::Revolute { axis } | BodyJoint::Prismatic { axis } => v3(&axis),
                BodyJoint::Root(_) => Vector3::zeros(),
            })
            .collect();
        let inertia: Vec<Inertia<T>> = model
            .bodies
            .iter()
            .map(|b| Inertia {
                mass: T::cst(b.inertia.mass),
                com: v3(&b.inertia.com),
                i_com: m3(&b.inertia.i_com),
            })
            .collect();
        Data {
            model_id: model.id,
            placement: model
                .bodies
                .iter()
                .map(|b| Se3 {
                    rot: m3(&b.placement.rot),
                    trans: v3(&b.placement.trans),
                })
                .collect(),
            axis,
            inertia6: inertia.iter().map(|i| i.matrix()).collect(),
            inertia_o: inertia.iter().map(OriginInertia::from_inertia).collect(),
            ycrb: vec![OriginInertia::from_inertia(&Inertia::zero()); nb],
            inertia,
            gravity: v3(&model.gravity),
            li_m_i: vec![Se3::identity(); nb],
            o_m_i: vec![Se3::identity(); nb],
            v: vec![Motion::zero(); nb],
            a: vec![Motion::zero(); nb],
            c: vec![Motion::zero(); nb],
            f: vec![Force::zero(); nb],
            ia: vec![Matrix6::zeros(); nb],
            pa: vec![Force::zero(); nb],
            u: vec![Force::zero(); nb],
            dinv: vec![T::zero(); nb],
            uu: vec![T::zero(); nb],
            root_s: Matrix6::zeros(),
            mass: DMatrix::zeros(model.nv, model.nv),
            pk: model
                .bodies
                .iter()
                .map(|b| m3(&(b.placement.rot * skew(&axis_of(b)))))
                .collect(),
            pk2: model
                .bodies
                .iter()
                .map(|b| {
                    let k = skew(&axis_of(b));
                    m3(&(b.placement.rot * (k * k)))
                })
                .collect(),
        }
    }

    /// Checks that this workspace was built for `model` (Pinocchio's `checkData`).
    pub fn check(&self, model: &Model) -> Result<(), ModelError> {
        if self.model_id == model.id {
            Ok(())
        } else {
            Err(ModelError::DataMismatch)
        }
    }
}

/// The joint axis of a body (zero for the root).
fn axis_of(b: &super::build::Body) -> Vector3<f64> {
    match b.joint {
        BodyJoint::Revolute { axis } | BodyJoint::Prismatic { axis } => axis,
        BodyJoint::Root(_) => Vector3::zeros(),
    }
}

/// Rotation matrix of the quaternion `(w, x, y, z)` after normalisation.
pub(crate) fn quat_matrix<T: Scalar>(w: T, x: T, y: T, z: T) -> Matrix3<T> {
    let s = T::cst(2.0) / (w * w + x * x + y * y + z * z);
    let one = T::one();
    Matrix3::new(
        one - s * (y * y + z * z),
        s * (x * y - w * z),
        s * (x * z + w * y),
        s * (x * y + w * z),
        one - s * (x * x + z * z),
        s * (y * z - w * x),
        s * (x * z - w * y),
        s * (y * z + w * x),
        one - s * (x * x + y * y),
    )
}

/// The motion subspace column of a 1-DOF joint (body frame).
#[inline]
fn joint_s<T: Scalar>(model: &Model, data: &Data<T>, i: usize) -> Motion<T> {
    match model.bodies[i].joint {
        BodyJoint::Prismatic { .. } => Motion {
            w: Vector3::zeros(),
            v: data.axis[i],
        },
        _ => Motion {
            w: data.axis[i],
            v: Vector3::zeros(),
        },
    }
}

#[inline]
fn root_col<T: Scalar>(data: &Data<T>, k: usize) -> Motion<T> {
    let c = data.root_s.column(k);
    Motion {
        w: Vector3::new(c[0], c[1], c[2]),
        v: Vector3::new(c[3], c[4], c[5]),
    }
}

/// Joint placements, world poses and the root's motion subspace from `q`.
fn kinematics_pos<T: Scalar>(model: &Model, data: &mut Data<T>, q: &[T]) {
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
fn kinematics_vel<T: Scalar>(model: &Model, data: &mut Data<T>, v: &[T]) {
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

fn gravity_accel<T: Scalar>(data: &Data<T>) -> Motion<T> {
    Motion {
        w: Vector3::zeros(),
        v: -data.gravity,
    }
}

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
fn rnea_inner<T: Scalar>(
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

/// True when body `i` (`i >= 1`) is moved by a prismatic joint.
#[inline]
fn is_prismatic(model: &Model, i: usize) -> bool {
    matches!(model.bodies[i].joint, BodyJoint::Prismatic { .. })
}

/// `S_i . f` for the 1-DOF joint of body `i`: one 3-vector dot product.
#[inline]
fn joint_dot<T: Scalar>(model: &Model, data: &Data<T>, i: usize, f: &Force<T>) -> T {
    if is_prismatic(model, i) {
        data.axis[i].dot(&f.f)
    } else {
        data.axis[i].dot(&f.n)
    }
}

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

/// In-place Cholesky of the leading `k x k` block of `a` (lower factor); `false` if not positive
/// definite.
fn cholesky<T: Scalar>(a: &mut Matrix6<T>, k: usize) -> bool {
    for j in 0..k {
        let mut d = a[(j, j)];
        for p in 0..j {
            d -= a[(j, p)] * a[(j, p)];
        }
        if d.re().is_nan() || d.re() <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..k {
            let mut s = a[(i, j)];
            for p in 0..j {
                s -= a[(i, p)] * a[(j, p)];
            }
            a[(i, j)] = s / d;
        }
    }
    true
}

/// Solves `L L^T x = b` for the leading `k` entries.
fn cholesky_solve<T: Scalar>(l: &Matrix6<T>, k: usize, b: &mut Vector6<T>) {
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= l[(i, p)] * b[p];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..k).rev() {
        let mut s = b[i];
        for p in i + 1..k {
            s -= l[(p, i)] * b[p];
        }
        b[i] = s / l[(i, i)];
    }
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
