//! `mpc` and `ampc`: the linear MPC of [`crate::control::mpc::linear`] as a [`Controller`], with its estimator,
//! disturbance model, fallback and (for `ampc`) model adaptation.
//!
//! # Wiring
//! `Mpc::new(&signals, &settings, dynamics)` with `settings` deserialised from
//! `[controller.mpc]` / `[controller.ampc]` ([`MpcSettings`]) and `dynamics` the controller's own
//! model (`Some(Box<dyn Dynamics>)`; required for `model.source = "linearize"` and for
//! `adapt = "linearize"`). Per step:
//! - the state measurement is `Observation::x` when it is non-empty (model coordinates), else the
//!   measured signals named by `state` (default: the model's state names) read from
//!   `Observation::y`;
//! - the estimator (if any) measures either the full state (`estimator.measured` empty) or the named
//!   outputs/states, read from `Observation::y` by name;
//! - each tracked variable (`track`) follows the reference channel of the same name when
//!   [`Signals::reference`] has one, else holds its value at the model's operating point;
//!   `preview_len() = np + 1` samples are used (`Preview::at` holds the last one).
//!
//! # Step
//! measure -> estimator step (the last period's transition with the applied `u`, then the
//! correction of state and disturbance) -> (ampc) new model at the estimate -> steady-state
//! target -> QP -> check status -> `u` (clamped to the hard bounds) or the fallback (the previous
//! plan shifted by one sample, else `safe_input`) with [`SolveStatus::Fallback`] -> this
//! period's transition kept for the next step.

pub mod basis;
pub mod linear;
mod reference;
mod settings;
mod setup;

pub use settings::{Adapt, EstimatorKind, EstimatorSettings, MpcSettings, Terminal};

use crate::control::fault::Fault;
use crate::control::linear_model::ResolvedModel;
use crate::control::settings::broadcast;
use crate::control::state_reader::StateReader;
use crate::estimate::adapt::{EstimationSettings, ModelEstimator, StateTransition};
use crate::estimate::disturbance::{Augmentation, Disturbance};
use crate::estimate::kalman::{KalmanSample, LinearKalman};
use crate::estimate::{check_finite, Estimator, Measurement, Transition};
use crate::horizon::{DiscreteModel, MpcInput, StageModels};
use crate::model::{Dynamics, ModelError};
use crate::solve::riccati::dare;
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use linear::LinearMpc;
use nalgebra::{DMatrix, DVector};
use reference::{ReferenceLinearization, Stages};
use std::time::Instant;

/// The estimator's transition over the last period (augmented `A`, `B`, `e`, applied `u`).
#[derive(Debug, Clone)]
struct Pending {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    u: DVector<f64>,
    e: DVector<f64>,
}

