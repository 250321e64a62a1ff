//! The linear MPC problem the benches share: the cart-pendulum of paper 000 (4 states, 1 input,
//! period 0.05 s), Np = 30, |u| <= 1.5 N, and initial states that make the bound active for part
//! of the horizon. Each bench uses part of it.
#![allow(dead_code)]

use mpc_controllers::control::mpc::linear::LinearMpc;
use mpc_controllers::horizon::{DiscreteModel, Formulation, MpcInput, MpcProblem};
use mpc_controllers::models::cart_pendulum_linear;
use mpc_controllers::solve::qp::QpSettings;
use nalgebra::{DMatrix, DVector};

pub const NP: usize = 30;
pub const DT: f64 = 0.05;

/// The linear MPC core on the problem, in formulation `form`.
pub fn problem(form: Formulation, qp: QpSettings) -> LinearMpc {
    let (a, b) = cart_pendulum_linear(DT);
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1, 1.0, 0.1]));
    let mut prob = MpcProblem::unconstrained(
        NP,
        DMatrix::identity(4, 4),
        q,
        DMatrix::identity(1, 1) * 0.1,
    );
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    prob.formulation = form;
    LinearMpc::new(prob, DiscreteModel::linear(a, b), qp).unwrap()
}

/// The input of solve `k`: a state that makes the bound active for part of the horizon, varied
/// per call.
pub fn input(k: usize) -> MpcInput {
    let s = 1.0 + 0.01 * (k % 7) as f64;
    MpcInput {
        u_ref: Vec::new(),
        x0: DVector::from_vec(vec![-0.5 * s, 0.0, 0.05 * s, 0.0]),
        u_prev: DVector::zeros(1),
        z_ref: vec![DVector::zeros(4); NP],
        z_off: DVector::zeros(4),
        soft_off: DVector::zeros(0),
        x_target: DVector::zeros(4),
        u_target: DVector::zeros(1),
    }
}
