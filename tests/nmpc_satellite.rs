//! `nmpc` on the free-floating planar satellite of paper 003 (zero gravity), closed loop against
//! the model itself (no rapier): the NMPC (N = 6, Nc = 2, 0.1 s, |u| <= 100 N m, unit weights on
//! the 10 states and the tip's x, y, vx, vy) tracks a reachable moving end-effector reference in
//! both modes; the plant's total momentum stays zero.
//! Run: `cargo test --release --test nmpc_satellite`.

mod common;

use common::satellite::{reference, satellite, TIP_OUTPUTS};
use mpc_controllers::control::nmpc::{Nmpc, NmpcMode, NmpcSettings};
use mpc_controllers::model::{Dynamics, RigidBody};
use mpc_controllers::{Controller, Observation, Preview, Signals, SolveStatus};
use mpc_testbed::model::RigidBodyModel;
use nalgebra::DVector;

const PERIOD: f64 = 0.1;
const OUTPUTS: [&str; 4] = TIP_OUTPUTS;

fn signals(model: &RigidBodyModel) -> Signals {
    let mut reference = model.state_names();
    reference.extend(OUTPUTS.iter().map(|s| s.to_string()));
    Signals {
        measured: reference.clone(),
        reference,
        actuated: vec!["joint1".into(), "joint2".into()],
        effort_limit: vec![100.0, 100.0],
        period: PERIOD,
    }
}

fn settings(mode: NmpcMode) -> NmpcSettings {
    let mut track: Vec<String> = satellite(1).state_names();
    track.extend(OUTPUTS.iter().map(|s| s.to_string()));
    NmpcSettings {
        mode,
        np: 6,
        nc: Some(2),
        track,
        q: vec![1.0],
        r: vec![0.0],
        ..Default::default()
    }
}

fn preview(refs: &[DVector<f64>], k: usize, n: usize) -> Preview {
    Preview {
        dt: PERIOD,
        values: (0..n)
            .map(|i| refs[(k + i).min(refs.len() - 1)].clone())
            .collect(),
    }
}

#[test]
fn substeps_of_the_controller_model() {
    // RK4 substeps per 0.1 s against 256, from a state of the reference run with 10 N m on both
    // joints (a hundred times the loop's torques): 4 substeps (the controller's) are within 1e-4
    // in the step and its Jacobian.
    let refs = reference(40, PERIOD);
    let x = refs[30].rows(0, 10).into_owned();
    let u = DVector::from_vec(vec![10.0, -10.0]);
    let fine = satellite(256).linearize(&x, &u, Some(PERIOD)).unwrap();
    for sub in [1, 2, 4, 8] {
        let l = satellite(sub).linearize(&x, &u, Some(PERIOD)).unwrap();
        let dx = (&l.f0 - &fine.f0).amax();
        let da = (&l.a - &fine.a).amax().max((&l.b - &fine.b).amax());
        println!("{sub} substeps vs 256: |dx| {dx:.1e}, |dA, dB| {da:.1e}");
        if sub == 4 {
            assert!(dx < 1e-4 && da < 1e-4, "{dx:e} {da:e}");
        }
    }
}

