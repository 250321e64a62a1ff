//! The free-floating satellite studies of paper 003 against the rapier plant
//! (worlds/satellite_*.toml): the planned rendezvous tracked by nmpc, ampc and inverse dynamics,
//! with and without the model mismatch; the plant's momentum stays zero in every controlled run
//! (no base actuation); the inverse-dynamics paths. Figures are printed for the issue note.

use mpc_testbed::report::{summarize, Summary};
use mpc_testbed::sim;
use mpc_testbed::world::Scenario;
use std::path::Path;

fn load(world: &str, set: &[&str]) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(world);
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::load(&path, &set).unwrap_or_else(|e| panic!("{e}"))
}

fn run(scenario: &Scenario, kind: &str) -> Summary {
    let log = sim::run(scenario, kind).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.status, sim::RunStatus::Ok, "{kind}: {:?}", log.status);
    let s = summarize(scenario, &log);
    let tip = &s.tracking_error.positions["tip_position"];
    println!(
        "{} {kind}: tip error mean {:.3e} m, max {:.3e} m; run {:.3} s; solve mean {:.0} us p95 {:.0} us; fallbacks {}; momentum drift linear {:.2e} angular {:.2e}",
        s.world,
        tip.mean_norm,
        tip.max_norm,
        s.run_time_s,
        s.solve_time_s.mean * 1e6,
        s.solve_time_s.p95 * 1e6,
        s.fallback_steps,
        s.momentum_drift.linear,
        s.momentum_drift.angular
    );
    // Free floating, no base actuation, zero initial momentum: the engine keeps it (rapier's
    // angular momentum error is first order in its substep and grows with the efforts: 1.5e-3
    // kg m^2/s for inverse dynamics under the mismatch, whose efforts reach tens of N m; below
    // 1e-6 for the others; tests/plant_physics.rs).
    assert!(
        s.momentum_drift.linear < 1e-9,
        "{kind}: linear momentum drift"
    );
    assert!(
        s.momentum_drift.angular < 5e-3,
        "{kind}: angular momentum drift"
    );
    s
}

fn tip_mean(s: &Summary) -> f64 {
    s.tracking_error.positions["tip_position"].mean_norm
}

#[test]
fn plan_meets_the_rendezvous_conditions() {
    let sc = load("satellite_rendezvous.toml", &[]);
    let r = sc.plan.as_ref().and_then(|p| p.report.as_ref()).unwrap();
    println!("{r:?}");
    assert!(r.constraint_violation < 1e-6, "{r:?}");
    for t in &r.terminal {
        assert!(
            (t.at_knots - t.target).abs() <= t.tolerance + 1e-6,
            "{}: {} vs {}",
            t.output,
            t.at_knots,
            t.target
        );
    }
    assert!(r.max_abs_u <= 5.0 + 1e-9);
}

#[test]
fn nmpc_tracks_the_nominal_rendezvous() {
    let sc = load("satellite_rendezvous.toml", &[]);
    let s = run(&sc, "nmpc");
    assert!(tip_mean(&s) <= 1e-3, "mean tip error {}", tip_mean(&s));
    assert_eq!(s.fallback_steps, 0);
    let rti = run(
        &load(
            "satellite_rendezvous.toml",
            &["controller.nmpc.mode=\"rti\""],
        ),
        "nmpc",
    );
    println!("rti mean tip error {:.3e}", tip_mean(&rti));
}

