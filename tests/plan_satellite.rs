//! Trajectory planning on the free-floating planar satellite of paper 003 (zero gravity, planar
//! root, outputs tip.x, tip.y, tip.vx, tip.vy):
//!
//! - point to point: tip (0, 1.54) -> (0.9, 0.5) m in 2 s from rest, tip velocity zero at the end
//!   (tip.vx, tip.vy only, not all ten rates), |u| <= 2 N m, 21 knots, tolerance 0.01 m, m/s;
//!   single shooting and trapezoidal collocation (Hermite-Simpson as well, for reference) must
//!   meet the conditions, the bounds exactly, and agree (final tip, objective, inputs);
//! - rendezvous: tip (0.9, 0.9) at rest -> (1.00, 0.53) m with velocity (-0.110, -0.022) m/s at
//!   4 s, |u| <= 5 N m, 21 knots.
//!
//! Each plan's input law (`Plan::input_at`) is simulated forward with the model's RK4 at 1 ms as
//! an independent check of the transcription.
//!
//! Initial configurations (base at the origin, at rest) by inverse kinematics (`ik` below,
//! cross-checked against `plan::solve_outputs`):
//! - point to point: (0, 1.54) is 1.574 m from joint 1 when the base yaw is 0 (joint 1 sits at
//!   (0.327, 0)), beyond the arm's 1.22 m, so the tip cannot be there with yaw 0. With yaw pi/2
//!   (base +x along world +y) joint 1 is at (0, 0.327) and the target 1.213 m away: the arm is
//!   nearly stretched straight up, which is what "reach 1.547 m" (0.327 + 1.22) describes. Elbow:
//!   see `ELBOW_P2P`.
//! - rendezvous: yaw 0 works ((0.9, 0.9) is 1.067 m from joint 1).
//!
//! Run: `cargo test --release --test plan_satellite -- --nocapture`.

mod common;

use common::satellite::{ik, rest_state, satellite};
use mpc_controllers::model::Dynamics;
use mpc_controllers::plan::{plan, solve_outputs, Method, Plan, PlanProblem};
use mpc_testbed::model::RigidBodyModel;
use nalgebra::DVector;
use std::f64::consts::FRAC_PI_2;

const TOL: f64 = 0.01;
const KNOTS: usize = 21;

/// Elbow branch of the point-to-point start: `+1` bends joint 2 counter-clockwise (q2 > 0).
/// Both branches are planned in `point_to_point_elbow_branches` (trapezoidal, from the rest
/// guess): q2 = +0.214 rad ends at J = 4.01 N²m²s, q2 = -0.214 rad at J = 4.56 N²m²s, so the main
/// test starts from q2 > 0. Either way the planned motion straightens the arm through q2 = 0 and
/// ends with q2 near -0.9 rad while the free base turns by about half a turn.
const ELBOW_P2P: f64 = 1.0;
/// Elbow branch of the rendezvous start (q2 = +1.013 rad).
const ELBOW_RDV: f64 = 1.0;

/// Rest state with the base at the origin, the given yaw and the tip at `tip`.
fn start(m: &RigidBodyModel, yaw: f64, tip: (f64, f64), elbow: f64) -> DVector<f64> {
    let x = rest_state(yaw, tip, elbow);
    let y = m.output(&x).unwrap();
    assert!(
        (y[0] - tip.0).abs() < 1e-12 && (y[1] - tip.1).abs() < 1e-12,
        "{y}"
    );
    // The generic helper lands on the same branch from a guess on that side.
    let mut guess = x.clone();
    guess[3] += 0.05;
    guess[4] += 0.05 * elbow;
    let xs = solve_outputs(
        m,
        &guess,
        &["joint1.q", "joint2.q"],
        &[("tip.x", tip.0), ("tip.y", tip.1)],
        1e-12,
        100,
    )
    .unwrap();
    assert!((&xs - &x).amax() < 1e-9, "solve_outputs {xs} vs ik {x}");
    x
}

struct Case {
    x0: DVector<f64>,
    duration: f64,
    bound: f64,
    tip: (f64, f64),
    vel: (f64, f64),
}

fn problem(m: &RigidBodyModel, case: &Case, method: Method) -> PlanProblem {
    let _ = m;
    let mut p = PlanProblem::new(
        method,
        case.duration,
        KNOTS,
        case.x0.clone(),
        DVector::from_element(2, -case.bound),
        DVector::from_element(2, case.bound),
    )
    .with_target("tip.x", case.tip.0, TOL)
    .with_target("tip.y", case.tip.1, TOL)
    .with_target("tip.vx", case.vel.0, TOL)
    .with_target("tip.vy", case.vel.1, TOL);
    p.max_iterations = 200;
    p.shooting_substeps = 10;
    p
}

