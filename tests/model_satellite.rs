//! Free-floating checks on the satellite arms (zero gravity): the model's own RK4 integration of
//! satellite_open_loop (tau1 = 2 sin(pi t), tau2 = cos(2 pi t) N m held over 10 ms, 4 s, from rest)
//! conserves linear and angular momentum; the generalized Jacobian predicts the tip's velocity;
//! the floating and planar roots agree; the spatial satellite conserves momentum in 3D.

mod model_util;

use model_util::*;
use mpc_testbed::model::*;
use nalgebra::{DVector, Vector3};

const PERIOD: f64 = 0.01;
const STEPS: usize = 400;

fn zero_g(model: Model) -> Model {
    model.with_gravity(Vector3::zeros())
}

fn torques(t: f64) -> [f64; 2] {
    [
        2.0 * (std::f64::consts::PI * t).sin(),
        (2.0 * std::f64::consts::PI * t).cos(),
    ]
}

struct Run {
    states: Vec<DVector<f64>>,
}

fn open_loop(rb: &RigidBodyModel, x0: DVector<f64>, extra_u: usize) -> Run {
    let mut x = x0;
    let mut states = vec![x.clone()];
    for k in 0..STEPS {
        let t = k as f64 * PERIOD;
        let [a, b] = torques(t);
        let mut u = vec![a, b];
        u.extend(std::iter::repeat_n(0.3 * (3.0 * t).sin(), extra_u));
        x = rb.try_step(x.as_slice(), &u, PERIOD).unwrap();
        states.push(x.clone());
    }
    Run { states }
}

fn momentum_drift(rb: &RigidBodyModel, run: &Run) -> (f64, f64) {
    let m = rb.model();
    let (p0, l0) = rb
        .try_momentum(
            &run.states[0].as_slice()[..m.nq],
            &run.states[0].as_slice()[m.nq..],
        )
        .unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for x in &run.states {
        let (p, l) = rb
            .try_momentum(&x.as_slice()[..m.nq], &x.as_slice()[m.nq..])
            .unwrap();
        worst = (worst.0.max((p - p0).norm()), worst.1.max((l - l0).norm()));
    }
    worst
}

fn satellite(root: RootJoint) -> RigidBodyModel {
    RigidBodyModel::new(zero_g(model("planar_satellite.urdf", root)))
        .with_step(StepSettings {
            integrator: Integrator::Rk4,
            substeps: 10,
        })
        .unwrap()
}

#[test]
fn rk4_open_loop_conserves_momentum_floating_and_planar() {
    for root in [RootJoint::Floating, RootJoint::Planar] {
        let rb = satellite(root);
        let m = rb.model();
        let x0 = DVector::from_iterator(
            m.nq + m.nv,
            m.neutral()
                .iter()
                .copied()
                .chain(std::iter::repeat_n(0.0, m.nv)),
        );
        let run = open_loop(&rb, x0, 0);
        let (dp, dl) = momentum_drift(&rb, &run);
        println!("{root:?}: max |P - P0| = {dp:e} kg m/s, max |L - L0| = {dl:e} kg m^2/s over 4 s");
        assert!(
            dp < 1e-9 && dl < 1e-9,
            "{root:?}: momentum drift {dp:e}, {dl:e}"
        );
        // the centre of mass stays put (zero initial momentum)
        let c0 = rb
            .try_center_of_mass(&run.states[0].as_slice()[..m.nq])
            .unwrap();
        let c1 = rb
            .try_center_of_mass(&run.states[STEPS].as_slice()[..m.nq])
            .unwrap();
        assert!(
            (c1 - c0).norm() < 1e-9,
            "{root:?}: centre of mass moved {:e}",
            (c1 - c0).norm()
        );
        // and the arm did move
        assert!(run.states[STEPS][m.nq - 2].abs() > 0.1);
    }
}

#[test]
fn generalized_jacobian_predicts_tip_velocity() {
    for root in [RootJoint::Floating, RootJoint::Planar] {
        let rb = satellite(root);
        let m = rb.model();
        let k = m.root.nv();
        let x0 = DVector::from_iterator(
            m.nq + m.nv,
            m.neutral()
                .iter()
                .copied()
                .chain(std::iter::repeat_n(0.0, m.nv)),
        );
        let run = open_loop(&rb, x0, 0);
        let mut worst = 0.0f64;
        for x in run.states.iter().step_by(10) {
            let (q, v) = x.as_slice().split_at(m.nq);
            let (w, lin) = rb.try_frame_velocity("tip", q, v).unwrap();
            let jstar = rb.try_generalized_jacobian("tip", q).unwrap();
            let pred = jstar * DVector::from_column_slice(&v[k..]);
            let err = (pred.fixed_rows::<3>(0) - w)
                .norm()
                .max((pred.fixed_rows::<3>(3) - lin).norm());
            worst = worst.max(err);
        }
        println!("{root:?}: max |J* qdot_m - tip twist| = {worst:e}");
        assert!(
            worst < 1e-8,
            "{root:?}: generalized Jacobian error {worst:e}"
        );
    }
}

