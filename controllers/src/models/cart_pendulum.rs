//! The cart-pendulum, nonlinear and linearised upright.
//!
//! [`CartPendulum`]: a point-mass pendulum of length `l` on a cart, angle `phi` from upright
//! (positive in the direction of positive cart motion), force `u` on the cart, no friction.
//! State `[x, x', phi, phi']`:
//! `x'' = (u + m l phi'^2 sin phi - m g sin phi cos phi) / (mc + m sin^2 phi)`,
//! `phi'' = (g sin phi - x'' cos phi) / l`.
//! Linearised upright it is eq. 13 of the self-balancing robot paper (docs/references.md, 000):
//! `A[1][2] = -m g / mc`, `A[3][2] = (mc + m) g / (mc l)`, `B = [0, 1/mc, 0, -1/(mc l)]`.

use crate::model::{check_finite, check_len, Dynamics, Linearization, ModelError};
use crate::solve::riccati::discretize;
use nalgebra::{DMatrix, DVector};

/// The linear cart-pendulum (docs/references.md, paper 000, eq. 13), continuous: `(A, B)` with
/// mc = 0.7 kg, m = 0.4 kg, lc = 0.4 m, g = 9.81,
/// exactly as printed (rounded to the paper's digits).
pub fn cart_pendulum_linear_continuous() -> (DMatrix<f64>, DMatrix<f64>) {
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -5.606, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 38.539, 0.0,
        ],
    );
    let b = DMatrix::from_row_slice(4, 1, &[0.0, 1.4286, 0.0, -3.5714]);
    (a, b)
}

/// [`cart_pendulum_linear_continuous`] discretised with a zero-order hold over `dt` (matrix exponential).
pub fn cart_pendulum_linear(dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (a, b) = cart_pendulum_linear_continuous();
    let (ad, bd, _) = discretize(&a, &b, &DVector::zeros(4), dt);
    (ad, bd)
}

/// Nonlinear cart-pendulum (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct CartPendulum {
    /// Cart mass (kg).
    pub mc: f64,
    /// Pendulum (point) mass (kg).
    pub m: f64,
    /// Pendulum length (m).
    pub l: f64,
    /// Gravity (m/s^2).
    pub g: f64,
    /// Largest RK4 substep of [`Dynamics::step`] (s).
    pub max_substep: f64,
}

impl Default for CartPendulum {
    /// Paper 000: mc = 0.7 kg, m = 0.4 kg, l = 0.4 m, g = 9.81.
    fn default() -> Self {
        CartPendulum {
            mc: 0.7,
            m: 0.4,
            l: 0.4,
            g: 9.81,
            max_substep: 0.005,
        }
    }
}

impl CartPendulum {
    fn rhs(&self, x: &[f64], u: f64) -> [f64; 4] {
        let (s, c) = x[2].sin_cos();
        let xdd = (u + self.m * self.l * x[3] * x[3] * s - self.m * self.g * s * c)
            / (self.mc + self.m * s * s);
        let pdd = (self.g * s - xdd * c) / self.l;
        [x[1], xdd, x[3], pdd]
    }

