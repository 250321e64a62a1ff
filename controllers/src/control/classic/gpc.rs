//! `gpc`: Generalized Predictive Control (Clarke, Mohtadi and Tuffs), SISO and MIMO.
//!
//! Model: a [`Carima`] (MIMO: one common-denominator row per output, [`Carima::row`]), the
//! `T` filter per output (default 1; `T = C` is the usual choice). For each output the
//! Diophantine recursion ([`crate::iomodel::diophantine`]) gives, with `y_f = y / T`,
//! `Delta u_f = Delta u / T`,
//!
//! `y^(t+j|t) = sum_(k=1..j) g_k Delta u(t+j-k) + F_j y_f(t) + Gamma_j Delta u_f(t-1)`,
//!
//! the free response a fixed map of the filtered history. The moves minimise
//! `sum_(j=N1..N2) delta |y^ - w|^2 + sum_(j<Nu) lambda Delta u^2` (gain row or QP,
//! [`super::prediction`]).
//!
//! Unconstrained, SISO, the law is the R-S-T controller ([`GpcDesign::rst`]):
//!
//! `R(z^-1) Delta u(t) = -S(z^-1) y(t) + T(z^-1) sum_j t_j w(t+j)`,
//! `R = T + z^-1 sum_j k_j Gamma_j`, `S = sum_j k_j F_j`, `t_j = k_j`,
//!
//! `k_j` the gain row over `j = N1 .. N2` (`t_j = 0` for `j < N1`); with `T = 1` the reference
//! term is `sum_j t_j w(t+j)`. `S(1) = T(1) sum_j k_j`: no offset for a constant setpoint.

use super::prediction::{dynamic_matrix, push_front, Core, Free, Horizon, Layout, MoveOptimizer};
use super::settings::{MoveLawSettings, Wiring};
use crate::iomodel::{check_monic, poly, Carima, Predictor};
use crate::{Command, ControlError, Controller, Observation, Preview, Signals};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// `[controller.gpc]`.
pub type GpcSettings = MoveLawSettings<Carima>;

/// The unconstrained SISO law in R-S-T form (see the module docs); serialises as
/// `{"gain": [...], "r": [1, r1, ...], "s": [s0, ...], "t": [t1, ..., tN2], "t_filter": [1, ...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RstLaw {
    /// Gain row `k_j`, `j = N1 .. N2`: the first row of `(G'G + lambda I)^-1 G'`.
    pub gain: Vec<f64>,
    /// `R(z^-1)`, monic.
    pub r: Vec<f64>,
    /// `S(z^-1)`.
    pub s: Vec<f64>,
    /// `t_j`, `j = 1 .. N2`, weights of the future reference.
    pub t: Vec<f64>,
    /// The `T` filter acting on `sum_j t_j w(t+j)` (`[1]` without one).
    pub t_filter: Vec<f64>,
}

/// The GPC law of a model: predictors, `G`, the free-response map and the gain rows.
#[derive(Debug, Clone)]
pub struct GpcDesign {
    /// Sizes.
    pub layout: Layout,
    /// One predictor per output.
    pub predictors: Vec<Predictor>,
    /// `T` of each output.
    pub t: Vec<Vec<f64>>,
    opt: MoveOptimizer,
    phi: DMatrix<f64>,
    gain_phi: DMatrix<f64>,
    y_off: Vec<usize>,
    u_off: Vec<Vec<usize>>,
}