/// The plan's input law through the model's RK4 step at `dt`, the input of each step sampled at
/// its midpoint (ZOH plans: constant over the interval); returns the final outputs.
fn forward(m: &RigidBodyModel, plan: &Plan, x0: &DVector<f64>, dt: f64) -> DVector<f64> {
    let t_end = plan.duration();
    let n = (t_end / dt).round() as usize;
    let h = t_end / n as f64;
    let mut x = x0.clone();
    for k in 0..n {
        let u = plan.input_at((k as f64 + 0.5) * h);
        x = m.step(&x, &u, h).unwrap();
    }
    m.output(&x).unwrap()
}

struct Checked {
    plan: Plan,
    sim: DVector<f64>,
}

/// Plans `case` by `method` and checks the plan; `resim` is the measured distance (m) between
/// the plan's final tip and the tip its input law reaches in an independent forward simulation
/// (RK4 at 1 ms), asserted at twice that.
fn check(m: &RigidBodyModel, case: &Case, method: Method, label: &str, resim: f64) -> Checked {
    let p = plan(m, &problem(m, case, method)).unwrap();
    assert!(p.converged(), "{label} {method}: {}", p.status);
    assert!(p.constraint_violation <= 1e-8, "{label} {method}");
    // Bounds, exactly (knots; midpoints for Hermite-Simpson; shooting holds u over intervals).
    let umax =
        p.u.iter()
            .chain(&p.u_mid)
            .map(|u| u.amax())
            .fold(0.0, f64::max);
    assert!(umax <= case.bound, "{label} {method}: max |u| {umax}");
    let y = &p.y[KNOTS - 1];
    let targets = [case.tip.0, case.tip.1, case.vel.0, case.vel.1];
    for i in 0..4 {
        assert!(
            (y[i] - targets[i]).abs() <= TOL + 1e-8,
            "{label} {method}: y[{i}] = {} vs {}",
            y[i],
            targets[i]
        );
    }
    let sim = forward(m, &p, &case.x0, 1e-3);
    let pos_plan = ((sim[0] - y[0]).powi(2) + (sim[1] - y[1]).powi(2)).sqrt();
    let pos_target = ((sim[0] - targets[0]).powi(2) + (sim[1] - targets[1]).powi(2)).sqrt();
    let vel_target = ((sim[2] - targets[2]).powi(2) + (sim[3] - targets[3]).powi(2)).sqrt();
    let worst_box = (0..4)
        .map(|i| (sim[i] - targets[i]).abs())
        .fold(0.0, f64::max);
    assert!(
        pos_plan <= 2.0 * resim,
        "{label} {method}: forward simulation {pos_plan:e} m from the plan's tip (measured {resim:e})"
    );
    if method == Method::Shooting {
        // Shooting simulates its own input law: the forward simulation meets the conditions.
        assert!(
            worst_box <= TOL + 1e-6,
            "{label} {method}: forward simulation {worst_box:e} off a target"
        );
    }
    let xf = &p.x[KNOTS - 1];
    println!(
        "{label} {method:>15}: J = {:.5} N²m²s, {} SQP it, {:.1?}, max|u| {umax}, final tip ({:.4}, {:.4}) m, v ({:.4}, {:.4}) m/s, final yaw {:.3} q1 {:.3} q2 {:.3} rad\n\
         {:>33} forward sim (RK4 1 ms): tip {pos_plan:.2e} m from the plan's, {pos_target:.2e} m from the target (max box entry {worst_box:.2e}), velocity {vel_target:.2e} m/s from the target",
        p.objective,
        p.iterations,
        p.solve_time,
        y[0],
        y[1],
        y[2],
        y[3],
        xf[2],
        xf[3],
        xf[4],
        ""
    );
    Checked { plan: p, sim }
}

/// Max input difference on a fine grid (0.5 ms) and at the shooting intervals' midpoints.
fn input_gap(a: &Plan, b: &Plan) -> (f64, f64) {
    let t_end = a.duration();
    let n = (t_end / 5e-4) as usize;
    let fine = (0..=n)
        .map(|k| (a.input_at(k as f64 * 5e-4) - b.input_at(k as f64 * 5e-4)).amax())
        .fold(0.0, f64::max);
    let h = t_end / (KNOTS - 1) as f64;
    let mid = (0..KNOTS - 1)
        .map(|k| {
            let t = (k as f64 + 0.5) * h;
            (a.input_at(t) - b.input_at(t)).amax()
        })
        .fold(0.0, f64::max);
    (fine, mid)
}

fn p2p_case(m: &RigidBodyModel, elbow: f64) -> Case {
    Case {
        x0: start(m, FRAC_PI_2, (0.0, 1.54), elbow),
        duration: 2.0,
        bound: 2.0,
        tip: (0.9, 0.5),
        vel: (0.0, 0.0),
    }
}

