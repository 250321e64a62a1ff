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

/// Most control periods a `[plan]` covers with its coast (the plan is re-simulated and kept on a
/// grid finer than the control period).
pub const MAX_PLAN_PERIODS: f64 = 1e5;

/// `Err(message)` when `duration` at `period` is more than `max` periods (an experiment, a plan
/// or a tuning run that would exhaust memory).
pub fn periods_within(duration: f64, period: f64, max: f64) -> Result<(), String> {
    let n = duration / period;
    if n <= max {
        Ok(())
    } else {
        Err(format!(
            "{duration} s is {n:e} control periods of {period} s, beyond the limit of {max:e}"
        ))
    }
}
