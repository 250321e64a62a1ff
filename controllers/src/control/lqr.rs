//! `lqr`: infinite-horizon discrete LQR on the prediction model, with saturation.
//!
//! `u = clamp(u_T - K (x - x_T), u_min, u_max)` with `K` from the DARE of the discrete model at
//! the control period, `x_T` the reference state (each state follows the reference channel of its
//! name, else holds the operating point `model.x0`) and `u_T` the least-squares input holding
//! it: `B u_T = x_T - A x_T - e`. The state is read as for [`crate::control::mpc::Mpc`]
//! (`Observation::x`, else the measured signals named by `state`).

use crate::control::linear_model::{ModelSettings, ResolvedModel};
use crate::control::settings::broadcast;
use crate::control::state_reader::StateReader;
use crate::model::Dynamics;
use crate::solve::pinv::pseudo_inverse;
use crate::solve::riccati::lqr;
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

/// Settings of `lqr` (`[controller.lqr]`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LqrSettings {
    /// Model (as for `mpc`).
    pub model: ModelSettings,
    /// State weights (diagonal; one value or one per state; default 1).
    #[serde(default = "crate::control::settings::unit_weights")]
    pub q: Vec<f64>,
    /// Input weights (diagonal, > 0; default 1).
    #[serde(default = "crate::control::settings::unit_weights")]
    pub r: Vec<f64>,
    /// Lower input bounds (default `-effort_limit`).
    #[serde(default)]
    pub u_min: Option<Vec<f64>>,
    /// Upper input bounds (default `effort_limit`).
    #[serde(default)]
    pub u_max: Option<Vec<f64>>,
    /// Measured signals forming the state when `Observation::x` is empty (default: the model's
    /// state names).
    #[serde(default)]
    pub state: Vec<String>,
}

/// The `lqr` controller.
pub struct Lqr {
    k: DMatrix<f64>,
    p: DMatrix<f64>,
    model: ResolvedModel,
    b_pinv: DMatrix<f64>,
    state: StateReader,
    ref_idx: Vec<Option<usize>>,
    u_min: DVector<f64>,
    u_max: DVector<f64>,
}

impl Lqr {
    /// Builds the gain; `dynamics` is needed for `model.source = "linearize"`.
    pub fn new(
        signals: &Signals,
        settings: &LqrSettings,
        dynamics: Option<&dyn Dynamics>,
    ) -> Result<Self, ControlError> {
        let nu = signals.actuated.len();
        if nu == 0 || signals.effort_limit.len() != nu {
            return Err(ControlError::Config(
                "lqr needs actuated joints with one effort limit each".into(),
            ));
        }
        let model = ResolvedModel::new(&settings.model, dynamics, nu, signals.period)?;
        let nx = model.state_names.len();
        let q = broadcast(&settings.q, nx, "q")?;
        let r = broadcast(&settings.r, nu, "r")?;
        if q.iter().any(|v| !(v.is_finite() && *v >= 0.0))
            || r.iter().any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(ControlError::Config("lqr: q must be >= 0 and r > 0".into()));
        }
        let (k, p) = lqr(
            &model.model.a,
            &model.model.b,
            &DMatrix::from_diagonal(&q),
            &DMatrix::from_diagonal(&r),
        )
        .map_err(|e| ControlError::Config(format!("lqr: {e}")))?;
        let lim = DVector::from_column_slice(&signals.effort_limit);
        let u_min = match &settings.u_min {
            Some(v) => broadcast(v, nu, "u_min")?,
            None => -lim.clone(),
        };
        let u_max = match &settings.u_max {
            Some(v) => broadcast(v, nu, "u_max")?,
            None => lim,
        };
        if u_min
            .iter()
            .zip(u_max.iter())
            .any(|(lo, hi)| lo.is_nan() || hi.is_nan() || lo > hi)
        {
            return Err(ControlError::Config("lqr: u_min > u_max".into()));
        }
        let names = if settings.state.is_empty() {
            model.state_names.clone()
        } else {
            settings.state.clone()
        };
        let state = StateReader::new(signals, &names, nx)?;
        let ref_idx = model
            .state_names
            .iter()
            .map(|n| signals.reference_index(n).ok())
            .collect();
        let b_pinv = pseudo_inverse(&model.model.b, 1e-12, f64::EPSILON).ok_or_else(|| {
            ControlError::Config("lqr: the model's B has no pseudo-inverse (not finite)".into())
        })?;
        Ok(Lqr {
            k,
            p,
            model,
            b_pinv,
            state,
            ref_idx,
            u_min,
            u_max,
        })
    }

    /// The gain `K` (u = -K x).
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.k
    }

    /// The DARE solution.
    pub fn cost_matrix(&self) -> &DMatrix<f64> {
        &self.p
    }
}