#[test]
fn generalized_jacobian_rate_matches_finite_difference_in_time() {
    let rb = satellite(RootJoint::Floating);
    let m = rb.model();
    let mut rng = Lcg::new(21);
    let q = random_q(m, &mut rng);
    let v = rng.vector(m.nv, 1.0);
    let rate = rb
        .try_generalized_jacobian_rate("tip", q.as_slice(), v.as_slice())
        .unwrap();
    let mut qd = vec![0.0; m.nq];
    config_rate(m, q.as_slice(), v.as_slice(), &mut qd);
    let h = 1e-6;
    let qp: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
    let qm: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a - h * b).collect();
    let fd = (rb.try_generalized_jacobian("tip", &qp).unwrap()
        - rb.try_generalized_jacobian("tip", &qm).unwrap())
        / (2.0 * h);
    assert!((rate - fd).abs().max() < 1e-7);
}

#[test]
fn floating_and_planar_roots_agree_on_planar_motion() {
    let fl = satellite(RootJoint::Floating);
    let pl = satellite(RootJoint::Planar);
    let xf = DVector::from_iterator(
        17,
        fl.model()
            .neutral()
            .iter()
            .copied()
            .chain(std::iter::repeat_n(0.0, 8)),
    );
    let xp = DVector::zeros(10);
    let rf = open_loop(&fl, xf, 0);
    let rp = open_loop(&pl, xp, 0);
    let (a, b) = (&rf.states[STEPS], &rp.states[STEPS]);
    let yaw = 2.0 * a[6].atan2(a[3]);
    let dyaw = (yaw - b[2]).sin().atan2((yaw - b[2]).cos());
    let err = [
        (a[0] - b[0]),
        (a[1] - b[1]),
        dyaw,
        (a[7] - b[3]),
        (a[8] - b[4]),
    ]
    .iter()
    .fold(0.0f64, |m, e| m.max(e.abs()));
    println!("floating vs planar root after 4 s: max difference {err:e}");
    assert!(err < 1e-10, "floating and planar roots differ by {err:e}");
    assert!(
        a[2].abs() < 1e-12 && a[4].abs() < 1e-12 && a[5].abs() < 1e-12,
        "left the plane"
    );
}

#[test]
fn spatial_satellite_floating_conserves_momentum_and_energy_free() {
    // tumbling at up to 0.5 rad/s needs a finer substep: RK4 at 1 ms drifts 1.4e-8 kg m^2/s, at 0.5 ms 8.7e-10
    let rb = RigidBodyModel::new(zero_g(model("spatial_satellite.urdf", RootJoint::Floating)))
        .with_step(StepSettings {
            integrator: Integrator::Rk4,
            substeps: 30,
        })
        .unwrap();
    let m = rb.model();
    let mut rng = Lcg::new(22);
    // start tumbling with random rates: nonzero momentum that must stay constant
    let q0 = random_q(m, &mut rng);
    let v0 = rng.vector(m.nv, 0.5);
    let x0 = DVector::from_iterator(m.nq + m.nv, q0.iter().chain(v0.iter()).copied());
    let run = open_loop(&rb, x0, 1);
    let (dp, dl) = momentum_drift(&rb, &run);
    println!("spatial satellite, floating: max |P - P0| = {dp:e}, max |L - L0| = {dl:e}");
    assert!(dp < 1e-9 && dl < 1e-9, "momentum drift {dp:e}, {dl:e}");
    // quaternion stays unit
    let x = &run.states[STEPS];
    assert!((x.rows(3, 4).norm() - 1.0).abs() < 1e-14);
    // free (no torque) motion keeps the kinetic energy
    let free = RigidBodyModel::new(zero_g(model("spatial_satellite.urdf", RootJoint::Floating)))
        .with_step(StepSettings {
            integrator: Integrator::Rk4,
            substeps: 10,
        })
        .unwrap();
    let energy = |x: &DVector<f64>| {
        let (q, v) = x.as_slice().split_at(m.nq);
        let mm = free.try_mass_matrix(q).unwrap();
        let v = DVector::from_column_slice(v);
        0.5 * v.dot(&(mm * &v))
    };
    let mut x = run.states[0].clone();
    let e0 = energy(&x);
    for _ in 0..100 {
        x = free.try_step(x.as_slice(), &[0.0; 3], PERIOD).unwrap();
    }
    let e1 = energy(&x);
    assert!((e1 - e0).abs() < 1e-9 * e0.max(1.0), "energy {e0} -> {e1}");
}
