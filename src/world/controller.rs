//! The controller part of a world file: which controller runs ([`ControllerKind`]), the
//! `[controller.<kind>]` tables, and a resolved [`ControllerSpec`]: one tagged value per
//! controller, as a run uses it and as `controller.toml` records it.

use super::schema::ProfileSpec;
use mpc_controllers::control::classic::{
    DmcSettings, EhacSettings, EpsacSettings, GpcSettings, MacSettings, PfcSettings,
};
use mpc_controllers::control::inverse_dynamics::InverseDynamicsSettings;
use mpc_controllers::control::lqr::LqrSettings;
use mpc_controllers::control::mpc::MpcSettings;
use mpc_controllers::control::nmpc::NmpcSettings;
use mpc_controllers::control::pid::PidLoop;
use mpc_controllers::control::tilt_mpc::TiltMpcSettings;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The controllers a world can run: `[controller] kind`, `run --controller`, `compare
/// --controllers`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum ControllerKind {
    /// An effort schedule per actuated joint (`[controller.open_loop]`).
    OpenLoop,
    /// The reference channels `<joint>.u` replayed (no table).
    Feedforward,
    /// PID loops, optionally Ziegler-Nichols tuned (`[controller.pid]`).
    Pid,
    /// Infinite-horizon LQR (`[controller.lqr]`).
    Lqr,
    /// Linear MPC (`[controller.mpc]`).
    Mpc,
    /// Adaptive MPC (`[controller.ampc]`).
    Ampc,
    /// Nonlinear MPC (`[controller.nmpc]`).
    Nmpc,
    /// Computed torque on a frame (`[controller.inverse_dynamics]`).
    InverseDynamics,
    /// Dynamic Matrix Control on a step-response model (`[controller.dmc]`).
    Dmc,
    /// Model Algorithmic Control on an impulse-response model (`[controller.mac]`).
    Mac,
    /// Predictive Functional Control (`[controller.pfc]`).
    Pfc,
    /// Extended Prediction Self-Adaptive Control (`[controller.epsac]`).
    Epsac,
    /// Extended Horizon Adaptive Control (`[controller.ehac]`).
    Ehac,
    /// Generalized Predictive Control on a CARIMA model (`[controller.gpc]`).
    Gpc,
    /// The analytic predictive tilt law of a balancing robot on its two-state model
    /// (`[controller.tilt_mpc]`).
    TiltMpc,
}

impl ControllerKind {
    /// Every kind, in the order above.
    pub const ALL: [ControllerKind; 15] = [
        ControllerKind::OpenLoop,
        ControllerKind::Feedforward,
        ControllerKind::Pid,
        ControllerKind::Lqr,
        ControllerKind::Mpc,
        ControllerKind::Ampc,
        ControllerKind::Nmpc,
        ControllerKind::InverseDynamics,
        ControllerKind::Dmc,
        ControllerKind::Mac,
        ControllerKind::Pfc,
        ControllerKind::Epsac,
        ControllerKind::Ehac,
        ControllerKind::Gpc,
        ControllerKind::TiltMpc,
    ];

    /// The classic predictive kinds (input-output models, no rigid-body model).
    pub const CLASSIC: [ControllerKind; 6] = [
        ControllerKind::Dmc,
        ControllerKind::Mac,
        ControllerKind::Pfc,
        ControllerKind::Epsac,
        ControllerKind::Ehac,
        ControllerKind::Gpc,
    ];

