//! `nmpc`: equals linear MPC on a linear model, respects hard bounds, stabilises the nonlinear
//! cart-pendulum in both modes, falls back (no panic) on a model returning NaN.
//! Run: `cargo test --release -p mpc-controllers --test nmpc`.

use mpc_controllers::control::mpc::linear::LinearMpc;
use mpc_controllers::control::nmpc::{Nmpc, NmpcFormulation, NmpcMode, NmpcSettings};
use mpc_controllers::horizon::{DiscreteModel, Formulation, MpcInput, MpcProblem};
use mpc_controllers::model::{Dynamics, Linearization, ModelError};
use mpc_controllers::models::CartPendulum;
use mpc_controllers::solve::qp::QpSettings;
use mpc_controllers::solve::riccati::discretize;
use mpc_controllers::testing::{FailingModel, Failure};
use mpc_controllers::{Controller, Observation, Preview, Signals, SolveStatus};
use nalgebra::{DMatrix, DVector};

const DT: f64 = 0.1;

/// A 3-state LTI system (a lightly damped mass with an actuator lag), exact ZOH discretisation;
/// one output `y = p + 0.5 w`.
#[derive(Clone)]
struct Lti {
    ac: DMatrix<f64>,
    bc: DMatrix<f64>,
    ad: DMatrix<f64>,
    bd: DMatrix<f64>,
    c: DMatrix<f64>,
}

impl Lti {
    fn new(dt: f64) -> Self {
        let ac = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, -0.5, -0.2, 1.0, 0.0, 0.0, -2.0]);
        let bc = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 2.0]);
        let (ad, bd, _) = discretize(&ac, &bc, &DVector::zeros(3), dt);
        let c = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.5]);
        Lti { ac, bc, ad, bd, c }
    }
}

impl Dynamics for Lti {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        1
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(&self.ac * x + &self.bc * u)
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok({
            assert!(
                (dt - DT).abs() < 1e-15,
                "the test model is discretised at DT"
            );
            &self.ad * x + &self.bd * u
        })
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        Ok({
            let (a, b, f0) = match dt {
                Some(dt) => (self.ad.clone(), self.bd.clone(), self.step(x, u, dt)?),
                None => (self.ac.clone(), self.bc.clone(), self.f(x, u)?),
            };
            Linearization {
                a,
                b,
                c: self.c.clone(),
                d: DMatrix::zeros(1, 1),
                x0: x.clone(),
                u0: u.clone(),
                f0,
                y0: self.output(x)?,
            }
        })
    }
    fn state_names(&self) -> Vec<String> {
        vec!["p".into(), "v".into(), "w".into()]
    }
    fn output_names(&self) -> Vec<String> {
        vec!["y".into()]
    }
    fn output(&self, x: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(&self.c * x)
    }
}

fn lti_signals(limit: f64) -> Signals {
    Signals {
        measured: vec!["p".into(), "v".into(), "w".into(), "y".into()],
        reference: vec!["y".into(), "v".into(), "u_ff".into()],
        actuated: vec!["motor".into()],
        effort_limit: vec![limit],
        period: DT,
    }
}

/// Reference channels `(y, v, u_ff)` at `t + k DT`: a ramp-and-sine in `y`, zero `v`.
fn lti_reference(t: f64, n: usize) -> Preview {
    Preview {
        dt: DT,
        values: (0..n)
            .map(|k| {
                let tk = t + k as f64 * DT;
                DVector::from_vec(vec![0.3 * tk + 0.2 * (2.0 * tk).sin(), 0.0, 0.0])
            })
            .collect(),
    }
}

fn obs(x: &DVector<f64>) -> Observation {
    Observation {
        y: DVector::zeros(0),
        x: x.clone(),
    }
}

struct Case {
    np: usize,
    nc: usize,
    q: [f64; 2],
    qt: Option<[f64; 2]>,
    r: f64,
    r_du: f64,
}

