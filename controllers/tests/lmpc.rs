//! `mpc` with `adapt = "reference"` (paper 004's LMPC) on the unicycle: its unconstrained plan
//! against the paper's stacked closed form, and a reference that stops (`v_r = 0`).

use mpc_controllers::control::mpc::{Mpc, MpcSettings};
use mpc_controllers::model::Dynamics;
use mpc_controllers::models::{Unicycle, UnicycleMethod};
use mpc_controllers::{Controller, Observation, Preview, Signals, SolveStatus};
use nalgebra::{DMatrix, DVector};

const T: f64 = 0.1;

fn signals() -> Signals {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    Signals {
        measured: s(&["base.x", "base.y", "base.yaw"]),
        reference: s(&["base.x", "base.y", "base.yaw", "v.u", "omega.u"]),
        actuated: s(&["v", "omega"]),
        effort_limit: vec![1.0, 2.0],
        period: T,
    }
}

fn lmpc(np: usize, growth: Option<f64>, bounds: (f64, f64)) -> Mpc {
    let growth = growth.map_or(String::new(), |g| format!("weight_growth = {g}"));
    let s: MpcSettings = toml::from_str(&format!(
        r#"
        adapt = "reference"
        np = {np}
        formulation = "condensed"
        q = [1.0, 1.0, 0.5]
        r = [0.1, 0.1]
        feedforward = ["v.u", "omega.u"]
        u_min = [-{v}, -{w}]
        u_max = [{v}, {w}]
        {growth}
        [model]
        source = "linearize"
        "#,
        v = bounds.0,
        w = bounds.1
    ))
    .unwrap();
    Mpc::new(
        &signals(),
        &s,
        Some(Box::new(Unicycle::new(UnicycleMethod::Euler))),
    )
    .unwrap()
}

/// A reference the Euler model follows exactly: `[x, y, theta, v, omega]` per sample.
fn reference(n: usize, input: impl Fn(usize) -> (f64, f64)) -> Vec<DVector<f64>> {
    let m = Unicycle::new(UnicycleMethod::Euler);
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.3]);
    (0..n)
        .map(|k| {
            let (v, w) = input(k);
            let row = DVector::from_vec(vec![x[0], x[1], x[2], v, w]);
            x = m.step(&x, &DVector::from_vec(vec![v, w]), T).unwrap();
            row
        })
        .collect()
}

fn obs(x: &DVector<f64>) -> Observation {
    Observation {
        x: x.clone(),
        y: x.clone(),
    }
}

