//! Bounds on sizes a world file can ask for, each refused at load with the key named: beyond
//! them a run would exhaust memory or time rather than fail with a message.

/// Most control periods in one run (the log keeps one record per period).
pub const MAX_CONTROL_STEPS: f64 = 1e7;

/// Most physics steps in one run (`sim.duration / physics.dt`).
pub const MAX_PHYSICS_STEPS: f64 = 1e9;