/// NMPC (converged, both formulations, and RTI from a cold start) against `LinearMpc` on the
/// same cost, step by step along a closed loop with a moving reference.
#[test]
fn converged_nmpc_on_a_linear_model_equals_linear_mpc() {
    let cases = [
        Case {
            np: 15,
            nc: 15,
            q: [10.0, 1.0],
            qt: None,
            r: 0.1,
            r_du: 0.0,
        },
        Case {
            np: 20,
            nc: 4,
            q: [5.0, 0.5],
            qt: Some([50.0, 2.0]),
            r: 0.05,
            r_du: 0.3,
        },
        Case {
            np: 8,
            nc: 1,
            q: [1.0, 0.0],
            qt: Some([3.0, 1.0]),
            r: 0.01,
            r_du: 1.0,
        },
    ];
    let sys = Lti::new(DT);
    // Tracked: the output y and the state v. Cz = [C; e_v].
    let cz = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.5, 0.0, 1.0, 0.0]);
    let cz_pinv = cz.clone().pseudo_inverse(1e-12).unwrap();
    for (ci, c) in cases.iter().enumerate() {
        for (mode, form) in [
            (NmpcMode::Converged, NmpcFormulation::Condensed),
            (NmpcMode::Converged, NmpcFormulation::Sparse),
            (NmpcMode::Rti, NmpcFormulation::Condensed),
            (NmpcMode::Rti, NmpcFormulation::Sparse),
        ] {
            let settings = NmpcSettings {
                mode,
                formulation: form,
                np: c.np,
                nc: Some(c.nc),
                track: vec!["y".into(), "v".into()],
                q: c.q.to_vec(),
                q_terminal: c.qt.map(|v| v.to_vec()),
                r: vec![c.r],
                r_du: vec![c.r_du],
                ..Default::default()
            };
            let mut nmpc = Nmpc::new(
                &lti_signals(f64::INFINITY),
                &settings,
                Box::new(sys.clone()),
            )
            .unwrap();
            assert_eq!(nmpc.preview_len(), c.np + 1);
            let qm = DMatrix::from_diagonal(&DVector::from_row_slice(&c.q));
            let mut prob =
                MpcProblem::unconstrained(c.np, cz.clone(), qm, DMatrix::from_element(1, 1, c.r));
            prob.nc = c.nc;
            prob.r_du = DMatrix::from_element(1, 1, c.r_du);
            prob.formulation = Formulation::Sparse;
            // A terminal weight on the tracked variables: P = Cz' Qt Cz about x_T with
            // Cz x_T = r_Np.
            prob.terminal = c.qt.map(|qt| {
                cz.transpose() * DMatrix::from_diagonal(&DVector::from_row_slice(&qt)) * &cz
            });
            let mut lin = LinearMpc::new(
                prob,
                DiscreteModel::linear(sys.ad.clone(), sys.bd.clone()),
                QpSettings::default(),
            )
            .unwrap();
            let mut x = DVector::from_vec(vec![0.4, -0.2, 0.1]);
            let mut u_prev = DVector::zeros(1);
            for step in 0..6 {
                let t = step as f64 * DT;
                let pv = lti_reference(t, nmpc.preview_len());
                let cmd = nmpc.step(t, &obs(&x), &pv).unwrap();
                let z_ref: Vec<DVector<f64>> = (1..=c.np)
                    .map(|k| pv.at(k).rows(0, 2).into_owned())
                    .collect();
                let inp = MpcInput {
                    u_ref: Vec::new(),
                    x0: x.clone(),
                    u_prev: u_prev.clone(),
                    x_target: &cz_pinv * &z_ref[c.np - 1],
                    z_ref,
                    z_off: DVector::zeros(2),
                    soft_off: DVector::zeros(0),
                    u_target: DVector::zeros(1),
                };
                let plan = lin.solve(&inp).unwrap();
                assert!(plan.status.is_ok());
                let label = format!("case {ci}, {mode:?}/{form:?}, step {step}");
                assert_eq!(cmd.diag.status, SolveStatus::Solved, "{label}");
                let du = (cmd.u[0] - plan.u[0][0]).abs();
                assert!(
                    du < 1e-6,
                    "{label}: u {} vs {} ({du:e})",
                    cmd.u[0],
                    plan.u[0][0]
                );
                let pred = cmd.diag.predicted.as_ref().unwrap();
                assert_eq!(pred.shape(), (3, c.np + 1));
                for (k, xk) in plan.x.iter().enumerate() {
                    let e = (pred.column(k) - xk).amax();
                    assert!(e < 1e-6, "{label}: x_{k} off by {e:e}");
                }
                let kkt = cmd.diag.extra.iter().find(|e| e.0 == "kkt").unwrap().1;
                if mode == NmpcMode::Converged {
                    // One full Gauss-Newton step solves a linear problem; the second QP's step
                    // is zero.
                    assert!(kkt <= 1e-8, "{label}: kkt {kkt:e}");
                    assert!(
                        cmd.diag.iterations <= 2,
                        "{label}: {} SQP iterations",
                        cmd.diag.iterations
                    );
                } else {
                    // Cold at step 0 (iterates like converged: two QPs on a linear model).
                    assert_eq!(cmd.diag.iterations, if step == 0 { 2 } else { 1 });
                }
                x = sys.step(&x, &cmd.u, DT).unwrap();
                u_prev = cmd.u.clone();
            }
        }
    }
}

/// Paper 000's linearised cart-pendulum as a `Dynamics` (discrete, exact).
struct Paper000 {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
}