    /// The name in world files, on the command line and in output folders.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::OpenLoop => "open_loop",
            ControllerKind::Feedforward => "feedforward",
            ControllerKind::Pid => "pid",
            ControllerKind::Lqr => "lqr",
            ControllerKind::Mpc => "mpc",
            ControllerKind::Ampc => "ampc",
            ControllerKind::Nmpc => "nmpc",
            ControllerKind::InverseDynamics => "inverse_dynamics",
            ControllerKind::Dmc => "dmc",
            ControllerKind::Mac => "mac",
            ControllerKind::Pfc => "pfc",
            ControllerKind::Epsac => "epsac",
            ControllerKind::Ehac => "ehac",
            ControllerKind::Gpc => "gpc",
            ControllerKind::TiltMpc => "tilt_mpc",
        }
    }

    /// True for the kinds that predict with the controller's model (and read its state).
    pub fn uses_model(self) -> bool {
        matches!(
            self,
            ControllerKind::Lqr
                | ControllerKind::Mpc
                | ControllerKind::Ampc
                | ControllerKind::Nmpc
                | ControllerKind::InverseDynamics
        )
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown controller name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller '{name}' (known: {})", known())]
pub struct UnknownController {
    /// The name given.
    pub name: String,
}

fn known() -> String {
    ControllerKind::ALL.map(ControllerKind::name).join(", ")
}

impl std::str::FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, UnknownController> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownController { name: s.into() })
    }
}

impl<'de> Deserialize<'de> for ControllerKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// `[controller]`: the kind that runs by default and one table per controller.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerTable {
    /// Which controller runs: one of the tables below (or `feedforward`, which needs none).
    pub kind: ControllerKind,
    /// Effort schedule per actuated joint.
    #[serde(default)]
    pub open_loop: Option<BTreeMap<String, ProfileSpec>>,
    /// PID loops.
    #[serde(default)]
    pub pid: Option<PidTable>,
    /// Infinite-horizon LQR on a linearization of the model (or given matrices).
    #[serde(default)]
    pub lqr: Option<LqrSettings>,
    /// Linear MPC.
    #[serde(default)]
    pub mpc: Option<MpcSettings>,
    /// Adaptive MPC (`adapt = "linearize"` or `"estimate"` in the table).
    #[serde(default)]
    pub ampc: Option<MpcSettings>,
    /// Nonlinear MPC (multiple shooting, Gauss-Newton SQP).
    #[serde(default)]
    pub nmpc: Option<NmpcSettings>,
    /// Computed torque on a frame's position (free-floating bases stay unforced).
    #[serde(default)]
    pub inverse_dynamics: Option<InverseDynamicsSettings>,
    /// DMC (step-response model, inline or `model.file`).
    #[serde(default)]
    pub dmc: Option<DmcSettings>,
    /// MAC (impulse-response model).
    #[serde(default)]
    pub mac: Option<MacSettings>,
    /// PFC (first order plus delay or state-space internal model).
    #[serde(default)]
    pub pfc: Option<PfcSettings>,
    /// EPSAC (transfer-function model, disturbance filter, optional RLS).
    #[serde(default)]
    pub epsac: Option<EpsacSettings>,
    /// EHAC (transfer-function model, one costed point).
    #[serde(default)]
    pub ehac: Option<EhacSettings>,
    /// GPC (CARIMA model, `T` filter).
    #[serde(default)]
    pub gpc: Option<GpcSettings>,
    /// The predictive tilt law (two-state model with input delay, optional speed loop).
    #[serde(default)]
    pub tilt_mpc: Option<TiltMpcSettings>,
    /// Which controllers run as the outer loop of a cascade over another one.
    #[serde(default)]
    pub cascade: Option<CascadeTable>,
}

/// `[controller.cascade]`: the kinds in `outer` run as the outer loop of a cascade whose inner
/// loop is the `inner` controller (its own table); the outer output sets the inner reference
/// channels `sets`. Other kinds run alone.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeTable {
    /// The controller closing the inner loop (it drives the joints).
    pub inner: ControllerKind,
    /// The controllers that run over it.
    pub outer: Vec<ControllerKind>,
    /// The inner loop's reference channels the outer output sets (measured signal names).
    pub sets: Vec<String>,
    /// The outer loop runs on every n-th control period, the inner on every one (default 1).
    #[serde(default = "one")]
    pub every: usize,
}

fn one() -> usize {
    1
}

