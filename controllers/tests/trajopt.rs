//! Trajectory optimisation (`trajopt`): the double integrator's minimum-energy rest-to-rest move
//! against its closed form for each method (order of the cost error in N), the same move with an
//! active input bound against the saturated closed form, and a damped pendulum swing with
//! terminal conditions on its tip where shooting and collocation agree.
//!
//! Run: `CARGO_TARGET_DIR=/work/target-plan cargo test --release -p mpc-controllers --test trajopt -- --nocapture`

use mpc_controllers::model::{Dynamics, Linearization, ModelError};
use mpc_controllers::plan::{plan, solve_outputs, Method, Plan, PlanProblem, Target};
use mpc_controllers::ControlError;
use nalgebra::{DMatrix, DVector};

// ----- models -------------------------------------------------------------------------------

/// x'' = u, state (p, v); exact zero-order-hold step.
struct DoubleIntegrator;

impl Dynamics for DoubleIntegrator {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(DVector::from_vec(vec![x[1], u[0]]))
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok(DVector::from_vec(vec![
            x[0] + x[1] * dt + 0.5 * u[0] * dt * dt,
            x[1] + u[0] * dt,
        ]))
    }
    fn linearize(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: Option<f64>,
    ) -> Result<Linearization, ModelError> {
        Ok({
            let (a, b, f0) = match dt {
                None => (
                    DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
                    DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
                    self.f(x, u)?,
                ),
                Some(h) => (
                    DMatrix::from_row_slice(2, 2, &[1.0, h, 0.0, 1.0]),
                    DMatrix::from_row_slice(2, 1, &[0.5 * h * h, h]),
                    self.step(x, u, h)?,
                ),
            };
            Linearization {
                a,
                b,
                c: DMatrix::identity(2, 2),
                d: DMatrix::zeros(2, 1),
                x0: x.clone(),
                u0: u.clone(),
                f0,
                y0: x.clone(),
            }
        })
    }
    fn state_names(&self) -> Vec<String> {
        vec!["p".into(), "v".into()]
    }
}

/// Damped pendulum of paper 003's check (m = 1 kg, l = 1 m, b = 0.3, g = 9.8), angle from hanging
/// down: m l² θ'' = u - b θ' - m g l sin θ. Outputs: the state and the tip (l sin θ, -l cos θ).
/// The discrete step is RK4 over `substeps` with its exact tangent.
struct Pendulum {
    substeps: usize,
}

const M: f64 = 1.0;
const L: f64 = 1.0;
const B: f64 = 0.3;
const G: f64 = 9.8;

impl Pendulum {
    fn jac(&self, x: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let ml2 = M * L * L;
        (
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -G / L * x[0].cos(), -B / ml2]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / ml2]),
        )
    }
    /// One RK4 step and its Jacobian [dx+/dx, dx+/du].
    fn rk4(&self, x: &DVector<f64>, u: &DVector<f64>, h: f64) -> (DVector<f64>, DMatrix<f64>) {
        let n = 2;
        // Tangent of (x) w.r.t. (x0, u): n x (n + 1).
        let sx = DMatrix::<f64>::identity(n, n + 1);
        let su = {
            let mut m = DMatrix::zeros(1, n + 1);
            m[(0, n)] = 1.0;
            m
        };
        let stage = |xs: &DVector<f64>, sxs: &DMatrix<f64>| {
            let (a, b) = self.jac(xs);
            (self.f(xs, u).unwrap(), &a * sxs + &b * &su)
        };
        let (k1, d1) = stage(x, &sx);
        let (k2, d2) = stage(&(x + &k1 * (h / 2.0)), &(&sx + &d1 * (h / 2.0)));
        let (k3, d3) = stage(&(x + &k2 * (h / 2.0)), &(&sx + &d2 * (h / 2.0)));
        let (k4, d4) = stage(&(x + &k3 * h), &(&sx + &d3 * h));
        let xn = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        let jn = &sx + (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (h / 6.0);
        (xn, jn)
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
        Ok({
            let ml2 = M * L * L;
            DVector::from_vec(vec![x[1], (u[0] - B * x[1] - M * G * L * x[0].sin()) / ml2])
        })
    }
    fn step(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
        dt: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok({
            let h = dt / self.substeps as f64;
            let mut x = x.clone();
            for _ in 0..self.substeps {
                x = self.rk4(&x, u, h).0;
            }
            x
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
                None => {
                    let (a, b) = self.jac(x);
                    (a, b, self.f(x, u)?)
                }
                Some(dt) => {
                    let h = dt / self.substeps as f64;
                    let mut xk = x.clone();
                    let mut j = DMatrix::<f64>::identity(2, 3);
                    for _ in 0..self.substeps {
                        let (xn, jn) = self.rk4(&xk, u, h);
                        // chain: d xn / d(x0, u) = jn_x * j + [0, jn_u]
                        let jx = jn.columns(0, 2).into_owned();
                        let mut jnew = &jx * &j;
                        for r in 0..2 {
                            jnew[(r, 2)] += jn[(r, 2)];
                        }
                        j = jnew;
                        xk = xn;
                    }
                    (
                        j.columns(0, 2).into_owned(),
                        j.columns(2, 1).into_owned(),
                        xk,
                    )
                }
            };
            let c = DMatrix::from_row_slice(
                4,
                2,
                &[1.0, 0.0, 0.0, 1.0, L * x[0].cos(), 0.0, L * x[0].sin(), 0.0],
            );
            Linearization {
                a,
                b,
                c,
                d: DMatrix::zeros(4, 1),
                x0: x.clone(),
                u0: u.clone(),
                f0,
                y0: self.output(x)?,
            }
        })
    }
    fn state_names(&self) -> Vec<String> {
        vec!["pole.q".into(), "pole.v".into()]
    }
    fn output_names(&self) -> Vec<String> {
        vec![
            "pole.q".into(),
            "pole.v".into(),
            "tip.x".into(),
            "tip.y".into(),
        ]
    }
    fn output(&self, x: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        Ok(DVector::from_vec(vec![
            x[0],
            x[1],
            L * x[0].sin(),
            -L * x[0].cos(),
        ]))
    }
}