    fn rk4(&self, x: &[f64; 4], u: f64, dt: f64) -> [f64; 4] {
        let n = (dt.abs() / self.max_substep).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut y = *x;
        let add = |a: &[f64; 4], k: &[f64; 4], s: f64| {
            [
                a[0] + s * k[0],
                a[1] + s * k[1],
                a[2] + s * k[2],
                a[3] + s * k[3],
            ]
        };
        for _ in 0..n {
            let k1 = self.rhs(&y, u);
            let k2 = self.rhs(&add(&y, &k1, h / 2.0), u);
            let k3 = self.rhs(&add(&y, &k2, h / 2.0), u);
            let k4 = self.rhs(&add(&y, &k3, h), u);
            for i in 0..4 {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        y
    }

    /// `f` and its Jacobian `[df/dx, df/du]` (4 x 5, row-major rows).
    fn rhs_jac(&self, x: &[f64; 4], u: f64) -> ([f64; 4], [[f64; 5]; 4]) {
        let (m, l, g) = (self.m, self.l, self.g);
        let (s, c) = x[2].sin_cos();
        let num = u + m * l * x[3] * x[3] * s - m * g * s * c;
        let den = self.mc + m * s * s;
        let xdd = num / den;
        let pdd = (g * s - xdd * c) / l;
        // d xdd / d(phi, phi', u).
        let dx_phi =
            (m * l * x[3] * x[3] * c - m * g * (c * c - s * s) - xdd * 2.0 * m * s * c) / den;
        let dx_dphi = 2.0 * m * l * x[3] * s / den;
        let dx_u = 1.0 / den;
        let mut j = [[0.0; 5]; 4];
        j[0][1] = 1.0;
        j[1][2] = dx_phi;
        j[1][3] = dx_dphi;
        j[1][4] = dx_u;
        j[2][3] = 1.0;
        j[3][2] = (g * c - dx_phi * c + xdd * s) / l;
        j[3][3] = -dx_dphi * c / l;
        j[3][4] = -dx_u * c / l;
        ([x[1], xdd, x[3], pdd], j)
    }

    /// [`Self::rk4`] (the same arithmetic for the state) with its exact Jacobian
    /// `d x+ / d(x, u)` (4 x 5), from the variational equations taken through the same stages.
    fn rk4_jac(&self, x: &[f64; 4], u: f64, dt: f64) -> ([f64; 4], [[f64; 5]; 4]) {
        let n = (dt.abs() / self.max_substep).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut y = *x;
        let mut sy = [[0.0; 5]; 4];
        for (i, row) in sy.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        let add = |a: &[f64; 4], k: &[f64; 4], s: f64| {
            [
                a[0] + s * k[0],
                a[1] + s * k[1],
                a[2] + s * k[2],
                a[3] + s * k[3],
            ]
        };
        let add_s = |a: &[[f64; 5]; 4], k: &[[f64; 5]; 4], s: f64| {
            let mut o = *a;
            for (orow, krow) in o.iter_mut().zip(k) {
                for (ov, kv) in orow.iter_mut().zip(krow) {
                    *ov += s * kv;
                }
            }
            o
        };
        // Stage sensitivity J [S; e_u].
        let stage = |yy: &[f64; 4], ss: &[[f64; 5]; 4]| {
            let (k, j) = self.rhs_jac(yy, u);
            let mut ks = [[0.0; 5]; 4];
            for (ksrow, jrow) in ks.iter_mut().zip(&j) {
                for (c, kv) in ksrow.iter_mut().enumerate() {
                    let mut v = if c == 4 { jrow[4] } else { 0.0 };
                    for (l, srow) in ss.iter().enumerate() {
                        v += jrow[l] * srow[c];
                    }
                    *kv = v;
                }
            }
            (k, ks)
        };
        for _ in 0..n {
            let (k1, s1) = stage(&y, &sy);
            let (k2, s2) = stage(&add(&y, &k1, h / 2.0), &add_s(&sy, &s1, h / 2.0));
            let (k3, s3) = stage(&add(&y, &k2, h / 2.0), &add_s(&sy, &s2, h / 2.0));
            let (k4, s4) = stage(&add(&y, &k3, h), &add_s(&sy, &s3, h));
            for i in 0..4 {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                for c in 0..5 {
                    sy[i][c] += h / 6.0 * (s1[i][c] + 2.0 * s2[i][c] + 2.0 * s3[i][c] + s4[i][c]);
                }
            }
        }
        (y, sy)
    }

    fn arr(x: &DVector<f64>) -> [f64; 4] {
        [x[0], x[1], x[2], x[3]]
    }

    /// Lengths and finiteness of a state and an input.
    fn check(x: &DVector<f64>, u: &DVector<f64>) -> Result<(), ModelError> {
        check_len("state", 4, x.len())?;
        check_len("input", 1, u.len())?;
        check_finite("state", x.as_slice())?;
        check_finite("input", u.as_slice())
    }
}

impl Dynamics for CartPendulum {
    fn nx(&self) -> usize {
        4
    }

    fn nu(&self) -> usize {
        1
    }

    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Self::check(x, u)?;
        Ok(DVector::from_row_slice(&self.rhs(x.as_slice(), u[0])))
    }

    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Self::check(x, u)?;
        Ok(DVector::from_row_slice(&self.rk4(&Self::arr(x), u[0], dt)))
    }