/// One controller as the outer loop of a cascade over another.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeSpec {
    /// The outer controller (its inputs are the set channels).
    pub outer: ControllerSpec,
    /// The inner controller (it drives the joints).
    pub inner: ControllerSpec,
    /// The inner reference channels the outer output sets.
    pub sets: Vec<String>,
    /// Control periods per outer step.
    pub every: usize,
}

impl ControllerTable {
    /// The spec of `kind` from its table; `None` when the world has no such table.
    pub fn spec(&self, kind: ControllerKind) -> Option<ControllerSpec> {
        Some(match kind {
            ControllerKind::OpenLoop => ControllerSpec::OpenLoop(self.open_loop.clone()?),
            ControllerKind::Feedforward => ControllerSpec::Feedforward,
            ControllerKind::Pid => ControllerSpec::Pid(self.pid.clone()?),
            ControllerKind::Lqr => ControllerSpec::Lqr(self.lqr.clone()?),
            ControllerKind::Mpc => ControllerSpec::Mpc(self.mpc.clone()?),
            ControllerKind::Ampc => ControllerSpec::Ampc(self.ampc.clone()?),
            ControllerKind::Nmpc => ControllerSpec::Nmpc(self.nmpc.clone()?),
            ControllerKind::InverseDynamics => {
                ControllerSpec::InverseDynamics(self.inverse_dynamics.clone()?)
            }
            ControllerKind::Dmc => ControllerSpec::Dmc(self.dmc.clone()?),
            ControllerKind::Mac => ControllerSpec::Mac(self.mac.clone()?),
            ControllerKind::Pfc => ControllerSpec::Pfc(self.pfc.clone()?),
            ControllerKind::Epsac => ControllerSpec::Epsac(self.epsac.clone()?),
            ControllerKind::Ehac => ControllerSpec::Ehac(self.ehac.clone()?),
            ControllerKind::Gpc => ControllerSpec::Gpc(self.gpc.clone()?),
            ControllerKind::TiltMpc => ControllerSpec::TiltMpc(self.tilt_mpc.clone()?),
        })
    }

    /// Sets the table of `spec`'s kind (and leaves `kind` alone).
    pub fn set(&mut self, spec: ControllerSpec) {
        match spec {
            ControllerSpec::OpenLoop(t) => self.open_loop = Some(t),
            ControllerSpec::Feedforward => {}
            ControllerSpec::Pid(t) => self.pid = Some(t),
            ControllerSpec::Lqr(s) => self.lqr = Some(s),
            ControllerSpec::Mpc(s) => self.mpc = Some(s),
            ControllerSpec::Ampc(s) => self.ampc = Some(s),
            ControllerSpec::Nmpc(s) => self.nmpc = Some(s),
            ControllerSpec::InverseDynamics(s) => self.inverse_dynamics = Some(s),
            ControllerSpec::Dmc(s) => self.dmc = Some(s),
            ControllerSpec::Mac(s) => self.mac = Some(s),
            ControllerSpec::Pfc(s) => self.pfc = Some(s),
            ControllerSpec::Epsac(s) => self.epsac = Some(s),
            ControllerSpec::Ehac(s) => self.ehac = Some(s),
            ControllerSpec::Gpc(s) => self.gpc = Some(s),
            ControllerSpec::TiltMpc(s) => self.tilt_mpc = Some(s),
            ControllerSpec::Cascade(c) => {
                let c = *c;
                self.set(c.outer);
                self.set(c.inner);
            }
        }
    }
}

