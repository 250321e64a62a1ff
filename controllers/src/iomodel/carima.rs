//! Discrete transfer functions and CARIMA models.
//!
//! SISO: `A(z^-1) y(t) = z^-d B(z^-1) u(t) + C(z^-1) e(t) / Delta` with `A` and `C` monic and the
//! input delay `d >= 1` (the input at `t` reaches the output at `t + d` at the earliest; no direct
//! feedthrough). MIMO: a matrix of SISO transfer functions `tf[i][j] = z^-d_ij B_ij / A_ij`, each
//! with its own denominator and delay, and one noise polynomial `C_i` per output:
//! `y_i = sum_j tf[i][j] u_j + C_i / (A_i Delta) e_i`, where `A_i` is the common denominator of
//! row `i` ([`Carima::row`]: the product of its distinct `A_ij`). That is a matrix of SISO models,
//! not a left matrix fraction with coupled denominators; it covers the process benchmarks
//! (Wood-Berry, Shell) and models identified one input-output pair at a time.

use super::{check_monic, check_polynomial, poly, ModelError, MAX_DELAY};
use crate::defaults::one;
use serde::{Deserialize, Serialize};

fn one_poly() -> Vec<f64> {
    vec![1.0]
}

/// `z^-d B(z^-1) / A(z^-1)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferFunction {
    /// Numerator `B(z^-1) = b0 + b1 z^-1 + ...` (the delay is separate).
    pub b: Vec<f64>,
    /// Denominator `A(z^-1) = 1 + a1 z^-1 + ...`, monic (default `[1]`, a finite impulse response).
    #[serde(default = "one_poly")]
    pub a: Vec<f64>,
    /// Input delay `d >= 1` in samples (default 1).
    #[serde(default = "one")]
    pub delay: usize,
}

impl TransferFunction {
    /// A validated transfer function (see [`TransferFunction::validate`]).
    pub fn new(b: Vec<f64>, a: Vec<f64>, delay: usize) -> Result<Self, ModelError> {
        let tf = TransferFunction { b, a, delay };
        tf.validate()?;
        Ok(tf)
    }

    /// Checks `A` is monic, `B` non-empty, all finite and within [`super::MAX_COEFFICIENTS`],
    /// `1 <= delay <= MAX_DELAY`.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_monic(&self.a, "a", "A")?;
        check_polynomial(&self.b, "b")?;
        if self.b.is_empty() {
            return Err(ModelError::new(
                "b",
                "B is empty (give at least one coefficient)",
            ));
        }
        if self.delay < 1 {
            return Err(ModelError::new(
                "delay",
                format!(
                    "must be >= 1, got {}: the input acts one sample later at the earliest (no direct feedthrough)",
                    self.delay
                ),
            ));
        }
        if self.delay > MAX_DELAY {
            return Err(ModelError::new(
                "delay",
                format!("{} samples, more than the limit of {MAX_DELAY}", self.delay),
            ));
        }
        Ok(())
    }

    /// `z^-d B` as one polynomial (`d` leading zeros).
    pub fn delayed_b(&self) -> Vec<f64> {
        poly::shift(&self.b, self.delay)
    }

    /// Static gain `B(1) / A(1)` (infinite or NaN when `A(1) = 0`).
    pub fn dc_gain(&self) -> f64 {
        poly::at_one(&self.b) / poly::at_one(&self.a)
    }

    /// Largest pole modulus (below one: stable).
    pub fn pole_modulus(&self) -> f64 {
        poly::max_root_modulus(&self.a)
    }

    /// Step response `g_1, ..., g_n` (`g_k` the output `k` samples after a unit step at sample 0).
    pub fn step_coefficients(&self, n: usize) -> Vec<f64> {
        super::convert::step_coefficients(self, n)
    }

    /// Impulse response `h_1, ..., h_n`.
    pub fn impulse_coefficients(&self, n: usize) -> Vec<f64> {
        super::convert::impulse_coefficients(self, n)
    }
}

