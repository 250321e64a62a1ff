//! Settings pieces shared by the classic controllers, and their wiring to named signals.

use crate::control::settings::classic_horizon;
use crate::defaults::one;
use crate::solve::qp::QpSettings;
use crate::{ControlError, Observation, Preview, Signals};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// One value for every channel (`lambda = 0.8`) or one per channel (`lambda = [0.8, 1.0]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PerChannel {
    /// The same value on every channel.
    All(f64),
    /// One value per channel, in channel order.
    Each(Vec<f64>),
}

impl From<f64> for PerChannel {
    fn from(v: f64) -> Self {
        PerChannel::All(v)
    }
}

impl PerChannel {
    /// The `n` values; `key` names the setting in the error.
    pub fn resolve(&self, n: usize, key: &str) -> Result<Vec<f64>, ControlError> {
        let v = match self {
            PerChannel::All(v) => vec![*v; n],
            PerChannel::Each(v) if v.len() == n => v.clone(),
            PerChannel::Each(v) => {
                return Err(ControlError::Config(format!(
                "{key}: {} values for {n} channels (give one number for all, or one per channel)",
                v.len()
            )))
            }
        };
        if v.iter().any(|x| x.is_nan()) {
            return Err(ControlError::Config(format!("{key}: NaN is not a value")));
        }
        Ok(v)
    }

    /// The values, each checked `>= 0` and finite.
    pub(crate) fn weights(&self, n: usize, key: &str) -> Result<Vec<f64>, ControlError> {
        let v = self.resolve(n, key)?;
        if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
            return Err(ControlError::Config(format!(
                "{key}: must be finite and >= 0, got {x}"
            )));
        }
        Ok(v)
    }
}

/// Which named signals a classic controller works on, and the operating point its model is
/// linear about (`[controller.<kind>.signals]`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SignalMap {
    /// Measured signals the model's outputs are, in model order (default: the reference
    /// channels, in order; each is a measured signal it tracks).
    pub outputs: Vec<String>,
    /// Actuated joints the model's inputs are, in model order (default: every actuated joint).
    /// Joints not listed get zero effort.
    pub inputs: Vec<String>,
    /// Output operating point `y0` (default zeros): the model sees `y - y0`.
    pub y0: Vec<f64>,
    /// Input operating point `u0` (default zeros): the effort is `u0 + ` the model's input.
    pub u0: Vec<f64>,
}

/// Hard bounds on the absolute input, its moves and the outputs (`[controller.<kind>.constraints]`).
/// When any is given, the moves come from the QP; without any, from the gain row (inputs still
/// clamped to the effort limits).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Constraints {
    /// Lower input bound (effort units), per input or one for all.
    pub u_min: Option<PerChannel>,
    /// Upper input bound.
    pub u_max: Option<PerChannel>,
    /// Largest move `|u(t) - u(t-1)|` per control period.
    pub du_max: Option<PerChannel>,
    /// Lower output bound (measured units), per output or one for all.
    pub y_min: Option<PerChannel>,
    /// Upper output bound.
    pub y_max: Option<PerChannel>,
}

impl Constraints {
    /// Whether no bound is given.
    pub fn is_empty(&self) -> bool {
        self.u_min.is_none()
            && self.u_max.is_none()
            && self.du_max.is_none()
            && self.y_min.is_none()
            && self.y_max.is_none()
    }
}

fn three() -> usize {
    3
}
fn unit() -> PerChannel {
    PerChannel::All(1.0)
}
fn yes() -> bool {
    true
}

