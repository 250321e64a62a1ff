//! Input-output models the classic predictive controllers predict with, as plain data.
//!
//! - [`StepResponse`] and [`ImpulseResponse`]: truncated responses with a stated settling length,
//!   SISO and MIMO (`g[i][j][k]`: output `i`, input `j`, `k + 1` samples after the step or impulse).
//! - [`TransferFunction`] `z^-d B(z^-1) / A(z^-1)` and [`Carima`]
//!   `A(z^-1) y(t) = z^-d B(z^-1) u(t) + C(z^-1) e(t) / Delta`; a MIMO CARIMA is a matrix of SISO
//!   transfer functions with their own denominators and delays (one noise polynomial per output),
//!   brought to a common denominator per output by [`Carima::row`].
//! - [`diophantine`]: `T = E_j A Delta + z^-j F_j` and the split `E_j z^-d B = G_j T + z^-(j+1) Gamma_j`,
//!   computed once per model and horizon.
//! - [`arx`]: least-squares ARX fit of a stated order and delay; [`rls`]: recursive least squares
//!   with forgetting; [`convert`]: transfer function to step and impulse responses, step <-> impulse;
//!   [`discretize`]: zero-order hold of continuous state-space models and transfer functions;
//!   [`tilt`]: the two-state tilt model of a balancing robot with input delay, its
//!   prediction-error fit and output-error refinement.
//!
//! Every model validates in its constructor and names the offending key in its [`ModelError`]
//! (`a`, `delay`, `settling`, ...); the controllers prefix it with their own path.
//! Polynomials are in `z^-1`, `p[k]` the coefficient of `z^-k` ([`poly`]).

pub mod arx;
pub mod carima;
pub mod convert;
pub mod diophantine;
pub mod discretize;
pub mod impulse_response;
pub mod poly;
mod response;
pub mod rls;
pub mod step_response;
pub mod tilt;

pub use arx::{fit_arx, ArxFit};
pub use carima::{Carima, MisoRow, TransferFunction};
pub use diophantine::{Diophantine, Predictor};
pub use discretize::StateSpace;
pub use impulse_response::ImpulseResponse;
pub use rls::{Rls, RlsSettings};
pub use step_response::StepResponse;

/// A model that does not hold together: `key` names the setting, `message` says what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ModelError {
    /// The offending key, e.g. `a`, `delay`, `settling`, `model.tf[0][1].a`.
    pub key: String,
    /// What is wrong with it.
    pub message: String,
}

impl ModelError {
    /// An error on `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        ModelError {
            key: key.into(),
            message: message.into(),
        }
    }

    /// The same error with `prefix.` in front of the key.
    pub fn within(self, prefix: &str) -> Self {
        if prefix.is_empty() {
            return self;
        }
        ModelError {
            key: format!("{prefix}.{}", self.key),
            message: self.message,
        }
    }
}

impl From<ModelError> for crate::ControlError {
    fn from(e: ModelError) -> Self {
        crate::ControlError::Config(e.to_string())
    }
}

/// Most input delay of a transfer function (samples): predictions and plant delay lines hold
/// one entry per sample of it.
pub const MAX_DELAY: usize = 10_000;

/// Most coefficients of one polynomial (`A`, `B`, `C`, `T`, or a continuous `num` / `den`): a
/// realisation has that many states and its matrices their square.
pub const MAX_COEFFICIENTS: usize = 1000;

/// Checks a polynomial has at most [`MAX_COEFFICIENTS`] coefficients, all finite.
pub(crate) fn check_polynomial(p: &[f64], key: &str) -> Result<(), ModelError> {
    if p.len() > MAX_COEFFICIENTS {
        return Err(ModelError::new(
            key,
            format!(
                "{} coefficients, more than the limit of {MAX_COEFFICIENTS}",
                p.len()
            ),
        ));
    }
    check_finite(p, key)
}

/// Checks a polynomial is non-empty, within [`MAX_COEFFICIENTS`], finite and monic (`p[0] = 1`).
pub(crate) fn check_monic(p: &[f64], key: &str, what: &str) -> Result<(), ModelError> {
    check_polynomial(p, key)?;
    match p.first() {
        None => Err(ModelError::new(key, format!("{what} is empty (give at least [1])"))),
        Some(&p0) if (p0 - 1.0).abs() > 1e-12 => Err(ModelError::new(
            key,
            format!(
                "{what} must be monic (first coefficient 1), got {p0}: divide the model's polynomials by it"
            ),
        )),
        _ => Ok(()),
    }
}

/// Checks all values are finite.
pub(crate) fn check_finite(p: &[f64], key: &str) -> Result<(), ModelError> {
    match p.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ModelError::new(
            key,
            format!("coefficient {i} is not finite ({})", p[i]),
        )),
        None => Ok(()),
    }
}

/// Checks a `[i][j][k]` array has `ny >= 1` rows of `nu >= 1` sequences, all of one length
/// `>= 1`, finite; returns `(ny, nu, len)`.
pub(crate) fn check_cube(
    c: &[Vec<Vec<f64>>],
    key: &str,
) -> Result<(usize, usize, usize), ModelError> {
    let ny = c.len();
    if ny == 0 {
        return Err(ModelError::new(
            key,
            "no outputs (give [[[...]]] for one output and one input)",
        ));
    }
    let nu = c[0].len();
    if nu == 0 {
        return Err(ModelError::new(key, "output 0 has no inputs"));
    }
    let len = c[0][0].len();
    if len == 0 {
        return Err(ModelError::new(
            key,
            "the response from input 0 to output 0 is empty",
        ));
    }
    for (i, row) in c.iter().enumerate() {
        if row.len() != nu {
            return Err(ModelError::new(
                key,
                format!("output {i} has {} inputs, output 0 has {nu}", row.len()),
            ));
        }
        for (j, s) in row.iter().enumerate() {
            if s.len() != len {
                return Err(ModelError::new(
                    key,
                    format!(
                        "the response from input {j} to output {i} has {} samples, the first one {len}",
                        s.len()
                    ),
                ));
            }
            check_finite(s, &format!("{key}[{i}][{j}]"))?;
        }
    }
    Ok((ny, nu, len))
}