/// The `mpc` / `ampc` controller.
pub struct Mpc {
    name: &'static str,
    core: LinearMpc,
    dynamics: Option<Box<dyn Dynamics>>,
    base: ResolvedModel,
    dt: f64,
    nx: usize,
    state: StateReader,
    // Estimation.
    kind: EstimatorKind,
    meas_idx: Option<Vec<usize>>,
    dist: Augmentation,
    nd: usize,
    kf: Option<LinearKalman>,
    /// The filter's transition of the last period `(A, B, u, e)`, taken in at the next sample.
    pending: Option<Pending>,
    kf_cov: (DMatrix<f64>, DMatrix<f64>, f64),
    /// The estimator's measurement map `[C_m, C_d]` on the augmented state (model-independent).
    c_aug: DMatrix<f64>,
    /// The reference of the last step (buffer).
    z_ref_buf: Vec<DVector<f64>>,
    // Tracking.
    ref_idx: Vec<Option<usize>>,
    z_default: DVector<f64>,
    /// Output maps of the tracked and soft-bounded rows: `z = Cz x + affine` ([`OutputMap`]).
    track_map: OutputMap,
    soft_map: OutputMap,
    /// Constant terms of the estimator's measured rows (model outputs among them).
    meas_offset: DVector<f64>,
    dare_weights: Option<(DMatrix<f64>, DMatrix<f64>)>,
    /// Adapted steps whose model gave no usable DARE terminal weight (the previous one kept).
    terminal_kept: u64,
    /// The model `(A, B)` of the last DARE solve and the change that calls for a new one.
    dare_model: Option<(DMatrix<f64>, DMatrix<f64>)>,
    dare_tolerance: f64,
    /// Adapted steps that kept the terminal weight, the model having moved less than that.
    dare_skipped: u64,
    // Adaptation.
    adapt: Adapt,
    /// `adapt = "reference"`: where the reference states and inputs are.
    reference_lin: Option<ReferenceLinearization>,
    /// `adapt = "reference"`: this step's first stage model.
    ltv_first: Option<DiscreteModel>,
    estimator: Option<ModelEstimator>,
    estimation: EstimationSettings,
    prev_post: Option<DVector<f64>>,
    // Plan and fallback.
    u_prev: DVector<f64>,
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    safe: DVector<f64>,
    plan: Vec<DVector<f64>>,
    plan_age: usize,
    started: bool,
    fallbacks: u64,
    steps: u64,
}

impl Mpc {
    /// The Kalman correction of the state and disturbance estimates with the measurement `y_m`
    /// (the measured state itself without a filter).
    fn correct(
        &mut self,
        x_meas: &DVector<f64>,
        y_m: &DVector<f64>,
    ) -> Result<(DVector<f64>, DVector<f64>), ControlError> {
        match self.kf.as_mut() {
            None => Ok((x_meas.clone(), DVector::zeros(0))),
            Some(kf) => {
                let offset = self.meas_offset.clone();
                let transition = self.pending.as_ref().map(|p| Transition {
                    a: &p.a,
                    b: &p.b,
                    u: &p.u,
                    e: &p.e,
                });
                let s = kf.step(KalmanSample {
                    transition,
                    measurement: Measurement {
                        c: &self.c_aug,
                        y: y_m,
                        offset: &offset,
                    },
                });
                check_finite("the Kalman estimate", s.iter())?;
                Ok((
                    s.rows(0, self.nx).into_owned(),
                    s.rows(self.nx, self.nd).into_owned(),
                ))
            }
        }
    }

    /// The input of a step whose QP gave no plan: the previous plan shifted by one more sample
    /// while it lasts, then the safe input; with how it was chosen.
    fn fall_back(&mut self) -> (DVector<f64>, String) {
        self.fallbacks += 1;
        self.plan_age += 1;
        if self.plan_age < self.plan.len() {
            (
                self.plan[self.plan_age].clone(),
                format!("previous plan shifted by {}", self.plan_age),
            )
        } else {
            (self.safe.clone(), "safe input".to_string())
        }
    }