impl GpcDesign {
    /// Validates the model, `T` and the horizons and sets up the law (errors name
    /// `gpc.model.tf[0][0].a`, `gpc.t[0]`, `gpc.nu`, ...).
    pub fn new(s: &GpcSettings) -> Result<Self, ControlError> {
        s.model.validate().map_err(|e| e.within("gpc.model"))?;
        if s.settle_tolerance.is_some() {
            return Err(ControlError::Config(
                "gpc.settle_tolerance: the settling check is DMC's; a CARIMA model has none".into(),
            ));
        }
        let (ny, nu) = (s.model.outputs(), s.model.inputs());
        let t: Vec<Vec<f64>> = match s.t.len() {
            0 => vec![vec![1.0]; ny],
            1 => vec![s.t[0].clone(); ny],
            n if n == ny => s.t.clone(),
            n => {
                return Err(ControlError::Config(format!(
                "gpc.t: {n} filters for {ny} outputs (give none, one for all, or one per output)"
            )))
            }
        };
        for (i, ti) in t.iter().enumerate() {
            check_monic(ti, &format!("gpc.t[{i}]"), "T")?;
        }
        let horizon = Horizon::new(s.n1, s.n2, s.nu, "gpc")?;
        let layout = Layout {
            outputs: ny,
            inputs: nu,
            horizon,
        };
        let lambda = s.lambda.weights(nu, "gpc.lambda")?;
        let q = s.output_weight.weights(ny, "gpc.output_weight")?;
        let predictors = (0..ny)
            .map(|i| Predictor::new(&s.model.row(i), &t[i], horizon.n2))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| ControlError::from(e.within("gpc.model")))?;
        let g = dynamic_matrix(&layout, |i, l, k| predictors[i].g[l][k - 1]);
        let opt = MoveOptimizer::new(layout, g, &q, &lambda, "gpc")?;
        // History: filtered outputs of each output, then filtered moves of each (output, input).
        let mut off = 0;
        let mut y_off = Vec::with_capacity(ny);
        for p in &predictors {
            y_off.push(off);
            off += p.f_len();
        }
        let mut u_off = Vec::with_capacity(ny);
        for p in &predictors {
            let mut row = Vec::with_capacity(nu);
            for l in 0..nu {
                row.push(off);
                off += p.gamma_len(l);
            }
            u_off.push(row);
        }
        let mut phi = DMatrix::zeros(layout.rows(), off);
        for (i, p) in predictors.iter().enumerate() {
            for j in horizon.n1..=horizon.n2 {
                let r = layout.row(i, j);
                for (m, v) in p.dioph.f[j - 1].iter().enumerate() {
                    phi[(r, y_off[i] + m)] = *v;
                }
                for l in 0..nu {
                    for (m, v) in p.gamma[l][j - 1].iter().enumerate() {
                        phi[(r, u_off[i][l] + m)] = *v;
                    }
                }
            }
        }
        let gain_phi = opt.gain() * &phi;
        Ok(GpcDesign {
            layout,
            predictors,
            t,
            opt,
            phi,
            gain_phi,
            y_off,
            u_off,
        })
    }

    /// Gain rows (inputs x costed rows).
    pub fn gain(&self) -> &DMatrix<f64> {
        self.opt.gain()
    }

    /// The dynamic matrix `G`.
    pub fn dynamic_matrix(&self) -> &DMatrix<f64> {
        self.opt.g()
    }

    /// `Phi` of `f = Phi h` (filtered outputs, then filtered moves per output and input).
    pub fn free_response_map(&self) -> &DMatrix<f64> {
        &self.phi
    }

    /// The unconstrained law in R-S-T form (SISO models only).
    pub fn rst(&self) -> Result<RstLaw, ControlError> {
        let lay = self.layout;
        if lay.outputs != 1 || lay.inputs != 1 {
            return Err(ControlError::Config(format!(
                "gpc: the R-S-T form is for SISO models (this one is {} x {})",
                lay.outputs, lay.inputs
            )));
        }
        let h = lay.horizon;
        let p = &self.predictors[0];
        let k: Vec<f64> = self.opt.gain().row(0).iter().copied().collect();
        let mut s = vec![0.0; p.f_len()];
        let mut r = self.t[0].clone();
        r.resize(r.len().max(p.gamma_len(0) + 1), 0.0);
        let mut t = vec![0.0; h.n2];
        for j in h.n1..=h.n2 {
            let kj = k[j - h.n1];
            t[j - 1] = kj;
            for (m, v) in p.dioph.f[j - 1].iter().enumerate() {
                s[m] += kj * v;
            }
            for (m, v) in p.gamma[0][j - 1].iter().enumerate() {
                r[m + 1] += kj * v;
            }
        }
        Ok(RstLaw {
            gain: k,
            r,
            s,
            t,
            t_filter: self.t[0].clone(),
        })
    }

    /// Closed-loop characteristic polynomial `A Delta R + z^-d B S` of the SISO R-S-T law (its
    /// roots are the closed-loop poles).
    pub fn characteristic_polynomial(&self) -> Result<Vec<f64>, ControlError> {
        let law = self.rst()?;
        let p = &self.predictors[0];
        Ok(poly::add(
            &poly::mul(&p.dioph.a_tilde, &law.r),
            &poly::mul(&p.bd[0], &law.s),
        ))
    }
}

