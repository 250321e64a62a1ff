//! The free-floating satellite studies of paper 003 against the rapier plant
//! (worlds/satellite_*.toml): the planned rendezvous tracked by nmpc, ampc, inverse dynamics and
//! the plan's feed-forward, with and without the model mismatch; the square and acute-angle paths
//! of inverse dynamics; the plant's momentum in every controlled run (no base actuation).
//!
//! Every figure docs/worlds.md quotes is asserted at about twice its measured value (the
//! measured value stands beside each bound), so a threefold regression fails; the degradation
//! under the mismatch (mismatch error / nominal error) is asserted per controller, with the
//! ordering paper 003's Table XI reports.

mod common;

use common::{at_least, at_most, load, run_ok, tip_mean};
use mpc_testbed::report::Summary;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;

const NOMINAL: &str = "satellite_rendezvous.toml";
const MISMATCH: &str = "satellite_rendezvous_mismatch.toml";

/// Runs `kind`, checks the plant's momentum, returns the summary.
///
/// Free floating, no base actuation, zero initial momentum: the engine keeps it. The summary's
/// drift is the largest deviation over the run: linear up to 1.04e-11 kg m/s (round-off),
/// angular 6.5e-7 to 4.0e-6 kg m^2/s over every controlled run here (rapier's error, first order
/// in its substep; tests/plant_physics.rs).
fn run(scenario: &Study, kind: ControllerKind) -> Summary {
    let (_, s) = run_ok(scenario, kind);
    let label = format!("{} {kind}", s.world);
    at_most(
        &format!("{label}: linear momentum drift"),
        s.momentum_drift.linear,
        1.04e-11,
        2.1e-11,
    );
    at_most(
        &format!("{label}: angular momentum drift"),
        s.momentum_drift.angular,
        4.0e-6,
        8e-6,
    );
    s
}

fn tip(world: &str, set: &[&str], kind: ControllerKind) -> f64 {
    let s = run(&load(world, set), kind);
    assert_eq!(s.fallback_steps, 0, "{world} {kind} {set:?}");
    tip_mean(&s)
}

#[test]
fn plan_meets_the_rendezvous_conditions() {
    for world in [NOMINAL, MISMATCH] {
        let sc = load(world, &[]);
        let r = sc.plan().and_then(|p| p.report.as_ref()).unwrap();
        assert!(r.converged, "{world}: {}", r.status);
        at_most(
            &format!("{world}: plan constraint violation"),
            r.constraint_violation,
            4.2e-10,
            1e-9,
        );
        assert!(r.max_abs_u <= 5.0 + 1e-9, "{world}: {}", r.max_abs_u);
        for t in &r.terminal {
            // At the knots and after the re-simulation the tracked reference comes from.
            for (at, v) in [("knots", t.at_knots), ("re-simulated", t.resimulated)] {
                assert!(
                    (v - t.target).abs() <= t.tolerance + 1e-6,
                    "{world} {} {at}: {v} vs {} +- {}",
                    t.output,
                    t.target,
                    t.tolerance
                );
            }
            at_most(
                &format!("{world} {}: re-simulated minus knots", t.output),
                (t.resimulated - t.at_knots).abs(),
                1.07e-10,
                2.5e-10,
            );
        }
    }
}

#[test]
fn nmpc_tracks_the_nominal_rendezvous() {
    // Paper 003, Table XI: 10.1 mm.
    let e = tip(NOMINAL, &[], ControllerKind::Nmpc);
    at_most(
        "nominal nmpc converged: mean tip error (m)",
        e,
        1.72e-6,
        3.5e-6,
    );
    let rti = tip(
        NOMINAL,
        &["controller.nmpc.mode=\"rti\""],
        ControllerKind::Nmpc,
    );
    at_most("nominal nmpc rti: mean tip error (m)", rti, 1.72e-6, 3.5e-6);
}

#[test]
fn nmpc_tracks_the_rendezvous_with_mismatch() {
    // Paper 003, Table XI: 12.6 mm (an independent implementation: 0.86 mm). The world's nmpc
    // predicts with an additive state disturbance estimated every sample; without it the 30 %
    // mass errors bias every prediction.
    let e = tip(MISMATCH, &[], ControllerKind::Nmpc);
    at_most(
        "mismatch nmpc converged: mean tip error (m)",
        e,
        1.44e-3,
        2.9e-3,
    );
    let plain = tip(
        MISMATCH,
        &["controller.nmpc.disturbance=\"none\""],
        ControllerKind::Nmpc,
    );
    at_most(
        "mismatch nmpc without the disturbance estimate: mean tip error (m)",
        plain,
        5.58e-3,
        1.1e-2,
    );
    at_least(
        "mismatch nmpc: error without the estimate / with it",
        plain / e,
        3.87,
        2.0,
    );
    let rti = tip(
        MISMATCH,
        &["controller.nmpc.mode=\"rti\""],
        ControllerKind::Nmpc,
    );
    at_most(
        "mismatch nmpc rti: mean tip error (m)",
        rti,
        1.43e-3,
        2.9e-3,
    );
}