/// `[controller.dmc]` and `[controller.gpc]`: the two move laws of [`super::prediction`] differ
/// only in the model that predicts (`M`: a step response for DMC, a CARIMA model for GPC); each
/// refuses the one key that belongs to the other's model (`t` is GPC's, `settle_tolerance` DMC's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveLawSettings<M> {
    /// The model that predicts.
    pub model: M,
    /// First costed sample `N1` (default 1; for GPC the delay is the natural choice).
    #[serde(default = "one")]
    pub n1: usize,
    /// Last costed sample `N2`, the prediction horizon (default 10).
    #[serde(default = "classic_horizon")]
    pub n2: usize,
    /// Free moves per input `Nu`, the control horizon (default 3).
    #[serde(default = "three")]
    pub nu: usize,
    /// Move weight `lambda` per input (default 1).
    #[serde(default = "unit")]
    pub lambda: PerChannel,
    /// Tracking weight `delta` per output (default 1).
    #[serde(default = "unit")]
    pub output_weight: PerChannel,
    /// GPC: the `T` filter, none (`T = 1`), one monic polynomial for every output, or one per
    /// output.
    #[serde(default)]
    pub t: Vec<Vec<f64>>,
    /// DMC: relative tolerance of the step response's settling check (default 0.01).
    #[serde(default)]
    pub settle_tolerance: Option<f64>,
    /// Hard bounds (default none: the gain row).
    #[serde(default)]
    pub constraints: Constraints,
    /// Reference trajectory (default: the setpoint preview).
    #[serde(default)]
    pub reference: ReferenceSettings,
    /// Signals and operating point.
    #[serde(default)]
    pub signals: SignalMap,
    /// QP settings (when constrained; the interior point's).
    #[serde(default)]
    pub qp: QpSettings,
    /// How the constrained moves are found (default `active_set`).
    #[serde(default)]
    pub qp_method: QpMethod,
    /// Compute the planned inputs and predicted outputs for the diagnostics (default true; off,
    /// an unconstrained step is the gain-row dot products only).
    #[serde(default = "yes")]
    pub predictions: bool,
}

impl<M> MoveLawSettings<M> {
    /// Defaults around a model.
    pub fn new(model: M) -> Self {
        MoveLawSettings {
            model,
            n1: 1,
            n2: classic_horizon(),
            nu: three(),
            lambda: unit(),
            output_weight: unit(),
            t: Vec::new(),
            settle_tolerance: None,
            constraints: Constraints::default(),
            reference: ReferenceSettings::default(),
            signals: SignalMap::default(),
            qp: QpSettings::default(),
            qp_method: QpMethod::default(),
            predictions: yes(),
        }
    }
}

/// How the constrained moves are found (`qp_method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpMethod {
    /// The dual active-set method on the fixed Hessian
    /// ([`crate::solve::active_set`]), the interior point when it fails (default).
    #[default]
    ActiveSet,
    /// The project's dense interior point ([`crate::solve::dense_qp`]) every step.
    InteriorPoint,
}

/// The first-order reference trajectory (`[controller.<kind>.reference]`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceSettings {
    /// Time constant `Tr` (s) of the path from the measured output to the previewed setpoint,
    /// `alpha = exp(-period / Tr)` (default 0: `alpha = 0`, the setpoint preview itself).
    pub time_constant: f64,
}

impl ReferenceSettings {
    /// `alpha` at the control period; `prefix` names the controller in the error.
    pub fn alpha(&self, period: f64, prefix: &str) -> Result<f64, ControlError> {
        let tr = self.time_constant;
        if !(tr.is_finite() && tr >= 0.0) {
            return Err(ControlError::Config(format!(
                "{prefix}.reference.time_constant: must be finite and >= 0 (s), got {tr}"
            )));
        }
        if tr == 0.0 {
            return Ok(0.0);
        }
        if !(period.is_finite() && period > 0.0) {
            return Err(ControlError::Config(format!(
                "{prefix}.reference.time_constant: needs a control period > 0, got {period}"
            )));
        }
        Ok((-period / tr).exp())
    }
}

/// Bounds in the model's deviation variables (infinite where none), as the QP takes them.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Largest move per input.
    pub du: Vec<f64>,
    /// Lower input bound per input.
    pub u_lo: Vec<f64>,
    /// Upper input bound per input.
    pub u_hi: Vec<f64>,
    /// Lower output bound per output.
    pub y_lo: Vec<f64>,
    /// Upper output bound per output.
    pub y_hi: Vec<f64>,
}

/// The wiring of a classic controller to the loop's signals, fixed at construction.
#[derive(Debug, Clone)]
pub(crate) struct Wiring {
    y_idx: Vec<usize>,
    r_idx: Vec<Option<usize>>,
    u_idx: Vec<usize>,
    n_act: usize,
    y0: Vec<f64>,
    u0: Vec<f64>,
    /// Input bounds in deviation variables (constraints and effort limits together).
    pub u_lo: Vec<f64>,
    /// Upper input bounds.
    pub u_hi: Vec<f64>,
    /// Control period (s).
    pub period: f64,
}