/// The `gpc` controller.
#[derive(Debug, Clone)]
pub struct Gpc {
    design: GpcDesign,
    core: Core,
    wiring: Wiring,
    hist: DVector<f64>,
    u_prev: Vec<f64>,
    applied: Vec<f64>,
    y: Vec<f64>,
    alpha: f64,
    started: bool,
}

impl Gpc {
    /// Builds the controller for `signals`.
    pub fn new(signals: &Signals, s: &GpcSettings) -> Result<Self, ControlError> {
        let mut design = GpcDesign::new(s)?;
        let lay = design.layout;
        let wiring = Wiring::new(
            "gpc",
            signals,
            &s.signals,
            &s.constraints,
            lay.outputs,
            lay.inputs,
        )?;
        let alpha = s.reference.alpha(wiring.period, "gpc")?;
        let mut opt = design.opt.clone();
        if !s.constraints.is_empty() {
            opt.constrain(wiring.bounds("gpc", &s.constraints)?, &s.qp, s.qp_method)?;
        }
        design.opt = opt.clone();
        let hlen = design.phi.ncols();
        Ok(Gpc {
            design,
            core: Core::new(opt, s.predictions),
            wiring,
            hist: DVector::zeros(hlen),
            u_prev: vec![0.0; lay.inputs],
            applied: vec![0.0; lay.inputs],
            y: vec![0.0; lay.outputs],
            alpha,
            started: false,
        })
    }

    /// The law's design (gain rows, predictors, R-S-T form).
    pub fn design(&self) -> &GpcDesign {
        &self.design
    }

    /// Steps whose QP failed so far.
    pub fn fallback_steps(&self) -> u64 {
        self.core.fallbacks
    }
}

impl Controller for Gpc {
    fn name(&self) -> &str {
        "gpc"
    }

    fn preview_len(&self) -> usize {
        self.design.layout.horizon.n2 + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.started = false;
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
        let d = &self.design;
        let lay = d.layout;
        let (h, nrow) = (lay.horizon, lay.horizon.rows());
        let hist = self.hist.as_mut_slice();
        if !self.started {
            // At rest: every past filtered output y / T(1), no past moves.
            self.started = true;
            hist.fill(0.0);
            for (i, p) in d.predictors.iter().enumerate() {
                let v = self.y[i] / poly::at_one(&d.t[i]);
                hist[d.y_off[i]..d.y_off[i] + p.f_len()].fill(v);
            }
        }
        for (i, p) in d.predictors.iter().enumerate() {
            let (off, len) = (d.y_off[i], p.f_len());
            let t = &d.t[i];
            let mut yf = self.y[i];
            for k in 1..t.len() {
                yf -= t[k] * hist[off + k - 1];
            }
            push_front(&mut hist[off..off + len], yf);
            let w = &mut self.core.w.as_mut_slice()[i * nrow..(i + 1) * nrow];
            let (alpha, y) = (self.alpha, self.y[i]);
            self.wiring
                .filtered_reference(reference, i, alpha, y, h.n1..=h.n2, w);
        }
        let diag = self.core.step_incremental(
            &self.wiring,
            Free::Map {
                phi: &d.phi,
                gain_phi: &d.gain_phi,
                h: &self.hist,
            },
            &mut self.u_prev,
            &mut self.applied,
            t0,
        );
        let hist = self.hist.as_mut_slice();
        for (i, p) in d.predictors.iter().enumerate() {
            let t = &d.t[i];
            for l in 0..lay.inputs {
                let (off, len) = (d.u_off[i][l], p.gamma_len(l));
                if len == 0 {
                    continue;
                }
                let mut v = self.applied[l];
                for k in 1..t.len() {
                    v -= t[k] * hist[off + k - 1];
                }
                push_front(&mut hist[off..off + len], v);
            }
        }
        Ok(Command {
            u: self.wiring.command(&self.u_prev),
            diag,
        })
    }

    fn report(&self) -> Vec<(String, f64)> {
        self.core.report(self.design.layout.horizon)
    }
}
