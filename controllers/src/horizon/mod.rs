//! One description of a horizon problem ([`MpcProblem`] on a [`DiscreteModel`], per-solve data
//! [`MpcInput`]) and its QP forms: `sparse` (multiple shooting) and `condensed` (states
//! eliminated, optionally prestabilised), with the dense `kernels` of the condensing; [`time_varying`]: the condensing of a
//! linearisation along a trajectory (the NMPC's SQP).
//!
//! Model `x+ = A x + B u + e`, tracked variables `z = Cz x + z_off` (outputs `y = C x` or the
//! state itself). With `Np` prediction steps and `Nc` free moves (move blocking: `u_k = U_min(k, Nc-1)`),
//! the cost is
//!
//! `J = sum_{k=1}^{Np-1} |z_k - r_k|^2_Q + T + sum_{k=0}^{Np-1} |u_k - u_T|^2_R
//!      + sum_{j=0}^{Nc-1} |U_j - U_{j-1}|^2_Rdu + rho1 sum eps + rho2 sum eps^2`,
//!
//! with `U_{-1}` the previous input, the terminal term `T = |x_Np - x_T|^2_P` when a terminal
//! weight `P` is set and `|z_Np - r_Np|^2_Q` otherwise, `(x_T, u_T)` a steady-state target (see
//! `LinearMpc::target`). Hard constraints: `u_min <= U_j <= u_max`,
//! `du_min <= U_j - U_{j-1} <= du_max` (per control period). Soft constraints on
//! `s_k = Cs x_k + s_off`, `k = 1..Np`: `lo - eps <= s_k <= hi + eps`, `eps >= 0`, with an exact
//! (L1) penalty `rho1` (exact when `rho1` exceeds the largest multiplier of the hard-constrained
//! problem) plus an optional quadratic `rho2`.
//!
//! Two formulations ([`Formulation`]): condensed (states eliminated: decision variables `U`, `eps`,
//! dense Hessian) and sparse multiple shooting (decision variables `U`, `x_1..x_Np`, `eps`, the model as
//! equality rows, block-diagonal Hessian). The model-dependent matrices are cached by [`crate::control::mpc::linear::LinearMpc`]; a new model
//! (`LinearMpc::set_model`) rebuilds them.

pub(crate) mod condensed;
pub(crate) mod kernels;
mod problem;
pub(crate) mod sparse;
pub mod time_varying;

pub use problem::{
    exponential_schedule, DiscreteModel, Formulation, MpcInput, MpcProblem, StageModels,
};

/// Longest prediction horizon any controller accepts, in samples: the condensed forms are dense
/// in it (an Np = 10^6 horizon would ask for terabytes), and published predictive controllers
/// use tens to a few hundred samples.
pub const MAX_HORIZON: usize = 2000;

/// Refuses a horizon `n` beyond [`MAX_HORIZON`]; `what` names it in the message (e.g. `np`).
pub fn check_length(what: &str, n: usize) -> Result<(), crate::ControlError> {
    if n > MAX_HORIZON {
        return Err(crate::ControlError::Config(format!(
            "{what} = {n} is beyond the longest horizon of {MAX_HORIZON} samples"
        )));
    }
    Ok(())
}
