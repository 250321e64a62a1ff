//! The adaptive MPC's terminal weight when a new model has no DARE solution: the previous weight
//! is kept, the step still returns a command, and the report counts it (`terminal_kept`). The
//! model is the cart-pendulum whose input Jacobian is zeroed beyond a cart position, so from
//! there the linearisation (the upright pole, unstable, with no input) is not stabilisable and
//! the discrete Riccati equation has no stabilising solution.

use mpc_controllers::control::mpc::{Mpc, MpcSettings};
use mpc_controllers::model::{Dynamics, Linearization, ModelError};
use mpc_controllers::models::CartPendulum;
use mpc_controllers::solve::riccati::dare;
use mpc_controllers::{Controller, Observation, Preview, Signals};
use nalgebra::{DMatrix, DVector};

const PERIOD: f64 = 0.05;

/// The cart-pendulum, its input Jacobian zero where `cart.q > cut`.
struct NoInputBeyond {
    inner: CartPendulum,
    cut: f64,
}

impl Dynamics for NoInputBeyond {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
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

fn signals() -> Signals {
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

fn settings() -> MpcSettings {
    toml::from_str(
        r#"
        adapt = "linearize"
        np = 40
        track = ["cart.q", "pole.q"]
        q = [1, 1]
        r = [0.1]
        r_du = [1]
        terminal = "dare"
        [model]
        source = "linearize"
        "#,
    )
    .unwrap()
}

/// Runs 200 steps towards `cart.q = 1` on the true cart-pendulum; returns the report's
/// `terminal_kept` and the number of steps taken beyond `cut`.
fn run(cut: f64) -> (f64, usize) {
    let model = NoInputBeyond {
        inner: CartPendulum::default(),
        cut,
    };
    let plant = CartPendulum::default();
    let mut c = Mpc::new(&signals(), &settings(), Some(Box::new(model))).unwrap();
    let mut x = DVector::zeros(4);
    let obs = |x: &DVector<f64>| Observation {
        y: x.clone(),
        x: DVector::zeros(0),
    };
    c.reset(&obs(&x));
    let mut beyond = 0;
    for k in 0..200 {
        let preview = Preview {
            dt: PERIOD,
            values: vec![DVector::from_element(1, 1.0); c.preview_len()],
        };
        beyond += usize::from(x[0] > cut);
        let cmd = c.step(k as f64 * PERIOD, &obs(&x), &preview).unwrap();
        assert!(
            cmd.u[0].is_finite() && cmd.u[0].abs() <= 1.5,
            "step {k}: {}",
            cmd.u[0]
        );
        x = plant
            .step(&x, &DVector::from_element(1, cmd.u[0]), PERIOD)
            .unwrap();
    }
    let kept = c
        .report()
        .into_iter()
        .find(|(k, _)| k == "terminal_kept")
        .map(|(_, v)| v)
        .unwrap();
    (kept, beyond)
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

    // Without the cut every model has a solution; with it, each step beyond the cut keeps the
    // weight (the model is re-linearised at every step, and a skipped DARE needs a tolerance).
    let (kept, beyond) = run(f64::INFINITY);
    assert_eq!((kept, beyond), (0.0, 0));
    let (kept, beyond) = run(0.3);
    assert!(beyond > 0, "the run never passed the cut");
    assert_eq!(kept, beyond as f64);
}