impl Dynamics for Paper000 {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn f(&self, _x: &DVector<f64>, _u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        unreachable!("the NMPC uses the discrete step")
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok(&self.a * x + &self.b * u)
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        Ok({
            assert!(
                dt.is_some(),
                "all tracked names are states: no output Jacobian needed"
            );
            Linearization {
                a: self.a.clone(),
                b: self.b.clone(),
                c: DMatrix::identity(4, 4),
                d: DMatrix::zeros(4, 1),
                x0: x.clone(),
                u0: u.clone(),
                f0: self.step(x, u, 0.05)?,
                y0: x.clone(),
            }
        })
    }
    fn state_names(&self) -> Vec<String> {
        ["cart.q", "cart.v", "pole.q", "pole.v"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }
}

/// With active hard input bounds and an active soft bound (the L1 slack penalty) the converged
/// NMPC still equals `LinearMpc` (same `slack_weight` = `slack_l1`).
#[test]
fn converged_nmpc_equals_linear_mpc_with_active_hard_and_soft_bounds() {
    let (a, b) = mpc_controllers::models::cart_pendulum_linear(0.05);
    let q = [10.0, 0.1, 10.0, 0.1];
    for form in [NmpcFormulation::Sparse, NmpcFormulation::Condensed] {
        let mut s: NmpcSettings = toml::from_str(&format!(
            "mode = \"converged\"\nformulation = \"{}\"\nnp = 30\nnc = 20\nq = [10, 0.1, 10, 0.1]\n\
             r = [0.01]\nu_max = [1.0]\nslack_weight = 1e4\n[[soft]]\nsignal = \"cart.q\"\nmax = 0.5",
            if form == NmpcFormulation::Sparse { "sparse" } else { "condensed" }
        ))
        .unwrap();
        // Both QPs at tight tolerances: over 30 samples of this unstable model an
        // interior point's 1e-8 leaves ~1e-6 in the tail states.
        s.qp.tol_gap_abs = 1e-11;
        s.qp.tol_gap_rel = 1e-11;
        s.qp.tol_feas = 1e-11;
        let mut c = Nmpc::new(
            &cp_signals(3.0),
            &s,
            Box::new(Paper000 {
                a: a.clone(),
                b: b.clone(),
            }),
        )
        .unwrap();
        let mut prob = MpcProblem::unconstrained(
            30,
            DMatrix::identity(4, 4),
            DMatrix::from_diagonal(&DVector::from_row_slice(&q)),
            DMatrix::from_element(1, 1, 0.01),
        );
        prob.nc = 20;
        prob.u_min = DVector::from_element(1, -3.0);
        prob.u_max = DVector::from_element(1, 1.0);
        prob.soft_c = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]);
        prob.soft_lo = DVector::from_element(1, f64::NEG_INFINITY);
        prob.soft_hi = DVector::from_element(1, 0.5);
        prob.slack_l1 = 1e4;
        // Tight tolerances: the reference should be more accurate than the comparison.
        let tight = QpSettings {
            tol_gap_abs: 1e-11,
            tol_gap_rel: 1e-11,
            tol_feas: 1e-11,
            ..Default::default()
        };
        let mut lin =
            LinearMpc::new(prob, DiscreteModel::linear(a.clone(), b.clone()), tight).unwrap();
        // Reference 1 m (beyond the soft bound), start past the bound and moving on.
        let pv = cp_reference(1.0, 31);
        let mut x = DVector::from_vec(vec![0.48, 0.3, 0.02, 0.0]);
        let mut u_prev = DVector::zeros(1);
        let (mut soft_active, mut hard_active) = (false, false);
        for step in 0..8 {
            let cmd = c.step(0.05 * step as f64, &obs(&x), &pv).unwrap();
            let inp = MpcInput {
                u_ref: Vec::new(),
                x0: x.clone(),
                u_prev: u_prev.clone(),
                z_ref: vec![DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0]); 30],
                z_off: DVector::zeros(4),
                soft_off: DVector::zeros(1),
                x_target: DVector::zeros(4),
                u_target: DVector::zeros(1),
            };
            let plan = lin.solve(&inp).unwrap();
            assert!(plan.status.is_ok());
            let label = format!("{form:?} step {step}");
            assert_eq!(cmd.diag.status, SolveStatus::Solved, "{label}");
            let kkt = cmd.diag.extra[0].1;
            assert!(kkt <= 1e-8, "{label}: kkt {kkt:e}");
            assert!(
                (cmd.u[0] - plan.u[0][0]).abs() < 1e-6,
                "{label}: {} vs {}",
                cmd.u[0],
                plan.u[0][0]
            );
            let pred = cmd.diag.predicted.unwrap();
            for (k, xk) in plan.x.iter().enumerate() {
                let e = (pred.column(k) - xk).amax();
                assert!(e < 1e-6, "{label}: x_{k} off by {e:e}");
            }
            soft_active |= plan.slack_max > 1e-6;
            hard_active |= plan
                .u
                .iter()
                .any(|u| u[0] < -3.0 + 1e-6 || u[0] > 1.0 - 1e-6);
            x = &a * &x + &b * &cmd.u;
            u_prev = cmd.u.clone();
        }
        assert!(
            soft_active && hard_active,
            "{form:?}: bounds not active ({soft_active}, {hard_active})"
        );
    }
}

