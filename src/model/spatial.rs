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

// Small fixed-size products written out: nalgebra's generic gemm/gemv path (`y = a A x + b y`)
// dominates the cost with dual numbers.

/// `m v`.
#[inline]
pub fn mv3<T: Scalar>(m: &Matrix3<T>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::new(
        m[(0, 0)] * v.x + m[(0, 1)] * v.y + m[(0, 2)] * v.z,
        m[(1, 0)] * v.x + m[(1, 1)] * v.y + m[(1, 2)] * v.z,
        m[(2, 0)] * v.x + m[(2, 1)] * v.y + m[(2, 2)] * v.z,
    )
}

/// `m^T v`.
#[inline]
pub fn mtv3<T: Scalar>(m: &Matrix3<T>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::new(
        m[(0, 0)] * v.x + m[(1, 0)] * v.y + m[(2, 0)] * v.z,
        m[(0, 1)] * v.x + m[(1, 1)] * v.y + m[(2, 1)] * v.z,
        m[(0, 2)] * v.x + m[(1, 2)] * v.y + m[(2, 2)] * v.z,
    )
}

/// `a b`.
#[inline]
pub fn mm3<T: Scalar>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    Matrix3::from_fn(|r, c| a[(r, 0)] * b[(0, c)] + a[(r, 1)] * b[(1, c)] + a[(r, 2)] * b[(2, c)])
}

/// `a b^T`.
#[inline]
pub fn mmt3<T: Scalar>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    Matrix3::from_fn(|r, c| a[(r, 0)] * b[(c, 0)] + a[(r, 1)] * b[(c, 1)] + a[(r, 2)] * b[(c, 2)])
}

/// `m x` for a 6x6 matrix.
#[inline]
pub fn mv6<T: Scalar>(m: &Matrix6<T>, x: &Vector6<T>) -> Vector6<T> {
    Vector6::from_fn(|r, _| {
        let mut s = m[(r, 0)] * x[0];
        for c in 1..6 {
            s += m[(r, c)] * x[c];
        }
        s
    })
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
            rot: mm3(&self.rot, &other.rot),
            trans: mv3(&self.rot, &other.trans) + self.trans,
        }
    }
    /// The inverse transform (pose of A in B).
    pub fn inverse(&self) -> Se3<T> {
        let rt = self.rot.transpose();
        Se3 {
            rot: rt,
            trans: -mv3(&rt, &self.trans),
        }
    }
    /// A point given in B, in A.
    #[inline]
    pub fn act_point(&self, p: &Vector3<T>) -> Vector3<T> {
        mv3(&self.rot, p) + self.trans
    }
    /// A motion vector in B coordinates, in A coordinates.
    #[inline]
    pub fn act_motion(&self, m: &Motion<T>) -> Motion<T> {
        let w = mv3(&self.rot, &m.w);
        Motion {
            w,
            v: mv3(&self.rot, &m.v) + self.trans.cross(&w),
        }
    }
    /// A motion vector in A coordinates, in B coordinates.
    #[inline]
    pub fn act_inv_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            w: mtv3(&self.rot, &m.w),
            v: mtv3(&self.rot, &(m.v - self.trans.cross(&m.w))),
        }
    }
    /// A force vector in B coordinates, in A coordinates.
    #[inline]
    pub fn act_force(&self, f: &Force<T>) -> Force<T> {
        let ff = mv3(&self.rot, &f.f);
        Force {
            n: mv3(&self.rot, &f.n) + self.trans.cross(&ff),
            f: ff,
        }
    }
    /// A force vector in A coordinates, in B coordinates.
    #[inline]
    pub fn act_inv_force(&self, f: &Force<T>) -> Force<T> {
        Force {
            n: mtv3(&self.rot, &(f.n - self.trans.cross(&f.f))),
            f: mtv3(&self.rot, &f.f),
        }
    }
    /// A spatial inertia (6x6, `[n; f] = I [w; v]`, symmetric) in B coordinates, in A
    /// coordinates: `Xf I Xf^T`.
    pub fn act_inertia6(&self, i: &Matrix6<T>) -> Matrix6<T> {
        let mut out = Matrix6::zeros();
        self.add_act_inertia6(i, &mut out);
        out
    }

    /// `acc += Xf I Xf^T` for a symmetric spatial inertia `I` in B coordinates (the articulated
    /// inertia pass of ABA). With the blocks `I = [[A, B], [B^T, C]]` rotated (`A' = R A R^T`, ...)
    /// and `[t]` the skew of the translation: `ur = B' + [t] C'`, `ul = A' + [t] B'^T - ur [t]`,
    /// `lr = C'`; the skew products are written as cross products.
    pub fn add_act_inertia6(&self, i: &Matrix6<T>, acc: &mut Matrix6<T>) {
        let r = &self.rot;
        let a = rot_sym3(r, &i.fixed_view::<3, 3>(0, 0).into_owned());
        let b = mmt3(&mm3(r, &i.fixed_view::<3, 3>(0, 3).into_owned()), r);
        let c = rot_sym3(r, &i.fixed_view::<3, 3>(3, 3).into_owned());
        let t = &self.trans;
        // ur = B' + [t] C' (column-wise t x c_j)
        let tc = skew_mul3(t, &c);
        let ur = b + tc;
        // [t] B'^T (column j: t x row_j(B')) and ur [t] (row r: row_r(ur) x t)
        let tbt = skew_mul3(t, &b.transpose());
        let urt = -skew_mul3(t, &ur.transpose()).transpose();
        let ul = a + tbt - urt;
        for col in 0..3 {
            for row in 0..3 {
                acc[(row, col)] += ul[(row, col)];
                acc[(row, col + 3)] += ur[(row, col)];
                acc[(col + 3, row)] += ur[(row, col)];
                acc[(row + 3, col + 3)] += c[(row, col)];
            }
        }
    }
}