#[test]
fn start_of_point_to_point_needs_a_turned_base() {
    // With yaw 0 the target is out of reach.
    assert!(ik((0.0, 0.0, 0.0), (0.0, 1.54), 1.0).is_none());
    let (q1, q2) = ik((0.0, 0.0, FRAC_PI_2), (0.0, 1.54), ELBOW_P2P).unwrap();
    println!("point-to-point start: yaw pi/2, q1 = {q1:.6} rad, q2 = {q2:.6} rad");
    let (q1, q2) = ik((0.0, 0.0, 0.0), (0.9, 0.9), ELBOW_RDV).unwrap();
    println!("rendezvous start: yaw 0, q1 = {q1:.6} rad, q2 = {q2:.6} rad");
}

#[test]
fn point_to_point_shooting_and_collocation_agree() {
    let m = satellite(1);
    let case = p2p_case(&m, ELBOW_P2P);
    // Measured distances of the forward simulation from the plans' final tips: shooting 2.4e-8 m
    // (its own 10 ms RK4 against 1 ms), trapezoidal 2.3e-2 m (its O(h^2) defect error over 21
    // knots: more than twice the 0.01 tolerance), Hermite-Simpson 8.8e-5 m.
    let sh = check(&m, &case, Method::Shooting, "p2p", 2.44e-8);
    let tr = check(&m, &case, Method::Trapezoidal, "p2p", 2.26e-2);
    let hs = check(&m, &case, Method::HermiteSimpson, "p2p", 8.75e-5);
    let yf = |c: &Checked| c.plan.y[KNOTS - 1].clone();
    for (other, name) in [(&tr, "trapezoidal"), (&hs, "hermite_simpson")] {
        let rel = (other.plan.objective - sh.plan.objective).abs() / sh.plan.objective;
        let (fine, mid) = input_gap(&sh.plan, &other.plan);
        let dtip = (yf(&sh) - yf(other)).rows(0, 2).amax();
        println!(
            "p2p shooting vs {name}: objective {:.2} %, final tip {dtip:.2e} m apart, max |du| {fine:.3} N m (fine grid, ZOH steps included), {mid:.3} N m at interval midpoints",
            100.0 * rel
        );
        assert!(dtip <= TOL, "{name}");
        assert!(rel < 0.05, "{name}: objectives {rel}");
        assert!(mid < 0.3, "{name}: inputs {mid}");
    }
    // The transcriptions' accuracy orders: shooting, Hermite-Simpson, trapezoidal.
    let d = |c: &Checked| (&c.sim - yf(c)).rows(0, 2).norm();
    assert!(d(&sh) < d(&hs) && d(&hs) < d(&tr));
}

#[test]
fn point_to_point_elbow_branches() {
    let m = satellite(1);
    let mut costs = Vec::new();
    for elbow in [1.0, -1.0] {
        let case = p2p_case(&m, elbow);
        let p = plan(&m, &problem(&m, &case, Method::Trapezoidal)).unwrap();
        let q2: Vec<f64> = p.x.iter().map(|x| x[4]).collect();
        println!(
            "elbow q2 {}: converged {} ({}), J = {:.5}, q2 from {:.3} to {:.3} rad (min {:.3}, max {:.3}), base yaw end {:.4} rad",
            if elbow > 0.0 { "> 0" } else { "< 0" },
            p.converged(),
            p.status,
            p.objective,
            q2[0],
            q2[KNOTS - 1],
            q2.iter().copied().fold(f64::INFINITY, f64::min),
            q2.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            p.x[KNOTS - 1][2]
        );
        assert!(p.converged());
        costs.push(p.objective);
    }
    // The branch the main test uses is the cheaper one.
    assert!(costs[0] < costs[1], "{costs:?}");
}

#[test]
fn rendezvous_plan() {
    let m = satellite(1);
    let case = Case {
        x0: start(&m, 0.0, (0.9, 0.9), ELBOW_RDV),
        duration: 4.0,
        bound: 5.0,
        tip: (1.00, 0.53),
        vel: (-0.110, -0.022),
    };
    // Forward simulation from the plans' final tips: trapezoidal 1.4e-3 m, shooting 1.3e-9 m.
    let tr = check(&m, &case, Method::Trapezoidal, "rdv", 1.39e-3);
    let sh = check(&m, &case, Method::Shooting, "rdv", 1.29e-9);
    let rel = (tr.plan.objective - sh.plan.objective).abs() / sh.plan.objective;
    let (fine, mid) = input_gap(&sh.plan, &tr.plan);
    println!(
        "rdv shooting vs trapezoidal: objective {:.2} %, max |du| {fine:.3} N m (fine grid), {mid:.3} N m at interval midpoints",
        100.0 * rel
    );
    assert!(rel < 0.05);
    assert!(mid < 0.05, "{mid}");
}