// ----- helpers ------------------------------------------------------------------------------

fn v(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}

const METHODS: [Method; 3] = [
    Method::Shooting,
    Method::Trapezoidal,
    Method::HermiteSimpson,
];

fn rest_to_rest(method: Method, d: f64, t: f64, knots: usize, bound: f64) -> PlanProblem {
    let mut p = PlanProblem::new(method, t, knots, v(&[0.0, 0.0]), v(&[-bound]), v(&[bound]))
        .with_target("p", d, 0.0)
        .with_target("v", 0.0, 0.0);
    p.max_iterations = 50;
    p
}

/// Max |u| over the enforced points (knots, and midpoints for Hermite-Simpson).
fn max_abs_u(p: &Plan) -> f64 {
    p.u.iter()
        .chain(&p.u_mid)
        .map(|u| u.amax())
        .fold(0.0, f64::max)
}

/// Forward simulation of a plan's input law with RK4 at step `dt` (input sampled at the stage
/// times); returns the final state.
fn simulate(dy: &dyn Dynamics, plan: &Plan, x0: &DVector<f64>, dt: f64) -> DVector<f64> {
    let t_end = plan.duration();
    let n = (t_end / dt).round() as usize;
    let h = t_end / n as f64;
    let mut x = x0.clone();
    for k in 0..n {
        let t = k as f64 * h;
        // Inside each interval of the plan (ZOH: constant; the clamp keeps the sample inside).
        let eps = 1e-12;
        let u0 = plan.input_at(t + eps);
        let um = plan.input_at(t + h / 2.0);
        let u1 = plan.input_at(t + h - eps);
        let k1 = dy.f(&x, &u0).unwrap();
        let k2 = dy.f(&(&x + &k1 * (h / 2.0)), &um).unwrap();
        let k3 = dy.f(&(&x + &k2 * (h / 2.0)), &um).unwrap();
        let k4 = dy.f(&(&x + &k3 * h), &u1).unwrap();
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

// ----- double integrator ----------------------------------------------------------------------

#[test]
fn double_integrator_matches_closed_form_for_each_method() {
    let (d, t) = (1.0, 2.0);
    let exact = 12.0 * d * d / (t * t * t);
    let u_exact = |s: f64| 6.0 * d / (t * t) * (1.0 - 2.0 * s / t);
    for method in METHODS {
        let mut errs = Vec::new();
        for knots in [6, 11, 21, 41] {
            let p = plan(
                &DoubleIntegrator,
                &rest_to_rest(method, d, t, knots, f64::INFINITY),
            )
            .unwrap();
            assert!(p.converged(), "{method} N={knots}: {}", p.status);
            assert!(p.constraint_violation <= 1e-8, "{}", p.constraint_violation);
            let xn = &p.x[knots - 1];
            assert!((xn[0] - d).abs() <= 1e-8 && xn[1].abs() <= 1e-8, "{xn}");
            let err = (p.objective - exact).abs() / exact;
            // Input at the knots (shooting: interval midpoints, where ZOH best matches), interior
            // knots and the two end knots apart (trapezoidal collocation is O(h²) inside and
            // less accurate at the half-weight end knots).
            let h = t / (knots - 1) as f64;
            let du_at = |k: usize| {
                let s = if method == Method::Shooting {
                    (k as f64 + 0.5) * h
                } else {
                    k as f64 * h
                };
                (p.u[k][0] - u_exact(s)).abs()
            };
            let last = if method == Method::Shooting {
                knots - 2
            } else {
                knots - 1
            };
            let du_in = (1..last).map(du_at).fold(0.0, f64::max);
            let du_end = du_at(0).max(du_at(last));
            println!(
                "{method:>15} N={knots:>2}: J={:.10} (exact {exact:.10}, rel err {err:.2e}), max |u-u*| interior {du_in:.2e} ends {du_end:.2e}, {} it, {:?}",
                p.objective, p.iterations, p.solve_time
            );
            match method {
                // Simpson is exact for a cubic position and a quadratic integrand.
                Method::HermiteSimpson => {
                    assert!(err < 1e-8, "HS N={knots}: {err}");
                    assert!(du_in.max(du_end) < 1e-6, "HS N={knots}");
                }
                _ => {
                    assert!(du_in < 5.0 * h * h + 1e-6, "{method}: {du_in}");
                    assert!(du_end < 0.5 * h.sqrt(), "{method}: {du_end}");
                }
            }
            errs.push(err);
        }
        if method != Method::HermiteSimpson {
            // Second order in h: halving h divides the cost error by about 4.
            for w in errs.windows(2).skip(1) {
                let ratio = w[0] / w[1];
                assert!(
                    (3.0..5.5).contains(&ratio),
                    "{method}: ratio {ratio} ({errs:?})"
                );
            }
            assert!(errs[3] < 3e-3, "{method}: {errs:?}");
        }
    }
}

/// The bound-constrained minimum-energy move: `u(t) = clamp(α (T/2 - t), -U, U)` (odd about
/// T/2, so v(T) = 0), α from p(T) = ∫ (T - t) u dt = d.
fn saturated_closed_form(d: f64, t: f64, bound: f64) -> (f64, impl Fn(f64) -> f64) {
    let n = 200_000;
    let quad = |alpha: f64, g: &dyn Fn(f64, f64) -> f64| -> f64 {
        let h = t / n as f64;
        (0..n)
            .map(|i| {
                let s = (i as f64 + 0.5) * h;
                g(s, (alpha * (t / 2.0 - s)).clamp(-bound, bound)) * h
            })
            .sum()
    };
    let (mut lo, mut hi) = (0.0, 1e4);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if quad(mid, &|s, u| (t - s) * u) < d {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let alpha = 0.5 * (lo + hi);
    let cost = quad(alpha, &|_, u| u * u);
    (cost, move |s: f64| {
        (alpha * (t / 2.0 - s)).clamp(-bound, bound)
    })
}

#[test]
fn bounds_hold_exactly_and_cost_more() {
    let (d, t) = (1.0, 2.0);
    let peak = 6.0 * d / (t * t); // 1.5
    let bound = 1.2; // bang-bang reaches 1.2 m: the move is feasible but saturates
    let unconstrained = 12.0 * d * d / (t * t * t);
    let (exact, u_star) = saturated_closed_form(d, t, bound);
    assert!(exact > unconstrained);
    println!(
        "saturated closed form: J = {exact:.6} (unconstrained {unconstrained:.6}), peak {peak}"
    );
    for method in METHODS {
        let knots = 41;
        let p = plan(&DoubleIntegrator, &rest_to_rest(method, d, t, knots, bound)).unwrap();
        assert!(p.converged(), "{method}: {}", p.status);
        assert!(p.constraint_violation <= 1e-8);
        let umax = max_abs_u(&p);
        assert!(umax <= bound, "{method}: max |u| {umax} > {bound}");
        // The bound is active over the saturated arcs (the solver snaps an iterate within
        // 1e-9 of a bound onto it).
        assert_eq!(umax, bound, "{method}");
        assert!(
            p.objective > unconstrained * 1.01,
            "{method}: {}",
            p.objective
        );
        let h = t / (knots - 1) as f64;
        let du = (0..knots - 1)
            .map(|k| {
                let s = if method == Method::Shooting {
                    (k as f64 + 0.5) * h
                } else {
                    k as f64 * h
                };
                (p.u[k][0] - u_star(s)).abs()
            })
            .fold(0.0, f64::max);
        let err = (p.objective - exact).abs() / exact;
        println!(
            "{method:>15}: J = {:.6} (rel err {err:.2e}), max |u| = {umax}, max |u-u*| {du:.2e}, {} it",
            p.objective, p.iterations
        );
        assert!(err < 5e-3, "{method}: {err}");
        assert!(du < 0.05, "{method}: {du}");
    }
}

// ----- nonlinear: pendulum swing ---------------------------------------------------------------

#[test]
fn pendulum_swing_shooting_and_collocation_agree() {
    // From hanging at rest to 2 rad (tip at (0.909, 0.416)) in 3 s, at rest, |u| <= 6 N m: the
    // static torque at 2 rad is 8.9 N m, so the swing must pump and arrive on the bound.
    let dy = Pendulum { substeps: 10 };
    let (th, tol) = (2.0f64, 0.01);
    let x0 = v(&[0.0, 0.0]);
    let mk = |method: Method, knots: usize| {
        let mut p = PlanProblem::new(method, 3.0, knots, x0.clone(), v(&[-6.0]), v(&[6.0]))
            .with_target("tip.x", th.sin(), tol)
            .with_target("tip.y", -th.cos(), tol)
            .with_target("pole.v", 0.0, tol);
        p.max_iterations = 200;
        p
    };
    let knots = 41;
    let mut plans = Vec::new();
    for method in METHODS {
        let p = plan(&dy, &mk(method, knots)).unwrap();
        assert!(p.converged(), "{method}: {}", p.status);
        assert!(p.constraint_violation <= 1e-8, "{method}");
        assert!(max_abs_u(&p) <= 6.0);
        let y = &p.y[knots - 1];
        for (i, target) in [(2, th.sin()), (3, -th.cos()), (1, 0.0)] {
            assert!(
                (y[i] - target).abs() <= tol + 1e-8,
                "{method}: y[{i}] = {}",
                y[i]
            );
        }
        // Independent check: the input law simulated forward at a fine RK4 step.
        let xe = simulate(&dy, &p, &x0, 1e-3);
        let ye = dy.output(&xe).unwrap();
        let miss = ((ye[2] - th.sin()).powi(2) + (ye[3] + th.cos()).powi(2)).sqrt();
        let off = ((ye[2] - y[2]).powi(2) + (ye[3] - y[3]).powi(2)).sqrt();
        println!(
            "{method:>15}: J = {:.5}, {} it, {:?}, tip ({:.4}, {:.4}), v {:.4}; forward sim (RK4 1 ms): tip {off:.2e} m from the plan's, {miss:.2e} m from the target, v {:.3e}",
            p.objective, p.iterations, p.solve_time, y[2], y[3], y[1], ye[1]
        );
        assert!(
            off < 0.015,
            "{method}: forward simulation ends {off} m from the plan"
        );
        plans.push(p);
    }
    let (sh, tr, hs) = (&plans[0], &plans[1], &plans[2]);
    for other in [tr, hs] {
        let rel = (other.objective - sh.objective).abs() / sh.objective;
        // Input profiles: compare on a fine grid away from the ZOH jumps (interval midpoints).
        let h = 3.0 / (knots - 1) as f64;
        let du = (0..knots - 1)
            .map(|k| {
                let s = (k as f64 + 0.5) * h;
                (sh.input_at(s)[0] - other.input_at(s)[0]).abs()
            })
            .fold(0.0, f64::max);
        let dtip = (sh.y[knots - 1].rows(2, 2) - other.y[knots - 1].rows(2, 2)).amax();
        println!(
            "shooting vs {}: objective {:.2} %, max |du| at interval midpoints {du:.3} N m, tip {dtip:.2e} m",
            other.method,
            100.0 * rel
        );
        assert!(rel < 0.03, "{}: {rel}", other.method);
        assert!(du < 0.6, "{}: {du}", other.method);
        assert!(dtip <= 2.0 * tol, "{}", other.method);
    }
}

// ----- validation and helpers -------------------------------------------------------------------

#[test]
fn validation_errors_name_the_field() {
    let base = rest_to_rest(Method::Trapezoidal, 1.0, 1.0, 11, 2.0);
    let check = |p: PlanProblem, field: &str| match plan(&DoubleIntegrator, &p) {
        Err(ControlError::Config(m)) => assert!(m.contains(field), "{m}"),
        other => panic!("{field}: {other:?}"),
    };
    check(
        PlanProblem {
            knots: 1,
            ..base.clone()
        },
        "plan.knots",
    );
    check(
        PlanProblem {
            duration: 0.0,
            ..base.clone()
        },
        "plan.duration",
    );
    check(
        PlanProblem {
            duration: f64::NAN,
            ..base.clone()
        },
        "plan.duration",
    );
    check(
        PlanProblem {
            x0: v(&[f64::NAN, 0.0]),
            ..base.clone()
        },
        "plan.x0",
    );
    check(
        PlanProblem {
            u_min: v(&[3.0]),
            ..base.clone()
        },
        "plan.u_min",
    );
    check(
        PlanProblem {
            max_iterations: 0,
            ..base.clone()
        },
        "plan.max_iterations",
    );
    check(
        PlanProblem {
            tolerance: 0.0,
            ..base.clone()
        },
        "plan.tolerance",
    );
    check(
        PlanProblem {
            shooting_substeps: 0,
            ..base.clone()
        },
        "plan.shooting_substeps",
    );
    let mut bad = base.clone();
    bad.terminal.push(Target::new("tip.z", 0.0, 0.01));
    check(bad, "tip.z");
    let mut bad = base.clone();
    bad.terminal[0].tolerance = -1.0;
    check(bad, "plan.terminal[0].tolerance");
    assert!(matches!(
        plan(
            &DoubleIntegrator,
            &PlanProblem {
                x0: v(&[0.0]),
                ..base.clone()
            }
        ),
        Err(ControlError::Dimension(_))
    ));
    assert_eq!(
        "hermite_simpson".parse::<Method>().unwrap(),
        Method::HermiteSimpson
    );
    assert!("euler".parse::<Method>().is_err());
}

#[test]
fn non_convergence_is_reported_not_an_error() {
    let mut p = rest_to_rest(Method::Trapezoidal, 1.0, 1.0, 11, f64::INFINITY);
    p.max_iterations = 1;
    // One SQP step solves this linear problem, but convergence is only seen at the next QP.
    let out = plan(&DoubleIntegrator, &p).unwrap();
    assert!(!out.converged(), "{}", out.status);
    assert!(
        out.status.to_string().contains("iteration limit"),
        "{}",
        out.status
    );
    // An infeasible terminal condition under the bound: reported in the status.
    let p = rest_to_rest(Method::Trapezoidal, 10.0, 1.0, 11, 1.0);
    let out = plan(&DoubleIntegrator, &p).unwrap();
    assert!(!out.converged());
    println!("infeasible: {}", out.status);
}

#[test]
fn input_law_per_method() {
    for method in METHODS {
        let p = plan(
            &DoubleIntegrator,
            &rest_to_rest(method, 1.0, 2.0, 5, f64::INFINITY),
        )
        .unwrap();
        let h = 0.5;
        for k in 0..4 {
            let t = k as f64 * h;
            assert!((p.input_at(t)[0] - p.u[k][0]).abs() < 1e-12);
            let mid = p.input_at(t + h / 2.0)[0];
            let expect = match method {
                Method::Shooting => p.u[k][0],
                Method::Trapezoidal => 0.5 * (p.u[k][0] + p.u[k + 1][0]),
                Method::HermiteSimpson => p.u_mid[k][0],
            };
            assert!((mid - expect).abs() < 1e-12, "{method}");
        }
        assert_eq!(p.u.len(), 5);
        assert_eq!(p.t.len(), 5);
        assert_eq!(p.y.len(), 5);
    }
}

#[test]
fn solve_outputs_finds_a_pendulum_angle() {
    let dy = Pendulum { substeps: 1 };
    let x = solve_outputs(
        &dy,
        &v(&[0.5, 0.0]),
        &["pole.q"],
        &[("tip.x", 0.8)],
        1e-12,
        50,
    )
    .unwrap();
    assert!((x[0] - 0.8f64.asin()).abs() < 1e-10, "{x}");
    assert!(solve_outputs(
        &dy,
        &v(&[0.5, 0.0]),
        &["pole.q"],
        &[("tip.x", 1.5)],
        1e-9,
        50
    )
    .is_err());
}
