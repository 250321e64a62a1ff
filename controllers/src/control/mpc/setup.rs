//! Building `mpc` / `ampc` from their settings: the horizon problem (weights, bounds, soft
//! bounds, terminal weight) and the estimator with its disturbance model.

use super::basis::MoveBasis;
use super::settings::{Adapt, EstimatorKind, MpcSettings, Terminal};
use crate::control::linear_model::ResolvedModel;
use crate::control::settings::{broadcast, nonneg};
use crate::estimate::disturbance::{Augmentation, Disturbance};
use crate::horizon::{Formulation, MpcProblem};
use crate::model::Dynamics;
use crate::solve::riccati::dare;
use crate::{ControlError, Signals};
use nalgebra::{DMatrix, DVector};

/// The horizon problem of the settings, with the names of its tracked and soft-bounded
/// variables and the weights of a DARE terminal weight (`terminal = "dare"`).
pub(super) struct Problem {
    pub prob: MpcProblem,
    pub track: Vec<String>,
    pub soft_names: Vec<String>,
    pub dare_weights: Option<(DMatrix<f64>, DMatrix<f64>)>,
}

/// The dynamics model is there when `adapt` needs it and has the prediction model's size.
pub(super) fn check_dynamics(
    s: &MpcSettings,
    dynamics: Option<&dyn Dynamics>,
    nx: usize,
    nu: usize,
) -> Result<(), ControlError> {
    if matches!(s.adapt, Adapt::Linearize | Adapt::Reference) && dynamics.is_none() {
        return Err(ControlError::Config(
            "adapt = \"linearize\" or \"reference\" needs the controller's dynamics model".into(),
        ));
    }
    if let Some(d) = dynamics {
        if d.nx() != nx || d.nu() != nu {
            return Err(ControlError::Config(format!(
                "dynamics is {}x{}, the prediction model {nx}x{nu}",
                d.nx(),
                d.nu()
            )));
        }
    }
    Ok(())
}

/// The move basis of `s` (`basis`), which needs the condensed form (the moves as variables).
pub(super) fn move_basis(
    s: &MpcSettings,
    prob: &MpcProblem,
    nu: usize,
) -> Result<Option<MoveBasis>, ControlError> {
    match &s.basis {
        Some(b) if prob.formulation == Formulation::Condensed => {
            Ok(Some(MoveBasis::new(b, prob.nc, nu, "mpc")?))
        }
        Some(_) => Err(ControlError::Config(
            "mpc.basis: needs formulation = \"condensed\" (the moves are its variables)".into(),
        )),
        None => Ok(None),
    }
}

/// The horizon problem of `s` on the resolved model `base` for `nu` actuated joints.
pub(super) fn problem(
    s: &MpcSettings,
    signals: &Signals,
    base: &ResolvedModel,
) -> Result<Problem, ControlError> {
    let nu = signals.actuated.len();
    if !(s.dare_tolerance.is_finite() && s.dare_tolerance >= 0.0) {
        return Err(ControlError::Config(format!(
            "dare_tolerance = {} must be finite and >= 0",
            s.dare_tolerance
        )));
    }
    // Tracked variables and weights.
    let track = if s.track.is_empty() {
        base.state_names.clone()
    } else {
        s.track.clone()
    };
    let cz = base.rows(&track)?;
    let nz = track.len();
    let qd = broadcast(&s.q, nz, "q")?;
    let rd = broadcast(&s.r, nu, "r")?;
    let rdu = broadcast(&s.r_du, nu, "r_du")?;
    nonneg(&qd, "q")?;
    nonneg(&rd, "r")?;
    nonneg(&rdu, "r_du")?;
    let q = DMatrix::from_diagonal(&qd);
    let r = DMatrix::from_diagonal(&rd);
    let r_du = DMatrix::from_diagonal(&rdu);
    let lim = DVector::from_column_slice(&signals.effort_limit);
    let u_min = match &s.u_min {
        Some(v) => broadcast(v, nu, "u_min")?,
        None => -lim.clone(),
    };
    let u_max = match &s.u_max {
        Some(v) => broadcast(v, nu, "u_max")?,
        None => lim,
    };
    let du_max = match &s.du_max {
        Some(v) => broadcast(v, nu, "du_max")?,
        None => DVector::from_element(nu, f64::INFINITY),
    };
    let du_min = match &s.du_min {
        Some(v) => broadcast(v, nu, "du_min")?,
        None => -du_max.clone(),
    };
    let soft_names: Vec<String> = s.soft.iter().map(|b| b.signal.clone()).collect();
    let soft_c = base.rows(&soft_names)?;
    let dare_weights = match s.terminal {
        Terminal::Stage => None,
        Terminal::Dare => {
            let qx = cz.transpose() * &q * &cz;
            let rr = DMatrix::from_diagonal(&rd.zip_map(&rdu, |a, b| if a > 0.0 { a } else { b }));
            Some((qx, rr))
        }
    };
    let terminal = match &dare_weights {
        None => None,
        Some((qx, rr)) => Some(
            dare(&base.model.a, &base.model.b, qx, rr)
                .map_err(|e| ControlError::Config(format!("terminal = \"dare\": {e}")))?,
        ),
    };
    let prob = MpcProblem {
        np: s.np,
        nc: s.nc.unwrap_or(s.np),
        cz: cz.clone(),
        q,
        r,
        r_du,
        terminal,
        u_min: u_min.clone(),
        u_max: u_max.clone(),
        du_min,
        du_max,
        soft_c,
        soft_lo: DVector::from_iterator(s.soft.len(), s.soft.iter().map(|b| b.min)),
        soft_hi: DVector::from_iterator(s.soft.len(), s.soft.iter().map(|b| b.max)),
        slack_l1: s.slack_weight,
        slack_l2: s.slack_weight_quadratic,
        formulation: s.formulation,
        weight_schedule: match s.weight_growth {
            Some(g) if g.is_finite() && g > 0.0 => crate::horizon::exponential_schedule(s.np, g),
            Some(g) => {
                return Err(ControlError::Config(format!(
                    "mpc.weight_growth: must be a positive finite number, got {g}"
                )))
            }
            None => Vec::new(),
        },
    };
    Ok(Problem {
        prob,
        track,
        soft_names,
        dare_weights,
    })
}

