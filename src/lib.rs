//! mpc-testbed: URDF robots simulated in rapier3d-f64 (the plant) and controlled by model-based
//! controllers that predict with their own, deliberately mismatched, rigid-body model.
//!
//! The pipeline runs one way: [`world`] (parse, check, resolve a world file) -> [`rig`] (plant
//! recipe, signal layout, the controller's model, built once) -> [`plan`] / [`tune`] (steps on
//! the rig that give plain data: reference channels, gains) -> [`sim`] (the closed loop) ->
//! [`report`] (summary, files). [`study::Study`] strings them together for the CLI and for tests;
//! [`sweep`] runs a world over many cases. ARCHITECTURE.md has the map.
//!
//! A robustness test in a user's `cargo test`: load a world with overrides, run it, read the
//! typed summary; then the same world over a grid, in parallel, as rows.
//!
//! ```
//! use mpc_testbed::{report, study::Study, sweep, world::ControllerKind};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let world = std::path::Path::new("worlds/cart_pendulum_pid.toml");
//! let study = Study::load(world, &["sim.duration=1", "model.mismatch.mass=1.2"])?;
//! let summary: report::Summary = report::summarize(&study, &study.run(ControllerKind::Lqr)?);
//! assert_eq!(summary.status, "ok");
//! assert!(summary.effort.saturated_steps == 0);
//!
//! let def = sweep::SweepDef {
//!     world: world.into(),
//!     controllers: vec!["pid".into(), "lqr".into()],
//!     set: vec!["sim.duration=1".into()],
//!     axes: vec![sweep::parse_grid("model.mismatch.mass=0.8:1.2:3")?],
//!     monte_carlo: None,
//!     metric: "effort_rms".into(),
//! };
//! let result = sweep::run(&def, &sweep::Options::default())?;
//! assert_eq!(result.rows.len(), 6);
//! for row in &result.rows {
//!     assert!(row.ok(), "{} {:?}: {}", row.controller, row.params, row.status);
//!     assert!(row.metric("effort_rms").is_some());
//! }
//! # Ok(())
//! # }
//! ```
pub mod bounded;
pub mod design;
pub mod identify;
pub mod interrupt;
pub mod model;
pub mod plan;
pub mod plant;
pub mod progress;
pub mod report;
pub mod rig;
pub mod robot;
pub mod sim;
pub mod study;
pub mod sweep;
pub mod tilt_identify;
pub mod tune;
pub mod world;