impl Wiring {
    /// Resolves the signal names for a model with `ny` outputs and `nu` inputs.
    pub fn new(
        prefix: &str,
        signals: &Signals,
        map: &SignalMap,
        cons: &Constraints,
        ny: usize,
        nu: usize,
    ) -> Result<Self, ControlError> {
        let outputs = if map.outputs.is_empty() {
            signals.reference.clone()
        } else {
            map.outputs.clone()
        };
        let inputs = if map.inputs.is_empty() {
            signals.actuated.clone()
        } else {
            map.inputs.clone()
        };
        if outputs.len() != ny {
            return Err(ControlError::Config(format!(
                "{prefix}.signals.outputs: the model has {ny} outputs, the controller is given {} ({}){}",
                outputs.len(),
                outputs.join(", "),
                if map.outputs.is_empty() { " from the reference channels" } else { "" }
            )));
        }
        if inputs.len() != nu {
            return Err(ControlError::Config(format!(
                "{prefix}.signals.inputs: the model has {nu} inputs, the controller is given {} ({}){}",
                inputs.len(),
                inputs.join(", "),
                if map.inputs.is_empty() { " from the actuated joints" } else { "" }
            )));
        }
        let cfg = |e: ControlError| ControlError::Config(format!("{prefix}.signals: {e}"));
        let y_idx = outputs
            .iter()
            .map(|s| signals.measured_index(s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(cfg)?;
        let u_idx = inputs
            .iter()
            .map(|s| signals.actuated_index(s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(cfg)?;
        let r_idx = outputs
            .iter()
            .map(|s| signals.reference.iter().position(|r| r == s))
            .collect();
        let op = |v: &Vec<f64>, n: usize, key: &str| -> Result<Vec<f64>, ControlError> {
            if v.is_empty() {
                Ok(vec![0.0; n])
            } else if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                Err(ControlError::Config(format!(
                    "{prefix}.signals.{key}: needs {n} finite values, got {:?}",
                    v
                )))
            } else {
                Ok(v.clone())
            }
        };
        let y0 = op(&map.y0, ny, "y0")?;
        let u0 = op(&map.u0, nu, "u0")?;
        let lim = |l: usize| {
            signals
                .effort_limit
                .get(u_idx[l])
                .copied()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .unwrap_or(f64::INFINITY)
        };
        let u_min = match &cons.u_min {
            Some(p) => p.resolve(nu, &format!("{prefix}.constraints.u_min"))?,
            None => vec![f64::NEG_INFINITY; nu],
        };
        let u_max = match &cons.u_max {
            Some(p) => p.resolve(nu, &format!("{prefix}.constraints.u_max"))?,
            None => vec![f64::INFINITY; nu],
        };
        let mut u_lo = vec![0.0; nu];
        let mut u_hi = vec![0.0; nu];
        for l in 0..nu {
            u_lo[l] = u_min[l].max(-lim(l)) - u0[l];
            u_hi[l] = u_max[l].min(lim(l)) - u0[l];
            if u_lo[l].is_nan() || u_hi[l].is_nan() || u_lo[l] > u_hi[l] {
                return Err(ControlError::Config(format!(
                    "{prefix}.constraints.u_min: input {l} has an empty range [{}, {}] (with the effort limit {})",
                    u_min[l],
                    u_max[l],
                    lim(l)
                )));
            }
        }
        Ok(Wiring {
            y_idx,
            r_idx,
            u_idx,
            n_act: signals.actuated.len(),
            y0,
            u0,
            u_lo,
            u_hi,
            period: signals.period,
        })
    }

    /// The QP bounds of `cons` in deviation variables (the input bounds include the effort
    /// limits).
    pub fn bounds(&self, prefix: &str, cons: &Constraints) -> Result<Bounds, ControlError> {
        let (ny, nu) = (self.y_idx.len(), self.u_idx.len());
        let du = match &cons.du_max {
            Some(p) => p.resolve(nu, &format!("{prefix}.constraints.du_max"))?,
            None => vec![f64::INFINITY; nu],
        };
        if let Some(v) = du.iter().find(|v| v.is_nan() || **v < 0.0) {
            return Err(ControlError::Config(format!(
                "{prefix}.constraints.du_max: must be >= 0, got {v}"
            )));
        }
        let y_lo = match &cons.y_min {
            Some(p) => p.resolve(ny, &format!("{prefix}.constraints.y_min"))?,
            None => vec![f64::NEG_INFINITY; ny],
        };
        let y_hi = match &cons.y_max {
            Some(p) => p.resolve(ny, &format!("{prefix}.constraints.y_max"))?,
            None => vec![f64::INFINITY; ny],
        };
        for i in 0..ny {
            if y_lo[i].is_nan() || y_hi[i].is_nan() || y_lo[i] > y_hi[i] {
                return Err(ControlError::Config(format!(
                    "{prefix}.constraints.y_min: output {i} has an empty range [{}, {}]",
                    y_lo[i], y_hi[i]
                )));
            }
        }
        Ok(Bounds {
            du,
            u_lo: self.u_lo.clone(),
            u_hi: self.u_hi.clone(),
            y_lo: y_lo.iter().zip(&self.y0).map(|(v, o)| v - o).collect(),
            y_hi: y_hi.iter().zip(&self.y0).map(|(v, o)| v - o).collect(),
        })
    }

    /// The start of a step: the reference must reach at least one sample, the measured outputs
    /// minus the operating point go into `y`; the step's start time (for its solve time).
    pub fn observe(
        &self,
        obs: &Observation,
        reference: &Preview,
        y: &mut [f64],
    ) -> Result<std::time::Instant, ControlError> {
        let t0 = std::time::Instant::now();
        reference.check_not_empty()?;
        self.read(obs, y)?;
        Ok(t0)
    }

    /// Measured outputs minus the operating point, into `out`.
    pub fn read(&self, obs: &Observation, out: &mut [f64]) -> Result<(), ControlError> {
        for (o, (&i, y0)) in out.iter_mut().zip(self.y_idx.iter().zip(&self.y0)) {
            let v = obs.y.get(i).copied().ok_or_else(|| {
                ControlError::Dimension(format!(
                    "measured signal {i} missing (the observation has {})",
                    obs.y.len()
                ))
            })?;
            if !v.is_finite() {
                return Err(ControlError::Failed(format!(
                    "measured signal {i} is not finite ({v})"
                )));
            }
            *o = v - y0;
        }
        Ok(())
    }

    /// The filtered reference trajectory of output `i` (measured deviation `y`, filter `alpha`)
    /// over the horizon samples `rows` into `out` (see [`super::reference::filtered`]).
    pub fn filtered_reference(
        &self,
        preview: &Preview,
        i: usize,
        alpha: f64,
        y: f64,
        rows: std::ops::RangeInclusive<usize>,
        out: &mut [f64],
    ) {
        let (n1, n2) = rows.into_inner();
        super::reference::filtered(alpha, y, |j| self.reference(preview, j, i), n1, n2, out);
    }

    /// Reference of output `i` at preview sample `k`, minus the operating point (the operating
    /// point itself when the reference has no channel of that name).
    #[inline]
    pub fn reference(&self, preview: &Preview, k: usize, i: usize) -> f64 {
        match self.r_idx[i] {
            Some(j) => preview.at(k).get(j).copied().unwrap_or(self.y0[i]) - self.y0[i],
            None => 0.0,
        }
    }

    /// Clamps input `l` (deviation) into its bounds.
    #[inline]
    pub fn clamp(&self, l: usize, v: f64) -> f64 {
        v.clamp(self.u_lo[l], self.u_hi[l])
    }

    /// The effort vector (actuated order) for the model inputs `u` (deviation).
    pub fn command(&self, u: &[f64]) -> DVector<f64> {
        let mut out = DVector::zeros(self.n_act);
        for (l, &j) in self.u_idx.iter().enumerate() {
            out[j] = self.u0[l] + u[l];
        }
        out
    }

    /// Planned efforts, actuated rows by `cols` samples, from `u(l, m)` (deviation, clamped).
    pub fn plan_matrix(&self, cols: usize, u: impl Fn(usize, usize) -> f64) -> DMatrix<f64> {
        let mut out = DMatrix::zeros(self.n_act, cols);
        for (l, &j) in self.u_idx.iter().enumerate() {
            for m in 0..cols {
                out[(j, m)] = self.u0[l] + self.clamp(l, u(l, m));
            }
        }
        out
    }

    /// Predicted outputs, one row an output, from `y(i, c)` (deviation).
    pub fn output_matrix(&self, cols: usize, y: impl Fn(usize, usize) -> f64) -> DMatrix<f64> {
        DMatrix::from_fn(self.y_idx.len(), cols, |i, c| self.y0[i] + y(i, c))
    }
}