fn cp_signals(limit: f64) -> Signals {
    Signals {
        measured: ["cart.q", "cart.v", "pole.q", "pole.v"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        reference: vec!["cart.q".into(), "pole.q".into()],
        actuated: vec!["cart".into()],
        effort_limit: vec![limit],
        period: 0.05,
    }
}

/// The cart-pendulum's `linearize` is by central differences (step 1e-6): over 30 samples of
/// this open-loop unstable model their round-off (~1e-10) is amplified to ~1e-7 in the SQP step,
/// so converged mode asks for 1e-6 here (the exact-Jacobian pendulum below reaches 1e-8).
fn cp_settings(mode: NmpcMode, extra: &str) -> NmpcSettings {
    let mode = match mode {
        NmpcMode::Rti => "rti",
        NmpcMode::Converged => "converged",
    };
    toml::from_str(&format!(
        "mode = \"{mode}\"\nnp = 30\ntrack = [\"cart.q\", \"pole.q\", \"cart.v\", \"pole.v\"]\n\
         q = [10, 10, 0.1, 0.1]\nr = [0.01]\nkkt_tolerance = 1e-6\n{extra}"
    ))
    .unwrap()
}

fn cp_reference(r: f64, n: usize) -> Preview {
    Preview {
        dt: 0.05,
        values: vec![DVector::from_vec(vec![r, 0.0]); n],
    }
}

struct Run {
    xs: Vec<DVector<f64>>,
    us: Vec<f64>,
    status: Vec<SolveStatus>,
    kkt: Vec<f64>,
    iterations: Vec<u32>,
}

fn run_cp(c: &mut Nmpc, x0: DVector<f64>, r: f64, steps: usize) -> Run {
    let plant = CartPendulum::default();
    let mut x = x0;
    let mut out = Run {
        xs: vec![],
        us: vec![],
        status: vec![],
        kkt: vec![],
        iterations: vec![],
    };
    let pv = cp_reference(r, c.preview_len());
    c.reset(&obs(&x));
    for k in 0..steps {
        let cmd = c.step(k as f64 * 0.05, &obs(&x), &pv).unwrap();
        x = plant.step(&x, &cmd.u, 0.05).unwrap();
        out.xs.push(x.clone());
        out.us.push(cmd.u[0]);
        out.kkt.push(cmd.diag.extra[0].1);
        out.iterations.push(cmd.diag.iterations);
        out.status.push(cmd.diag.status);
    }
    out
}

#[test]
fn tight_input_bound_is_never_left() {
    // The linear system with |u| <= 0.05 (the unconstrained plan asks for several times more).
    for (mode, form) in [
        (NmpcMode::Rti, NmpcFormulation::Condensed),
        (NmpcMode::Converged, NmpcFormulation::Condensed),
        (NmpcMode::Converged, NmpcFormulation::Sparse),
    ] {
        let settings = NmpcSettings {
            mode,
            formulation: form,
            np: 15,
            track: vec!["y".into()],
            q: vec![10.0],
            r: vec![0.01],
            u_max: Some(vec![0.05]),
            ..Default::default()
        };
        // u_min defaults to -effort_limit = -0.08: asymmetric bounds.
        let mut c = Nmpc::new(&lti_signals(0.08), &settings, Box::new(Lti::new(DT))).unwrap();
        let sys = Lti::new(DT);
        let mut x = DVector::from_vec(vec![1.0, 0.0, 0.0]);
        let (mut hit_lo, mut hit_hi) = (false, false);
        for k in 0..60 {
            let t = k as f64 * DT;
            let cmd = c
                .step(t, &obs(&x), &lti_reference(t, c.preview_len()))
                .unwrap();
            let u = cmd.u[0];
            assert!((-0.08..=0.05).contains(&u), "{mode:?}: u = {u}");
            assert_eq!(cmd.diag.status, SolveStatus::Solved, "{mode:?} step {k}");
            hit_lo |= u < -0.08 + 1e-6;
            hit_hi |= u > 0.05 - 1e-6;
            x = sys.step(&x, &cmd.u, DT).unwrap();
        }
        assert!(hit_lo && hit_hi, "{mode:?}: the bounds were never active");
    }
    // The nonlinear cart-pendulum at |u| <= 1.5 N: never beyond.
    for mode in [NmpcMode::Rti, NmpcMode::Converged] {
        let mut c = Nmpc::new(
            &cp_signals(1.5),
            &cp_settings(mode, ""),
            Box::new(CartPendulum::default()),
        )
        .unwrap();
        let run = run_cp(
            &mut c,
            DVector::from_vec(vec![0.0, 0.0, 0.1, 0.0]),
            1.0,
            100,
        );
        assert!(run.us.iter().all(|u| u.abs() <= 1.5), "{mode:?}");
        assert!(
            run.xs.iter().all(|x| x[2].abs() < 0.5),
            "{mode:?}: fell over"
        );
        assert!(
            run.us.iter().any(|u| u.abs() > 1.5 - 1e-6),
            "{mode:?}: never saturated"
        );
    }
}

#[test]
fn stabilises_the_nonlinear_cart_pendulum_in_both_modes() {
    for mode in [NmpcMode::Rti, NmpcMode::Converged] {
        let mut c = Nmpc::new(
            &cp_signals(5.0),
            &cp_settings(mode, ""),
            Box::new(CartPendulum::default()),
        )
        .unwrap();
        // From 0.3 rad off upright to the cart at 1 m (|u| <= 5 N; holding 0.3 rad takes about
        // 3.4 N, so the bound is active at first).
        let run = run_cp(
            &mut c,
            DVector::from_vec(vec![0.0, 0.0, 0.3, 0.0]),
            1.0,
            160,
        );
        assert!(
            run.status.iter().all(|s| *s == SolveStatus::Solved),
            "{mode:?}: {:?}",
            run.status.iter().find(|s| **s != SolveStatus::Solved)
        );
        assert!(
            run.xs.iter().all(|x| x[2].abs() < 0.6),
            "{mode:?}: fell over"
        );
        let end = run.xs.last().unwrap();
        assert!(
            (end[0] - 1.0).abs() < 1e-3 && end[2].abs() < 1e-3,
            "{mode:?}: not settled at 8 s: {end}"
        );
        if mode == NmpcMode::Converged {
            let worst = run.kkt.iter().cloned().fold(0.0, f64::max);
            assert!(worst <= 1e-6, "converged: kkt up to {worst:e}");
            let max_it = run.iterations.iter().max().unwrap();
            assert!(*max_it <= 20);
            eprintln!(
                "converged: SQP iterations max {max_it}, mean {:.2}",
                run.iterations.iter().sum::<u32>() as f64 / run.iterations.len() as f64
            );
        } else {
            // The first sample has nothing to shift and iterates; then one QP per sample.
            assert!(run.iterations.iter().skip(1).all(|&i| i == 1));
        }
    }
}

#[test]
fn rti_tracks_converged_closely_once_warm() {
    // Same loop, same settings: after the transient RTI's inputs stay close to the converged
    // ones (RTI is one Newton-type step per sample on a problem that changes little).
    let x0 = DVector::from_vec(vec![0.0, 0.0, 0.15, 0.0]);
    let mut rti = Nmpc::new(
        &cp_signals(3.0),
        &cp_settings(NmpcMode::Rti, ""),
        Box::new(CartPendulum::default()),
    )
    .unwrap();
    let mut conv = Nmpc::new(
        &cp_signals(3.0),
        &cp_settings(NmpcMode::Converged, ""),
        Box::new(CartPendulum::default()),
    )
    .unwrap();
    let a = run_cp(&mut rti, x0.clone(), 0.5, 120);
    let b = run_cp(&mut conv, x0, 0.5, 120);
    let worst =
        a.us.iter()
            .zip(&b.us)
            .skip(20)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    assert!(worst < 0.05, "RTI vs converged input gap {worst}");
}

#[test]
fn soft_bound_limits_the_pole_angle_during_a_move() {
    // A 1 m move at |u| <= 3 N tilts the pole to 0.21 rad; the soft bound |pole.q| <= 0.1 with
    // the exact penalty keeps it there (measured: 0.100 in both modes), and the cart still
    // arrives.
    for mode in [NmpcMode::Rti, NmpcMode::Converged] {
        let mut free = Nmpc::new(
            &cp_signals(3.0),
            &cp_settings(mode, ""),
            Box::new(CartPendulum::default()),
        )
        .unwrap();
        let run = run_cp(&mut free, DVector::zeros(4), 1.0, 160);
        let tilt = |run: &Run| run.xs.iter().map(|x| x[2].abs()).fold(0.0, f64::max);
        assert!(tilt(&run) > 0.2, "{mode:?}: {}", tilt(&run));
        let mut c = Nmpc::new(
            &cp_signals(3.0),
            &cp_settings(mode, "[[soft]]\nsignal = \"pole.q\"\nmin = -0.1\nmax = 0.1"),
            Box::new(CartPendulum::default()),
        )
        .unwrap();
        let run = run_cp(&mut c, DVector::zeros(4), 1.0, 160);
        assert!(
            run.status.iter().all(|s| *s == SolveStatus::Solved),
            "{mode:?}"
        );
        assert!(tilt(&run) < 0.1 + 1e-3, "{mode:?}: tilt {}", tilt(&run));
        let end = run.xs.last().unwrap();
        assert!(
            (end[0] - 1.0).abs() < 1e-3 && end[2].abs() < 1e-3,
            "{mode:?}: {end}"
        );
    }
}

#[test]
fn feedforward_gives_u_ref_and_the_guess() {
    // No tracking weight: the input follows the feed-forward channel (clamped).
    let settings: NmpcSettings = toml::from_str(
        "np = 5\ntrack = [\"y\"]\nq = [0]\nr = [1]\nfeedforward = [\"u_ff\"]\nmode = \"converged\"",
    )
    .unwrap();
    let mut c = Nmpc::new(&lti_signals(0.5), &settings, Box::new(Lti::new(DT))).unwrap();
    for (uff, want) in [(0.3, 0.3), (-0.2, -0.2), (0.9, 0.5)] {
        let pv = Preview {
            dt: DT,
            values: vec![DVector::from_vec(vec![0.0, 0.0, uff]); 6],
        };
        let cmd = c.step(0.0, &obs(&DVector::zeros(3)), &pv).unwrap();
        assert!((cmd.u[0] - want).abs() < 1e-6, "u_ff {uff}: u {}", cmd.u[0]);
    }
}

#[test]
fn a_nan_model_gives_fallbacks_not_panics() {
    for (mode, form) in [
        (NmpcMode::Rti, NmpcFormulation::Condensed),
        (NmpcMode::Converged, NmpcFormulation::Condensed),
        (NmpcMode::Converged, NmpcFormulation::Sparse),
    ] {
        let mut s = cp_settings(mode, "");
        s.formulation = form;
        let (model, nan) = FailingModel::new(CartPendulum::default());
        let mut c = Nmpc::new(&cp_signals(3.0), &s, Box::new(model)).unwrap();
        let plant = CartPendulum::default();
        let pv = cp_reference(0.0, c.preview_len());
        let mut x = DVector::from_vec(vec![0.0, 0.0, 0.1, 0.0]);
        let good = c.step(0.0, &obs(&x), &pv).unwrap();
        assert_eq!(good.diag.status, SolveStatus::Solved);
        // The plan the fallback walks along: the planned inputs of that solve.
        let pred = good.diag.predicted.clone().unwrap();
        assert_eq!(pred.shape(), (4, 31));
        let plan = good.diag.planned_inputs.clone().unwrap();
        assert_eq!(plan.shape(), (1, 30));
        assert_eq!(good.u[0], plan[(0, 0)]);
        // The plan is the model's: its first input takes the predicted x_0 to x_1.
        let x1 = CartPendulum::default()
            .step(&pred.column(0).into_owned(), &good.u, 0.05)
            .unwrap();
        assert!((x1 - pred.column(1)).amax() < 1e-6, "{mode:?}");
        x = plant.step(&x, &good.u, 0.05).unwrap();
        nan.set(Failure::Nan);
        for k in 1..=3 {
            let cmd = c.step(0.05 * k as f64, &obs(&x), &pv).unwrap();
            let want = format!("previous plan shifted by {k}");
            assert!(
                matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains(&want) && r.contains("not finite")),
                "{mode:?}/{form:?}: {:?}",
                cmd.diag.status
            );
            // The value applied is the previous plan's input k samples on.
            assert_eq!(cmd.u[0], plan[(0, k)], "{mode:?}/{form:?}: step {k}");
            assert!(cmd.u[0].abs() <= 3.0);
            assert!(cmd.diag.predicted.is_none() && cmd.diag.planned_inputs.is_none());
            x = plant.step(&x, &cmd.u, 0.05).unwrap();
        }
        assert_eq!(c.fallback_steps(), 3);
        nan.set(Failure::None);
        let cmd = c.step(0.2, &obs(&x), &pv).unwrap();
        assert_eq!(cmd.diag.status, SolveStatus::Solved, "{mode:?}: recovers");
        assert!(c
            .report()
            .iter()
            .any(|(k, v)| k == "fallback_steps" && *v == 3.0));
        // A model NaN from the first step on: u_ref (0) clamped.
        let (model, nan2) = FailingModel::new(CartPendulum::default());
        nan2.set(Failure::Nan);
        let mut c = Nmpc::new(&cp_signals(3.0), &s, Box::new(model)).unwrap();
        let cmd = c.step(0.0, &obs(&x), &pv).unwrap();
        assert!(
            matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains("u_ref")),
            "{:?}",
            cmd.diag.status
        );
        assert_eq!(cmd.u[0], 0.0);
    }
}

