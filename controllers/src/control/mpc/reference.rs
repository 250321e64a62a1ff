//! `adapt = "reference"`: the linear time-varying prediction of `mpc` about the reference
//! trajectory (paper 004's LMPC). At every sample `k = 0..Np-1` of the horizon the dynamics are
//! linearised at the reference state `x_r,k` (the reference channels of the model's state names)
//! and input `u_r,k` (the `feedforward` channels): `x_{k+1} = A_k x_k + B_k u_k + e_k` with
//! `e_k = F(x_r,k, u_r,k) - A_k x_r,k - B_k u_r,k`, so `x - x_r` follows the paper's
//! `A(k) x~ + B(k) u~` (plus the reference's own defect `F(x_r,k, u_r,k) - x_r,k+1`).
//!
//! Where the linearisation loses controllability (the unicycle at `v_r = 0`: no input moves the
//! lateral error) the QP stays well posed because `R > 0` keeps its Hessian positive definite:
//! the plan then holds the uncontrollable error instead of failing, and picks it up again once
//! the reference moves.

use crate::control::fault::Fault;
use crate::horizon::DiscreteModel;
use crate::model::Dynamics;
use crate::{ControlError, Preview, Signals};
use nalgebra::DVector;

/// Where the reference's states and inputs are in the preview.
#[derive(Debug, Clone)]
pub(super) struct ReferenceLinearization {
    state: Vec<usize>,
    input: Vec<usize>,
}

/// The per-stage models and the reference inputs of one horizon.
pub(super) struct Stages {
    pub models: Vec<DiscreteModel>,
    /// `u_r,k`, `k = 0..Np-1`.
    pub u_ref: Vec<DVector<f64>>,
    /// `x_r,Np`.
    pub x_end: DVector<f64>,
}

impl ReferenceLinearization {
    /// Checks that every state and each of the `feedforward` channels is a reference channel.
    pub fn new(
        signals: &Signals,
        state_names: &[String],
        feedforward: &[String],
    ) -> Result<Self, ControlError> {
        let nu = signals.actuated.len();
        if feedforward.len() != nu {
            return Err(ControlError::Config(format!(
                "mpc.feedforward: adapt = \"reference\" needs one reference input channel per actuated input ({nu}), got {}",
                feedforward.len()
            )));
        }
        let idx = |key: &str, names: &[String]| {
            names
                .iter()
                .map(|n| {
                    signals.reference_index(n).map_err(|e| {
                        ControlError::Config(format!("mpc.{key}: adapt = \"reference\": {e}"))
                    })
                })
                .collect::<Result<Vec<_>, _>>()
        };
        Ok(ReferenceLinearization {
            state: idx("state", state_names)?,
            input: idx("feedforward", feedforward)?,
        })
    }

    /// The models of samples `0..np` along the preview.
    pub fn stages(
        &self,
        d: &dyn Dynamics,
        preview: &Preview,
        np: usize,
        dt: f64,
    ) -> Result<Stages, Fault> {
        let pick = |k: usize, idx: &[usize]| {
            let v = preview.at(k);
            DVector::from_iterator(idx.len(), idx.iter().map(|&i| v[i]))
        };
        let mut models = Vec::with_capacity(np);
        let mut u_ref = Vec::with_capacity(np);
        for k in 0..np {
            let (x, u) = (pick(k, &self.state), pick(k, &self.input));
            let m = DiscreteModel::from_owned_linearization(d.linearize_state(&x, &u, Some(dt))?);
            if !m.is_finite() {
                return Err(
                    format!("the linearisation at reference sample {k} is not finite").into(),
                );
            }
            models.push(m);
            u_ref.push(u);
        }
        Ok(Stages {
            models,
            u_ref,
            x_end: pick(np, &self.state),
        })
    }
}