impl Controller for Lqr {
    fn name(&self) -> &str {
        "lqr"
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = Instant::now();
        reference.check_not_empty()?;
        let x = self.state.read(obs)?;
        let r = reference.at(0);
        let x_t = DVector::from_iterator(
            x.len(),
            self.ref_idx.iter().enumerate().map(|(i, j)| {
                j.and_then(|j| r.get(j).copied())
                    .unwrap_or(self.model.x0[i])
            }),
        );
        let m = &self.model.model;
        let u_t = &self.b_pinv * (&x_t - &m.a * &x_t - &m.e);
        let u = (u_t - &self.k * (x - x_t))
            .zip_zip_map(&self.u_min, &self.u_max, |v, lo, hi| v.clamp(lo, hi));
        Ok(Command {
            u,
            diag: Diagnostics {
                solve_time: t0.elapsed(),
                status: SolveStatus::NotApplicable,
                ..Default::default()
            },
        })
    }

    fn report(&self) -> Vec<(String, f64)> {
        self.k
            .iter()
            .enumerate()
            .map(|(i, v)| (format!("k{i}"), *v))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{cart_pendulum_linear, CartPendulum};

    fn signals() -> Signals {
        Signals {
            measured: ["cart.q", "cart.v", "pole.q", "pole.v"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            reference: vec!["cart.q".into()],
            actuated: vec!["cart".into()],
            effort_limit: vec![1.5],
            period: 0.05,
        }
    }

    #[test]
    fn lqr_saturates_and_balances() {
        let s: LqrSettings =
            toml::from_str("q = [1, 0.1, 10, 0.1]\nr = [1]\n[model]\nsource = \"linearize\"")
                .unwrap();
        let cp = CartPendulum::default();
        let mut c = Lqr::new(&signals(), &s, Some(&cp)).unwrap();
        let (ad, bd) = cart_pendulum_linear(0.05);
        let (k, _) = lqr(
            &ad,
            &bd,
            &DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1, 10.0, 0.1])),
            &DMatrix::identity(1, 1),
        )
        .unwrap();
        // The model linearised from the analytic dynamics is paper 000's to 4 digits.
        assert!(
            (c.gain() - &k).abs().max() < 0.05 * k.abs().max(),
            "{} vs {k}",
            c.gain()
        );
        let mut x = DVector::from_vec(vec![0.0, 0.0, 0.1, 0.0]);
        let pv = Preview {
            dt: 0.05,
            values: vec![DVector::from_element(1, 0.5)],
        };
        let mut saturated = false;
        for _ in 0..300 {
            let u = c
                .step(
                    0.0,
                    &Observation {
                        y: x.clone(),
                        x: DVector::zeros(0),
                    },
                    &pv,
                )
                .unwrap()
                .u;
            assert!(u[0].abs() <= 1.5);
            saturated |= u[0].abs() == 1.5;
            x = cp.step(&x, &u, 0.05).unwrap();
        }
        assert!(saturated);
        assert!((x[0] - 0.5).abs() < 1e-3 && x[2].abs() < 1e-3, "{x}");
        assert!(Lqr::new(
            &signals(),
            &LqrSettings {
                r: vec![0.0],
                ..s.clone()
            },
            Some(&cp)
        )
        .is_err());
    }
}