/// One closed loop: returns the mean tip error over all steps and after 3 s, the momentum drift
/// (P, L) and the number of steps not `Solved` (converged mode at its iteration cap; never a
/// fallback).
fn closed_loop(
    mode: NmpcMode,
    settings: &NmpcSettings,
    refs: &[DVector<f64>],
    offset: f64,
    steps: usize,
) -> (f64, f64, f64, f64, usize) {
    let model = satellite(4);
    let sig = signals(&model);
    let mut c = Nmpc::new(&sig, settings, Box::new(model)).unwrap();
    // The plant: the same model with a finer step (the momentum check is about the loop, not
    // about the integrator).
    let plant = satellite(100);
    let mut x = refs[0].rows(0, 10).into_owned();
    x[3] += offset;
    x[4] -= offset;
    let momentum = |x: &DVector<f64>| {
        plant
            .momentum(&x.rows(0, 5).into(), &x.rows(5, 5).into())
            .unwrap()
    };
    let (p0, l0) = momentum(&x);
    assert!(p0.norm() < 1e-12 && l0.norm() < 1e-12, "starts at rest");
    let (mut err, mut worst_p, mut worst_l) = (vec![], 0.0_f64, 0.0_f64);
    let (mut kkt_max, mut iters, mut time, mut u_max) = (0.0_f64, 0u32, 0.0, 0.0_f64);
    let mut solved = 0;
    for k in 0..steps {
        let obs = Observation {
            y: DVector::zeros(0),
            x: x.clone(),
        };
        let cmd = c
            .step(k as f64 * PERIOD, &obs, &preview(refs, k, c.preview_len()))
            .unwrap();
        assert!(
            !matches!(cmd.diag.status, SolveStatus::Fallback(_)),
            "{mode:?} step {k}: {:?}",
            cmd.diag.status
        );
        if cmd.diag.status == SolveStatus::Solved {
            solved += 1;
        }
        assert!(cmd.u.iter().all(|u| u.abs() <= 100.0));
        u_max = u_max.max(cmd.u.amax());
        if k > 0 && cmd.diag.status == SolveStatus::Solved {
            kkt_max = kkt_max.max(cmd.diag.extra[0].1);
            iters += cmd.diag.iterations;
            time += cmd.diag.solve_time.as_secs_f64();
        }
        x = plant.step(&x, &cmd.u, PERIOD).unwrap();
        let tip = plant.output(&x).unwrap();
        let r = &refs[k + 1];
        err.push(((tip[0] - r[10]).powi(2) + (tip[1] - r[11]).powi(2)).sqrt());
        let (p, l) = momentum(&x);
        worst_p = worst_p.max((p - p0).norm());
        worst_l = worst_l.max((l - l0).norm());
    }
    let n = (steps - 1) as f64;
    let mean_all = err.iter().sum::<f64>() / err.len() as f64;
    let tail = &err[30..];
    let mean_tail = tail.iter().sum::<f64>() / tail.len() as f64;
    println!(
        "{mode:?}, offset {offset}: mean tip error {mean_all:.2e} m (after 3 s {mean_tail:.2e} m, \
         max {:.2e}), |u| <= {u_max:.2} N m, {solved} solved, momentum drift |P| {worst_p:.1e} |L| {worst_l:.1e}, \
         kkt max {kkt_max:.1e}, SQP iterations mean {:.2}, solve time mean {:.0} us",
        tail.iter().cloned().fold(0.0, f64::max),
        iters as f64 / n,
        time / n * 1e6
    );
    if mode == NmpcMode::Converged {
        assert!(kkt_max <= 1e-8, "kkt {kkt_max:e}");
    }
    (mean_all, mean_tail, worst_p, worst_l, steps - solved)
}

#[test]
fn nmpc_tracks_the_tip_and_keeps_the_momentum_zero() {
    let steps = 150;
    let refs = reference(steps + 10, PERIOD);
    for mode in [NmpcMode::Rti, NmpcMode::Converged] {
        // Paper 003's cost (unit weights on every state and the tip), from the reference's start:
        // every step solved (converged: 3 SQP iterations, KKT residual <= 1e-8).
        let (mean, _, dp, dl, unsolved) = closed_loop(mode, &settings(mode), &refs, 0.0, steps);
        assert!(dp < 1e-9 && dl < 1e-9, "{mode:?}: momentum {dp:e} {dl:e}");
        assert!(mean < 2e-3, "{mode:?}: mean tip error {mean:e} m");
        assert_eq!(unsolved, 0, "{mode:?}");
        // From the arm 0.1 rad off in both joints: the base cannot return to its reference pose
        // (a free-floating base's attitude depends on the joint path) and the joint angles that
        // put the tip on its reference differ from the reference's, so weigh the tip (and a
        // little the joint rates and the torques); the tip converges to the reference. With these
        // weights Gauss-Newton converges slowly (5 to 6 SQP iterations a step on average, a few
        // steps at the cap of 20 with a usable iterate).
        let mut s = settings(mode);
        s.q = vec![
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.01, 100.0, 100.0, 1.0, 1.0,
        ];
        s.r = vec![0.01];
        let (_, tail, dp, dl, unsolved) = closed_loop(mode, &s, &refs, 0.1, steps);
        assert!(dp < 1e-9 && dl < 1e-9, "{mode:?}: momentum {dp:e} {dl:e}");
        assert!(tail < 2e-3, "{mode:?}: mean tip error after 3 s {tail:e} m");
        assert!(
            unsolved <= 10,
            "{mode:?}: {unsolved} steps at the iteration cap"
        );
    }
}