#[test]
fn nmpc_tracks_the_rendezvous_with_mismatch() {
    // Issue target 2 mm (an independent implementation: 0.86 mm; paper 003: 12.6 mm). The
    // world's nmpc predicts with an additive state disturbance estimated every sample; without
    // it the 30 % mass errors bias every prediction (5.6 mm, measured).
    let sc = load("satellite_rendezvous_mismatch.toml", &[]);
    let s = run(&sc, "nmpc");
    assert!(tip_mean(&s) <= 2e-3, "mean tip error {}", tip_mean(&s));
    assert_eq!(s.fallback_steps, 0);
    let plain = run(
        &load(
            "satellite_rendezvous_mismatch.toml",
            &["controller.nmpc.disturbance=\"none\""],
        ),
        "nmpc",
    );
    println!("without the disturbance estimate {:.3e}", tip_mean(&plain));
    assert!(tip_mean(&plain) > 2.0 * tip_mean(&s));
    let rti = run(
        &load(
            "satellite_rendezvous_mismatch.toml",
            &["controller.nmpc.mode=\"rti\""],
        ),
        "nmpc",
    );
    println!("rti mean tip error {:.3e}", tip_mean(&rti));
}

#[test]
fn nmpc_with_the_papers_control_horizon_2_and_feedforward() {
    // Paper 003's Nc = 2: the two free moves are deviations from the plan's efforts (the held
    // samples follow their profile). Both worlds, same settings.
    let set = [
        "controller.nmpc.nc=2",
        "controller.nmpc.feedforward=[\"joint1.u\", \"joint2.u\"]",
    ];
    let nominal = tip_mean(&run(&load("satellite_rendezvous.toml", &set), "nmpc"));
    let mismatch = tip_mean(&run(
        &load("satellite_rendezvous_mismatch.toml", &set),
        "nmpc",
    ));
    println!("nc = 2 with feed-forward: nominal {nominal:.3e} m, mismatch {mismatch:.3e} m");
    assert!(nominal <= 1e-3, "{nominal}");
    assert!(mismatch <= 2e-3, "{mismatch}");
    // Without the feed-forward the held moves cannot follow the manoeuvre.
    let held = tip_mean(&run(
        &load("satellite_rendezvous.toml", &["controller.nmpc.nc=2"]),
        "nmpc",
    ));
    println!("nc = 2 without feed-forward: nominal {held:.3e} m");
    assert!(held > 10.0 * nominal);
}

#[test]
fn ampc_and_inverse_dynamics_on_both_rendezvous_worlds() {
    for world in [
        "satellite_rendezvous.toml",
        "satellite_rendezvous_mismatch.toml",
    ] {
        let sc = load(world, &[]);
        for kind in ["ampc", "inverse_dynamics", "feedforward"] {
            let s = run(&sc, kind);
            assert!(tip_mean(&s).is_finite());
        }
    }
}

#[test]
fn inverse_dynamics_follows_the_square_and_the_acute_angle_on_rapier() {
    for world in ["satellite_square.toml", "satellite_acute.toml"] {
        let sc = load(world, &[]);
        let s = run(&sc, "inverse_dynamics");
        // On the rapier plant (not the model): the engine's fidelity sets the floor.
        assert!(tip_mean(&s) < 1e-3, "{world}: {}", tip_mean(&s));
        assert_eq!(s.effort.saturated_steps, 0);
    }
}

#[test]
fn ampc_degrades_more_than_nmpc_under_the_mismatch() {
    // Paper 003, Table XI: NMPC 10.1 -> 12.6 mm, adaptive MPC 9.0 -> 59 mm with the mismatch.
    let nominal = load("satellite_rendezvous.toml", &[]);
    let mismatch = load("satellite_rendezvous_mismatch.toml", &[]);
    let (n0, n1) = (
        tip_mean(&run(&nominal, "nmpc")),
        tip_mean(&run(&mismatch, "nmpc")),
    );
    let (a0, a1) = (
        tip_mean(&run(&nominal, "ampc")),
        tip_mean(&run(&mismatch, "ampc")),
    );
    println!("nmpc {n0:.3e} -> {n1:.3e} m; ampc {a0:.3e} -> {a1:.3e} m");
    assert!(
        a1 > n1,
        "with the mismatch ampc {a1} should be worse than nmpc {n1}"
    );
    assert!(a1 - a0 > n1 - n0);
}
