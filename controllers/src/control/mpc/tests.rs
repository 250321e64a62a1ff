//! Tests of `mpc` / `ampc` on the cart-pendulum: offset-free control, fallbacks, bad settings,
//! the nonlinear plant, a terminal weight kept when the DARE has no solution.

use super::*;
use crate::model::Linearization;
use crate::models::{cart_pendulum_linear, CartPendulum};

pub(super) const PERIOD: f64 = 0.05;

pub(super) fn signals() -> Signals {
    Signals {
        measured: ["cart.q", "cart.v", "pole.q", "pole.v"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        reference: vec!["cart.q".into()],
        actuated: vec!["cart".into()],
        effort_limit: vec![1.5],
        period: PERIOD,
    }
}

/// Paper 000, eq. 13, as a world file would state it.
pub(super) const PAPER_MODEL: &str = r#"
    [model]
    source = "matrices"
    a = [[0, 1, 0, 0], [0, 0, -5.606, 0], [0, 0, 0, 1], [0, 0, 38.539, 0]]
    b = [[0], [1.4286], [0], [-3.5714]]
    state_names = ["cart.q", "cart.v", "pole.q", "pole.v"]
    c = [[1, 0, 0, 0]]
    outputs = ["cart.q"]
"#;

fn settings(extra: &str) -> MpcSettings {
    toml::from_str(&format!(
        "{extra}
{PAPER_MODEL}"
    ))
    .expect("settings parse")
}

fn preview(r: f64, n: usize) -> Preview {
    Preview {
        dt: PERIOD,
        values: vec![DVector::from_element(1, r); n],
    }
}

/// Closed loop on a plant step function; returns the states and inputs.
pub(super) fn run(
    c: &mut Mpc,
    x0: DVector<f64>,
    r: f64,
    steps: usize,
    plant: impl Fn(&DVector<f64>, f64) -> DVector<f64>,
) -> (Vec<DVector<f64>>, Vec<f64>, Vec<SolveStatus>) {
    let mut x = x0;
    let (mut xs, mut us, mut st) = (Vec::new(), Vec::new(), Vec::new());
    let obs = |x: &DVector<f64>| Observation {
        y: x.clone(),
        x: DVector::zeros(0),
    };
    c.reset(&obs(&x));
    for k in 0..steps {
        let cmd = c
            .step(k as f64 * PERIOD, &obs(&x), &preview(r, c.preview_len()))
            .unwrap();
        let u = cmd.u[0];
        x = plant(&x, u);
        xs.push(x.clone());
        us.push(u);
        st.push(cmd.diag.status);
    }
    (xs, us, st)
}

#[test]
fn offset_free_under_constant_input_disturbance() {
    let (ad, bd) = cart_pendulum_linear(PERIOD);
    let force = 0.2; // unmodelled constant force on the cart (N)
    let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * (u + force);
    let base = r#"
        np = 30
        track = ["cart.q", "pole.q"]
        q = [10, 1]
        r = [0.01]
        r_du = [0.1]
        terminal = "dare"
    "#;
    // Without the disturbance model: a steady offset.
    let mut plain = Mpc::new(&signals(), &settings(base), None).unwrap();
    let (xs, us, _) = run(&mut plain, DVector::zeros(4), 1.0, 400, plant);
    let offset = (xs.last().unwrap()[0] - 1.0).abs();
    assert!(
        offset > 1e-3,
        "expected an offset without the disturbance model, got {offset}"
    );
    assert!(us.iter().all(|u| u.abs() <= 1.5));
    // With the input disturbance model and the steady-state Kalman filter: zero offset.
    let s = settings(&format!(
        "{base}
disturbance = \"input\"\n[estimator]\nkind = \"kalman\"\nq_d = [1e-2]"
    ));
    let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
    let (xs, us, st) = run(&mut mpc, DVector::zeros(4), 1.0, 400, plant);
    let err = (xs.last().unwrap()[0] - 1.0).abs();
    assert!(err < 1e-6, "steady-state position error {err:e}");
    assert!(
        (mpc.disturbance_estimate()[0] - force).abs() < 1e-6,
        "d_hat {}",
        mpc.disturbance_estimate()[0]
    );
    assert!(us.iter().all(|u| u.abs() <= 1.5), "hard bound");
    assert!(st.iter().all(|s| *s == SolveStatus::Solved));
    // The LTV filter does the same.
    let s = settings(&format!(
        "{base}
disturbance = \"input\"\n[estimator]\nkind = \"ltv\"\nq_d = [1e-2]"
    ));
    let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
    let (xs, _, _) = run(&mut mpc, DVector::zeros(4), 1.0, 400, plant);
    assert!((xs.last().unwrap()[0] - 1.0).abs() < 1e-6);
}

#[test]
fn offset_free_under_a_sensor_bias_with_the_output_disturbance_model() {
    let (ad, bd) = cart_pendulum_linear(PERIOD);
    let bias = 0.02; // pole angle sensor offset (rad)
    let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * u;
    let s = settings(
        // Tracking the measured (biased) angle too would ask for an unreachable target.
        "np = 30
track = [\"cart.q\"]\nq = [10]\nr = [0.01]\nr_du = [0.1]\n\
         terminal = \"dare\"
disturbance = \"output\"\ndisturbance_channels = [\"pole.q\"]\n\
         [estimator]
kind = \"kalman\"\nmeasured = [\"cart.q\", \"pole.q\"]\nq_d = [1e-2]",
    );
    let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
    let mut x = DVector::zeros(4);
    let pv = preview(1.0, mpc.preview_len());
    for k in 0..400 {
        let mut y = x.clone();
        y[2] += bias;
        let obs = Observation {
            y,
            x: DVector::zeros(0),
        };
        let u = mpc.step(k as f64 * PERIOD, &obs, &pv).unwrap().u[0];
        assert!(u.abs() <= 1.5);
        x = plant(&x, u);
    }
    assert!((x[0] - 1.0).abs() < 1e-6 && x[2].abs() < 1e-6, "{x}");
    assert!((mpc.disturbance_estimate()[0] - bias).abs() < 1e-6);
    // An offset on the (integrated) cart position is not detectable: refused.
    let bad = settings(
        "disturbance = \"output\"
[estimator]\nkind = \"kalman\"\nmeasured = [\"cart.q\", \"pole.q\"]",
    );
    assert!(Mpc::new(&signals(), &bad, None).is_err());
}

#[test]
fn forced_infeasible_runs_on_fallbacks() {
    let (ad, bd) = cart_pendulum_linear(PERIOD);
    // The input must rise by at least 0.1 N every period yet stay within 1.5 N over 30
    // periods: contradictory on purpose, infeasible at every step.
    let s = settings(
        "np = 30
track = [\"cart.q\", \"pole.q\"]\nr = [0.01]\ndu_min = [0.1]\ndu_max = [0.5]\nsafe_input = [0.0]",
    );
    let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
    let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * u;
    let (_, us, st) = run(
        &mut mpc,
        DVector::from_vec(vec![0.0, 0.0, 0.01, 0.0]),
        0.0,
        40,
        plant,
    );
    assert_eq!(st.len(), 40);
    assert!(
        st.iter()
            .all(|s| matches!(s, SolveStatus::Fallback(r) if r.contains("infeasible"))),
        "{:?}",
        st[0]
    );
    assert!(us.iter().all(|&u| u == 0.0));
    assert_eq!(mpc.fallback_steps(), 40);
    assert!(mpc
        .report()
        .iter()
        .any(|(k, v)| k == "fallback_steps" && *v == 40.0));
}

#[test]
fn fallback_applies_the_shifted_plan() {
    let s = settings(
        "np = 20
track = [\"cart.q\", \"pole.q\"]\nr = [0.01]\nqp = { max_iter = 3, dense_solver = \"interior_point\" }",
    );
    let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
    let obs = Observation {
        y: DVector::from_vec(vec![0.0, 0.0, 0.05, 0.0]),
        x: DVector::zeros(0),
    };
    let cmd = mpc.step(0.0, &obs, &preview(0.0, 21)).unwrap();
    assert!(
        matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains("iteration limit") && r.contains("safe input"))
    );
    // With a plan from an earlier good solve, failing steps walk along it.
    mpc.plan = (0..20)
        .map(|k| DVector::from_element(1, 0.1 * k as f64))
        .collect();
    mpc.plan_age = 0;
    for k in 1..=3 {
        let cmd = mpc.step(0.0, &obs, &preview(0.0, 21)).unwrap();
        assert!((cmd.u[0] - 0.1 * k as f64).abs() < 1e-12);
        let want = format!("previous plan shifted by {k}");
        assert!(
            matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains(&want)),
            "{:?}",
            cmd.diag.status
        );
    }
    // A good solve reports its predicted trajectory (x_0..x_Np).
    let s2 = settings(
        "np = 20
track = [\"cart.q\", \"pole.q\"]\nr = [0.01]",
    );
    let mut good = Mpc::new(&signals(), &s2, None).unwrap();
    let c0 = good.step(0.0, &obs, &preview(0.0, 21)).unwrap();
    assert_eq!(c0.diag.status, SolveStatus::Solved);
    assert_eq!(c0.diag.predicted.unwrap().shape(), (4, 21));
}

#[test]
fn bad_settings_are_errors_not_panics() {
    assert!(Mpc::new(
        &signals(),
        &settings(
            "u_min = [2]
u_max = [1]"
        ),
        None
    )
    .is_err());
    assert!(Mpc::new(&signals(), &settings("np = 0"), None).is_err());
    assert!(Mpc::new(&signals(), &settings("track = [\"nope\"]"), None).is_err());
    assert!(Mpc::new(&signals(), &settings("q = [1, 2, 3]"), None).is_err());
    assert!(Mpc::new(
        &signals(),
        &settings(
            "disturbance = \"input\"
[estimator]\nkind = \"none\""
        ),
        None
    )
    .is_err());
    assert!(toml::from_str::<MpcSettings>(&format!(
        "bogus = 1
{PAPER_MODEL}"
    ))
    .is_err());
    // Linearize without dynamics.
    let s: MpcSettings = toml::from_str(
        "[model]
source = \"linearize\"",
    )
    .unwrap();
    assert!(Mpc::new(&signals(), &s, None).is_err());
}

pub(super) fn ampc_settings(adapt: &str) -> MpcSettings {
    // Gentle enough for the 1.5 N bound on the nonlinear plant (q = [10, 1], r = 0.01 makes
    // every variant, fixed or adaptive, saturate and drop the pole on a 1 m step).
    toml::from_str(&format!(
        r#"
        adapt = "{adapt}"
        np = 40
        track = ["cart.q", "pole.q"]
        q = [1, 1]
        r = [0.1]
        r_du = [1]
        terminal = "dare"
        [model]
        source = "linearize"
        "#
    ))
    .unwrap()
}

#[test]
fn ampc_settles_the_nonlinear_cart_pendulum() {
    for adapt in ["linearize", "estimate"] {
        let cp = CartPendulum::default();
        let plant = cp.clone();
        let mut c = Mpc::new(&signals(), &ampc_settings(adapt), Some(Box::new(cp))).unwrap();
        assert_eq!(c.name(), "ampc");
        let (xs, us, st) = run(&mut c, DVector::zeros(4), 1.0, 300, |x, u| {
            plant.step(x, &DVector::from_element(1, u), PERIOD).unwrap()
        });
        assert!(us.iter().all(|u| u.abs() <= 1.5));
        assert!(xs.iter().all(|x| x[2].abs() < 0.5), "{adapt}: fell over");
        let fails = st
            .iter()
            .filter(|s| !matches!(s, SolveStatus::Solved))
            .count();
        assert_eq!(fails, 0, "{adapt}");
        // Settles within 2 % by 5 s (measured: 4.0 s, undershoot -0.022 m, max angle 0.11 rad).
        let tail = &xs[100..];
        assert!(
            tail.iter().all(|x| (x[0] - 1.0).abs() < 0.02),
            "{adapt}: not settled, x_end = {}",
            xs[299]
        );
        assert!((xs[299][0] - 1.0).abs() < 1e-3);
    }
}

#[test]
fn nonlinear_plant_zero_offset_under_0_2_n() {
    // mpc (LTI at upright, steady-state filter), ampc (both modes, LTV filter) and mpc with
    // the EKF, all with the input disturbance model, on the nonlinear cart-pendulum pushed by
    // a constant 0.2 N: zero steady-state position error, pole upright, |u| <= 1.5.
    let cases = [
        ("none", "kalman"),
        ("none", "ekf"),
        ("linearize", "ltv"),
        ("estimate", "ltv"),
    ];
    for (adapt, kind) in cases {
        let cp = CartPendulum::default();
        let plant = cp.clone();
        let mut s = ampc_settings(adapt);
        s.disturbance = Disturbance::Input;
        s.estimator.kind = Some(if kind == "kalman" {
            EstimatorKind::Kalman
        } else if kind == "ekf" {
            EstimatorKind::Ekf
        } else {
            EstimatorKind::Ltv
        });
        s.estimator.q_d = vec![1e-2];
        let mut c = Mpc::new(&signals(), &s, Some(Box::new(cp))).unwrap();
        let (xs, us, st) = run(&mut c, DVector::zeros(4), 1.0, 400, |x, u| {
            plant
                .step(x, &DVector::from_element(1, u + 0.2), PERIOD)
                .unwrap()
        });
        assert!(us.iter().all(|u| u.abs() <= 1.5));
        assert!(
            xs.iter().all(|x| x[2].abs() < 0.5),
            "{adapt}/{kind}: fell over"
        );
        assert!(
            st.iter().all(|s| *s == SolveStatus::Solved),
            "{adapt}/{kind}"
        );
        let end = &xs[399];
        assert!(
            (end[0] - 1.0).abs() < 1e-5 && end[2].abs() < 1e-5,
            "{adapt}/{kind}: {end}"
        );
    }
}

/// The cart-pendulum, its input Jacobian zero where `cart.q > cut`: from there the
/// linearisation (the upright pole, unstable, with no input) is not stabilisable and the
/// discrete Riccati equation has no stabilising solution.
struct NoInputBeyond {
    inner: CartPendulum,
    cut: f64,
}

impl Dynamics for NoInputBeyond {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        self.inner.f(x, u)
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        self.inner.step(x, u, dt)
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        let mut lin = self.inner.linearize(x, u, dt)?;
        if x[0] > self.cut {
            lin.b.fill(0.0);
        }
        Ok(lin)
    }
    fn state_names(&self) -> Vec<String> {
        self.inner.state_names()
    }
}

#[test]
fn a_model_without_a_riccati_solution_keeps_the_previous_terminal_weight() {
    // The premise: with B = 0 and the pole unstable the DARE has no solution.
    let lin = CartPendulum::default()
        .linearize(&DVector::zeros(4), &DVector::zeros(1), Some(PERIOD))
        .unwrap();
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.0, 1.0, 0.0]));
    let r = DMatrix::from_element(1, 1, 0.1);
    assert!(dare(&lin.a, &lin.b, &q, &r).is_ok());
    assert!(dare(&lin.a, &(&lin.b * 0.0), &q, &r).is_err());

    // Without a cut every model has a solution; with one, each step taken beyond it keeps the
    // weight (the model is re-linearised at every step; a skipped DARE needs a tolerance).
    // Every step still gives a finite command within the bound.
    for cut in [f64::INFINITY, 0.3] {
        let model = NoInputBeyond {
            inner: CartPendulum::default(),
            cut,
        };
        let plant = CartPendulum::default();
        let mut c = Mpc::new(
            &signals(),
            &ampc_settings("linearize"),
            Some(Box::new(model)),
        )
        .unwrap();
        let (xs, us, _) = run(&mut c, DVector::zeros(4), 1.0, 200, |x, u| {
            plant.step(x, &DVector::from_element(1, u), PERIOD).unwrap()
        });
        assert!(us.iter().all(|u| u.is_finite() && u.abs() <= 1.5));
        // The state each step saw: x0 = 0, then the states after the steps before it.
        let beyond = xs[..199].iter().filter(|x| x[0] > cut).count();
        let kept = c
            .report()
            .into_iter()
            .find(|(k, _)| k == "terminal_kept")
            .unwrap()
            .1;
        assert_eq!(kept, beyond as f64, "cut {cut}");
        assert_eq!(beyond > 0, cut < 1.0, "cut {cut}: the run never passed it");
    }
}