#[test]
fn settings_and_misuse_are_errors() {
    let sig = cp_signals(1.5);
    let cp = || Box::new(CartPendulum::default());
    let parse = |s: &str| toml::from_str::<NmpcSettings>(s);
    assert!(parse("bogus = 1").is_err(), "deny_unknown_fields");
    assert!(parse("mode = \"slow\"").is_err());
    let d = parse("").unwrap();
    assert_eq!(d, NmpcSettings::default());
    assert_eq!(
        (d.np, d.nc, d.mode, d.max_iterations),
        (20, None, NmpcMode::Rti, 20)
    );
    for bad in [
        "np = 0",
        "np = 5\nnc = 6",
        "track = [\"nope\"]",
        "q = [1, 2]",
        "r = [-1]",
        "u_min = [2]\nu_max = [1]",
        "feedforward = [\"cart.q\", \"pole.q\"]",
        "feedforward = [\"none\"]",
        "kkt_tolerance = 0",
        "max_iterations = 0",
        "[[soft]]\nsignal = \"cart.q\"\nmin = 1\nmax = 0",
        "[qp]\nmax_iter = 0",
    ] {
        assert!(
            Nmpc::new(&sig, &parse(bad).unwrap(), cp()).is_err(),
            "{bad}"
        );
    }
    let mut two = sig.clone();
    two.actuated.push("other".into());
    two.effort_limit.push(1.0);
    assert!(Nmpc::new(&two, &d, cp()).is_err(), "input count mismatch");
    // An empty Observation::x is an error, so is a wrong length.
    let mut c = Nmpc::new(&sig, &d, cp()).unwrap();
    assert_eq!(c.name(), "nmpc");
    let pv = cp_reference(0.0, 21);
    let empty = Observation {
        y: DVector::zeros(4),
        x: DVector::zeros(0),
    };
    assert!(c.step(0.0, &empty, &pv).is_err());
    assert!(c.step(0.0, &obs(&DVector::zeros(3)), &pv).is_err());
    let report = c.report();
    assert!(report.iter().any(|(k, v)| k == "np" && *v == 20.0));
    assert!(report.iter().any(|(k, v)| k == "nc" && *v == 20.0));
}

