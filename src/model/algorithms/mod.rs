//! Rigid-body algorithms as free functions over `(model, data, ...)`, generic over the scalar.
//!
//! Every function checks the lengths of its arguments and returns [`ModelError::Dimension`] on a
//! mismatch. Kinematic quantities (poses, twists, accelerations) are left in [`Data`] (documented
//! per function); the main result goes to the caller's output argument.

mod forward;
mod inverse;
mod kinematics;

pub use forward::*;
pub use inverse::*;
pub use kinematics::*;

use super::build::{BodyJoint, Model};
use super::spatial::{m3, skew, v3, Force, Inertia, Motion, OriginInertia, Se3};
use super::{ModelError, Scalar};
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

pub(super) fn gravity_accel<T: Scalar>(data: &Data<T>) -> Motion<T> {
    Motion {
        w: Vector3::zeros(),
        v: -data.gravity,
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