    /// Builds `mpc` (`settings.adapt = none`) or `ampc` (`linearize` / `estimate`).
    pub fn new(
        signals: &Signals,
        settings: &MpcSettings,
        dynamics: Option<Box<dyn Dynamics>>,
    ) -> Result<Self, ControlError> {
        let s = settings;
        let nu = signals.actuated.len();
        if nu == 0 {
            return Err(ControlError::Config(
                "mpc needs at least one actuated joint".into(),
            ));
        }
        if signals.effort_limit.len() != nu {
            return Err(ControlError::Config(
                "signals: one effort limit per actuated joint".into(),
            ));
        }
        let dt = signals.period;
        let base = ResolvedModel::new(&s.model, dynamics.as_deref(), nu, dt)?;
        let nx = base.state_names.len();
        setup::check_dynamics(s, dynamics.as_deref(), nx, nu)?;
        let setup::Problem {
            prob,
            track,
            soft_names,
            dare_weights,
        } = setup::problem(s, signals, &base)?;
        // State source.
        let state_names = if s.state.is_empty() {
            base.state_names.clone()
        } else {
            s.state.clone()
        };
        let state = StateReader::new(signals, &state_names, nx)?;
        let reference_lin = match s.adapt {
            Adapt::Reference => Some(ReferenceLinearization::new(
                signals,
                &base.state_names,
                &s.feedforward,
            )?),
            _ => None,
        };
        let setup::Estimation {
            kind,
            meas_idx,
            dist,
            kf_cov,
        } = setup::estimation(s, signals, &base, &track, &soft_names, dynamics.is_some())?;
        let ref_idx = track
            .iter()
            .map(|n| signals.reference_index(n).ok())
            .collect();
        let track_map = OutputMap::new(&base, &track, dynamics.as_deref());
        let soft_map = OutputMap::new(&base, &soft_names, dynamics.as_deref());
        let meas_offset = if s.estimator.measured.is_empty() {
            DVector::zeros(nx)
        } else {
            base.offsets(&s.estimator.measured)
        };
        let z_default = &prob.cz * &base.x0 + &track_map.affine;
        let (u_min, u_max) = (prob.u_min.clone(), prob.u_max.clone());
        let basis = setup::move_basis(s, &prob, nu)?;
        let mut core = LinearMpc::new(prob, base.model.clone(), s.qp.clone())?;
        core.set_basis(basis);
        let estimator = match s.adapt {
            Adapt::Estimate => Some(ModelEstimator::new(&base.model, s.estimation.clone())?),
            _ => None,
        };
        let safe = match &s.safe_input {
            Some(v) => broadcast(v, nu, "safe_input")?,
            None => base.u0.clone(),
        };
        let safe = safe.zip_zip_map(&u_min, &u_max, |v, lo, hi| v.clamp(lo, hi));
        let mut me = Mpc {
            name: match s.adapt {
                Adapt::None => "mpc",
                Adapt::Reference => "lmpc",
                _ => "ampc",
            },
            core,
            dynamics,
            dt,
            nx,
            state,
            kind,
            meas_idx,
            nd: dist.nd,
            dist,
            kf: None,
            pending: None,
            kf_cov,
            c_aug: DMatrix::zeros(0, 0),
            z_ref_buf: Vec::new(),
            ref_idx,
            z_default,
            track_map,
            soft_map,
            meas_offset,
            dare_weights,
            terminal_kept: 0,
            dare_model: None,
            dare_tolerance: s.dare_tolerance,
            dare_skipped: 0,
            adapt: s.adapt,
            reference_lin,
            ltv_first: None,
            estimator,
            estimation: s.estimation.clone(),
            prev_post: None,
            u_prev: safe.clone(),
            u_min,
            u_max,
            safe,
            plan: Vec::new(),
            plan_age: 0,
            started: false,
            fallbacks: 0,
            steps: 0,
            base,
        };
        me.c_aug = me.dist.augment(&me.base.model).3;
        me.check_estimator()?;
        Ok(me)
    }

    /// Steps whose command was a fallback so far.
    pub fn fallback_steps(&self) -> u64 {
        self.fallbacks
    }

    /// The MPC core (problem, model, QP solver).
    pub fn core(&self) -> &LinearMpc {
        &self.core
    }

    /// The current disturbance estimate (empty without a disturbance model).
    pub fn disturbance_estimate(&self) -> DVector<f64> {
        match &self.kf {
            Some(kf) => kf.state().rows(self.nx, self.nd).into_owned(),
            None => DVector::zeros(self.nd),
        }
    }

    fn check_estimator(&mut self) -> Result<(), ControlError> {
        if self.kind == EstimatorKind::Kalman {
            let (a, _, _, c) = self.dist.augment(&self.base.model);
            LinearKalman::steady_state(
                DVector::zeros(self.nx + self.nd),
                &a,
                &c,
                self.kf_cov.0.clone(),
                self.kf_cov.1.clone(),
            )
            .map_err(|e| {
                ControlError::Config(format!(
                    "steady-state Kalman filter (is the disturbance model detectable?): {e}"
                ))
            })?;
        }
        Ok(())
    }