/// A torque-driven pendulum (paper 003's check: m = 1 kg, l = 1 m, b = 0.3 N m s), angle from
/// hanging down: `th'' = (u - b th' - m g l sin th) / (m l^2)`; RK4 with 5 substeps and its exact
/// Jacobian (the chain rule through the stages); outputs the tip `x = l sin th`, `y = -l cos th`.
#[derive(Clone)]
struct Pendulum {
    m: f64,
    l: f64,
    b: f64,
    g: f64,
}

impl Pendulum {
    fn new() -> Self {
        Pendulum {
            m: 1.0,
            l: 1.0,
            b: 0.3,
            g: 9.81,
        }
    }
    fn rhs(&self, x: &[f64; 2], u: f64) -> [f64; 2] {
        let ml2 = self.m * self.l * self.l;
        [
            x[1],
            (u - self.b * x[1] - self.m * self.g * self.l * x[0].sin()) / ml2,
        ]
    }
    /// `d rhs / d(x, u)` (2 x 3).
    fn jac(&self, x: &[f64; 2]) -> [[f64; 3]; 2] {
        let ml2 = self.m * self.l * self.l;
        [
            [0.0, 1.0, 0.0],
            [
                -self.m * self.g * self.l * x[0].cos() / ml2,
                -self.b / ml2,
                1.0 / ml2,
            ],
        ]
    }
    /// RK4 step and its Jacobian `d x+ / d(x, u)` (2 x 3).
    fn rk4(&self, x0: &[f64; 2], u: f64, dt: f64) -> ([f64; 2], [[f64; 3]; 2]) {
        let n = 5;
        let h = dt / n as f64;
        let mut x = *x0;
        // Sensitivity X = dx/d(x0, u0), 2 x 3; input direction U = [0 0 1].
        let mut xs = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let stage = |xv: &[f64; 2], xsv: &[[f64; 3]; 2]| {
            let f = self.rhs(xv, u);
            let j = self.jac(xv);
            let mut k = [[0.0; 3]; 2];
            for r in 0..2 {
                for c in 0..3 {
                    k[r][c] = j[r][0] * xsv[0][c]
                        + j[r][1] * xsv[1][c]
                        + if c == 2 { j[r][2] } else { 0.0 };
                }
            }
            (f, k)
        };
        let add = |a: &[f64; 2], b: &[f64; 2], s: f64| [a[0] + s * b[0], a[1] + s * b[1]];
        let addm = |a: &[[f64; 3]; 2], b: &[[f64; 3]; 2], s: f64| {
            let mut o = *a;
            for r in 0..2 {
                for c in 0..3 {
                    o[r][c] += s * b[r][c];
                }
            }
            o
        };
        for _ in 0..n {
            let (f1, k1) = stage(&x, &xs);
            let (f2, k2) = stage(&add(&x, &f1, h / 2.0), &addm(&xs, &k1, h / 2.0));
            let (f3, k3) = stage(&add(&x, &f2, h / 2.0), &addm(&xs, &k2, h / 2.0));
            let (f4, k4) = stage(&add(&x, &f3, h), &addm(&xs, &k3, h));
            for r in 0..2 {
                x[r] += h / 6.0 * (f1[r] + 2.0 * f2[r] + 2.0 * f3[r] + f4[r]);
                for c in 0..3 {
                    xs[r][c] += h / 6.0 * (k1[r][c] + 2.0 * k2[r][c] + 2.0 * k3[r][c] + k4[r][c]);
                }
            }
        }
        (x, xs)
    }
}