/// A CARIMA model, SISO or MIMO (a matrix of SISO transfer functions, see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Carima {
    /// `tf[i][j]`: from input `j` to output `i`.
    pub tf: Vec<Vec<TransferFunction>>,
    /// Noise polynomial `C_i(z^-1)` of each output, monic; empty for `C = 1` on every output.
    #[serde(default)]
    pub c: Vec<Vec<f64>>,
}

/// One output of a [`Carima`] over a common denominator:
/// `A Delta y(t) = sum_j bd[j] Delta u_j(t) + C e(t)`, where `bd[j]` already holds the delay
/// (`z^-d_j B_j` times the other distinct denominators of the row).
#[derive(Debug, Clone, PartialEq)]
pub struct MisoRow {
    /// Common denominator `A`, monic.
    pub a: Vec<f64>,
    /// Delayed numerators, one per input (leading zeros for the delay).
    pub bd: Vec<Vec<f64>>,
    /// Noise polynomial `C`, monic.
    pub c: Vec<f64>,
}

impl Carima {
    /// A validated model.
    pub fn new(tf: Vec<Vec<TransferFunction>>, c: Vec<Vec<f64>>) -> Result<Self, ModelError> {
        let m = Carima { tf, c };
        m.validate()?;
        Ok(m)
    }

    /// The SISO model `A y(t) = z^-d B u(t) + C e(t) / Delta` (`c` empty for `C = 1`).
    pub fn siso(a: Vec<f64>, b: Vec<f64>, delay: usize, c: Vec<f64>) -> Result<Self, ModelError> {
        let c = if c.is_empty() { Vec::new() } else { vec![c] };
        Carima::new(vec![vec![TransferFunction { b, a, delay }]], c)
    }

    /// Checks the shape (at least one output and input, equal row lengths), every transfer
    /// function, and each `C` monic; keys name the element (`tf[0][1].a`, `c[1]`).
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.tf.is_empty() || self.tf[0].is_empty() {
            return Err(ModelError::new(
                "tf",
                "no transfer functions (give [[{ b = [...] }]])",
            ));
        }
        let nu = self.tf[0].len();
        for (i, row) in self.tf.iter().enumerate() {
            if row.len() != nu {
                return Err(ModelError::new(
                    "tf",
                    format!("output {i} has {} inputs, output 0 has {nu}", row.len()),
                ));
            }
            for (j, tf) in row.iter().enumerate() {
                tf.validate()
                    .map_err(|e| e.within(&format!("tf[{i}][{j}]")))?;
            }
        }
        if !self.c.is_empty() && self.c.len() != self.tf.len() {
            return Err(ModelError::new(
                "c",
                format!(
                    "{} noise polynomials for {} outputs (give one per output, or none for C = 1)",
                    self.c.len(),
                    self.tf.len()
                ),
            ));
        }
        for (i, c) in self.c.iter().enumerate() {
            check_monic(c, &format!("c[{i}]"), "C")?;
        }
        Ok(())
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.tf.len()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.tf[0].len()
    }

    /// The noise polynomial of output `i` (`[1]` when none is given).
    pub fn c(&self, i: usize) -> Vec<f64> {
        self.c.get(i).cloned().unwrap_or_else(one_poly)
    }

    /// Output `i` over the product of the distinct denominators of its row (a SISO model or a
    /// row with one denominator keeps it as it is).
    pub fn row(&self, i: usize) -> MisoRow {
        let row = &self.tf[i];
        let mut distinct: Vec<&Vec<f64>> = Vec::new();
        for tf in row {
            if !distinct.contains(&&tf.a) {
                distinct.push(&tf.a);
            }
        }
        let a = distinct.iter().fold(vec![1.0], |acc, d| poly::mul(&acc, d));
        let bd = row
            .iter()
            .map(|tf| {
                distinct
                    .iter()
                    .filter(|d| ***d != tf.a)
                    .fold(tf.delayed_b(), |acc, d| poly::mul(&acc, d))
            })
            .collect();
        MisoRow {
            a,
            bd,
            c: self.c(i),
        }
    }

    /// Largest pole modulus over all transfer functions.
    pub fn pole_modulus(&self) -> f64 {
        self.tf
            .iter()
            .flatten()
            .map(|tf| tf.pole_modulus())
            .fold(0.0, f64::max)
    }
}
