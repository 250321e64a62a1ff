//! Trajectory optimisation: single shooting and direct collocation by SQP (work in progress).
