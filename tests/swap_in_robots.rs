//! Robots swapped in with a world file only (assets/ros/: ROS-style packages with package://
//! meshes and massless dummy links): each world's task is met by pid, lqr, mpc, nmpc and
//! inverse_dynamics; the UR5-like arm's tool frame agrees with the UR5's published DH table; the
//! `dynamics` command's forward dynamics agrees with the CRBA solve on each robot.

mod model_util;

use model_util::Lcg;
use mpc_controllers::model::RigidBody;
use mpc_testbed::model::{Model, RigidBodyModel, RootJoint};
use mpc_testbed::report::summarize;
use mpc_testbed::robot::load_urdf;
use mpc_testbed::sim::RunStatus;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use nalgebra::{DMatrix, DVector, Matrix4, Vector3};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The swap-in worlds and their robot files.
const ROBOTS: [(&str, &str); 3] = [
    ("ur5_joint_step", "ur5_description/urdf/ur5.urdf"),
    ("rrbot_joint_step", "rrbot_description/urdf/rrbot.urdf"),
    ("leg_joint_step", "leg_description/urdf/leg.urdf"),
];

fn urdf(rel: &str) -> PathBuf {
    root().join("assets/ros").join(rel)
}

/// Joint-space controllers end within 10 % of every joint step (linear models linearised once
/// at the start keep an offset where gravity changes with the pose); the computed-torque
/// controller follows the world's tip circle to within 2 mm on average.
#[test]
fn every_swap_in_world_is_met_by_each_controller() {
    for (world, _) in ROBOTS {
        let file = root().join("worlds").join(format!("{world}.toml"));
        let study = Study::load(&file, mpc_testbed::world::NO_OVERRIDES)
            .unwrap_or_else(|e| panic!("{world}: {e}"));
        for kind in [
            ControllerKind::Pid,
            ControllerKind::Lqr,
            ControllerKind::Mpc,
            ControllerKind::Nmpc,
            ControllerKind::InverseDynamics,
        ] {
            let log = study
                .run(kind)
                .unwrap_or_else(|e| panic!("{world} ({kind}): {e}"));
            assert_eq!(log.status, RunStatus::Ok, "{world} ({kind})");
            let s = summarize(&study, &log);
            if kind == ControllerKind::InverseDynamics {
                let (frame, e) = s.tracking_error.positions.iter().next().expect("a tip");
                println!("{world:<18} {kind:<17} {frame} mean {:.2e} m", e.mean_norm);
                assert!(e.mean_norm < 2e-3, "{world}: {frame} {e:?}");
                assert!(e.max_norm < 1e-2, "{world}: {frame} {e:?}");
                continue;
            }
            assert!(!s.step_response.is_empty(), "{world}: no step");
            for (name, step) in &s.step_response {
                let size = step_size(&study, name);
                println!(
                    "{world:<18} {kind:<17} {name:<22} final error {:.2e} of a {size} step",
                    step.steady_state_error
                );
                assert!(
                    step.steady_state_error < 0.1 * size,
                    "{world} ({kind}): {name} ends {} off a {size} step",
                    step.steady_state_error
                );
            }
        }
    }
}

/// Size of the step reference `name` of the world.
fn step_size(study: &Study, name: &str) -> f64 {
    let text = study.scenario().text();
    let doc: toml::Table = toml::from_str(text).unwrap();
    let (signal, quantity) = name.rsplit_once('.').unwrap();
    let r = &doc["reference"][signal][quantity];
    (r["after"].as_float().unwrap() - r["before"].as_float().unwrap()).abs()
}

/// The UR5's standard DH parameters (Universal Robots' published table).
const UR5_D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
const UR5_A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
const UR5_ALPHA: [f64; 6] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];

fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// tool0 of the URDF is the DH flange frame seen from the `base` frame (base_link turned by pi
/// about z), at any joint angles: the URDF's chain of offsets and the DH table are two ways to
/// the same point.
#[test]
fn ur5_tool_frame_matches_the_dh_table() {
    let robot = load_urdf(&urdf("ur5_description/urdf/ur5.urdf"), &Default::default()).unwrap();
    let model = RigidBodyModel::new(Model::new(&robot, RootJoint::Fixed).unwrap());
    let mut rng = Lcg::new(7);
    for _ in 0..20 {
        let q = rng.vector(6, 3.0);
        let mut t = Matrix4::<f64>::identity();
        for k in 0..6 {
            t *= dh(q[k], UR5_D[k], UR5_A[k], UR5_ALPHA[k]);
        }
        let p_base = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        let p = Vector3::new(-p_base.x, -p_base.y, p_base.z);
        let got = model.frame_position("tool0", &q).unwrap();
        assert!((got - p).norm() < 1e-5, "q {q:?}: {got:?} vs DH {p:?}");
    }
}

/// `mpc-testbed dynamics` on each robot: its forward dynamics (ABA) equals the solve of the
/// mass matrix (CRBA) with the bias and the damping, `M qdd = tau - h - b v`.
#[test]
fn dynamics_command_aba_equals_the_crba_solve() {
    let mut rng = Lcg::new(3);
    for (_, rel) in ROBOTS {
        let file = urdf(rel);
        let robot = load_urdf(&file, &Default::default()).unwrap();
        let n = robot.moving_joints().len();
        let list = |v: &DVector<f64>| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        let (q, v, tau) = (rng.vector(n, 1.0), rng.vector(n, 1.0), rng.vector(n, 5.0));
        let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
            .arg("dynamics")
            .arg(&file)
            .args(["--root", "fixed", "--q", &list(&q), "--v", &list(&v)])
            .args(["--tau", &list(&tau)])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{rel}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let vec = |key: &str| {
            DVector::from_iterator(
                n,
                j[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap()),
            )
        };
        let m = DMatrix::from_fn(n, n, |r, c| j["mass_matrix"][r][c].as_f64().unwrap());
        let rhs = &tau - vec("bias") - vec("damping").component_mul(&v);
        let solved = m.cholesky().expect("M positive definite").solve(&rhs);
        let aba = vec("forward_dynamics");
        let err = (&aba - &solved).amax() / (1.0 + solved.amax());
        assert!(err < 1e-9, "{rel}: ABA {aba} vs CRBA solve {solved}");
    }
}
