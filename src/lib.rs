//! mpc-testbed: URDF robots simulated in rapier3d-f64 (the plant) and controlled by model-based
//! controllers that predict with their own, deliberately mismatched, rigid-body model.
//!
//! The pipeline runs one way: [`world`] (parse, check, resolve a world file) -> [`rig`] (plant
//! recipe, signal layout, the controller's model, built once) -> [`plan`] / [`tune`] (steps on
//! the rig that give plain data: reference channels, gains) -> [`sim`] (the closed loop) ->
//! [`report`] (summary, files). [`study::Study`] strings them together for the CLI and for tests;
//! ARCHITECTURE.md has the map.
pub mod design;
pub mod identify;
pub mod model;
pub mod plan;
pub mod plant;
pub mod progress;
pub mod report;
pub mod rig;
pub mod robot;
pub mod sim;
pub mod study;
pub mod tune;
pub mod world;
