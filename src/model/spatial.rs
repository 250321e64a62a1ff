//! Spatial algebra (Featherstone's 6D vectors, Pinocchio's conventions), generic over the scalar.
//!
//! Motion vectors are `(w, v)`: angular velocity and the linear velocity of the point at the frame
//! origin. Force vectors are `(n, f)`: moment about the frame origin and force. An [`Se3`] is the pose
//! of a frame B in a frame A: `p_A = rot * p_B + trans`; `act_*` maps B coordinates to A
//! coordinates and `act_inv_*` maps A to B.

use super::Scalar;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A spatial motion vector (twist or spatial acceleration): angular part first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion<T: Scalar> {
    /// Angular part.
    pub w: Vector3<T>,
    /// Linear part (velocity of the point at the frame origin).
    pub v: Vector3<T>,
}

/// A spatial force vector (wrench or momentum): moment about the frame origin first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Force<T: Scalar> {
    /// Moment about the frame origin.
    pub n: Vector3<T>,
    /// Force.
    pub f: Vector3<T>,
}

/// A rigid transform: the pose of frame B in frame A.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3<T: Scalar> {
    /// Rotation of B's axes in A.
    pub rot: Matrix3<T>,
    /// Position of B's origin in A.
    pub trans: Vector3<T>,
}

/// Rigid-body inertia in a body frame: mass, centre of mass and rotational inertia about the
/// centre of mass (body axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia<T: Scalar> {
    /// Mass (kg).
    pub mass: T,
    /// Centre of mass in the body frame (m).
    pub com: Vector3<T>,
    /// Rotational inertia about the centre of mass, body axes (kg m^2).
    pub i_com: Matrix3<T>,
}

#[inline]
pub(crate) fn v3<T: Scalar>(v: &Vector3<f64>) -> Vector3<T> {
    Vector3::new(T::cst(v.x), T::cst(v.y), T::cst(v.z))
}

#[inline]
pub(crate) fn m3<T: Scalar>(m: &Matrix3<f64>) -> Matrix3<T> {
    m.map(T::cst)
}

/// Skew matrix `[a]x` with `[a]x b = a x b`.
#[inline]
pub fn skew<T: Scalar>(a: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -a.z, a.y, a.z, z, -a.x, -a.y, a.x, z)
}

impl<T: Scalar> Motion<T> {
    /// The zero motion.
    pub fn zero() -> Self {
        Motion {
            w: Vector3::zeros(),
            v: Vector3::zeros(),
        }
    }
    /// From angular and linear parts.
    pub fn new(w: Vector3<T>, v: Vector3<T>) -> Self {
        Motion { w, v }
    }
    /// As a 6-vector `[w; v]`.
    pub fn to_vector(&self) -> Vector6<T> {
        Vector6::new(self.w.x, self.w.y, self.w.z, self.v.x, self.v.y, self.v.z)
    }
    /// From a 6-vector `[w; v]`.
    pub fn from_vector(x: &Vector6<T>) -> Self {
        Motion {
            w: Vector3::new(x[0], x[1], x[2]),
            v: Vector3::new(x[3], x[4], x[5]),
        }
    }
    /// Motion cross product `self x m`.
    #[inline]
    pub fn cross(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            w: self.w.cross(&m.w),
            v: self.w.cross(&m.v) + self.v.cross(&m.w),
        }
    }
    /// Force cross product `self x* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force<T>) -> Force<T> {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }
    /// Power pairing `self . f`.
    #[inline]
    pub fn dot(&self, f: &Force<T>) -> T {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }
    /// Scaled by `s`.
    #[inline]
    pub fn scale(&self, s: T) -> Motion<T> {
        Motion {
            w: self.w * s,
            v: self.v * s,
        }
    }
}

impl<T: Scalar> std::ops::Add for Motion<T> {
    type Output = Motion<T>;
    #[inline]
    fn add(self, o: Motion<T>) -> Motion<T> {
        Motion {
            w: self.w + o.w,
            v: self.v + o.v,
        }
    }
}

impl<T: Scalar> std::ops::Sub for Motion<T> {
    type Output = Motion<T>;
    #[inline]
    fn sub(self, o: Motion<T>) -> Motion<T> {
        Motion {
            w: self.w - o.w,
            v: self.v - o.v,
        }
    }
}

impl<T: Scalar> Force<T> {
    /// The zero force.
    pub fn zero() -> Self {
        Force {
            n: Vector3::zeros(),
            f: Vector3::zeros(),
        }
    }
    /// From moment and force parts.
    pub fn new(n: Vector3<T>, f: Vector3<T>) -> Self {
        Force { n, f }
    }
    /// As a 6-vector `[n; f]`.
    pub fn to_vector(&self) -> Vector6<T> {
        Vector6::new(self.n.x, self.n.y, self.n.z, self.f.x, self.f.y, self.f.z)
    }
    /// From a 6-vector `[n; f]`.
    pub fn from_vector(x: &Vector6<T>) -> Self {
        Force {
            n: Vector3::new(x[0], x[1], x[2]),
            f: Vector3::new(x[3], x[4], x[5]),
        }
    }
}

impl<T: Scalar> std::ops::Add for Force<T> {
    type Output = Force<T>;
    #[inline]
    fn add(self, o: Force<T>) -> Force<T> {
        Force {
            n: self.n + o.n,
            f: self.f + o.f,
        }
    }
}

impl<T: Scalar> std::ops::Sub for Force<T> {
    type Output = Force<T>;
    #[inline]
    fn sub(self, o: Force<T>) -> Force<T> {
        Force {
            n: self.n - o.n,
            f: self.f - o.f,
        }
    }
}

