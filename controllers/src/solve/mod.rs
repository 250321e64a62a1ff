//! Optimisation solvers: the sparse QP layer over Clarabel ([`qp`]), the dense interior-point QP
//! ([`dense_qp`]) and the active-set [`polish`] of its solutions, the dual active-set method for
//! small dense QPs ([`active_set`]), the discrete Riccati equation with LQR and zero-order-hold
//! discretisation ([`riccati`]), and a pseudo-inverse and eigenvalues with an iteration bound
//! ([`pinv`], [`eigen`]).

pub mod active_set;
pub mod box_lq;
pub mod dense_qp;
pub mod eigen;
pub mod pinv;
pub mod polish;
pub mod qp;
pub mod riccati;