    fn start(&mut self, x: &DVector<f64>) -> Result<(), ControlError> {
        let n = self.nx + self.nd;
        let mut x0 = DVector::zeros(n);
        x0.rows_mut(0, self.nx)
            .copy_from(if self.meas_idx.is_none() {
                x
            } else {
                &self.base.x0
            });
        let (qn, rn, p0) = self.kf_cov.clone();
        self.kf = match self.kind {
            EstimatorKind::None => None,
            EstimatorKind::Kalman => {
                let (a, _, _, c) = self.dist.augment(&self.base.model);
                Some(
                    LinearKalman::steady_state(x0, &a, &c, qn, rn)
                        .map_err(|e| ControlError::Config(format!("kalman: {e}")))?,
                )
            }
            EstimatorKind::Ltv | EstimatorKind::Ekf => Some(LinearKalman::time_varying(
                x0,
                DMatrix::identity(n, n) * p0,
                qn,
                rn,
            )),
        };
        self.u_prev = self.safe.clone();
        self.plan.clear();
        self.plan_age = 0;
        self.prev_post = None;
        self.pending = None;
        self.core.set_model(self.base.model.clone())?;
        if self.estimator.is_some() {
            self.estimator = Some(ModelEstimator::new(
                &self.base.model,
                self.estimation.clone(),
            )?);
        }
        self.started = true;
        Ok(())
    }

    fn clamp(&self, u: &DVector<f64>) -> DVector<f64> {
        u.zip_zip_map(&self.u_min, &self.u_max, |v, lo, hi| v.clamp(lo, hi))
    }

    /// The estimator's measurement: the state, or the named measured signals.
    fn measured(
        &self,
        obs: &Observation,
        x_meas: &DVector<f64>,
    ) -> Result<DVector<f64>, ControlError> {
        match &self.meas_idx {
            None => Ok(x_meas.clone()),
            Some(idx) => {
                let y = DVector::from_iterator(
                    idx.len(),
                    idx.iter()
                        .map(|&i| obs.y.get(i).copied().unwrap_or(f64::NAN)),
                );
                if y.iter().any(|v| !v.is_finite()) {
                    return Err(ControlError::Failed(
                        "measured outputs are not finite".into(),
                    ));
                }
                Ok(y)
            }
        }
    }

    /// The model of this step (adapted at the estimate `xh`, else the base model) and, when it
    /// could not be had or set, why; the core's model gets the input disturbance `dh` in `e`.
    fn prediction_model(
        &mut self,
        xh: &DVector<f64>,
        dh: &DVector<f64>,
        d_prior: Option<DVector<f64>>,
    ) -> (DiscreteModel, Option<Fault>) {
        let mut fallback_reason: Option<Fault> = None;
        // Model of this step.
        let model = match self.step_model(xh) {
            Ok(m) => m,
            Err(e) => {
                fallback_reason = Some(e);
                // The model of the previous step (stored in the core); its e carries B d, which
                // the filter's augmented model adds itself.
                let mut m = self.core.model().clone();
                if let Some(d) = &d_prior {
                    m.e -= &self.dist.bd * d;
                }
                m
            }
        };
        if self.dist.kind == Disturbance::Input {
            self.dist.bd = model.b.clone();
        }
        let mut pred_model = model.clone();
        if self.dist.kind == Disturbance::Input {
            pred_model.e += &self.dist.bd * dh;
        }
        if fallback_reason.is_none() {
            if let Err(e) = self.core.set_model(pred_model) {
                fallback_reason = Some(e.to_string().into());
            } else if self.adapt != Adapt::None {
                if let Some((qx, rr)) = &self.dare_weights {
                    // Keep the previous terminal weight when the new model has no DARE solution
                    // or the core refuses it; counted in the report.
                    let m = self.core.model();
                    let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| {
                        (x - y).norm() / y.norm().max(f64::MIN_POSITIVE)
                    };
                    let moved = self
                        .dare_model
                        .as_ref()
                        .is_none_or(|(a, b)| rel(&m.a, a) + rel(&m.b, b) > self.dare_tolerance);
                    if !moved {
                        self.dare_skipped += 1;
                    } else {
                        let solved = dare(&m.a, &m.b, qx, rr).ok();
                        let model = (m.a.clone(), m.b.clone());
                        if solved.is_some_and(|p| self.core.set_terminal(Some(p)).is_ok()) {
                            self.dare_model = Some(model);
                        } else {
                            self.terminal_kept += 1;
                        }
                    }
                }
            }
        }
        (model, fallback_reason)
    }

