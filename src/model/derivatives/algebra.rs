//! Small f64 spatial algebra of the analytical derivatives: 3-vectors and row-major 3x3 as
//! arrays, motions, forces, inertias about the frame origin and the inertia rates `B`.

pub(super) type V3 = [f64; 3];
/// Row-major 3x3.
pub(super) type M3 = [[f64; 3]; 3];

#[inline(always)]
pub(super) fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub(super) fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub(super) fn scale(a: &V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
pub(super) fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline(always)]
pub(super) fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub(super) fn mv(m: &M3, v: &V3) -> V3 {
    [dot(&m[0], v), dot(&m[1], v), dot(&m[2], v)]
}
#[inline(always)]
pub(super) fn mtv(m: &M3, v: &V3) -> V3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}
#[inline(always)]
pub(super) fn mm(a: &M3, b: &M3) -> M3 {
    let mut o = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            o[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
    o
}
pub(super) fn m3f(m: &nalgebra::Matrix3<f64>) -> M3 {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}
pub(super) fn v3f(v: &nalgebra::Vector3<f64>) -> V3 {
    [v.x, v.y, v.z]
}

/// A motion vector `(w, v)`.
#[derive(Clone, Copy, Default, Debug)]
pub(super) struct Mo {
    pub(super) w: V3,
    pub(super) v: V3,
}

/// A force vector `(n, f)`.
#[derive(Clone, Copy, Default, Debug)]
pub(super) struct Fo {
    pub(super) n: V3,
    pub(super) f: V3,
}

impl Mo {
    #[inline(always)]
    pub(super) fn add(&self, o: &Mo) -> Mo {
        Mo {
            w: add(&self.w, &o.w),
            v: add(&self.v, &o.v),
        }
    }
    #[inline(always)]
    pub(super) fn scale(&self, s: f64) -> Mo {
        Mo {
            w: scale(&self.w, s),
            v: scale(&self.v, s),
        }
    }
    /// `self x m`.
    #[inline(always)]
    pub(super) fn cross(&self, m: &Mo) -> Mo {
        Mo {
            w: cross(&self.w, &m.w),
            v: add(&cross(&self.w, &m.v), &cross(&self.v, &m.w)),
        }
    }
    /// `self x* f`.
    #[inline(always)]
    pub(super) fn cross_force(&self, f: &Fo) -> Fo {
        Fo {
            n: add(&cross(&self.w, &f.n), &cross(&self.v, &f.f)),
            f: cross(&self.w, &f.f),
        }
    }
    /// `self . f`.
    #[inline(always)]
    pub(super) fn dot(&self, f: &Fo) -> f64 {
        dot(&self.w, &f.n) + dot(&self.v, &f.f)
    }
}

impl Fo {
    #[inline(always)]
    pub(super) fn add(&self, o: &Fo) -> Fo {
        Fo {
            n: add(&self.n, &o.n),
            f: add(&self.f, &o.f),
        }
    }
}

/// A rigid-body inertia about the frame origin: mass, first moment `h = m c`, rotational inertia
/// about the origin (symmetric).
#[derive(Clone, Copy, Default, Debug)]
pub(super) struct Oi {
    pub(super) m: f64,
    pub(super) h: V3,
    pub(super) i: M3,
}

impl Oi {
    /// In the parent frame, `(rot, t)` being the pose of this frame in the parent.
    #[inline(always)]
    pub(super) fn act(&self, rot: &M3, t: &V3) -> Oi {
        let y = mv(rot, &self.h);
        let ri = mm(rot, &self.i);
        let m = self.m;
        let diag = 2.0 * dot(t, &y) + m * dot(t, t);
        let mut i = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in r..3 {
                let x = ri[r][0] * rot[c][0] + ri[r][1] * rot[c][1] + ri[r][2] * rot[c][2]
                    - (t[r] * y[c] + y[r] * t[c] + m * t[r] * t[c]);
                i[r][c] = x;
                i[c][r] = x;
            }
            i[r][r] += diag;
        }
        Oi {
            m,
            h: add(&y, &scale(t, m)),
            i,
        }
    }
    /// `I x = (I_o w + h x v, m v - h x w)`.
    #[inline(always)]
    pub(super) fn mul(&self, x: &Mo) -> Fo {
        Fo {
            n: add(&mv(&self.i, &x.w), &cross(&self.h, &x.v)),
            f: sub(&scale(&x.v, self.m), &cross(&self.h, &x.w)),
        }
    }
    #[inline(always)]
    pub(super) fn add_assign(&mut self, o: &Oi) {
        self.m += o.m;
        self.h = add(&self.h, &o.h);
        for r in 0..3 {
            self.i[r] = add(&self.i[r], &o.i[r]);
        }
    }
}

/// `B = Idot + [x -> x x* mom]` of a body or a subtree: the inertia's rate along the body's motion
/// (`dh`, `di`; zero mass rate) and the momentum `mom`.
#[derive(Clone, Copy, Default, Debug)]
pub(super) struct Bm {
    pub(super) dh: V3,
    pub(super) di: M3,
    pub(super) mom: Fo,
}

impl Bm {
    /// Of a body with inertia `y` moving with `vel` (momentum `mom = y vel`).
    #[inline(always)]
    pub(super) fn of(y: &Oi, vel: &Mo, mom: &Fo) -> Bm {
        let (w, v) = (&vel.w, &vel.v);
        let dh = add(&scale(v, y.m), &cross(w, &y.h));
        // [w] I - I [w]: (w x I_c) - (I_c' ...); with I symmetric, ([w] I)^T = -I [w]
        let mut wi = [[0.0; 3]; 3];
        for c in 0..3 {
            let col = [y.i[0][c], y.i[1][c], y.i[2][c]];
            let x = cross(w, &col);
            for r in 0..3 {
                wi[r][c] = x[r];
            }
        }
        let hv2 = 2.0 * dot(&y.h, v);
        let mut di = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in r..3 {
                let x = wi[r][c] + wi[c][r] - v[r] * y.h[c] - y.h[r] * v[c];
                di[r][c] = x;
                di[c][r] = x;
            }
            di[r][r] += hv2;
        }
        Bm { dh, di, mom: *mom }
    }
    #[inline(always)]
    pub(super) fn add_assign(&mut self, o: &Bm) {
        self.dh = add(&self.dh, &o.dh);
        for r in 0..3 {
            self.di[r] = add(&self.di[r], &o.di[r]);
        }
        self.mom = self.mom.add(&o.mom);
    }
    /// `B x = (di xw + dh x xv + xw x n + xv x f, xw x f - dh x xw)`.
    #[inline(always)]
    pub(super) fn mul(&self, x: &Mo) -> Fo {
        let (n, f) = (&self.mom.n, &self.mom.f);
        Fo {
            n: add(
                &add(&mv(&self.di, &x.w), &cross(&self.dh, &x.v)),
                &add(&cross(&x.w, n), &cross(&x.v, f)),
            ),
            f: sub(&cross(&x.w, f), &cross(&self.dh, &x.w)),
        }
    }
    /// `B^T s = (di sw + n x sw + (dh + f) x sv, (f - dh) x sw)` (paired with a motion).
    #[inline(always)]
    pub(super) fn tmul(&self, s: &Mo) -> Fo {
        let (n, f) = (&self.mom.n, &self.mom.f);
        Fo {
            n: add(
                &add(&mv(&self.di, &s.w), &cross(n, &s.w)),
                &cross(&add(&self.dh, f), &s.v),
            ),
            f: cross(&sub(f, &self.dh), &s.w),
        }
    }
}
