//! `epsac`: Extended Prediction Self-Adaptive Control (De Keyser and Van Cauwenberghe), SISO.
//!
//! Model: `y(t) = x(t) + n(t)`, the model output `x = z^-d B / A u` run in parallel with the
//! plant on the applied input, and the disturbance `n = y - x` modelled as `n = C / D e`
//! (default `C = 1`, `D = Delta`: a random-walk disturbance, predicted constant).
//!
//! The prediction is the base response plus the optimising response:
//! - base: `x` simulated forward with the future input held at `u(t-1)` (constant future
//!   control) plus the disturbance predicted by its filter, `D n^(t+j) = C e^(t+j)` with the
//!   future `e` zero and the past `e` reconstructed by `e = D / C n`;
//! - optimising: the step responses `g_k` of `z^-d B / A` to the future moves
//!   `Delta u(t) .. Delta u(t+Nu-1)` (`Nu = 1`: constant future control, one move; `Nu > 1`: the
//!   several-moves variant),
//!
//! and the moves minimise `sum_(j=N1..N2) |y^ - w|^2 + lambda sum Delta u^2`
//! ([`super::prediction`]; with `Nu = 1`, `lambda = 0` that is the paper's
//! `Delta u(t) = sum_j g_j (w - y_base)(t+j) / sum_j g_j^2`).
//!
//! On-line model (`adapt`): recursive least squares on the increments,
//! `Delta y(t) = -sum a_i Delta y(t-i) + sum b_k Delta u(t-d-k)`, with the orders of the given
//! model (its coefficients the initial estimate); `G` and the gain are rebuilt every step, and a
//! model that gives no usable gain is skipped (counted as `model_rejects`).
//!
//! Equivalences (zero initial conditions, exact model): the EPSAC prediction with `C / D`
//! equals GPC's with noise model `T / (A Delta)` when `C / D = T / (A Delta)`, e.g. `C = 1`,
//! `D = Delta` against GPC with `T = A`, or `C = 1`, `D = A Delta` against `T = 1`; then the
//! moves are GPC's with the same `N1`, `N2`, `Nu`, `lambda`.

use super::prediction::{apply_increments, push_front, Core, Free, Horizon, Layout, MoveOptimizer};
use super::settings::{Constraints, QpMethod, ReferenceSettings, SignalMap, Wiring};
use crate::control::settings::classic_horizon;
use crate::defaults::one;
use crate::iomodel::{check_monic, poly, ModelError, Rls, RlsSettings, TransferFunction};
use crate::solve::qp::QpSettings;
use crate::{Command, ControlError, Controller, Observation, Preview, Signals};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

fn one_poly() -> Vec<f64> {
    vec![1.0]
}
fn delta() -> Vec<f64> {
    poly::DELTA.to_vec()
}
fn yes() -> bool {
    true
}

/// `[controller.epsac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpsacSettings {
    /// The process model `z^-d B / A`.
    pub model: TransferFunction,
    /// Disturbance filter numerator `C`, monic (default 1).
    #[serde(default = "one_poly")]
    pub c: Vec<f64>,
    /// Disturbance filter denominator `D`, monic (default `Delta = [1, -1]`).
    #[serde(default = "delta")]
    pub d: Vec<f64>,
    /// First costed sample (default: the model's delay).
    #[serde(default)]
    pub n1: Option<usize>,
    /// Last costed sample (default 10).
    #[serde(default = "classic_horizon")]
    pub n2: usize,
    /// Free moves (default 1: constant future control).
    #[serde(default = "one")]
    pub nu: usize,
    /// Move weight (default 0).
    #[serde(default)]
    pub lambda: f64,
    /// Reference trajectory (default: the setpoint preview).
    #[serde(default)]
    pub reference: ReferenceSettings,
    /// Signals and operating point.
    #[serde(default)]
    pub signals: SignalMap,
    /// Hard bounds (default none).
    #[serde(default)]
    pub constraints: Constraints,
    /// QP settings (when constrained; the interior point's).
    #[serde(default)]
    pub qp: QpSettings,
    /// How the constrained moves are found (default `active_set`).
    #[serde(default)]
    pub qp_method: QpMethod,
    /// Estimate the model on line by RLS (default off).
    #[serde(default)]
    pub adapt: Option<RlsSettings>,
    /// Compute the planned inputs and predicted outputs for the diagnostics (default true).
    #[serde(default = "yes")]
    pub predictions: bool,
}

impl EpsacSettings {
    /// Defaults around a model.
    pub fn new(model: TransferFunction) -> Self {
        EpsacSettings {
            model,
            c: one_poly(),
            d: delta(),
            n1: None,
            n2: 10,
            nu: 1,
            lambda: 0.0,
            reference: ReferenceSettings::default(),
            signals: SignalMap::default(),
            constraints: Constraints::default(),
            qp: QpSettings::default(),
            qp_method: QpMethod::default(),
            adapt: None,
            predictions: true,
        }
    }
}

