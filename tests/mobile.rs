//! The differential-drive robot of paper 004 on the rapier ground: contact checks of the plant
//! driven through its wheel-velocity loops, and the stand-in reference file.

mod common;

use common::{at_most, col, load};
use mpc_controllers::model::Dynamics;
use mpc_controllers::models::{Unicycle, UnicycleMethod};
use mpc_testbed::sim::RunLog;
use mpc_testbed::world::ControllerKind;
use nalgebra::DVector;

const WORLD: &str = "mobile_nmpc_n10.toml";
const RADIUS: f64 = 0.05;

/// The robot under constant `(v, omega)` commands for `duration` s on ground friction `mu`.
fn open_loop(v: f64, omega: f64, mu: f64, duration: f64) -> RunLog {
    let d = format!("sim.duration={duration}");
    let f = format!("physics.ground.friction={mu}");
    let pv = format!("controller.open_loop.v={{ kind = \"constant\", value = {v} }}");
    let pw = format!("controller.open_loop.omega={{ kind = \"constant\", value = {omega} }}");
    let study = load(WORLD, &[d.as_str(), f.as_str(), pv.as_str(), pw.as_str()]);
    study.run(ControllerKind::OpenLoop).unwrap()
}

fn speed(log: &RunLog) -> Vec<f64> {
    let (vx, vy) = (col(log, "base.vx"), col(log, "base.vy"));
    vx.iter().zip(&vy).map(|(a, b)| a.hypot(*b)).collect()
}

/// Rolling speed of the wheels, `r (w_left + w_right) / 2`.
fn rolling(log: &RunLog) -> Vec<f64> {
    let (l, r) = (col(log, "left_wheel.v"), col(log, "right_wheel.v"));
    l.iter()
        .zip(&r)
        .map(|(a, b)| RADIUS * (a + b) / 2.0)
        .collect()
}

#[test]
fn at_rest_stays_at_rest() {
    let log = open_loop(0.0, 0.0, 0.8, 3.0);
    let (x, y, yaw) = (
        col(&log, "base.x"),
        col(&log, "base.y"),
        col(&log, "base.yaw"),
    );
    let drift = x
        .iter()
        .zip(&y)
        .map(|(a, b)| a.hypot(b + 1.0))
        .fold(0.0, f64::max);
    let turn = yaw
        .iter()
        .map(|t| (t - std::f64::consts::FRAC_PI_2).abs())
        .fold(0.0, f64::max);
    println!("at rest: drift {drift:.2e} m, turn {turn:.2e} rad");
    assert!(drift < 1e-3, "drift {drift}");
    assert!(turn < 1e-3, "turn {turn}");
}

/// On high friction the wheels roll: the chassis moves at `omega r` within 1 %, and at the
/// commanded speed once the wheel loops have settled.
#[test]
fn straight_on_high_friction_rolls_at_omega_r() {
    let log = open_loop(0.3, 0.0, 0.8, 4.0);
    let (s, r) = (speed(&log), rolling(&log));
    for k in 20..s.len() {
        let rel = (s[k] - r[k]).abs() / r[k];
        assert!(
            rel < 0.01,
            "t = {:.1}: speed {} vs omega r {} ({rel:.3})",
            log.records[k].t,
            s[k],
            r[k]
        );
    }
    let last = *s.last().unwrap();
    println!(
        "straight: speed {last:.4} m/s for 0.3 commanded, omega r {:.4}",
        r.last().unwrap()
    );
    assert!((last - 0.3).abs() < 0.003, "{last}");
    let heading = col(&log, "base.yaw");
    assert!((heading.last().unwrap() - std::f64::consts::FRAC_PI_2).abs() < 0.01);
}

/// On low friction the wheels spin up faster than the chassis can follow: the slip
/// `1 - |v| / (omega r)` shows in the log's wheel speeds and base velocity.
#[test]
fn low_friction_slip_shows_in_the_log() {
    let slip_at = |mu: f64| {
        let log = open_loop(0.5, 0.0, mu, 1.0);
        let (s, r) = (speed(&log), rolling(&log));
        let k = s.len() - 1;
        1.0 - s[k] / r[k]
    };
    let (low, high) = (slip_at(0.02), slip_at(0.8));
    println!("slip after 0.9 s: {low:.3} at mu = 0.02, {high:.4} at mu = 0.8");
    assert!(low > 0.5, "{low}");
    assert!(high.abs() < 0.02, "{high}");
}