    /// The reference of the tracked variables at `k = 1..=np` (in the reused buffer): the
    /// channel of the same name, else the operating point's value.
    fn reference_samples(&mut self, reference: &Preview, np: usize) -> Vec<DVector<f64>> {
        let mut z_ref = std::mem::take(&mut self.z_ref_buf);
        z_ref.resize(np, DVector::zeros(self.ref_idx.len()));
        for (k, zk) in z_ref.iter_mut().enumerate() {
            let r = reference.at(k + 1);
            for (i, j) in self.ref_idx.iter().enumerate() {
                zk[i] = j
                    .and_then(|j| r.get(j).copied())
                    .unwrap_or(self.z_default[i]);
            }
        }
        z_ref
    }

    /// The filter's transition over this period with the applied `u` and the model of this step
    /// (without the disturbance in `e`: the filter adds it; through the nonlinear model for the
    /// EKF), taken in with the next measurement.
    ///
    /// When the nonlinear model fails, the transition is the linear model's and the error is
    /// returned (the step reports it).
    fn time_update(&mut self, model: &DiscreteModel, u: &DVector<f64>) -> Option<ModelError> {
        let (mut a, mut b, mut e, _) = self.dist.augment(model);
        let mut failed = None;
        if let (EstimatorKind::Ekf, Some(d), Some(kf)) =
            (self.kind, self.dynamics.as_deref(), self.kf.as_ref())
        {
            // Through the nonlinear model, with the input disturbance (if any) added to u.
            let xa = kf.state().clone();
            let xp = xa.rows(0, self.nx).into_owned();
            let mut u_eff = u.clone();
            if self.dist.kind == Disturbance::Input {
                u_eff += xa.rows(self.nx, self.nd);
            }
            let nonlinear = d
                .linearize(&xp, &u_eff, Some(self.dt))
                .and_then(|lin| Ok((lin, d.step(&xp, &u_eff, self.dt)?)));
            match nonlinear {
                Ok((lin, next)) => {
                    let mut target = xa.clone();
                    target.rows_mut(0, self.nx).copy_from(&next);
                    let nominal = DiscreteModel::linear(lin.a, lin.b);
                    (a, b, _, _) = self.dist.augment(&nominal);
                    e = &target - &a * &xa - &b * u;
                }
                Err(err) => failed = Some(err),
            }
        }
        if self.kf.is_some() {
            self.pending = Some(Pending {
                a,
                b,
                u: u.clone(),
                e,
            });
        }
        failed
    }

    /// `adapt = "reference"`: the stage models along the preview (`None` in the other modes);
    /// the first is kept for [`Self::step_model`].
    fn reference_stages(&mut self, preview: &Preview, np: usize) -> Result<Option<Stages>, Fault> {
        self.ltv_first = None;
        let (Some(rl), Some(d)) = (&self.reference_lin, self.dynamics.as_deref()) else {
            return Ok(None);
        };
        let st = rl.stages(d, preview, np, self.dt)?;
        self.ltv_first = Some(st.models[0].clone());
        Ok(Some(st))
    }

