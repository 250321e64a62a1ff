//! The unicycle: the kinematic model of a differential-drive (nonholonomic) wheeled robot.
//!
//! State `[x, y, theta]` (position of the axle midpoint in the plane, heading), input
//! `[v, omega]` (forward speed, turn rate): `x' = v cos theta`, `y' = v sin theta`,
//! `theta' = omega`. The discrete step is the forward Euler step of paper 004 (Kühne, Lages and
//! Gomes da Silva, docs/references.md), whose linearisation about a reference `(theta_r, v_r)`
//! is the paper's `A(k) = [[1, 0, -v_r sin theta_r T], [0, 1, v_r cos theta_r T], [0, 0, 1]]`,
//! `B(k) = [[cos theta_r T, 0], [sin theta_r T, 0], [0, T]]`; RK4 over the period is the option
//! (a closer prediction of the continuous motion). Both Jacobians are exact (the chain rule
//! through the stages), not differenced.

use crate::model::{check_finite, check_len, Dynamics, Linearization, ModelError};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x2, Vector3};

/// How [`Unicycle`]'s discrete step integrates over the period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UnicycleMethod {
    /// One forward Euler step (the paper's discretisation).
    #[default]
    Euler,
    /// One classic Runge-Kutta step with the input held.
    Rk4,
}

/// The unicycle kinematic model (module docs), its state read from the signals `names`.
#[derive(Debug, Clone, PartialEq)]
pub struct Unicycle {
    /// Discretisation of [`Dynamics::step`].
    pub method: UnicycleMethod,
    /// Names of `x`, `y`, `theta` among the measured signals (e.g. `base.x`, `base.y`,
    /// `base.yaw`).
    pub names: [String; 3],
}

impl Unicycle {
    /// A unicycle on the floating or planar base's signals `base.x`, `base.y`, `base.yaw`.
    pub fn new(method: UnicycleMethod) -> Self {
        Unicycle {
            method,
            names: ["base.x".into(), "base.y".into(), "base.yaw".into()],
        }
    }

    fn check(x: &DVector<f64>, u: &DVector<f64>) -> Result<(), ModelError> {
        check_len("state", 3, x.len())?;
        check_len("input", 2, u.len())?;
        check_finite("state", x.as_slice())?;
        check_finite("input", u.as_slice())
    }

    /// One discrete step over `dt` with its Jacobians `(x+, d x+ / dx, d x+ / du)`.
    pub fn step_jac(
        &self,
        x: &Vector3<f64>,
        u: [f64; 2],
        dt: f64,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3x2<f64>) {
        match self.method {
            UnicycleMethod::Euler => {
                let (f, fx, fu) = rate_jac(x, u);
                (x + f * dt, Matrix3::identity() + fx * dt, fu * dt)
            }
            UnicycleMethod::Rk4 => rk4_jac(x, u, dt),
        }
    }
}

/// `f(x, u)` and its Jacobians.
fn rate_jac(x: &Vector3<f64>, u: [f64; 2]) -> (Vector3<f64>, Matrix3<f64>, Matrix3x2<f64>) {
    let (s, c) = x[2].sin_cos();
    let [v, w] = u;
    let f = Vector3::new(v * c, v * s, w);
    let mut fx = Matrix3::zeros();
    fx[(0, 2)] = -v * s;
    fx[(1, 2)] = v * c;
    let fu = Matrix3x2::new(c, 0.0, s, 0.0, 0.0, 1.0);
    (f, fx, fu)
}

/// One RK4 step and its exact Jacobians: every stage `k_i = f(x + a_i h k_{i-1}, u)` is
/// differentiated with the stage before it.
fn rk4_jac(x: &Vector3<f64>, u: [f64; 2], h: f64) -> (Vector3<f64>, Matrix3<f64>, Matrix3x2<f64>) {
    let mut k = Vector3::zeros();
    let mut kx = Matrix3::zeros();
    let mut ku = Matrix3x2::zeros();
    let (mut sum, mut sum_x, mut sum_u) = (Vector3::zeros(), Matrix3::zeros(), Matrix3x2::zeros());
    for (a, weight) in [(0.0, 1.0), (0.5, 2.0), (0.5, 2.0), (1.0, 1.0)] {
        let xi = x + k * (a * h);
        let (f, fx, fu) = rate_jac(&xi, u);
        let dxi_dx = Matrix3::identity() + kx * (a * h);
        let dxi_du = ku * (a * h);
        k = f;
        kx = fx * dxi_dx;
        ku = fx * dxi_du + fu;
        sum += k * weight;
        sum_x += kx * weight;
        sum_u += ku * weight;
    }
    (
        x + sum * (h / 6.0),
        Matrix3::identity() + sum_x * (h / 6.0),
        sum_u * (h / 6.0),
    )
}

fn vec3(x: &DVector<f64>) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}

impl Dynamics for Unicycle {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Self::check(x, u)?;
        let (f, _, _) = rate_jac(&vec3(x), [u[0], u[1]]);
        Ok(DVector::from_column_slice(f.as_slice()))
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Self::check(x, u)?;
        let (next, _, _) = self.step_jac(&vec3(x), [u[0], u[1]], dt);
        Ok(DVector::from_column_slice(next.as_slice()))
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        // The outputs are the state: y = x.
        Ok(Linearization {
            c: DMatrix::identity(3, 3),
            d: DMatrix::zeros(3, 2),
            y0: x.clone(),
            ..self.linearize_state(x, u, dt)?
        })
    }
    fn linearize_state(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        Self::check(x, u)?;
        let (f0, a, b) = match dt {
            Some(dt) => self.step_jac(&vec3(x), [u[0], u[1]], dt),
            None => rate_jac(&vec3(x), [u[0], u[1]]),
        };
        Ok(Linearization {
            a: DMatrix::from_column_slice(3, 3, a.as_slice()),
            b: DMatrix::from_column_slice(3, 2, b.as_slice()),
            c: DMatrix::zeros(0, 3),
            d: DMatrix::zeros(0, 2),
            x0: x.clone(),
            u0: u.clone(),
            f0: DVector::from_column_slice(f0.as_slice()),
            y0: DVector::zeros(0),
        })
    }
    fn state_names(&self) -> Vec<String> {
        self.names.to_vec()
    }
}

#[cfg(test)]
mod tests;