impl<T: Scalar> Se3<T> {
    /// The identity transform.
    pub fn identity() -> Self {
        Se3 {
            rot: Matrix3::identity(),
            trans: Vector3::zeros(),
        }
    }
    /// From rotation and translation.
    pub fn new(rot: Matrix3<T>, trans: Vector3<T>) -> Self {
        Se3 { rot, trans }
    }
    /// Converts an f64 isometry.
    pub fn from_isometry(iso: &nalgebra::Isometry3<f64>) -> Self {
        Se3 {
            rot: m3(iso.rotation.to_rotation_matrix().matrix()),
            trans: v3(&iso.translation.vector),
        }
    }
    /// Composition `self * other`: the pose of C in A from B in A (self) and C in B (other).
    #[inline]
    pub fn compose(&self, other: &Se3<T>) -> Se3<T> {
        Se3 {
            rot: self.rot * other.rot,
            trans: self.rot * other.trans + self.trans,
        }
    }
    /// The inverse transform (pose of A in B).
    pub fn inverse(&self) -> Se3<T> {
        let rt = self.rot.transpose();
        Se3 {
            rot: rt,
            trans: -(rt * self.trans),
        }
    }
    /// A point given in B, in A.
    #[inline]
    pub fn act_point(&self, p: &Vector3<T>) -> Vector3<T> {
        self.rot * p + self.trans
    }
    /// A motion vector in B coordinates, in A coordinates.
    #[inline]
    pub fn act_motion(&self, m: &Motion<T>) -> Motion<T> {
        let w = self.rot * m.w;
        Motion {
            w,
            v: self.rot * m.v + self.trans.cross(&w),
        }
    }
    /// A motion vector in A coordinates, in B coordinates.
    #[inline]
    pub fn act_inv_motion(&self, m: &Motion<T>) -> Motion<T> {
        let rt = self.rot.transpose();
        Motion {
            w: rt * m.w,
            v: rt * (m.v - self.trans.cross(&m.w)),
        }
    }
    /// A force vector in B coordinates, in A coordinates.
    #[inline]
    pub fn act_force(&self, f: &Force<T>) -> Force<T> {
        let ff = self.rot * f.f;
        Force {
            n: self.rot * f.n + self.trans.cross(&ff),
            f: ff,
        }
    }
    /// A force vector in A coordinates, in B coordinates.
    #[inline]
    pub fn act_inv_force(&self, f: &Force<T>) -> Force<T> {
        let rt = self.rot.transpose();
        Force {
            n: rt * (f.n - self.trans.cross(&f.f)),
            f: rt * f.f,
        }
    }
    /// A spatial inertia (6x6, `[n; f] = I [w; v]`) in B coordinates, in A coordinates:
    /// `Xf I Xf^T`.
    pub fn act_inertia6(&self, i: &Matrix6<T>) -> Matrix6<T> {
        let r = &self.rot;
        let rt = r.transpose();
        let a: Matrix3<T> = r * i.fixed_view::<3, 3>(0, 0) * rt;
        let b: Matrix3<T> = r * i.fixed_view::<3, 3>(0, 3) * rt;
        let c: Matrix3<T> = r * i.fixed_view::<3, 3>(3, 3) * rt;
        let t = skew(&self.trans);
        let tc = t * c;
        let ur = b + tc;
        let ul = a + t * b.transpose() - b * t - tc * t;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&ul);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&ur);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&ur.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&c);
        out
    }
}

impl<T: Scalar> Inertia<T> {
    /// Zero mass.
    pub fn zero() -> Self {
        Inertia {
            mass: T::zero(),
            com: Vector3::zeros(),
            i_com: Matrix3::zeros(),
        }
    }
    /// Momentum `I m` of the body moving with twist `m` (body frame).
    #[inline]
    pub fn mul_motion(&self, m: &Motion<T>) -> Force<T> {
        let lin = (m.v - self.com.cross(&m.w)) * self.mass;
        Force {
            n: self.i_com * m.w + self.com.cross(&lin),
            f: lin,
        }
    }
    /// The 6x6 matrix `[[I_c - m [c]x^2, m [c]x], [-m [c]x, m 1]]`.
    pub fn matrix(&self) -> Matrix6<T> {
        let c = skew(&self.com);
        let mc = c * self.mass;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(self.i_com - mc * c));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&mc);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-mc));
        out.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.mass));
        out
    }
}

impl Inertia<f64> {
    /// Sum of two inertias given in the same frame (parallel-axis theorem).
    pub fn combine(&self, other: &Inertia<f64>) -> Inertia<f64> {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            return Inertia::zero();
        }
        let c = (self.com * self.mass + other.com * other.mass) / m;
        let shift = |i: &Inertia<f64>| {
            let d = i.com - c;
            i.i_com + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * i.mass
        };
        Inertia {
            mass: m,
            com: c,
            i_com: shift(self) + shift(other),
        }
    }

    /// This inertia (given in frame B) expressed in frame A, where `pose` is B in A.
    pub fn transformed(&self, pose: &Se3<f64>) -> Inertia<f64> {
        Inertia {
            mass: self.mass,
            com: pose.act_point(&self.com),
            i_com: pose.rot * self.i_com * pose.rot.transpose(),
        }
    }
}

/// Multiplies a 6x6 matrix with a motion given as a 6-vector in `[w; v]` order: `M [w; v]`.
#[inline]
pub(crate) fn mat6_mul_motion<T: Scalar>(m: &Matrix6<T>, x: &Motion<T>) -> Force<T> {
    Force::from_vector(&(m * x.to_vector()))
}