#[derive(Debug, Clone)]
struct Adaptation {
    rls: Rls,
    na: usize,
    nb: usize,
    /// `Delta y(t-1 ..)`.
    dy: Vec<f64>,
    /// `Delta u(t-1 ..)`, `delay + nb - 1` of them.
    du: Vec<f64>,
    y_prev: f64,
    phi: Vec<f64>,
    rejects: u64,
}

/// The `epsac` controller.
#[derive(Debug, Clone)]
pub struct Epsac {
    core: Core,
    wiring: Wiring,
    layout: Layout,
    lambda: f64,
    delay: usize,
    a: Vec<f64>,
    bd: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
    /// `x(t-1 .. t-na)`.
    x_past: Vec<f64>,
    /// `u(t-1 .. t-len(bd)+1)`.
    u_past: Vec<f64>,
    /// `n(t-1 ..)`, `e(t-1 ..)`.
    n_past: Vec<f64>,
    e_past: Vec<f64>,
    xs: Vec<f64>,
    ns: Vec<f64>,
    adapt: Option<Adaptation>,
    constraints: Constraints,
    qp: QpSettings,
    qp_method: QpMethod,
    u_prev: [f64; 1],
    applied: [f64; 1],
    y: [f64; 1],
    alpha: f64,
    started: bool,
}

fn optimizer(
    layout: Layout,
    a: &[f64],
    bd: &[f64],
    lambda: f64,
) -> Result<MoveOptimizer, ControlError> {
    let den = poly::mul(a, &poly::DELTA);
    let g = poly::series(bd, &den, layout.horizon.n2 + 1);
    let gm = super::prediction::dynamic_matrix(&layout, |_, _, k| g[k]);
    MoveOptimizer::new(layout, gm, &[1.0], &[lambda], "epsac")
}

impl Epsac {
    /// Builds the controller (errors name `epsac.model.a`, `epsac.d`, `epsac.nu`, ...).
    pub fn new(signals: &Signals, s: &EpsacSettings) -> Result<Self, ControlError> {
        s.model.validate().map_err(|e| e.within("epsac.model"))?;
        let within = |e: ModelError| ControlError::from(e.within("epsac"));
        check_monic(&s.c, "c", "C").map_err(within)?;
        check_monic(&s.d, "d", "D").map_err(within)?;
        if !(s.lambda.is_finite() && s.lambda >= 0.0) {
            return Err(ControlError::Config(format!(
                "epsac.lambda: must be finite and >= 0, got {}",
                s.lambda
            )));
        }
        let horizon = Horizon::new(s.n1.unwrap_or(s.model.delay), s.n2, s.nu, "epsac")?;
        let layout = Layout {
            outputs: 1,
            inputs: 1,
            horizon,
        };
        let bd = s.model.delayed_b();
        let mut opt = optimizer(layout, &s.model.a, &bd, s.lambda)?;
        let wiring = Wiring::new("epsac", signals, &s.signals, &s.constraints, 1, 1)?;
        if !s.constraints.is_empty() {
            opt.constrain(wiring.bounds("epsac", &s.constraints)?, &s.qp, s.qp_method)?;
        }
        let alpha = s.reference.alpha(wiring.period, "epsac")?;
        let adapt = match &s.adapt {
            None => None,
            Some(rs) => {
                let na = s.model.a.len() - 1;
                let nb = s.model.b.len();
                let mut theta0 = s.model.a[1..].to_vec();
                theta0.extend_from_slice(&s.model.b);
                Some(Adaptation {
                    rls: Rls::new(&theta0, rs).map_err(|e| e.within("epsac.adapt"))?,
                    na,
                    nb,
                    dy: vec![0.0; na],
                    du: vec![0.0; s.model.delay + nb - 1],
                    y_prev: 0.0,
                    phi: vec![0.0; na + nb],
                    rejects: 0,
                })
            }
        };
        Ok(Epsac {
            core: Core::new(opt, s.predictions),
            wiring,
            layout,
            lambda: s.lambda,
            delay: s.model.delay,
            x_past: vec![0.0; s.model.a.len() - 1],
            u_past: vec![0.0; bd.len() - 1],
            n_past: vec![0.0; s.d.len() - 1],
            e_past: vec![0.0; s.c.len() - 1],
            xs: Vec::new(),
            ns: Vec::new(),
            a: s.model.a.clone(),
            bd,
            c: s.c.clone(),
            d: s.d.clone(),
            adapt,
            constraints: s.constraints.clone(),
            qp: s.qp.clone(),
            qp_method: s.qp_method,
            u_prev: [0.0],
            applied: [0.0],
            y: [0.0],
            alpha,
            started: false,
        })
    }

    /// Gain row (one row over the costed samples).
    pub fn gain(&self) -> &DMatrix<f64> {
        self.core.opt.gain()
    }

    /// The current model `(A, z^-d B)` (the estimate when adapting).
    pub fn model(&self) -> (&[f64], &[f64]) {
        (&self.a, &self.bd)
    }

    /// Models rejected by the on-line estimation so far.
    pub fn model_rejects(&self) -> u64 {
        self.adapt.as_ref().map_or(0, |a| a.rejects)
    }

