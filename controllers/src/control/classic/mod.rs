//! The classic predictive family: DMC, MAC, PFC, EPSAC, EHAC and GPC behind the
//! [`crate::Controller`] seam.
//!
//! They act on named scalar signals (`signals.outputs`: measured signals, `signals.inputs`:
//! actuated joints; SISO one each, DMC / MAC / GPC also MIMO), read the reference preview
//! (`preview_len()`), and return efforts `u0 + u` with the model's input `u` clamped to the input
//! bounds (and effort limits). The clamped, applied input is what each controller remembers
//! (anti-windup). DMC, GPC and EPSAC take hard bounds on `u`, `Delta u` and `y` through a dense
//! QP (the unconstrained moves when they meet every bound; else the dual active-set method of
//! [`crate::solve::active_set`], or the project's dense interior point, which is also the active set's
//! fallback); a failed solve holds the last applied input and is reported as
//! [`crate::SolveStatus::Fallback`] and counted. Unconstrained, a step is the precomputed gain
//! row applied to the reference and the free response ([`prediction`]).
//!
//! When to use which:
//! - `dmc`: stable plants known by a measured step response, MIMO, constraints; offset-free
//!   against constant output disturbances; needs a settled response (no integrators).
//! - `mac`: stable plants known by an impulse response; the reference trajectory is the main
//!   tuning; penalising `u` leaves an offset ([`mac`] derives it).
//! - `pfc`: fast SISO loops with a simple (first order plus delay, or state-space) stable model;
//!   a few coincidence points and basis functions, very cheap, offset-free with a step basis.
//! - `epsac`: transfer-function model with an explicit disturbance filter and optional on-line
//!   RLS; constant future control is the simplest predictive law there is.
//! - `ehac`: one costed point at `t + N`; `N` is the only tuning; can handle some
//!   non-minimum-phase plants with a long enough `N`.
//! - `gpc`: CARIMA model, unstable and non-minimum-phase plants, the `T` filter for noise,
//!   constraints, MIMO; the unconstrained law is an R-S-T controller.

pub mod dmc;
pub mod ehac;
pub mod epsac;
pub mod gpc;
pub mod mac;
pub mod pfc;
pub mod prediction;
pub mod reference;
pub mod settings;

pub use dmc::{Dmc, DmcDesign, DmcSettings};
pub use ehac::{Ehac, EhacSettings, EhacStrategy};
pub use epsac::{Epsac, EpsacSettings};
pub use gpc::{Gpc, GpcDesign, GpcSettings, RstLaw};
pub use mac::{Mac, MacSettings};
pub use pfc::{Basis, Pfc, PfcModel, PfcSettings};
pub use prediction::{dynamic_matrix, Horizon, Layout, MoveOptimizer};
pub use settings::{
    Bounds, Constraints, MoveLawSettings, PerChannel, QpMethod, ReferenceSettings, SignalMap,
};