#[test]
fn nmpc_with_the_papers_control_horizon_2_and_feedforward() {
    // Paper 003's Nc = 2: the two free moves are deviations from the plan's efforts (the held
    // samples follow their profile). Both worlds, same settings.
    let set = [
        "controller.nmpc.nc=2",
        "controller.nmpc.feedforward=[\"joint1.u\", \"joint2.u\"]",
    ];
    let nominal = tip(NOMINAL, &set, ControllerKind::Nmpc);
    at_most("nc 2 + feed-forward, nominal (m)", nominal, 1.76e-6, 3.5e-6);
    let mismatch = tip(MISMATCH, &set, ControllerKind::Nmpc);
    at_most(
        "nc 2 + feed-forward, mismatch (m)",
        mismatch,
        1.76e-3,
        3.5e-3,
    );
    // Without the feed-forward the held moves cannot follow the manoeuvre.
    let held = tip(NOMINAL, &["controller.nmpc.nc=2"], ControllerKind::Nmpc);
    at_most(
        "nc 2 without feed-forward, nominal (m)",
        held,
        4.71e-3,
        9.4e-3,
    );
    at_least(
        "nc 2: error without feed-forward / with it",
        held / nominal,
        2670.0,
        100.0,
    );
}

#[test]
fn ampc_inverse_dynamics_and_feedforward_on_both_rendezvous_worlds() {
    // (world, controller, measured mean tip error, bound); paper 003 Table XI: ampc 9.0 / 59 mm.
    let cases = [
        (NOMINAL, ControllerKind::Ampc, 1.386e-4, 2.8e-4),
        (NOMINAL, ControllerKind::InverseDynamics, 3.496e-3, 7.0e-3),
        (NOMINAL, ControllerKind::Feedforward, 1.899e-5, 3.8e-5),
        (MISMATCH, ControllerKind::Ampc, 1.207e-2, 2.4e-2),
        (MISMATCH, ControllerKind::InverseDynamics, 1.715e-2, 3.4e-2),
        // The plan's efforts replayed: the model mismatch does not reach them (same plant).
        (MISMATCH, ControllerKind::Feedforward, 1.899e-5, 3.8e-5),
    ];
    for (world, kind, measured, bound) in cases {
        let e = tip(world, &[], kind);
        at_most(
            &format!("{world} {kind}: mean tip error (m)"),
            e,
            measured,
            bound,
        );
    }
}

#[test]
fn inverse_dynamics_follows_the_square_and_the_acute_angle_on_rapier() {
    // On the rapier plant (not the model): the engine's fidelity sets the floor.
    for (world, measured, bound) in [
        ("satellite_square.toml", 7.07e-6, 1.4e-5),
        ("satellite_acute.toml", 1.96e-6, 4.0e-6),
    ] {
        let s = run(&load(world, &[]), ControllerKind::InverseDynamics);
        at_most(
            &format!("{world}: mean tip error (m)"),
            tip_mean(&s),
            measured,
            bound,
        );
        assert_eq!(s.effort.saturated_steps, 0);
    }
}

#[test]
fn degradation_under_the_mismatch_follows_table_xi() {
    // Paper 003, Table XI: NMPC 10.1 -> 12.6 mm (x1.25), adaptive MPC 9.0 -> 59 mm (x6.6). Ours:
    // nmpc 1.72e-6 -> 1.44e-3 m (x838), ampc 1.39e-4 -> 1.21e-2 m (x87). The paper's finding
    // holds in what the mismatch costs (ampc loses 10.7 mm, nmpc 1.4 mm) and where each ends
    // (ampc 8.4x worse), not in the ratio: nmpc's nominal error sits at the plant's fidelity
    // floor (micrometres), so its ratio measures that floor rather than robustness.
    let (n0, n1) = (
        tip(NOMINAL, &[], ControllerKind::Nmpc),
        tip(MISMATCH, &[], ControllerKind::Nmpc),
    );
    let (a0, a1) = (
        tip(NOMINAL, &[], ControllerKind::Ampc),
        tip(MISMATCH, &[], ControllerKind::Ampc),
    );
    println!("nmpc {n0:.3e} -> {n1:.3e} m; ampc {a0:.3e} -> {a1:.3e} m");
    at_least("mismatch: ampc error / nmpc error", a1 / n1, 8.38, 4.0);
    at_least("ampc degradation (mismatch / nominal)", a1 / a0, 87.1, 40.0);
    at_most(
        "ampc degradation (mismatch / nominal)",
        a1 / a0,
        87.1,
        180.0,
    );
    at_most(
        "nmpc degradation (mismatch / nominal)",
        n1 / n0,
        838.0,
        1700.0,
    );
    assert!(a1 - a0 > n1 - n0, "ampc loses more than nmpc");
}