/// The state estimator of the settings: its kind, where its measurements are read
/// (`None`: the full state), the disturbance model, and the filter's `(Q, R, p0)`.
pub(super) struct Estimation {
    pub kind: EstimatorKind,
    pub meas_idx: Option<Vec<usize>>,
    pub dist: Augmentation,
    pub kf_cov: (DMatrix<f64>, DMatrix<f64>, f64),
}

/// The estimator of `s` for the model `base`; `track` and `soft_names` name the tracked and
/// soft-bounded variables an output disturbance shifts.
pub(super) fn estimation(
    s: &MpcSettings,
    signals: &Signals,
    base: &ResolvedModel,
    track: &[String],
    soft_names: &[String],
    has_dynamics: bool,
) -> Result<Estimation, ControlError> {
    let nx = base.state_names.len();
    // Estimator.
    let kind = match (s.estimator.kind, s.adapt, s.disturbance) {
        (Some(k), _, _) => k,
        (None, Adapt::None | Adapt::Reference, Disturbance::None) => EstimatorKind::None,
        (None, Adapt::None, _) => EstimatorKind::Kalman,
        (None, _, _) => EstimatorKind::Ltv,
    };
    if kind == EstimatorKind::Ekf && !has_dynamics {
        return Err(ControlError::Config(
            "estimator.kind = \"ekf\" needs the controller's dynamics model".into(),
        ));
    }
    if kind == EstimatorKind::None && s.disturbance != Disturbance::None {
        return Err(ControlError::Config(
            "a disturbance model needs an estimator (estimator.kind = \"kalman\" or \"ltv\")"
                .into(),
        ));
    }
    if kind == EstimatorKind::Kalman && s.adapt != Adapt::None {
        return Err(ControlError::Config(
            "ampc needs estimator.kind = \"ltv\" (or \"none\"): its model changes every step"
                .into(),
        ));
    }
    let (meas_idx, meas_names, cm) = if s.estimator.measured.is_empty() {
        (None, base.state_names.clone(), DMatrix::identity(nx, nx))
    } else {
        let idx = s
            .estimator
            .measured
            .iter()
            .map(|n| signals.measured_index(n))
            .collect::<Result<Vec<_>, _>>()?;
        (
            Some(idx),
            s.estimator.measured.clone(),
            base.rows(&s.estimator.measured)?,
        )
    };
    let nm = cm.nrows();
    let chans = if s.disturbance_channels.is_empty() {
        meas_names.clone()
    } else {
        for c in &s.disturbance_channels {
            if !meas_names.contains(c) {
                return Err(ControlError::Config(format!(
                    "disturbance channel '{c}' is not measured by the estimator ({})",
                    meas_names.join(", ")
                )));
            }
        }
        s.disturbance_channels.clone()
    };
    let dist = Augmentation::new(
        s.disturbance,
        &base.model.b,
        cm,
        &meas_names,
        &chans,
        track,
        soft_names,
    );
    let nd = dist.nd;
    let qx = broadcast(&s.estimator.q_x, nx, "estimator.q_x")?;
    let qdv = broadcast(&s.estimator.q_d, nd.max(1), "estimator.q_d")?
        .rows(0, nd)
        .into_owned();
    let rv = broadcast(&s.estimator.r, nm, "estimator.r")?;
    nonneg(&qx, "estimator.q_x")?;
    nonneg(&qdv, "estimator.q_d")?;
    if rv.iter().any(|v| !(v.is_finite() && *v > 0.0))
        || !(s.estimator.p0.is_finite() && s.estimator.p0 > 0.0)
    {
        return Err(ControlError::Config(
            "estimator.r and estimator.p0 must be > 0".into(),
        ));
    }
    let mut qaug = DVector::zeros(nx + nd);
    qaug.rows_mut(0, nx).copy_from(&qx);
    qaug.rows_mut(nx, nd).copy_from(&qdv);
    let kf_cov = (
        DMatrix::from_diagonal(&qaug),
        DMatrix::from_diagonal(&rv),
        s.estimator.p0,
    );
    Ok(Estimation {
        kind,
        meas_idx,
        dist,
        kf_cov,
    })
}
