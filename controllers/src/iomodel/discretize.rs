//! Zero-order-hold discretisation of continuous-time models: state space
//! `dx/dt = A x + B u` held over a sample `T` gives `x+ = e^(AT) x + (int_0^T e^(As) ds) B u`
//! (both from one matrix exponential of `[[A, B], [0, 0]] T`), and the discrete transfer function
//! `z^-d B(z^-1) / A(z^-1)` of such a model with a dead time of whole samples.
//!
//! A continuous transfer function is `num(s) / den(s)` with coefficients in descending powers of
//! `s` (`[16.7, 1]` is `16.7 s + 1`); it must be strictly proper (no direct feedthrough: the
//! held input reaches the output one sample later at the earliest).

use super::{check_finite, check_polynomial, ModelError, TransferFunction};
use nalgebra::DMatrix;

/// A continuous or discrete state-space model `(A, B, C)`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// State matrix (n x n).
    pub a: DMatrix<f64>,
    /// Input matrix (n x inputs).
    pub b: DMatrix<f64>,
    /// Output matrix (outputs x n).
    pub c: DMatrix<f64>,
}

impl StateSpace {
    /// Checks the shapes agree (`A` square, `B` and `C` fitting it) and all values are finite.
    pub fn validate(&self) -> Result<(), ModelError> {
        let n = self.a.nrows();
        if n == 0 || self.a.ncols() != n {
            return Err(ModelError::new(
                "a",
                format!("must be square and non-empty, got {}x{}", n, self.a.ncols()),
            ));
        }
        if self.b.nrows() != n || self.b.ncols() == 0 {
            return Err(ModelError::new(
                "b",
                format!(
                    "needs {n} rows and at least one column, got {}x{}",
                    self.b.nrows(),
                    self.b.ncols()
                ),
            ));
        }
        if self.c.ncols() != n || self.c.nrows() == 0 {
            return Err(ModelError::new(
                "c",
                format!(
                    "needs {n} columns and at least one row, got {}x{}",
                    self.c.nrows(),
                    self.c.ncols()
                ),
            ));
        }
        for (key, m) in [("a", &self.a), ("b", &self.b), ("c", &self.c)] {
            check_finite(m.as_slice(), key)?;
        }
        Ok(())
    }

    /// The zero-order-hold discretisation at sample `dt > 0` (`C` unchanged).
    pub fn zoh(&self, dt: f64) -> Result<StateSpace, ModelError> {
        self.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ModelError::new("dt", format!("must be > 0 (s), got {dt}")));
        }
        let (n, m) = (self.a.nrows(), self.b.ncols());
        let mut big = DMatrix::zeros(n + m, n + m);
        big.view_mut((0, 0), (n, n)).copy_from(&(&self.a * dt));
        big.view_mut((0, n), (n, m)).copy_from(&(&self.b * dt));
        let e = big.exp();
        if e.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::new(
                "a",
                format!(
                    "e^(A dt) is not finite at dt = {dt}: the model grows too fast for this step"
                ),
            ));
        }
        Ok(StateSpace {
            a: e.view((0, 0), (n, n)).into_owned(),
            b: e.view((0, n), (n, m)).into_owned(),
            c: self.c.clone(),
        })
    }

    /// The controllable canonical form of a strictly proper `num(s) / den(s)` (descending
    /// powers; `den[0] != 0`).
    pub fn from_continuous_tf(num: &[f64], den: &[f64]) -> Result<StateSpace, ModelError> {
        check_polynomial(num, "num")?;
        check_polynomial(den, "den")?;
        let den = trim_leading(den);
        let num = trim_leading(num);
        if den.is_empty() {
            return Err(ModelError::new("den", "is zero"));
        }
        let n = den.len() - 1;
        if num.len() > n {
            return Err(ModelError::new(
                "num",
                format!(
                    "degree {} is not below the denominator's {n}: the plant must be strictly proper (no direct feedthrough)",
                    num.len().saturating_sub(1)
                ),
            ));
        }
        let lead = den[0];
        let mut a = DMatrix::zeros(n, n);
        for i in 0..n.saturating_sub(1) {
            a[(i, i + 1)] = 1.0;
        }
        for j in 0..n {
            // Last row: -a_n .. -a_1 for x1 = y-like state, x_n its (n-1)th derivative.
            a[(n - 1, j)] = -den[n - j] / lead;
        }
        let mut b = DMatrix::zeros(n, 1);
        b[(n - 1, 0)] = 1.0;
        let mut c = DMatrix::zeros(1, n);
        for (k, v) in num.iter().rev().enumerate() {
            c[(0, k)] = v / lead;
        }
        Ok(StateSpace { a, b, c })
    }

    /// The discrete transfer function from input `j` to output `i` of this (discrete) model,
    /// with `extra_delay` more samples of input delay: `z^-(1 + extra) B / A`, `A` the
    /// characteristic polynomial of `A` (not reduced: common factors stay).
    pub fn transfer_function(&self, i: usize, j: usize, extra_delay: usize) -> TransferFunction {
        let n = self.a.nrows();
        let a = characteristic(&self.a);
        // Markov parameters h_k = C A^(k-1) B, k = 1 .. n.
        let mut h = Vec::with_capacity(n);
        let mut v = self.b.column(j).into_owned();
        for _ in 0..n {
            h.push((self.c.row(i) * &v)[(0, 0)]);
            v = &self.a * v;
        }
        // B(z^-1) z^-1 = A(z^-1) H(z^-1) truncated: b_k = sum_(l=0..k-1) a_l h_(k-l), k = 1..n.
        let b = (1..=n)
            .map(|k| (0..k).map(|l| a[l] * h[k - l - 1]).sum())
            .collect();
        TransferFunction {
            b,
            a,
            delay: 1 + extra_delay,
        }
    }
}

/// `det(zI - A)` as a monic polynomial in `z^-1` (Faddeev-LeVerrier).
pub fn characteristic(a: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut c = vec![0.0; n + 1];
    c[0] = 1.0;
    let mut m = DMatrix::<f64>::zeros(n, n);
    let eye = DMatrix::<f64>::identity(n, n);
    for k in 1..=n {
        m = a * &m + &eye * c[k - 1];
        c[k] = -(a * &m).trace() / k as f64;
    }
    c
}

fn trim_leading(p: &[f64]) -> &[f64] {
    let first = p.iter().position(|v| *v != 0.0).unwrap_or(p.len());
    &p[first..]
}

/// The ZOH discrete transfer function of `K e^(-theta s) / (tau s + 1)` at sample `dt`, with the
/// dead time `theta = m dt`: `z^-(m+1) K (1 - a) / (1 - a z^-1)`, `a = e^(-dt / tau)`.
pub fn first_order_zoh(
    gain: f64,
    time_constant: f64,
    dead_samples: usize,
    dt: f64,
) -> Result<TransferFunction, ModelError> {
    if !(time_constant.is_finite() && time_constant > 0.0) {
        return Err(ModelError::new(
            "time_constant",
            format!("must be > 0 (s), got {time_constant}"),
        ));
    }
    if !(dt.is_finite() && dt > 0.0 && gain.is_finite()) {
        return Err(ModelError::new("dt", format!("must be > 0 (s), got {dt}")));
    }
    let a = (-dt / time_constant).exp();
    TransferFunction::new(vec![gain * (1.0 - a)], vec![1.0, -a], dead_samples + 1)
}
