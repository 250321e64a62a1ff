//! mpc-testbed: URDF robots simulated in rapier3d-f64 (the plant) and controlled by model-based
//! controllers that predict with their own, deliberately mismatched, rigid-body model.
pub mod model;
pub mod plan;
pub mod plant;
pub mod report;
pub mod robot;
pub mod sim;
pub mod tune;
pub mod world;