/// The reference file is the unicycle driven by its own `v.u`, `omega.u` columns (RK4 at 1 ms
/// on the sinusoids the generator states), to within the interpolation of the inputs.
#[test]
fn reference_file_is_the_unicycle_driven_by_its_inputs() {
    let path = common::root().join("worlds/data/mobile/reference.csv");
    let cols: Vec<(Vec<f64>, Vec<f64>)> = ["base.x", "base.y", "base.yaw", "v.u", "omega.u"]
        .iter()
        .map(|c| mpc_testbed::world::read_csv_column(&path, c).unwrap())
        .collect();
    let t = &cols[0].0;
    assert!(
        *t.last().unwrap() >= 70.0 + 1.5,
        "the reference covers the run and a 15-step preview"
    );
    let pi2 = 2.0 * std::f64::consts::PI;
    let inputs = |t: f64| {
        DVector::from_vec(vec![
            0.375 - 0.125 * (pi2 * t / 35.0).cos(),
            0.6 * (pi2 * t / 35.0).sin(),
        ])
    };
    let m = Unicycle::new(UnicycleMethod::Rk4);
    let mut x: DVector<f64> = DVector::zeros(3);
    let mut worst: f64 = 0.0;
    let h = 1e-3;
    for (k, &tk) in t.iter().enumerate() {
        for i in 0..3 {
            worst = worst.max((x[i] - cols[i].1[k]).abs());
        }
        let u = inputs(tk);
        assert!((u[0] - cols[3].1[k]).abs() < 1e-9 && (u[1] - cols[4].1[k]).abs() < 1e-9);
        let next = t.get(k + 1).copied().unwrap_or(tk);
        let n = ((next - tk) / h).round() as usize;
        for j in 0..n {
            // The input held over each 1 ms step at its midpoint: second order, like RK4's
            // stage times up to O(h^2).
            x = m.step(&x, &inputs(tk + (j as f64 + 0.5) * h), h).unwrap();
        }
    }
    println!("reference file vs the model: {worst:.2e}");
    assert!(worst < 1e-5, "{worst}");
    let (xs, ys) = (&cols[0].1, &cols[1].1);
    let inside = xs
        .iter()
        .zip(ys)
        .all(|(x, y)| (-2.0..=10.0).contains(x) && (-2.0..=3.0).contains(y));
    assert!(inside, "the paper's plot range");
    let v = &cols[3].1;
    assert!(v.iter().all(|v| (0.25 - 1e-12..=0.5 + 1e-12).contains(v)));
    assert!(cols[4].1.iter().all(|w| w.abs() < 1.0));
}

/// Position error |p - p_r| over the log, and the heading error.
fn errors(log: &RunLog) -> (Vec<f64>, Vec<f64>) {
    let (x, y, yaw) = (col(log, "base.x"), col(log, "base.y"), col(log, "base.yaw"));
    let ref_col = |name: &str| {
        let i = log.reference.iter().position(|s| s == name).unwrap();
        log.records
            .iter()
            .map(|r| r.reference[i])
            .collect::<Vec<f64>>()
    };
    let (xr, yr, thr) = (ref_col("base.x"), ref_col("base.y"), ref_col("base.yaw"));
    let pos = (0..x.len())
        .map(|k| (x[k] - xr[k]).hypot(y[k] - yr[k]))
        .collect();
    let head = (0..x.len()).map(|k| (yaw[k] - thr[k]).abs()).collect();
    (pos, head)
}

/// Paper 004's claim for the nonlinear controller: from the offset start (1 m off, heading
/// pi/2 off) it converges to the reference and then tracks it closely.
#[test]
fn nmpc_converges_from_the_offset_start() {
    let study = load(WORLD, &[]);
    let (log, _) = common::run_ok(&study, ControllerKind::Nmpc);
    let (pos, head) = errors(&log);
    let settled = (0..pos.len())
        .find(|&k| pos[k..].iter().all(|e| *e < 0.05))
        .map(|k| log.records[k].t)
        .unwrap_or(f64::INFINITY);
    let after = &pos[100..];
    let mean = after.iter().sum::<f64>() / after.len() as f64;
    let max = after.iter().fold(0.0, |a: f64, b| a.max(*b));
    let head_max = head[100..].iter().fold(0.0, |a: f64, b| a.max(*b));
    at_most(
        "nmpc N=10: time to stay within 5 cm (s)",
        settled,
        8.9,
        15.0,
    );
    at_most(
        "nmpc N=10: mean position error after 10 s (m)",
        mean,
        5.5e-3,
        1.1e-2,
    );
    at_most(
        "nmpc N=10: max position error after 10 s (m)",
        max,
        2.9e-2,
        6e-2,
    );
    at_most(
        "nmpc N=10: max heading error after 10 s (rad)",
        head_max,
        3.1e-2,
        6e-2,
    );
}