/// One controller with its settings: what a run builds. Serialised with its `kind` beside the
/// settings, i.e. a `[controller.<kind>]` table plus `kind = "<kind>"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// Effort schedule per actuated joint (joints not named get zero).
    OpenLoop(BTreeMap<String, ProfileSpec>),
    /// Replays the reference channels `<joint>.u`.
    Feedforward,
    /// PID loops (and their Ziegler-Nichols tuning).
    Pid(PidTable),
    /// LQR.
    Lqr(LqrSettings),
    /// Linear MPC.
    Mpc(MpcSettings),
    /// Adaptive MPC.
    Ampc(MpcSettings),
    /// Nonlinear MPC.
    Nmpc(NmpcSettings),
    /// Computed torque.
    InverseDynamics(InverseDynamicsSettings),
    /// DMC.
    Dmc(DmcSettings),
    /// MAC.
    Mac(MacSettings),
    /// PFC.
    Pfc(PfcSettings),
    /// EPSAC.
    Epsac(EpsacSettings),
    /// EHAC.
    Ehac(EhacSettings),
    /// GPC.
    Gpc(GpcSettings),
    /// The predictive tilt law.
    TiltMpc(TiltMpcSettings),
    /// An outer controller setting an inner one's reference (`[controller.cascade]`).
    Cascade(Box<CascadeSpec>),
}

impl ControllerSpec {
    /// Its kind (a cascade's is its outer controller's).
    pub fn kind(&self) -> ControllerKind {
        match self {
            ControllerSpec::OpenLoop(_) => ControllerKind::OpenLoop,
            ControllerSpec::Feedforward => ControllerKind::Feedforward,
            ControllerSpec::Pid(_) => ControllerKind::Pid,
            ControllerSpec::Lqr(_) => ControllerKind::Lqr,
            ControllerSpec::Mpc(_) => ControllerKind::Mpc,
            ControllerSpec::Ampc(_) => ControllerKind::Ampc,
            ControllerSpec::Nmpc(_) => ControllerKind::Nmpc,
            ControllerSpec::InverseDynamics(_) => ControllerKind::InverseDynamics,
            ControllerSpec::Dmc(_) => ControllerKind::Dmc,
            ControllerSpec::Mac(_) => ControllerKind::Mac,
            ControllerSpec::Pfc(_) => ControllerKind::Pfc,
            ControllerSpec::Epsac(_) => ControllerKind::Epsac,
            ControllerSpec::Ehac(_) => ControllerKind::Ehac,
            ControllerSpec::Gpc(_) => ControllerKind::Gpc,
            ControllerSpec::TiltMpc(_) => ControllerKind::TiltMpc,
            ControllerSpec::Cascade(c) => c.outer.kind(),
        }
    }

    /// As TOML text (`kind = "..."` and the settings, defaults filled in).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

/// `[controller.pid]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PidTable {
    /// The loops (`[[controller.pid.loop]]`); loops on the same joint add up.
    #[serde(rename = "loop")]
    pub loops: Vec<PidLoop>,
    /// Ziegler-Nichols tuning of one loop by relay feedback on the plant (see `crate::tune`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tune: Option<TuneSpec>,
}

/// The Ziegler-Nichols table row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ZnRule {
    /// `0.6 Ku, Tu/2, Tu/8`.
    #[default]
    ClassicPid,
    /// `0.45 Ku, Tu/1.2`.
    Pi,
    /// `0.5 Ku`.
    P,
    /// Pessen integral rule `0.7 Ku, Tu/2.5, 3 Tu/20`.
    Pessen,
    /// `0.33 Ku, Tu/2, Tu/3`.
    SomeOvershoot,
    /// `0.2 Ku, Tu/2, Tu/3`.
    NoOvershoot,
}

impl ZnRule {
    /// `(Kp / Ku, Ti / Tu, Td / Tu)`; `Ti = inf` for no integral action.
    pub fn factors(self) -> (f64, f64, f64) {
        match self {
            ZnRule::ClassicPid => (0.6, 0.5, 0.125),
            ZnRule::Pi => (0.45, 1.0 / 1.2, 0.0),
            ZnRule::P => (0.5, f64::INFINITY, 0.0),
            ZnRule::Pessen => (0.7, 0.4, 0.15),
            ZnRule::SomeOvershoot => (0.33, 0.5, 1.0 / 3.0),
            ZnRule::NoOvershoot => (0.2, 0.5, 1.0 / 3.0),
        }
    }
}

/// How the ultimate gain and period are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TuneMethod {
    /// Astrom-Hagglund relay feedback.
    #[default]
    Relay,
}

