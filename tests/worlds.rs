//! Every world shipped in `worlds/` loads (its `[plan]`, if any, converges) and runs its default
//! controller to the end; the point-to-point satellite manoeuvre is tracked by each of its
//! controllers while the base turns past +-pi; the plant's base yaw is continuous.

mod common;

use common::col;

use mpc_testbed::plant::{InitialState, Plant, PlantConfig};
use mpc_testbed::report::summarize;
use mpc_testbed::robot::RootJoint;
use mpc_testbed::sim::RunStatus;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

fn worlds_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds")
}

/// A world that does not load or whose default controller does not reach the end is a broken
/// example for a newcomer (the point-to-point world once failed to plan: 115 SQP iterations
/// against the cap of 100).
#[test]
fn every_world_loads_and_runs_its_default_controller() {
    let files = common::world_files();
    assert!(files.len() >= 10, "{files:?}");
    for file in &files {
        let s = Study::load(file, mpc_testbed::world::NO_OVERRIDES)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        if let Some(r) = s.plan().and_then(|p| p.report.as_ref()) {
            assert!(r.converged, "{}: {}", file.display(), r.status);
            // The reference a run tracks is the plan re-simulated under held efforts: it must
            // meet the plan's terminal conditions too, not only the optimiser's knots.
            for t in &r.terminal {
                assert!(
                    (t.resimulated - t.target).abs() <= t.tolerance + 1e-6,
                    "{}: plan {} re-simulated {} vs {} +- {}",
                    file.display(),
                    t.output,
                    t.resimulated,
                    t.target,
                    t.tolerance
                );
            }
        }
        let kind = s.default_controller();
        let log = s
            .run(kind)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert_eq!(log.status, RunStatus::Ok, "{} ({kind})", file.display());
        assert_eq!(log.records.len(), s.scenario().steps, "{}", file.display());
        assert!(
            log.records
                .iter()
                .all(|r| r.truth.iter().chain(r.u.iter()).all(|v| v.is_finite())),
            "{}: non-finite log",
            file.display()
        );
        println!(
            "{:<40} {kind:<18} {} steps, {:.2} s",
            file.file_name().unwrap().to_string_lossy(),
            log.records.len(),
            log.wall_time
        );
    }
}

/// The point-to-point manoeuvre (paper 003) turns the free base from pi/2 to about 4.85 rad:
/// through +-pi. Every controller of the world tracks the plan's tip path (the measured yaw
/// once wrapped at pi and sent nmpc 0.21 m off the path, for a 2 pi "error").
#[test]
fn point_to_point_is_tracked_through_the_base_turn() {
    let s = Study::load(
        &worlds_dir().join("satellite_point_to_point.toml"),
        mpc_testbed::world::NO_OVERRIDES,
    )
    .unwrap();
    let plan = s.plan().unwrap();
    let report = plan.report.as_ref().unwrap();
    assert!(report.converged, "{}", report.status);
    let c = plan
        .dense
        .columns
        .iter()
        .position(|c| c == "base.yaw")
        .unwrap();
    let k_end = plan.dense.t.iter().position(|&t| t >= 2.0 - 1e-9).unwrap();
    let yaw_end = plan.dense.rows[k_end][c];
    assert!(yaw_end > 4.0, "planned yaw at 2 s {yaw_end}");
    // (controller, measured mean tip error, measured largest distance of the base yaw from the
    // plan's; inverse dynamics controls the tip only): each asserted at twice its value.
    for (kind, tip_measured, yaw_measured) in [
        (ControllerKind::Feedforward, 1.285e-5, 1.026e-4),
        (ControllerKind::Nmpc, 3.787e-6, 6.32e-5),
        (ControllerKind::InverseDynamics, 6.074e-4, 2.286e-2),
    ] {
        let log = s.run(kind).unwrap();
        assert_eq!(log.status, RunStatus::Ok, "{kind}");
        let sum = summarize(&s, &log);
        let tip = &sum.tracking_error.positions["tip_position"];
        let yaw = col(&log, "base.yaw");
        let jump = yaw
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        println!(
            "p2p {kind:<17}: tip mean {:.3e} m, max {:.3e} m; base yaw {:.4} -> {:.4} rad (plan at 2 s {yaw_end:.4}), largest step {jump:.3e} rad",
            tip.mean_norm,
            tip.max_norm,
            yaw[0],
            yaw.last().unwrap()
        );
        common::at_most(
            &format!("p2p {kind}: mean tip error (m)"),
            tip.mean_norm,
            tip_measured,
            2.0 * tip_measured,
        );
        assert!(jump < 0.1, "{kind}: yaw jumps by {jump}");
        // The logged base yaw against the plan's at the same instants.
        let r = log.reference.iter().position(|n| n == "base.yaw").unwrap();
        let off = log
            .records
            .iter()
            .zip(&yaw)
            .map(|(rec, y)| (rec.reference[r] - y).abs())
            .fold(0.0, f64::max);
        common::at_most(
            &format!("p2p {kind}: base yaw off the plan (rad)"),
            off,
            yaw_measured,
            2.0 * yaw_measured,
        );
    }
}

/// A free planar body spun at a constant rate: `base_yaw` counts whole turns (no wrap at pi).
#[test]
fn base_yaw_is_continuous_over_several_turns() {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/planar_satellite.urdf");
    let robot = mpc_testbed::robot::load_urdf(&urdf, &Default::default()).unwrap();
    let cfg = PlantConfig {
        root: RootJoint::Planar,
        gravity: Vector3::zeros(),
        dt: 1e-3,
        solver_iterations: 40,
        solver: Default::default(),
        ground: None,
    };
    let n = robot.moving_joints().len();
    let w = 5.0;
    let init = InitialState {
        base_angular_velocity: Vector3::new(0.0, 0.0, w),
        ..InitialState::zero(n)
    };
    let mut plant = Plant::new(&robot, &cfg, &init).unwrap();
    let efforts = vec![0.0; 2];
    let steps = 4000;
    for _ in 0..steps {
        plant.step(&efforts, &[]);
    }
    // Rigid spin (joints at rest, no efforts): the yaw grows at the initial rate.
    let want = w * steps as f64 * 1e-3;
    let got = plant.base_yaw();
    println!("spin: base yaw {got:.9} rad after 4 s at 5 rad/s (want {want:.9})");
    assert!((got - want).abs() < 1e-3 * want, "{got} vs {want}");
}
