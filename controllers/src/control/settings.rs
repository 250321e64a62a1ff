//! Settings pieces shared by the controllers: broadcast vectors, range checks, named soft bounds.

use crate::ControlError;
use nalgebra::DVector;

/// Serde default of a broadcast weight list: 1 on every entry.
pub(crate) fn unit_weights() -> Vec<f64> {
    vec![1.0]
}

/// Serde default of a broadcast weight list: 0 on every entry.
pub(crate) fn zero_weights() -> Vec<f64> {
    vec![0.0]
}

/// Serde default of a prediction horizon (steps).
pub(crate) fn default_horizon() -> usize {
    20
}

/// Serde default of the classic predictive controllers' output horizon `N2` (steps).
pub(crate) fn classic_horizon() -> usize {
    10
}

/// A vector from a broadcastable list.
pub(crate) fn broadcast(v: &[f64], n: usize, what: &str) -> Result<DVector<f64>, ControlError> {
    match v.len() {
        1 => Ok(DVector::from_element(n, v[0])),
        l if l == n => Ok(DVector::from_column_slice(v)),
        l => Err(ControlError::Config(format!(
            "{what}: {l} values given, need 1 or {n}"
        ))),
    }
}

pub(crate) fn nonneg(v: &DVector<f64>, what: &str) -> Result<(), ControlError> {
    if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(())
    } else {
        Err(ControlError::Config(format!(
            "{what} must be finite and >= 0"
        )))
    }
}

/// A soft bound on a state or output, by name.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SoftBound {
    /// State or output name.
    pub signal: String,
    /// Lower bound (default -inf).
    #[serde(default = "neg_inf")]
    pub min: f64,
    /// Upper bound (default +inf).
    #[serde(default = "pos_inf")]
    pub max: f64,
}

fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}

fn pos_inf() -> f64 {
    f64::INFINITY
}