    fn adapt_model(&mut self) -> Result<(), ControlError> {
        let Some(ad) = self.adapt.as_mut() else {
            return Ok(());
        };
        let y = self.y[0];
        let dy = if self.started { y - ad.y_prev } else { 0.0 };
        ad.y_prev = y;
        for i in 0..ad.na {
            ad.phi[i] = -ad.dy[i];
        }
        for k in 0..ad.nb {
            ad.phi[ad.na + k] = ad.du[self.delay + k - 1];
        }
        if self.started {
            ad.rls.update(&ad.phi, dy);
        }
        push_front(&mut ad.dy, dy);
        let th = ad.rls.theta();
        let mut a = vec![1.0];
        a.extend_from_slice(&th[..ad.na]);
        let bd = poly::shift(&th[ad.na..], self.delay);
        let built = optimizer(self.layout, &a, &bd, self.lambda).and_then(|mut o| {
            if !self.constraints.is_empty() {
                o.constrain(
                    self.wiring.bounds("epsac", &self.constraints)?,
                    &self.qp,
                    self.qp_method,
                )?;
            }
            Ok(o)
        });
        match built {
            Ok(o) if th.iter().all(|v| v.is_finite()) => {
                self.core.opt = o;
                self.a = a;
                self.bd = bd;
            }
            _ => ad.rejects += 1,
        }
        Ok(())
    }
}

impl Controller for Epsac {
    fn name(&self) -> &str {
        "epsac"
    }

    fn preview_len(&self) -> usize {
        self.layout.horizon.n2 + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.started = false;
        for v in [
            &mut self.x_past,
            &mut self.u_past,
            &mut self.n_past,
            &mut self.e_past,
        ] {
            v.fill(0.0);
        }
        self.u_prev = [0.0];
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = self.wiring.observe(obs, reference, &mut self.y)?;
        self.adapt_model()?;
        self.started = true;
        let (a, bd, c, d) = (&self.a, &self.bd, &self.c, &self.d);
        let (na, nd) = (a.len() - 1, d.len() - 1);
        // Model output now: x(t) = -sum a_i x(t-i) + sum_(k>=1) bd_k u(t-k).
        let dot = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(a, b)| a * b).sum::<f64>();
        let x = dot(&bd[1..], &self.u_past) - dot(&a[1..], &self.x_past);
        let n = self.y[0] - x;
        let e = n + dot(&d[1..], &self.n_past) - dot(&c[1..], &self.e_past);
        // Base response: inputs held at u(t-1), future e = 0.
        let h = self.layout.horizon;
        let n2 = h.n2;
        let u_hold = self.u_prev[0];
        self.xs.clear();
        self.xs.extend(self.x_past.iter().rev());
        self.xs.push(x);
        self.ns.clear();
        self.ns.extend(self.n_past.iter().rev());
        self.ns.push(n);
        for j in 1..=n2 {
            let (xi, ni) = (na + j, nd + j);
            let mut xv = 0.0;
            for (i, ai) in a.iter().enumerate().skip(1) {
                xv -= ai * self.xs[xi - i];
            }
            for (k, bk) in bd.iter().enumerate().skip(1) {
                xv += bk
                    * if k <= j {
                        u_hold
                    } else {
                        self.u_past[k - j - 1]
                    };
            }
            self.xs.push(xv);
            let mut nv = 0.0;
            for (i, di) in d.iter().enumerate().skip(1) {
                nv -= di * self.ns[ni - i];
            }
            for (i, ci) in c.iter().enumerate().skip(j) {
                // e(t + j - i), i >= j: e(t) for i = j, else e_past[i - j - 1].
                nv += ci * if i == j { e } else { self.e_past[i - j - 1] };
            }
            self.ns.push(nv);
            if j >= h.n1 {
                self.core.f[j - h.n1] = xv + nv;
            }
        }
        self.wiring.filtered_reference(
            reference,
            0,
            self.alpha,
            self.y[0],
            h.n1..=n2,
            self.core.w.as_mut_slice(),
        );
        let moves = self.core.moves(Free::Given, &self.u_prev);
        let u_before = self.u_prev;
        apply_increments(
            &self.wiring,
            &moves.first,
            &mut self.u_prev,
            &mut self.applied,
        );
        push_front(&mut self.x_past, x);
        push_front(&mut self.u_past, self.u_prev[0]);
        push_front(&mut self.n_past, n);
        push_front(&mut self.e_past, e);
        if let Some(ad) = self.adapt.as_mut() {
            push_front(&mut ad.du, self.applied[0]);
        }
        let mut diag = self.core.diagnostics(&self.wiring, moves, &u_before, t0);
        diag.extra.push(("disturbance", n));
        Ok(Command {
            u: self.wiring.command(&self.u_prev),
            diag,
        })
    }

    fn report(&self) -> Vec<(String, f64)> {
        vec![
            ("n2".into(), self.layout.horizon.n2 as f64),
            ("nu".into(), self.layout.horizon.nu as f64),
            ("steps".into(), self.core.steps as f64),
            ("fallback_steps".into(), self.core.fallbacks as f64),
            ("model_rejects".into(), self.model_rejects() as f64),
        ]
    }
}
