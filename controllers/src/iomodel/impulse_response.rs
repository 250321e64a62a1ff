//! Truncated impulse-response models (MAC's model), SISO and MIMO.

use super::{response, Carima, ModelError, StepResponse};
use serde::{Deserialize, Serialize};

/// `h[i][j][k]`: output `i`, `k + 1` samples after a unit impulse on input `j` at sample 0. The
/// model is `h_1 .. h_N` with `N = settling` and zero after it; samples past `N`, when given, are
/// the evidence that the response has died out ([`ImpulseResponse::check_settled`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpulseResponse {
    /// Coefficients `h[output][input][k]`, `k = 0` one sample after the impulse.
    pub h: Vec<Vec<Vec<f64>>>,
    /// Settling length `N` (samples): the response is taken as zero after sample `N`.
    pub settling: usize,
}

impl ImpulseResponse {
    /// A validated model: equal lengths, finite, `1 <= settling <= len`.
    pub fn new(h: Vec<Vec<Vec<f64>>>, settling: usize) -> Result<Self, ModelError> {
        let s = ImpulseResponse { h, settling };
        s.validate()?;
        Ok(s)
    }

    /// A SISO model.
    pub fn siso(h: Vec<f64>, settling: usize) -> Result<Self, ModelError> {
        ImpulseResponse::new(vec![vec![h]], settling)
    }

    /// The impulse response of a CARIMA model's transfer functions, `len` samples.
    pub fn from_carima(model: &Carima, settling: usize, len: usize) -> Result<Self, ModelError> {
        let h = model
            .tf
            .iter()
            .map(|row| row.iter().map(|tf| tf.impulse_coefficients(len)).collect())
            .collect();
        ImpulseResponse::new(h, settling)
    }

    /// Checks shape and the settling length.
    pub fn validate(&self) -> Result<(), ModelError> {
        response::validate(&self.h, "h", self.settling)
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.h.len()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.h[0].len()
    }

    /// Samples stored.
    pub fn len(&self) -> usize {
        self.h[0][0].len()
    }

    /// Always false (a valid model has at least one sample).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The model's `h_k` (`h_0 = 0`, zero beyond the settling length).
    pub fn coefficient(&self, i: usize, j: usize, k: usize) -> f64 {
        if k == 0 || k > self.settling {
            0.0
        } else {
            self.h[i][j][k - 1]
        }
    }

    /// Checks the response has died out by the stated length: every `|h_k|`, `k > N`, is at most
    /// `tolerance` times the pair's largest `|h|`. Needs at least one sample past `N`; the error
    /// names `settling`.
    pub fn check_settled(&self, tolerance: f64) -> Result<(), ModelError> {
        let n = self.settling;
        response::check_settled(
            &self.h,
            n,
            tolerance,
            |s, n| s[n..].iter().fold(0.0_f64, |a, v| a.max(v.abs())),
            |j, i, tail, scale| {
                format!(
                "the impulse response from input {j} to output {i} has not died out within {n} samples: |h| reaches {tail:.4e} after sample {n} (more than {tolerance} of its largest value {scale:.4e}); the plant is unstable, integrating or slower than stated, and this controller needs a stable model"
            )
            },
        )
    }

    /// The step response `g_k = h_1 + ... + h_k` with the same settling length.
    pub fn to_step(&self) -> StepResponse {
        StepResponse {
            g: response::map(&self.h, super::convert::impulse_to_step),
            settling: self.settling,
        }
    }
}
