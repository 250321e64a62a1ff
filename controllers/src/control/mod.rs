//! Controllers, one module per family, each with its settings, and the pieces they share
//! ([`settings`], [`linear_model`], [`state_reader`], [`fault`]).

pub mod cascade;
pub mod classic;
pub mod fault;
pub mod inverse_dynamics;
pub mod linear_model;
pub mod lqr;
pub mod mpc;
pub mod nmpc;
pub mod open_loop;
pub mod pid;
pub mod settings;
pub mod state_reader;
pub mod tilt_mpc;