impl Dynamics for Pendulum {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(DVector::from_row_slice(&self.rhs(&[x[0], x[1]], u[0])))
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok(DVector::from_row_slice(
            &self.rk4(&[x[0], x[1]], u[0], dt).0,
        ))
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        Ok({
            let xa = [x[0], x[1]];
            let (f0, j) = match dt {
                Some(dt) => self.rk4(&xa, u[0], dt),
                None => (self.rhs(&xa, u[0]), self.jac(&xa)),
            };
            let (s, c) = x[0].sin_cos();
            Linearization {
                a: DMatrix::from_fn(2, 2, |r, c| j[r][c]),
                b: DMatrix::from_fn(2, 1, |r, _| j[r][2]),
                c: DMatrix::from_row_slice(2, 2, &[self.l * c, 0.0, self.l * s, 0.0]),
                d: DMatrix::zeros(2, 1),
                x0: x.clone(),
                u0: u.clone(),
                f0: DVector::from_row_slice(&f0),
                y0: self.output(x)?,
            }
        })
    }
    fn state_names(&self) -> Vec<String> {
        vec!["pend.q".into(), "pend.v".into()]
    }
    fn output_names(&self) -> Vec<String> {
        vec!["tip.x".into(), "tip.y".into()]
    }
    fn output(&self, x: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(DVector::from_vec(vec![
            self.l * x[0].sin(),
            -self.l * x[0].cos(),
        ]))
    }
}

#[test]
fn pendulum_jacobian_is_exact() {
    let p = Pendulum::new();
    let x = DVector::from_vec(vec![0.7, -1.3]);
    let u = DVector::from_vec(vec![2.0]);
    let l = p.linearize(&x, &u, Some(0.05)).unwrap();
    let h = 1e-6;
    for c in 0..3 {
        let (mut xp, mut xm, mut up, mut um) = (x.clone(), x.clone(), u.clone(), u.clone());
        if c < 2 {
            xp[c] += h;
            xm[c] -= h;
        } else {
            up[0] += h;
            um[0] -= h;
        }
        let fd = (p.step(&xp, &up, 0.05).unwrap() - p.step(&xm, &um, 0.05).unwrap()) / (2.0 * h);
        let col = if c < 2 {
            l.a.column(c).into_owned()
        } else {
            l.b.column(0).into_owned()
        };
        assert!((fd - col).amax() < 1e-8);
    }
}

/// The pendulum's tip follows a moving reachable reference (nonlinear outputs, input bound active
/// on the way up); converged reaches the default KKT tolerance (1e-8) at every sample; RTI tracks
/// as well.
#[test]
fn pendulum_tip_tracking_rti_and_converged() {
    let dt = 0.05;
    let sig = Signals {
        measured: vec!["pend.q".into(), "pend.v".into()],
        reference: vec!["tip.x".into(), "tip.y".into()],
        actuated: vec!["pivot".into()],
        effort_limit: vec![12.0],
        period: dt,
    };
    // Angle reference: from hanging to a sway about horizontal (0.9 to 2.2 rad).
    let th_ref = |t: f64| 1.55 + 0.65 * (0.8 * t).sin() * (1.0 - (-t).exp());
    let preview = |t: f64, n: usize| Preview {
        dt,
        values: (0..n)
            .map(|k| {
                let th = th_ref(t + k as f64 * dt);
                DVector::from_vec(vec![th.sin(), -th.cos()])
            })
            .collect(),
    };
    let plant = Pendulum::new();
    let mut results = vec![];
    for mode in [NmpcMode::Rti, NmpcMode::Converged] {
        let s = NmpcSettings {
            mode,
            np: 20,
            nc: Some(10),
            track: vec!["tip.x".into(), "tip.y".into()],
            q: vec![100.0],
            r: vec![1e-3],
            r_du: vec![1e-3],
            ..Default::default()
        };
        let mut c = Nmpc::new(&sig, &s, Box::new(Pendulum::new())).unwrap();
        let mut x = DVector::from_vec(vec![0.0, 0.0]);
        let (mut err, mut n, mut us, mut worst_kkt) = (0.0, 0, vec![], 0.0_f64);
        for k in 0..200 {
            let t = k as f64 * dt;
            let cmd = c.step(t, &obs(&x), &preview(t, c.preview_len())).unwrap();
            assert_eq!(cmd.diag.status, SolveStatus::Solved, "{mode:?} step {k}");
            assert!(cmd.u[0].abs() <= 12.0);
            if k > 0 {
                worst_kkt = worst_kkt.max(cmd.diag.extra[0].1);
            }
            us.push(cmd.u[0]);
            x = plant.step(&x, &cmd.u, dt).unwrap();
            if k >= 60 {
                let th = th_ref(t + dt);
                err += ((x[0].sin() - th.sin()).powi(2) + (x[0].cos() - th.cos()).powi(2)).sqrt();
                n += 1;
            }
        }
        let mean = err / n as f64;
        eprintln!("{mode:?}: mean tip error {mean:.2e} m, worst kkt {worst_kkt:.1e}");
        assert!(mean < 5e-3, "{mode:?}: mean tip error {mean}");
        assert!(
            us.iter().take(20).any(|u| u.abs() > 12.0 - 1e-6),
            "{mode:?}: bound never active"
        );
        if mode == NmpcMode::Converged {
            assert!(worst_kkt <= 1e-8, "kkt {worst_kkt:e}");
        }
        results.push(us);
    }
    let gap = results[0]
        .iter()
        .zip(&results[1])
        .skip(60)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(gap < 0.05, "RTI vs converged input gap {gap} N m");
}