    /// Exact Jacobians: of `f` (closed form) or of the RK4 step (its variational equations
    /// through the same stages, so `A`, `B` are the derivatives of [`Dynamics::step`] to
    /// round-off); `C = I`, `D = 0`.
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        Self::check(x, u)?;
        let x0 = Self::arr(x);
        let (f0, j) = match dt {
            Some(dt) => self.rk4_jac(&x0, u[0], dt),
            None => self.rhs_jac(&x0, u[0]),
        };
        Ok(Linearization {
            a: DMatrix::from_fn(4, 4, |r, c| j[r][c]),
            b: DMatrix::from_fn(4, 1, |r, _| j[r][4]),
            c: DMatrix::identity(4, 4),
            d: DMatrix::zeros(4, 1),
            x0: x.clone(),
            u0: u.clone(),
            f0: DVector::from_row_slice(&f0),
            y0: x.clone(),
        })
    }

    fn state_names(&self) -> Vec<String> {
        ["cart.q", "cart.v", "pole.q", "pole.v"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_linearization_is_paper_eq13() {
        let cp = CartPendulum::default();
        let lin = cp
            .linearize(&DVector::zeros(4), &DVector::zeros(1), None)
            .unwrap();
        let (a, b) = cart_pendulum_linear_continuous();
        // The paper prints 4 significant digits.
        assert!((&lin.a - &a).abs().max() < 2e-3, "{}", lin.a);
        assert!((&lin.b - &b).abs().max() < 1e-4, "{}", lin.b);
        let dl = cp
            .linearize(&DVector::zeros(4), &DVector::zeros(1), Some(0.05))
            .unwrap();
        let (ad, bd, _) = discretize(&lin.a, &lin.b, &DVector::zeros(4), 0.05);
        assert!((&dl.a - ad).abs().max() < 1e-6 && (&dl.b - bd).abs().max() < 1e-6);
    }

    /// The exact Jacobians against Richardson-extrapolated central differences (steps 1e-3 and
    /// 5e-4, error O(h^4)) of `f` and of the RK4 step away from upright (measured agreement
    /// 1e-11 for `f`, 1e-12 for the step; plain central differences with step 1e-6 agree to
    /// 2e-9 only), and `f0` against `f` / `step` themselves.
    #[test]
    fn jacobians_equal_extrapolated_differences() {
        let cp = CartPendulum::default();
        let states = [
            [0.0, 0.0, 0.0, 0.0],
            [0.3, -0.7, 0.4, 1.3],
            [-1.0, 2.0, 2.5, -3.0],
            [0.1, 0.2, -1.2, 0.5],
        ];
        for (k, st) in states.iter().enumerate() {
            let x = DVector::from_row_slice(st);
            let u = DVector::from_element(1, 0.7 - 0.4 * k as f64);
            for dt in [None, Some(0.05), Some(0.013)] {
                let eval = |x: &DVector<f64>, u: &DVector<f64>| match dt {
                    Some(dt) => cp.step(x, u, dt).unwrap(),
                    None => cp.f(x, u).unwrap(),
                };
                let lin = cp.linearize(&x, &u, dt).unwrap();
                assert_eq!(lin.f0, eval(&x, &u));
                let central = |h: f64| {
                    let mut fd = DMatrix::zeros(4, 5);
                    for c in 0..5 {
                        let (mut xp, mut xm, mut up, mut um) =
                            (x.clone(), x.clone(), u.clone(), u.clone());
                        if c < 4 {
                            xp[c] += h;
                            xm[c] -= h;
                        } else {
                            up[0] += h;
                            um[0] -= h;
                        }
                        fd.set_column(c, &((eval(&xp, &up) - eval(&xm, &um)) / (2.0 * h)));
                    }
                    fd
                };
                let fd = (central(5e-4) * 4.0 - central(1e-3)) / 3.0;
                let err_a = (&lin.a - fd.columns(0, 4)).abs().max();
                let err_b = (&lin.b - fd.columns(4, 1)).abs().max();
                let scale = 1.0 + fd.abs().max();
                assert!(
                    err_a < 1e-10 * scale && err_b < 1e-10 * scale,
                    "state {k}, dt {dt:?}: A {err_a:e}, B {err_b:e}"
                );
            }
        }
    }
}
