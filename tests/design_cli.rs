//! `mpc-testbed design`: the printed law against the Camacho-Bordons example derived by hand,
//! and against the closed loop of the same controller run in a world (the law's difference
//! equation simulated here on the plant gives the run's inputs).
//!
//! Hand derivation (the full one, with every intermediate number, is in
//! controllers/tests/classic_gpc.rs): `(1 - 0.8 z^-1) y(t) = (0.4 + 0.6 z^-1) u(t-1) + e / Delta`,
//! `N1 = 1`, `N2 = Nu = 3`, `lambda = 0.8`. Dividing 1 by `A Delta = 1 - 1.8 z^-1 + 0.8 z^-2`:
//! `F_1 = 1.8 - 0.8 z^-1`, `F_2 = 2.44 - 1.44 z^-1`, `F_3 = 2.952 - 1.952 z^-1`,
//! `E_j B` gives the step response `0.4, 1.32, 2.056` and the past-move terms `0.6, 1.08, 1.464`.
//! `G = [[0.4, 0, 0], [1.32, 0.4, 0], [2.056, 1.32, 0.4]]`; the first row of
//! `(G'G + 0.8 I)^-1` is `[0.3334779, -0.3856840, -0.0735532]` (cofactors over the determinant
//! 6.94354944), so `K = row G' = [0.1333911, 0.2859172, 0.1471063]`,
//! `S = sum k_j F_j = 1.3720 - 0.8056 z^-1`, `R = 1 + (sum k_j gamma_j) z^-1 = 1 + 0.6042 z^-1`,
//! `t_j = k_j`.

mod common;

use common::{at_most, col, effort, load, run_ok};
use mpc_testbed::world::ControllerKind;
use std::process::Command;

fn design(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("design")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn law(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = design(args);
    assert_eq!(code, Some(0), "{err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

fn list(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("no {key} in {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "{a:?} vs {b:?}");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

const CB: [&str; 14] = [
    "gpc", "--a", "1,-0.8", "--b", "0.4,0.6", "--delay", "1", "--n1", "1", "--n2", "3", "--nu",
    "3", "--lambda",
];

#[test]
fn design_gpc_matches_the_hand_derivation() {
    let mut args = CB.to_vec();
    args.extend(["0.8", "--json"]);
    let v = law(&args);
    let hand_k = [0.1333911, 0.2859172, 0.1471063];
    assert!(max_diff(&list(&v, "gain"), &hand_k) < 1e-4, "{v}");
    assert!(max_diff(&list(&v, "t"), &hand_k) < 1e-4, "{v}");
    assert!(max_diff(&list(&v, "s"), &[1.3720, -0.8056]) < 1e-4, "{v}");
    assert!(max_diff(&list(&v, "r"), &[1.0, 0.6042]) < 1e-4, "{v}");
    // The text form prints the same numbers.
    args.pop();
    let (_, text, _) = design(&args);
    assert!(
        text.contains("0.13339114") && text.contains("0.60418888"),
        "{text}"
    );
}

/// `R du(t) = -S y(t) + sum_j t_j w(t+j)` on the Camacho-Bordons plant with the world's output
/// disturbance (0.2 from t = 40) and unit step at t = 5; returns the inputs.
fn simulate_law(v: &serde_json::Value, n: usize) -> Vec<f64> {
    let (r, s, t) = (list(v, "r"), list(v, "s"), list(v, "t"));
    let w = |k: usize| if k >= 5 { 1.0 } else { 0.0 };
    let (mut x, mut y, mut u, mut du) = (0.0, vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let past = |v: &[f64], k: usize, m: usize| if k >= m { v[k - m] } else { 0.0 };
    for k in 0..n {
        y[k] = x + if k >= 40 { 0.2 } else { 0.0 };
        let mut d: f64 = (1..=t.len()).map(|j| t[j - 1] * w(k + j)).sum();
        d -= (0..s.len()).map(|m| s[m] * past(&y, k, m)).sum::<f64>();
        d -= (1..r.len()).map(|m| r[m] * past(&du, k, m)).sum::<f64>();
        du[k] = d;
        u[k] = d + past(&u, k, 1);
        x = 0.8 * x + 0.4 * u[k] + 0.6 * past(&u, k, 1);
    }
    u
}

#[test]
fn the_designed_laws_are_the_controllers_in_closed_loop() {
    let study = load("gpc_camacho_bordons.toml", &[]);
    let mut args = CB.to_vec();
    args.extend(["0.8", "--json"]);
    let (gpc, _) = run_ok(&study, ControllerKind::Gpc);
    let u = simulate_law(&law(&args), gpc.records.len());
    at_most(
        "gpc run vs designed law",
        max_diff(&effort(&gpc, "u"), &u),
        4.4e-16,
        1e-9,
    );

    // DMC on the world's identified step response (40 samples and its settling length).
    let text = std::fs::read_to_string(common::world_path(
        "data/classic/camacho_bordons_model.toml",
    ))
    .unwrap();
    let file: toml::Value = toml::from_str(&text).unwrap();
    let g: Vec<String> = file["step_response"]["g"][0][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_float().unwrap().to_string())
        .collect();
    let g = g.join(",");
    let n = file["step_response"]["settling"]
        .as_integer()
        .unwrap()
        .to_string();
    let dmc_args = [
        "dmc",
        "--step",
        &g,
        "--settling",
        &n,
        "--n2",
        "3",
        "--nu",
        "3",
        "--lambda",
        "0.8",
        "--json",
    ];
    let dmc_law = law(&dmc_args);
    let (dmc, _) = run_ok(&study, ControllerKind::Dmc);
    let u = simulate_law(&dmc_law, dmc.records.len());
    at_most(
        "dmc run vs designed law",
        max_diff(&effort(&dmc, "u"), &u),
        1e-14,
        1e-9,
    );
    // Its gain row is GPC's on the same finite impulse response.
    let mut fir = dmc_args.to_vec();
    fir[0] = "gpc";
    at_most(
        "dmc gain vs gpc(FIR) gain",
        max_diff(&list(&dmc_law, "gain"), &list(&law(&fir), "gain")),
        1e-15,
        1e-12,
    );
    assert!(col(&dmc, "y.y").iter().all(|v| v.is_finite()));
}

#[test]
fn bad_design_input_exits_2_naming_the_flag() {
    let cases: [(&[&str], &[&str]); 4] = [
        (
            &[
                "gpc", "--a", "2,-0.8", "--b", "0.4", "--n2", "3", "--nu", "1",
            ],
            &["--a", "monic"],
        ),
        (
            &[
                "gpc", "--a", "1,-0.8", "--b", "0.4", "--n2", "3", "--nu", "5",
            ],
            &["--nu", "exceeds N2"],
        ),
        (
            &[
                "gpc", "--a", "1,-0.8", "--b", "0.4", "--delay", "0", "--n2", "3", "--nu", "1",
            ],
            &["--delay", ">= 1"],
        ),
        (
            &["dmc", "--step", "1,2,4,8", "--n2", "3", "--nu", "1"],
            &["--settling", "not settled"],
        ),
    ];
    for (args, expect) in cases {
        let (code, _, err) = design(args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        for e in expect {
            assert!(err.contains(e), "{args:?}: '{e}' not in {err}");
        }
    }
}