/// Paper 004's LMPC: `x~ = x - x_r`, `X = A_bar x~(k|k) + B_bar U~` with `A(k)`, `B(k)` as
/// printed, `H = 2 (B_bar' Q_bar B_bar + R_bar)`, `f = 2 B_bar' Q_bar A_bar x~`; unconstrained,
/// `U~ = -H^-1 f`. The controller's first move must be `u_r,0 + U~_0`, with and without the
/// exponential weight `diag(2^0 Q, .., 2^(N-1) Q)`.
#[test]
fn unconstrained_plan_is_the_papers_closed_form() {
    let np = 8;
    let refs = reference(np + 1, |k| (0.4 + 0.01 * k as f64, 0.5 - 0.05 * k as f64));
    let offset = DVector::from_vec(vec![0.03, -0.02, 0.04]);
    let x0 = refs[0].rows(0, 3) + &offset;
    for growth in [None, Some(2.0)] {
        let mut c = lmpc(np, growth, (10.0, 10.0));
        c.reset(&obs(&x0));
        let preview = Preview {
            dt: T,
            values: refs.clone(),
        };
        let cmd = c.step(0.0, &obs(&x0), &preview).unwrap();
        // Stacked prediction of the error: x~_{k+1} = A_k x~_k + B_k u~_k.
        let (nx, nu) = (3, 2);
        let a_k = |k: usize| {
            let (th, v) = (refs[k][2], refs[k][3]);
            DMatrix::from_row_slice(
                3,
                3,
                &[
                    1.0,
                    0.0,
                    -v * th.sin() * T,
                    0.0,
                    1.0,
                    v * th.cos() * T,
                    0.0,
                    0.0,
                    1.0,
                ],
            )
        };
        let b_k = |k: usize| {
            let th = refs[k][2];
            DMatrix::from_row_slice(3, 2, &[th.cos() * T, 0.0, th.sin() * T, 0.0, 0.0, T])
        };
        let mut abar = DMatrix::zeros(np * nx, nx);
        let mut bbar = DMatrix::zeros(np * nx, np * nu);
        let mut phi = DMatrix::identity(nx, nx);
        for k in 0..np {
            phi = a_k(k) * phi;
            abar.view_mut((k * nx, 0), (nx, nx)).copy_from(&phi);
            for j in 0..=k {
                let mut g = b_k(j);
                for i in j + 1..=k {
                    g = a_k(i) * g;
                }
                bbar.view_mut((k * nx, j * nu), (nx, nu)).copy_from(&g);
            }
        }
        let mut qbar = DMatrix::zeros(np * nx, np * nx);
        for k in 0..np {
            let s = growth.map_or(1.0, |g| g.powi(k as i32));
            for (i, q) in [1.0, 1.0, 0.5].iter().enumerate() {
                qbar[(k * nx + i, k * nx + i)] = s * q;
            }
        }
        let rbar = DMatrix::identity(np * nu, np * nu) * 0.1;
        let h = (bbar.transpose() * &qbar * &bbar + rbar) * 2.0;
        let f = bbar.transpose() * &qbar * &abar * &offset * 2.0;
        let u = -h.cholesky().unwrap().solve(&f);
        let expected = [refs[0][3] + u[0], refs[0][4] + u[1]];
        let err = (cmd.u[0] - expected[0])
            .abs()
            .max((cmd.u[1] - expected[1]).abs());
        println!(
            "growth {growth:?}: u {:?} vs closed form {expected:?} ({err:.1e})",
            cmd.u.as_slice()
        );
        assert!(err < 1e-7, "{err}");
    }
}

/// A reference that stops: `v_r = 0` for the last 3 s. The linearisation there is
/// uncontrollable (no input moves the lateral error), yet every step solves (R > 0), and the
/// robot, started 5 cm beside the reference, stops near its end point.
#[test]
fn a_reference_that_stops_is_solved_and_the_robot_stops() {
    let n = 80;
    let v = |k: usize| if k < 50 { 0.3 } else { 0.0 };
    let refs = reference(n + 12, |k| (v(k), if k < 50 { 0.2 } else { 0.0 }));
    let m = Unicycle::new(UnicycleMethod::Euler);
    let mut c = lmpc(10, None, (0.6, 1.5));
    let mut x = refs[0].rows(0, 3) + DVector::from_vec(vec![-0.035, 0.035, 0.0]);
    c.reset(&obs(&x));
    let mut u_last = DVector::zeros(2);
    for k in 0..n {
        let preview = Preview {
            dt: T,
            values: refs[k..k + 11].to_vec(),
        };
        let cmd = c.step(k as f64 * T, &obs(&x), &preview).unwrap();
        assert_eq!(cmd.diag.status, SolveStatus::Solved, "step {k}");
        assert!(cmd.u.iter().all(|v| v.is_finite()));
        x = m.step(&x, &cmd.u, T).unwrap();
        u_last = cmd.u;
    }
    let end = refs[n - 1].rows(0, 3);
    let pos = (x[0] - end[0]).hypot(x[1] - end[1]);
    println!(
        "stopped {pos:.3e} m from the end point, last u {:?}",
        u_last.as_slice()
    );
    assert!(u_last[0].abs() < 1e-3, "{u_last}");
    assert!(pos < 0.05, "{pos}");
}
