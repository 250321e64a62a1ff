//! `dmc`: Dynamic Matrix Control (Cutler and Ramaker), SISO and MIMO.
//!
//! Model: a truncated step response `g_k` ([`StepResponse`], settled by its stated length `N`,
//! held at `g_N` after it). With a constant output disturbance `n(t) = y_m(t) - y^(t|t)` the
//! prediction is
//!
//! `y^(t+j|t) = sum_(k=1..j) g_k Delta u(t+j-k) + f(t+j)`,
//! `f(t+j) = y_m(t) + sum_(k=1..N-1) (g_(k+j) - g_k) Delta u(t-k)`
//!
//! (moves older than `N` samples have reached `g_N` and no longer change the output). The moves
//! minimise `sum_j delta |y^ - w|^2 + sum lambda Delta u^2` ([`super::prediction`]): the gain row
//! without constraints, the QP with them. The free response is a fixed map of the history
//! `h = [y_m(t); Delta u(t-1 .. t-N+1)]`, so an unconstrained step is `K w - (K Phi) h`.
//!
//! An unstable or integrating plant has no settled step response: [`StepResponse::check_settled`]
//! rejects it (`dmc.model.settling`).

use super::prediction::{dynamic_matrix, push_front, Core, Free, Horizon, Layout, MoveOptimizer};
use super::settings::{MoveLawSettings, Wiring};
use crate::iomodel::StepResponse;
use crate::{Command, ControlError, Controller, Observation, Preview, Signals};
use nalgebra::{DMatrix, DVector};

pub(crate) fn settle_tolerance() -> f64 {
    0.01
}

/// `[controller.dmc]`.
pub type DmcSettings = MoveLawSettings<StepResponse>;

/// The unconstrained DMC law of a model: `G`, the free-response map and the gain rows.
#[derive(Debug, Clone)]
pub struct DmcDesign {
    /// Sizes.
    pub layout: Layout,
    /// Stated settling length `N`.
    pub settling: usize,
    opt: MoveOptimizer,
    phi: DMatrix<f64>,
    gain_phi: DMatrix<f64>,
}

impl DmcDesign {
    /// Validates the settings' model and horizons (not the signals) and sets up the law.
    pub fn new(s: &DmcSettings) -> Result<Self, ControlError> {
        let m = &s.model;
        m.validate().map_err(|e| e.within("dmc.model"))?;
        if !s.t.is_empty() {
            return Err(ControlError::Config(
                "dmc.t: a T filter belongs to GPC's CARIMA model; a step-response model has none"
                    .into(),
            ));
        }
        let tol = s.settle_tolerance.unwrap_or_else(settle_tolerance);
        if !(tol > 0.0 && tol.is_finite()) {
            return Err(ControlError::Config(format!(
                "dmc.settle_tolerance: must be finite and > 0, got {tol}"
            )));
        }
        m.check_settled(tol).map_err(|e| e.within("dmc.model"))?;
        let horizon = Horizon::new(s.n1, s.n2, s.nu, "dmc")?;
        let layout = Layout {
            outputs: m.outputs(),
            inputs: m.inputs(),
            horizon,
        };
        let lambda = s.lambda.weights(layout.inputs, "dmc.lambda")?;
        let q = s
            .output_weight
            .weights(layout.outputs, "dmc.output_weight")?;
        let g = dynamic_matrix(&layout, |i, l, k| m.coefficient(i, l, k));
        let opt = MoveOptimizer::new(layout, g, &q, &lambda, "dmc")?;
        let n = m.settling;
        let (ny, past) = (layout.outputs, n - 1);
        let mut phi = DMatrix::zeros(layout.rows(), ny + layout.inputs * past);
        for i in 0..ny {
            for j in horizon.n1..=horizon.n2 {
                let r = layout.row(i, j);
                phi[(r, i)] = 1.0;
                for l in 0..layout.inputs {
                    for k in 1..n {
                        phi[(r, ny + l * past + k - 1)] =
                            m.coefficient(i, l, k + j) - m.coefficient(i, l, k);
                    }
                }
            }
        }
        let gain_phi = opt.gain() * &phi;
        Ok(DmcDesign {
            layout,
            settling: n,
            opt,
            phi,
            gain_phi,
        })
    }

