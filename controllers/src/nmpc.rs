//! Nonlinear MPC by multiple shooting and Gauss-Newton SQP (work in progress).
