//! Truncated step-response models (DMC's model), SISO and MIMO.

use super::{response, Carima, ImpulseResponse, ModelError};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// `g[i][j][k]`: output `i`, `k + 1` samples after a unit step on input `j` at sample 0 (a step
/// acts one sample later at the earliest). The model is `g_1 .. g_N` with `N = settling`, held at
/// `g_N` after it; samples past `N`, when given, are the evidence that the response has settled
/// ([`StepResponse::check_settled`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepResponse {
    /// Coefficients `g[output][input][k]`, `k = 0` one sample after the step.
    pub g: Vec<Vec<Vec<f64>>>,
    /// Settling length `N` (samples): the response is taken as constant from sample `N` on.
    pub settling: usize,
}

impl StepResponse {
    /// A validated model: equal lengths, finite, `1 <= settling <= len`.
    pub fn new(g: Vec<Vec<Vec<f64>>>, settling: usize) -> Result<Self, ModelError> {
        let s = StepResponse { g, settling };
        s.validate()?;
        Ok(s)
    }

    /// A SISO model.
    pub fn siso(g: Vec<f64>, settling: usize) -> Result<Self, ModelError> {
        StepResponse::new(vec![vec![g]], settling)
    }

    /// The step response of a CARIMA model's transfer functions, `len` samples, stated settling
    /// length `settling`.
    pub fn from_carima(model: &Carima, settling: usize, len: usize) -> Result<Self, ModelError> {
        let g = model
            .tf
            .iter()
            .map(|row| row.iter().map(|tf| tf.step_coefficients(len)).collect())
            .collect();
        StepResponse::new(g, settling)
    }

    /// Checks shape and the settling length.
    pub fn validate(&self) -> Result<(), ModelError> {
        response::validate(&self.g, "g", self.settling)
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.g.len()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.g[0].len()
    }

    /// Samples stored (at least `settling`).
    pub fn len(&self) -> usize {
        self.g[0][0].len()
    }

    /// Always false (a valid model has at least one sample).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The model's `g_k` from input `j` to output `i` (`k >= 0`; `g_0 = 0`; held at `g_N`
    /// beyond the settling length).
    pub fn coefficient(&self, i: usize, j: usize, k: usize) -> f64 {
        if k == 0 {
            0.0
        } else {
            self.g[i][j][k.min(self.settling) - 1]
        }
    }

    /// Steady-state gains `g_N` (outputs x inputs).
    pub fn gains(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.outputs(), self.inputs(), |i, j| {
            self.coefficient(i, j, self.settling)
        })
    }

    /// Checks the response has settled by the stated length: for every pair, every sample from
    /// `N` to the last one stays within `tolerance` times the pair's largest `|g|` of `g_N`.
    /// Needs at least one sample past `N`. An unstable or integrating plant fails (DMC and MAC
    /// need a stable one); the error names `settling`.
    pub fn check_settled(&self, tolerance: f64) -> Result<(), ModelError> {
        let n = self.settling;
        response::check_settled(
            &self.g,
            n,
            tolerance,
            |s, n| {
                let gn = s[n - 1];
                s[n - 1..]
                    .iter()
                    .fold(0.0_f64, |a, v| a.max((v - gn).abs()))
            },
            |j, i, dev, scale| {
                format!(
                "the step response from input {j} to output {i} is not settled within {n} samples: it moves by {dev:.4e} after sample {n} (more than {tolerance} of its largest value {scale:.4e}); the plant is unstable, integrating or slower than stated, and this controller needs a stable step response"
            )
            },
        )
    }

    /// The impulse response `h_k = g_k - g_(k-1)` with the same settling length.
    pub fn to_impulse(&self) -> ImpulseResponse {
        ImpulseResponse {
            h: response::map(&self.g, super::convert::step_to_impulse),
            settling: self.settling,
        }
    }
}
