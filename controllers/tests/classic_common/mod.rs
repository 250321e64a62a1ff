//! Shared pieces of the classic-controller tests: the crate's deterministic random source, discrete
//! plants (CARIMA and transfer-function matrices), signals and previews.
#![allow(dead_code)]

use mpc_controllers::iomodel::{poly, TransferFunction};
use mpc_controllers::{Command, Controller, Observation, Preview, Signals};
use nalgebra::DVector;

// Not every test that includes this module draws numbers.
#[allow(unused_imports)]
pub use mpc_controllers::test_rng::Rng;

/// `A Delta y(t) = z^-d B Delta u(t) + C e(t)`, simulated sample by sample: call
/// [`CarimaPlant::output`] with `e(t)`, then [`CarimaPlant::input`] with the applied `u(t)`.
pub struct CarimaPlant {
    at: Vec<f64>,
    bd: Vec<f64>,
    c: Vec<f64>,
    /// y(t-1), y(t-2), ...
    y: Vec<f64>,
    /// Delta u(t-1), ...
    du: Vec<f64>,
    /// e(t-1), ...
    e: Vec<f64>,
    u_prev: f64,
}

impl CarimaPlant {
    pub fn new(a: &[f64], b: &[f64], delay: usize, c: &[f64]) -> Self {
        let at = poly::mul(a, &poly::DELTA);
        let bd = poly::shift(b, delay);
        CarimaPlant {
            y: vec![0.0; at.len()],
            du: vec![0.0; bd.len()],
            e: vec![0.0; c.len()],
            at,
            bd,
            c: c.to_vec(),
            u_prev: 0.0,
        }
    }

    /// `y(t)` for the noise sample `e(t)`.
    pub fn output(&mut self, e: f64) -> f64 {
        let mut y = e;
        for i in 1..self.at.len() {
            y -= self.at[i] * self.y[i - 1];
        }
        for k in 1..self.bd.len() {
            y += self.bd[k] * self.du[k - 1];
        }
        for i in 1..self.c.len() {
            y += self.c[i] * self.e[i - 1];
        }
        self.y.rotate_right(1);
        self.y[0] = y;
        self.e.rotate_right(1);
        self.e[0] = e;
        y
    }

    /// Records the applied `u(t)`.
    pub fn input(&mut self, u: f64) {
        self.du.rotate_right(1);
        self.du[0] = u - self.u_prev;
        self.u_prev = u;
    }
}

/// `y_i = sum_j tf[i][j] u_j` (each SISO transfer function simulated on its own).
pub struct TfPlant {
    tf: Vec<Vec<TransferFunction>>,
    /// x[i][j]: x(t-1), x(t-2), ... of each element.
    x: Vec<Vec<Vec<f64>>>,
    /// u[j]: u(t-1), u(t-2), ...
    u: Vec<Vec<f64>>,
}

impl TfPlant {
    pub fn new(tf: Vec<Vec<TransferFunction>>) -> Self {
        let nu = tf[0].len();
        let depth = tf
            .iter()
            .flatten()
            .map(|t| t.delay + t.b.len())
            .max()
            .unwrap_or(1);
        let x = tf
            .iter()
            .map(|row| row.iter().map(|t| vec![0.0; t.a.len()]).collect())
            .collect();
        TfPlant {
            tf,
            x,
            u: vec![vec![0.0; depth]; nu],
        }
    }

    pub fn siso(a: &[f64], b: &[f64], delay: usize) -> Self {
        TfPlant::new(vec![vec![TransferFunction::new(
            b.to_vec(),
            a.to_vec(),
            delay,
        )
        .unwrap()]])
    }

    /// Outputs now (from the inputs up to t-1).
    pub fn output(&mut self) -> Vec<f64> {
        let mut y = vec![0.0; self.tf.len()];
        for (i, row) in self.tf.iter().enumerate() {
            for (j, t) in row.iter().enumerate() {
                let mut v = 0.0;
                for k in 1..t.a.len() {
                    v -= t.a[k] * self.x[i][j][k - 1];
                }
                for (k, bk) in t.b.iter().enumerate() {
                    v += bk * self.u[j][t.delay + k - 1];
                }
                let h = &mut self.x[i][j];
                h.rotate_right(1);
                h[0] = v;
                y[i] += v;
            }
        }
        y
    }

    /// Records the applied inputs `u(t)`.
    pub fn input(&mut self, u: &[f64]) {
        for (j, h) in self.u.iter_mut().enumerate() {
            h.rotate_right(1);
            h[0] = u[j];
        }
    }
}

/// One measured output `y`, tracked by the reference channel `y`, one actuated joint `u`,
/// period 1 s, no effort limit.
pub fn siso_signals() -> Signals {
    Signals {
        measured: vec!["y".into()],
        reference: vec!["y".into()],
        actuated: vec!["u".into()],
        effort_limit: vec![f64::INFINITY],
        period: 1.0,
    }
}

/// Outputs `y1 .. yn` (each tracked), inputs `u1 .. um`, period 1.
pub fn mimo_signals(ny: usize, nu: usize) -> Signals {
    let ys: Vec<String> = (1..=ny).map(|i| format!("y{i}")).collect();
    Signals {
        measured: ys.clone(),
        reference: ys,
        actuated: (1..=nu).map(|j| format!("u{j}")).collect(),
        effort_limit: vec![f64::INFINITY; nu],
        period: 1.0,
    }
}

/// The preview of `len` samples from time step `t`, `r(t + k)` per channel.
pub fn preview(len: usize, t: usize, r: impl Fn(usize) -> Vec<f64>) -> Preview {
    Preview {
        dt: 1.0,
        values: (0..len).map(|k| DVector::from_vec(r(t + k))).collect(),
    }
}

/// One controller step on measured outputs `y` at sample `t` with setpoint `r(time)`.
pub fn step(c: &mut dyn Controller, t: usize, y: &[f64], r: &dyn Fn(usize) -> Vec<f64>) -> Command {
    let obs = Observation {
        y: DVector::from_column_slice(y),
        x: DVector::zeros(0),
    };
    let p = preview(c.preview_len(), t, r);
    c.step(t as f64, &obs, &p).expect("step")
}

/// Largest absolute difference of two sequences.
pub fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