#[test]
fn held_moves_follow_the_feedforward_shape() {
    // No tracking weight, R on u - u_ref, one free move: the held samples are the free move plus
    // the feed-forward's change, so the whole horizon can equal u_ref (cost 0); the predicted
    // states are the model's response to u_ref itself.
    let settings: NmpcSettings = toml::from_str(
        "np = 8\nnc = 1\ntrack = [\"y\"]\nq = [0]\nr = [1]\nfeedforward = [\"u_ff\"]\nmode = \"converged\"",
    )
    .unwrap();
    let model = Lti::new(DT);
    let mut c = Nmpc::new(&lti_signals(5.0), &settings, Box::new(model.clone())).unwrap();
    let uff = |k: usize| 0.4 * (0.7 * k as f64).sin() + 0.1 * k as f64;
    let pv = Preview {
        dt: DT,
        values: (0..9)
            .map(|k| DVector::from_vec(vec![0.0, 0.0, uff(k)]))
            .collect(),
    };
    let x0 = DVector::from_vec(vec![0.1, -0.2, 0.05]);
    let cmd = c.step(0.0, &obs(&x0), &pv).unwrap();
    assert!((cmd.u[0] - uff(0)).abs() < 1e-9, "u {}", cmd.u[0]);
    let pred = cmd.diag.predicted.unwrap();
    let mut x = x0.clone();
    for k in 0..8 {
        x = model
            .step(&x, &DVector::from_element(1, uff(k)), DT)
            .unwrap();
        let e = (&x - pred.column(k + 1)).amax();
        assert!(e < 1e-9, "sample {}: predicted state off by {e}", k + 1);
    }
    // The bound applies to every held sample: u_ff - u_ff(0) reaches 0.645 at k = 3; with
    // |u| <= 0.5 the single move is lowered until that held input is 0.5.
    let mut c = Nmpc::new(&lti_signals(0.5), &settings, Box::new(model.clone())).unwrap();
    let cmd = c.step(0.0, &obs(&x0), &pv).unwrap();
    assert_eq!(cmd.diag.status, SolveStatus::Solved);
    let off_max = (0..8).map(|k| uff(k) - uff(0)).fold(f64::MIN, f64::max);
    assert!(
        (cmd.u[0] - (0.5 - off_max)).abs() < 1e-6,
        "u0 {} vs {}",
        cmd.u[0],
        0.5 - off_max
    );
    // With |u| <= 0.3 no single move keeps every held sample inside (the feed-forward spans
    // 0.645 > 0.6): the QP is infeasible and the step says so.
    let mut c = Nmpc::new(&lti_signals(0.3), &settings, Box::new(model.clone())).unwrap();
    let cmd = c.step(0.0, &obs(&x0), &pv).unwrap();
    assert!(
        matches!(cmd.diag.status, SolveStatus::Fallback(_)),
        "{:?}",
        cmd.diag.status
    );
    assert!(cmd.u[0].abs() <= 0.3);
}

#[test]
fn state_disturbance_removes_the_offset_of_an_unmodelled_force() {
    // The plant is the model plus a constant input force 0.3 the model does not know; y tracks a
    // constant 1. Without a disturbance model the steady state is biased; with `state` it is not.
    let model = Lti::new(DT);
    let plant = |x: &DVector<f64>, u: &DVector<f64>| model.step(x, &u.add_scalar(0.3), DT).unwrap();
    let pv = Preview {
        dt: DT,
        values: vec![DVector::from_vec(vec![1.0, 0.0, 0.0]); 21],
    };
    let final_error = |extra: &str| {
        let settings: NmpcSettings = toml::from_str(&format!(
            "np = 20\nnc = 4\ntrack = [\"y\", \"v\"]\nq = [1, 0.1]\nr_du = [0.01]\nmode = \"converged\"\n{extra}"
        ))
        .unwrap();
        let mut c = Nmpc::new(&lti_signals(10.0), &settings, Box::new(model.clone())).unwrap();
        let mut x = DVector::zeros(3);
        let mut d_norm = 0.0;
        for k in 0..1000 {
            let cmd = c.step(k as f64 * DT, &obs(&x), &pv).unwrap();
            assert_eq!(cmd.diag.status, SolveStatus::Solved);
            d_norm = cmd
                .diag
                .extra
                .iter()
                .find(|(n, _)| *n == "disturbance")
                .unwrap()
                .1;
            x = plant(&x, &cmd.u);
        }
        ((&model.c * &x)[0] - 1.0, d_norm)
    };
    let (biased, d0) = final_error("");
    let (free, d1) = final_error("disturbance = \"state\"");
    let (filtered, _) = final_error("disturbance = \"state\"\ndisturbance_gain = 0.3");
    println!("steady-state error: none {biased:.3e}, state {free:.3e}, filtered {filtered:.3e}");
    assert!(
        biased.abs() > 1e-2,
        "the unmodelled force biases y: {biased}"
    );
    assert!(free.abs() < 1e-8, "offset-free: {free}");
    assert!(filtered.abs() < 1e-8, "offset-free (filtered): {filtered}");
    assert_eq!(d0, 0.0);
    // The estimate equals the force's one-step effect B_d 0.3.
    let want = (&model.bd * 0.3).amax();
    assert!((d1 - want).abs() < 1e-9, "d {d1} vs {want}");
    // A gain outside (0, 1] is refused.
    let bad: NmpcSettings =
        toml::from_str("np = 5\ndisturbance = \"state\"\ndisturbance_gain = 0").unwrap();
    assert!(Nmpc::new(&lti_signals(1.0), &bad, Box::new(model.clone())).is_err());
}
