//! Truncated impulse-response models (MAC's model), SISO and MIMO.

use super::{check_cube, Carima, ModelError, StepResponse};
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
        let (_, _, len) = check_cube(&self.h, "h")?;
        if self.settling < 1 || self.settling > len {
            return Err(ModelError::new(
                "settling",
                format!(
                    "must be in 1..={len} (the number of samples given), got {}",
                    self.settling
                ),
            ));
        }
        Ok(())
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
        let (n, len) = (self.settling, self.len());
        if len <= n {
            return Err(ModelError::new(
                "settling",
                format!(
                    "the response has {len} samples and the stated settling length is {n}: give samples past it so that settling can be checked"
                ),
            ));
        }
        for (i, row) in self.h.iter().enumerate() {
            for (j, s) in row.iter().enumerate() {
                let scale = s.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
                let tail = s[n..].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
                if tail > tolerance * scale {
                    return Err(ModelError::new(
                        "settling",
                        format!(
                            "the impulse response from input {j} to output {i} has not died out within {n} samples: |h| reaches {tail:.4e} after sample {n} (more than {tolerance} of its largest value {scale:.4e}); the plant is unstable, integrating or slower than stated, and this controller needs a stable model"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The step response `g_k = h_1 + ... + h_k` with the same settling length.
    pub fn to_step(&self) -> StepResponse {
        StepResponse {
            g: self
                .h
                .iter()
                .map(|row| {
                    row.iter()
                        .map(|s| super::convert::impulse_to_step(s))
                        .collect()
                })
                .collect(),
            settling: self.settling,
        }
    }
}
