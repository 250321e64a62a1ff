//! Bounds on sizes a world file can ask for, each refused at load with the key named: beyond
//! them a run would exhaust memory or time rather than fail with a message.

/// Most control periods in one run (the log keeps one record per period).
pub const MAX_CONTROL_STEPS: f64 = 1e7;

/// Most physics steps in one run (`sim.duration / physics.dt`).
pub const MAX_PHYSICS_STEPS: f64 = 1e9;

/// Most rapier solver iterations (substeps) per physics step, and most PGS and stabilisation
/// iterations per substep: the presets use at most a few dozen; each iteration costs a pass over
/// every joint, so a million would stall a run without a message.
pub const MAX_SOLVER_ITERATIONS: usize = 1000;