    /// The model for this step (adaptation) at the filtered estimate `xh`.
    fn step_model(&mut self, xh: &DVector<f64>) -> Result<DiscreteModel, Fault> {
        match self.adapt {
            Adapt::None => Ok(self.base.model.clone()),
            Adapt::Linearize => {
                let d = self.dynamics.as_deref().ok_or("no dynamics")?;
                let lin = d.linearize(xh, &self.u_prev, Some(self.dt))?;
                let m = DiscreteModel::from_linearization(&lin);
                if !m.is_finite() {
                    return Err("linearization is not finite".into());
                }
                Ok(m)
            }
            Adapt::Reference => Ok(self.ltv_first.clone().ok_or("no reference linearisation")?),
            Adapt::Estimate => {
                let est = self.estimator.as_mut().ok_or("no estimator")?;
                if let Some(prev) = &self.prev_post {
                    est.step(StateTransition {
                        x: prev,
                        u: &self.u_prev,
                        x_next: xh,
                    });
                }
                self.prev_post = Some(xh.clone());
                let m = est.model();
                if !m.is_finite() {
                    return Err("estimated model is not finite".into());
                }
                Ok(m)
            }
        }
    }
}

impl Controller for Mpc {
    fn name(&self) -> &str {
        self.name
    }

    fn preview_len(&self) -> usize {
        self.core.problem().np + 1
    }

    fn reset(&mut self, obs: &Observation) {
        self.started = false;
        if let Ok(x) = self.state.read(obs) {
            let _ = self.start(&x);
        }
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = Instant::now();
        reference.check_not_empty()?;
        let x_meas = self.state.read(obs)?;
        if !self.started {
            self.start(&x_meas)?;
        }
        self.steps += 1;
        let y_m = self.measured(obs, &x_meas)?;
        // Correction (the measurement map does not depend on the model). The prior disturbance
        // estimate is kept for the fallback model.
        let d_prior = (self.dist.kind == Disturbance::Input).then(|| self.disturbance_estimate());
        let (xh, dh) = self.correct(&x_meas, &y_m)?;
        let mut status = SolveStatus::Solved;
        let np = self.core.problem().np;
        let ltv = self.reference_stages(reference, np);
        let (model, mut fallback_reason) = self.prediction_model(&xh, &dh, d_prior);
        if let Some(est) = &self.estimator {
            check_finite("the model estimate [A B e]", est.parameters().iter())?;
        }
        let ltv = match (ltv, fallback_reason.is_none()) {
            (Ok(Some(st)), true) => {
                let models = StageModels::PerStage(st.models);
                if let Err(e) = self.core.set_stage_models(models) {
                    fallback_reason = Some(e.to_string().into());
                }
                Some((st.x_end, st.u_ref))
            }
            (Err(e), _) => {
                fallback_reason = Some(e);
                None
            }
            _ => None,
        };
        let z_ref = self.reference_samples(reference, np);
        if self.adapt == Adapt::Linearize {
            // The output map relinearised with the model: exact at the estimate.
            if let Some(d) = self.dynamics.as_deref() {
                let p = self.core.problem();
                self.track_map.relinearize(d, &p.cz, &xh);
                self.soft_map.relinearize(d, &p.soft_c, &xh);
            }
        }
        let z_off = &self.dist.cd_z * &dh + &self.track_map.affine;
        let soft_off = &self.dist.cd_s * &dh + &self.soft_map.affine;
        let mut diag = Diagnostics::default();
        let mut slack = 0.0;
        let u = if fallback_reason.is_none() {
            let (x_t, u_t, u_ref) = match ltv {
                Some((x_end, u_ref)) => (x_end, u_ref[np - 1].clone(), u_ref),
                None => {
                    let (x, u) = self
                        .core
                        .target(&z_ref[np - 1], &z_off, &DVector::zeros(self.nx));
                    (x, u, Vec::new())
                }
            };
            let inp = MpcInput {
                u_ref,
                x0: xh,
                u_prev: self.u_prev.clone(),
                z_ref,
                z_off,
                soft_off,
                x_target: x_t,
                u_target: u_t,
            };
            let solved = self.core.solve(&inp);
            self.z_ref_buf = inp.z_ref;
            let plan = solved?;
            diag.iterations = plan.iterations;
            if plan.status.is_ok() {
                slack = plan.slack_max;
                let mut pred = DMatrix::zeros(self.nx, plan.x.len());
                for (k, x) in plan.x.iter().enumerate() {
                    pred.set_column(k, x);
                }
                diag.predicted = Some(pred);
                let u0 = plan.u[0].clone();
                self.plan = plan.u;
                self.plan_age = 0;
                u0
            } else {
                fallback_reason = Some(plan.status.describe().into());
                DVector::zeros(0)
            }
        } else {
            DVector::zeros(0)
        };
        let u = match fallback_reason {
            Some(reason) => {
                let (u, how) = self.fall_back();
                status = reason.status(&how);
                u
            }
            None => u,
        };
        let u = self.clamp(&u);
        if let Some(e) = self.time_update(&model, &u) {
            if !matches!(status, SolveStatus::ModelError(_)) {
                status = SolveStatus::ModelError(format!(
                    "EKF time update: {e}; applied the linear model's transition"
                ));
            }
        }
        self.u_prev = u.clone();
        diag.status = status;
        diag.solve_time = t0.elapsed();
        diag.extra = vec![
            ("slack_max", slack),
            ("disturbance", dh.get(0).copied().unwrap_or(0.0)),
            ("fallbacks", self.fallbacks as f64),
        ];
        Ok(Command { u, diag })
    }