    /// Gain rows (inputs x costed rows): `Delta u(t) = K (w - f)`.
    pub fn gain(&self) -> &DMatrix<f64> {
        self.opt.gain()
    }

    /// The dynamic matrix `G`.
    pub fn dynamic_matrix(&self) -> &DMatrix<f64> {
        self.opt.g()
    }

    /// `Phi` of `f = Phi h`, `h = [y_m(t) (each output); Delta u_l(t-1 .. t-N+1) (each input)]`.
    pub fn free_response_map(&self) -> &DMatrix<f64> {
        &self.phi
    }
}

/// The `dmc` controller.
#[derive(Debug, Clone)]
pub struct Dmc {
    core: Core,
    wiring: Wiring,
    layout: Layout,
    phi: DMatrix<f64>,
    gain_phi: DMatrix<f64>,
    past: usize,
    hist: DVector<f64>,
    u_prev: Vec<f64>,
    applied: Vec<f64>,
    y: Vec<f64>,
    alpha: f64,
}

impl Dmc {
    /// Builds the controller for `signals` (errors name the key: `dmc.model.settling`,
    /// `dmc.nu`, `dmc.signals.outputs`, ...).
    pub fn new(signals: &Signals, s: &DmcSettings) -> Result<Self, ControlError> {
        let d = DmcDesign::new(s)?;
        let lay = d.layout;
        let wiring = Wiring::new(
            "dmc",
            signals,
            &s.signals,
            &s.constraints,
            lay.outputs,
            lay.inputs,
        )?;
        let alpha = s.reference.alpha(wiring.period, "dmc")?;
        let mut opt = d.opt;
        if !s.constraints.is_empty() {
            opt.constrain(wiring.bounds("dmc", &s.constraints)?, &s.qp, s.qp_method)?;
        }
        let hlen = d.phi.ncols();
        Ok(Dmc {
            core: Core::new(opt, s.predictions),
            wiring,
            layout: lay,
            phi: d.phi,
            gain_phi: d.gain_phi,
            past: d.settling - 1,
            hist: DVector::zeros(hlen),
            u_prev: vec![0.0; lay.inputs],
            applied: vec![0.0; lay.inputs],
            y: vec![0.0; lay.outputs],
            alpha,
        })
    }

    /// Gain rows (inputs x costed rows).
    pub fn gain(&self) -> &DMatrix<f64> {
        self.core.opt.gain()
    }

    /// Steps whose QP failed so far.
    pub fn fallback_steps(&self) -> u64 {
        self.core.fallbacks
    }
}

impl Controller for Dmc {
    fn name(&self) -> &str {
        "dmc"
    }

    fn preview_len(&self) -> usize {
        self.layout.horizon.n2 + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.hist.fill(0.0);
        self.u_prev.fill(0.0);
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = self.wiring.observe(obs, reference, &mut self.y)?;
        let lay = self.layout;
        let (h, nrow) = (lay.horizon, lay.horizon.rows());
        for i in 0..lay.outputs {
            self.hist[i] = self.y[i];
            let w = &mut self.core.w.as_mut_slice()[i * nrow..(i + 1) * nrow];
            let (alpha, y) = (self.alpha, self.y[i]);
            self.wiring
                .filtered_reference(reference, i, alpha, y, h.n1..=h.n2, w);
        }
        let diag = self.core.step_incremental(
            &self.wiring,
            Free::Map {
                phi: &self.phi,
                gain_phi: &self.gain_phi,
                h: &self.hist,
            },
            &mut self.u_prev,
            &mut self.applied,
            t0,
        );
        let ny = lay.outputs;
        for l in 0..lay.inputs {
            let off = ny + l * self.past;
            push_front(
                &mut self.hist.as_mut_slice()[off..off + self.past],
                self.applied[l],
            );
        }
        Ok(Command {
            u: self.wiring.command(&self.u_prev),
            diag,
        })
    }

    fn report(&self) -> Vec<(String, f64)> {
        self.core.report(self.layout.horizon)
    }
}