/// `[t]x m`, column by column as `t x m_j`.
#[inline]
fn skew_mul3<T: Scalar>(t: &Vector3<T>, m: &Matrix3<T>) -> Matrix3<T> {
    let mut out = Matrix3::zeros();
    for j in 0..3 {
        let (x, y, z) = (m[(0, j)], m[(1, j)], m[(2, j)]);
        out[(0, j)] = t.y * z - t.z * y;
        out[(1, j)] = t.z * x - t.x * z;
        out[(2, j)] = t.x * y - t.y * x;
    }
    out
}

/// `r s r^T` for a symmetric `s` (only the upper triangle is computed, then mirrored).
#[inline]
fn rot_sym3<T: Scalar>(r: &Matrix3<T>, s: &Matrix3<T>) -> Matrix3<T> {
    let rs = mm3(r, s);
    let mut out = Matrix3::zeros();
    for row in 0..3 {
        for col in row..3 {
            let x = rs[(row, 0)] * r[(col, 0)]
                + rs[(row, 1)] * r[(col, 1)]
                + rs[(row, 2)] * r[(col, 2)];
            out[(row, col)] = x;
            out[(col, row)] = x;
        }
    }
    out
}

/// A rigid-body inertia about the frame origin (Pinocchio's CRBA representation): mass `m`, first
/// moment `h = m c` and the rotational inertia about the origin `I_o = I_c - m [c]x^2`
/// (symmetric). Sums of bodies given in one frame are plain sums, and a change of frame costs two
/// 3x3 products, so CRBA composes these instead of 6x6 matrices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OriginInertia<T: Scalar> {
    pub mass: T,
    pub h: Vector3<T>,
    pub i: Matrix3<T>,
}

impl<T: Scalar> OriginInertia<T> {
    /// From mass, centre of mass and inertia about the centre of mass.
    pub fn from_inertia(x: &Inertia<T>) -> Self {
        let c = skew(&x.com);
        OriginInertia {
            mass: x.mass,
            h: x.com * x.mass,
            i: x.i_com - mm3(&c, &c) * x.mass,
        }
    }

    /// This inertia (in frame B) in frame A, `pose` being B in A: with `y = R h`,
    /// `h' = y + m t` and `I' = R I R^T - (t y^T + y t^T) + 2 (t.y) 1 - m (t t^T - |t|^2 1)`.
    #[inline]
    pub fn act(&self, pose: &Se3<T>) -> Self {
        let t = &pose.trans;
        let y = mv3(&pose.rot, &self.h);
        let m = self.mass;
        let mut i = rot_sym3(&pose.rot, &self.i);
        let diag = t.dot(&y) * T::cst(2.0) + t.dot(t) * m;
        for r in 0..3 {
            for c in 0..3 {
                i[(r, c)] -= t[r] * y[c] + y[r] * t[c] + t[r] * t[c] * m;
            }
            i[(r, r)] += diag;
        }
        OriginInertia {
            mass: m,
            h: y + t * m,
            i,
        }
    }

    /// `self += other` (both in the same frame).
    #[inline]
    pub fn add_assign(&mut self, o: &Self) {
        self.mass += o.mass;
        self.h += o.h;
        self.i += o.i;
    }

    /// Momentum `I m = (I_o w + h x v, m v - h x w)`.
    #[inline]
    pub fn mul_motion(&self, x: &Motion<T>) -> Force<T> {
        Force {
            n: mv3(&self.i, &x.w) + self.h.cross(&x.v),
            f: x.v * self.mass - self.h.cross(&x.w),
        }
    }

    /// `I S` for a revolute (`S = (axis, 0)`) or prismatic (`S = (0, axis)`) joint.
    #[inline]
    pub fn mul_axis(&self, axis: &Vector3<T>, prismatic: bool) -> Force<T> {
        if prismatic {
            Force {
                n: self.h.cross(axis),
                f: axis * self.mass,
            }
        } else {
            Force {
                n: mv3(&self.i, axis),
                f: axis.cross(&self.h),
            }
        }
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
            n: mv3(&self.i_com, &m.w) + self.com.cross(&lin),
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
    Force::from_vector(&mv6(m, &x.to_vector()))
}