/// `[controller.pid.tune]`: Ziegler-Nichols tuning of one loop by relay feedback on the plant.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TuneSpec {
    /// Index of the `[[controller.pid.loop]]` to tune (0 = the first).
    #[serde(rename = "loop")]
    pub loop_index: usize,
    /// Only `relay` (Astrom-Hagglund relay feedback).
    #[serde(default)]
    pub method: TuneMethod,
    /// Relay amplitude `d` (N or N m).
    pub amplitude: f64,
    /// Relay hysteresis on the error (default 0).
    #[serde(default)]
    pub hysteresis: f64,
    /// Length of the experiment (s, default 20); the second half is measured.
    #[serde(default = "d_duration")]
    pub duration: f64,
    /// Relay setpoint (default: the loop's `setpoint`).
    #[serde(default)]
    pub setpoint: Option<f64>,
    /// Table row (default `classic_pid`).
    #[serde(default)]
    pub rule: ZnRule,
}

fn d_duration() -> f64 {
    20.0
}

/// A `[controller.pid.tune]` table that does not fit its loops.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TuneSpecError {
    /// `loop` is out of range.
    #[error("loop = {index}: the table has {loops} loops")]
    NoLoop {
        /// The index given.
        index: usize,
        /// How many loops there are.
        loops: usize,
    },
    /// Amplitude, duration or hysteresis out of range.
    #[error("amplitude and duration must be > 0, hysteresis >= 0")]
    Range,
    /// The tuned loop's `kp` is zero or not finite.
    #[error("the tuned loop's kp must be non-zero: its sign gives the relay direction")]
    Direction,
    /// The setpoint is not finite.
    #[error("the setpoint must be finite")]
    Setpoint,
    /// The loops form a cascade (`inner`), which the relay experiment does not take apart.
    #[error("the relay experiment tunes loops that drive joints directly; these loops form a cascade (inner)")]
    Cascade,
}

impl TuneSpec {
    /// Checks the table against the loops it tunes.
    pub fn check(&self, loops: &[PidLoop]) -> Result<(), TuneSpecError> {
        let tuned = loops.get(self.loop_index).ok_or(TuneSpecError::NoLoop {
            index: self.loop_index,
            loops: loops.len(),
        })?;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let hysteresis_ok = self.hysteresis.is_finite() && self.hysteresis >= 0.0;
        if !positive(self.amplitude) || !positive(self.duration) || !hysteresis_ok {
            return Err(TuneSpecError::Range);
        }
        if tuned.kp == 0.0 || !tuned.kp.is_finite() {
            return Err(TuneSpecError::Direction);
        }
        if self.setpoint.is_some_and(|v| !v.is_finite()) {
            return Err(TuneSpecError::Setpoint);
        }
        if loops.iter().any(|l| !l.inner.is_empty()) {
            return Err(TuneSpecError::Cascade);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_parse_and_print_the_same_names() {
        for k in ControllerKind::ALL {
            assert_eq!(k.name().parse::<ControllerKind>(), Ok(k));
            let v = <ControllerKind as clap::ValueEnum>::to_possible_value(&k).unwrap();
            assert_eq!(v.get_name(), k.name());
        }
        let e = "magic".parse::<ControllerKind>().unwrap_err().to_string();
        assert!(e.contains("unknown controller 'magic'") && e.contains("feedforward, pid"));
    }

    #[test]
    fn a_spec_round_trips_through_toml() {
        let spec = ControllerSpec::Nmpc(NmpcSettings {
            np: 7,
            ..Default::default()
        });
        let text = spec.to_toml().unwrap();
        assert!(text.starts_with("kind = \"nmpc\""), "{text}");
        assert_eq!(toml::from_str::<ControllerSpec>(&text).unwrap(), spec);
        let text = ControllerSpec::Feedforward.to_toml().unwrap();
        assert_eq!(
            toml::from_str::<ControllerSpec>(&text).unwrap(),
            ControllerSpec::Feedforward
        );
    }
}