    fn report(&self) -> Vec<(String, f64)> {
        let p = self.core.problem();
        vec![
            ("np".into(), p.np as f64),
            ("nc".into(), p.nc as f64),
            ("steps".into(), self.steps as f64),
            ("fallback_steps".into(), self.fallbacks as f64),
            ("qp_setups".into(), self.core.qp_solver().rebuilds() as f64),
            // Solves that left the Riccati path for the condensed active set.
            (
                "riccati_fallbacks".into(),
                self.core.riccati_fallbacks() as f64,
            ),
            ("terminal_kept".into(), self.terminal_kept as f64),
            ("dare_skipped".into(), self.dare_skipped as f64),
        ]
    }
}

/// Named rows `z = C x + affine` of the prediction: states (affine 0) and the model's task-space
/// outputs, whose constant term comes from the output map's linearisation. `ampc` with
/// `adapt = "linearize"` moves it to the current estimate each step (`g(xh) - C xh`, the slope
/// `C` kept from the start: the horizon problem's rows are fixed).
struct OutputMap {
    affine: DVector<f64>,
    /// For each row that is a model output, its index in `Dynamics::output`.
    outputs: Vec<Option<usize>>,
}

impl OutputMap {
    fn new(base: &ResolvedModel, names: &[String], dynamics: Option<&dyn Dynamics>) -> Self {
        let model_outputs = dynamics.map(|d| d.output_names()).unwrap_or_default();
        let states = &base.state_names;
        OutputMap {
            affine: base.offsets(names),
            outputs: names
                .iter()
                .map(|n| {
                    let is_output = base.output_names.contains(n) && !states.contains(n);
                    is_output
                        .then(|| model_outputs.iter().position(|m| m == n))
                        .flatten()
                })
                .collect(),
        }
    }

    /// `affine = g(x) - C x` on the output rows; unchanged where the model cannot evaluate `g`.
    fn relinearize(&mut self, d: &dyn Dynamics, c: &DMatrix<f64>, x: &DVector<f64>) {
        if self.outputs.iter().all(Option::is_none) {
            return;
        }
        let Ok(y) = d.output(x) else {
            return;
        };
        for (i, k) in self.outputs.iter().enumerate() {
            if let Some(k) = k {
                self.affine[i] = y[*k] - (c.row(i) * x)[0];
            }
        }
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod basis_tests;
