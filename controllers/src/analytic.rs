//! Small analytic models for tests, benchmarks and worlds that state a model directly.
//!
//! [`CartPendulum`]: a point-mass pendulum of length `l` on a cart, angle `phi` from upright
//! (positive in the direction of positive cart motion), force `u` on the cart, no friction.
//! State `[x, x', phi, phi']`:
//! `x'' = (u + m l phi'^2 sin phi - m g sin phi cos phi) / (mc + m sin^2 phi)`,
//! `phi'' = (g sin phi - x'' cos phi) / l`.
//! Linearised upright it is the model of paper 000, eq. 13 (`A[1][2] = -m g / mc`,
//! `A[3][2] = (mc + m) g / (mc l)`, `B = [0, 1/mc, 0, -1/(mc l)]`).

use crate::model::{Dynamics, Linearization};
use crate::riccati::discretize;
use nalgebra::{DMatrix, DVector};

/// Paper 000, eq. 13 (continuous): `(A, B)` with mc = 0.7 kg, m = 0.4 kg, lc = 0.4 m, g = 9.81,
/// exactly as printed (rounded to the paper's digits).
pub fn paper000_continuous() -> (DMatrix<f64>, DMatrix<f64>) {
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

/// Paper 000, eq. 13 discretised with a zero-order hold over `dt` (matrix exponential).
pub fn paper000_discrete(dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (a, b) = paper000_continuous();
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

    fn arr(x: &DVector<f64>) -> [f64; 4] {
        [x[0], x[1], x[2], x[3]]
    }
}

impl Dynamics for CartPendulum {
    fn nx(&self) -> usize {
        4
    }

    fn nu(&self) -> usize {
        1
    }

    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        DVector::from_row_slice(&self.rhs(x.as_slice(), u[0]))
    }

    fn step(&self, x: &DVector<f64>, u: &DVector<f64>, dt: f64) -> DVector<f64> {
        DVector::from_row_slice(&self.rk4(&Self::arr(x), u[0], dt))
    }

    /// Central finite differences (step 1e-6) of `f` or of the RK4 step; `C = I`, `D = 0`.
    fn linearize(&self, x: &DVector<f64>, u: &DVector<f64>, dt: Option<f64>) -> Linearization {
        let x0 = Self::arr(x);
        let u0 = u[0];
        let eval = |xx: &[f64; 4], uu: f64| match dt {
            Some(dt) => self.rk4(xx, uu, dt),
            None => self.rhs(xx, uu),
        };
        let h = 1e-6;
        let mut a = DMatrix::zeros(4, 4);
        for j in 0..4 {
            let mut xp = x0;
            let mut xm = x0;
            xp[j] += h;
            xm[j] -= h;
            let (fp, fm) = (eval(&xp, u0), eval(&xm, u0));
            for i in 0..4 {
                a[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
            }
        }
        let (fp, fm) = (eval(&x0, u0 + h), eval(&x0, u0 - h));
        let b = DMatrix::from_fn(4, 1, |i, _| (fp[i] - fm[i]) / (2.0 * h));
        Linearization {
            a,
            b,
            c: DMatrix::identity(4, 4),
            d: DMatrix::zeros(4, 1),
            x0: x.clone(),
            u0: u.clone(),
            f0: DVector::from_row_slice(&eval(&x0, u0)),
            y0: x.clone(),
        }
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
        let lin = cp.linearize(&DVector::zeros(4), &DVector::zeros(1), None);
        let (a, b) = paper000_continuous();
        // The paper prints 4 significant digits.
        assert!((&lin.a - &a).abs().max() < 2e-3, "{}", lin.a);
        assert!((&lin.b - &b).abs().max() < 1e-4, "{}", lin.b);
        let dl = cp.linearize(&DVector::zeros(4), &DVector::zeros(1), Some(0.05));
        let (ad, bd, _) = discretize(&lin.a, &lin.b, &DVector::zeros(4), 0.05);
        assert!((&dl.a - ad).abs().max() < 1e-6 && (&dl.b - bd).abs().max() < 1e-6);
    }
}
