//! The Laguerre basis of the moves against the plain move parameterisation (the same problem
//! when `a = 0` and `N = Nc`) and against its own span (few terms).

use super::basis::laguerre_functions;
use super::tests::{run, signals, PERIOD};
use super::*;
use crate::models::cart_pendulum_linear;

const BASE: &str = r#"
np = 30
track = ["cart.q", "pole.q"]
q = [5.0, 1.0]
r = [0.1]
r_du = [1.0]
du_max = [0.3]
qp = { dense_solver = "active_set" }
"#;

fn mpc(extra: &str) -> Mpc {
    let text = format!(
        "{BASE}formulation = \"condensed\"\n{extra}\n{}",
        super::tests::PAPER_MODEL
    );
    let s: MpcSettings = toml::from_str(&text).expect("settings parse");
    Mpc::new(&signals(), &s, None).unwrap()
}

#[test]
fn pole_zero_with_nc_terms_equals_the_plain_moves() {
    let (ad, bd) = cart_pendulum_linear(PERIOD);
    let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * u;
    let x0 = DVector::from_vec(vec![0.0, 0.0, 0.05, 0.0]);
    for nc in [30, 8] {
        let nc_line = format!("nc = {nc}\n");
        let mut plain = mpc(&nc_line);
        let mut laguerre = mpc(&format!(
            "{nc_line}basis = {{ kind = \"laguerre\", pole = 0.0, terms = {nc} }}"
        ));
        assert_eq!(laguerre.core.move_variables(), plain.core.move_variables());
        let (_, u_plain, st) = run(&mut plain, x0.clone(), 1.0, 80, plant);
        let (_, u_lag, _) = run(&mut laguerre, x0.clone(), 1.0, 80, plant);
        // The bounds are active on the way (|u| <= 1.5 N, |du| <= 0.3 N).
        assert!(u_plain.iter().any(|u| u.abs() > 1.5 - 1e-9), "nc {nc}");
        assert!(st.iter().all(|s| *s == SolveStatus::Solved));
        for (k, (a, b)) in u_plain.iter().zip(&u_lag).enumerate() {
            assert!((a - b).abs() < 1e-9, "nc {nc}, step {k}: {a} vs {b}");
        }
    }
}

#[test]
fn few_terms_cut_the_qp_and_keep_the_moves_in_their_span() {
    let (ad, bd) = cart_pendulum_linear(PERIOD);
    let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * u;
    let (pole, terms) = (0.7, 4);
    let mut c = mpc(&format!(
        "basis = {{ kind = \"laguerre\", pole = {pole}, terms = {terms} }}"
    ));
    assert_eq!(c.core.move_variables(), terms);
    let dense = |c: &Mpc| c.core.last_dense_qp().map(|q| q.h.nrows());
    let (xs, _, st) = run(&mut c, DVector::zeros(4), 1.0, 120, plant);
    assert!(st.iter().all(|s| *s == SolveStatus::Solved));
    // The full condensed QP still has 30 moves; the solved one has 4 coefficients.
    assert_eq!(dense(&c), Some(30));
    assert!(
        (xs.last().unwrap()[0] - 1.0).abs() < 0.02,
        "{}",
        xs.last().unwrap()[0]
    );
    // The planned moves of the last solve are a combination of the 4 functions: their
    // least-squares fit on L leaves nothing.
    let obs = Observation {
        y: xs[100].clone(),
        x: DVector::zeros(0),
    };
    let pv = Preview {
        dt: PERIOD,
        values: vec![DVector::from_element(1, 1.0); c.preview_len()],
    };
    let u_prev = c.step(100.0 * PERIOD, &obs, &pv).unwrap().u[0];
    c.step(101.0 * PERIOD, &obs, &pv).unwrap();
    assert_eq!(c.plan.len(), 30);
    let mut du = DVector::zeros(30);
    let mut prev = u_prev;
    for j in 0..30 {
        du[j] = c.plan[j][0] - prev;
        prev = c.plan[j][0];
    }
    let l = laguerre_functions(pole, terms, 30).transpose();
    let eta = l.clone().svd(true, true).solve(&du, 1e-12).unwrap();
    assert!((&l * eta - &du).amax() < 1e-9 * (1.0 + du.amax()));
}

#[test]
fn a_basis_needs_the_condensed_formulation() {
    let text = format!(
        "{BASE}formulation = \"sparse\"\nbasis = {{ kind = \"laguerre\", pole = 0.5, terms = 3 }}\n{}",
        super::tests::PAPER_MODEL
    );
    let s: MpcSettings = toml::from_str(&text).unwrap();
    let e = Mpc::new(&signals(), &s, None).err().unwrap().to_string();
    assert!(e.contains("mpc.basis"), "{e}");
}
