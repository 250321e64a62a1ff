//! The analytical RNEA derivatives (and the mass matrix from the same pass) equal dual numbers
//! through the generic inverse dynamics (num-dual, [`model_util::rnea_partials_dual`]), to 1e-10, on random states of every asset robot and root joint,
//! with and without gravity, with non-unit quaternions, and on a branched test robot with
//! prismatic joints and rotated joint frames.

mod model_util;

use model_util::*;
use mpc_testbed::model::*;
use mpc_testbed::robot::parse_urdf_str;
use nalgebra::Vector3;
use std::path::Path;

/// A tree: two arms on the base (one with a prismatic joint), joint frames rotated, axes not
/// aligned with the frame axes, centres of mass off the joint axes.
const BRANCHED: &str = r#"<?xml version="1.0"?>
<robot name="branched">
  <link name="base"><inertial><origin xyz="0.05 -0.02 0.03"/><mass value="5"/>
    <inertia ixx="0.3" ixy="0.01" ixz="-0.02" iyy="0.25" iyz="0.03" izz="0.2"/></inertial></link>
  <joint name="a1" type="revolute"><parent link="base"/><child link="la1"/>
    <origin xyz="0.2 0.1 -0.05" rpy="0.3 -0.2 0.5"/><axis xyz="0.6 0 0.8"/>
    <limit effort="10" velocity="5" lower="-3" upper="3"/></joint>
  <link name="la1"><inertial><origin xyz="0.1 0.02 -0.01" rpy="0.1 0.2 0.3"/><mass value="1.2"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0.002" izz="0.025"/></inertial></link>
  <joint name="a2" type="prismatic"><parent link="la1"/><child link="la2"/>
    <origin xyz="0.3 0 0.02" rpy="-0.4 0.1 0.2"/><axis xyz="0 0.6 -0.8"/>
    <limit effort="10" velocity="5" lower="-1" upper="1"/></joint>
  <link name="la2"><inertial><origin xyz="0.05 -0.03 0.02"/><mass value="0.7"/>
    <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.012" iyz="0" izz="0.008"/></inertial></link>
  <joint name="a3" type="continuous"><parent link="la2"/><child link="la3"/>
    <origin xyz="0.1 0.05 0" rpy="0 0.7 0"/><axis xyz="0 0 1"/>
    <limit effort="10" velocity="5"/></joint>
  <link name="la3"><inertial><origin xyz="0.08 0 0.01"/><mass value="0.4"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.006"/></inertial></link>
  <joint name="b1" type="revolute"><parent link="base"/><child link="lb1"/>
    <origin xyz="-0.2 0.05 0.1" rpy="1.0 0 -0.3"/><axis xyz="0 1 0"/>
    <limit effort="10" velocity="5" lower="-3" upper="3"/></joint>
  <link name="lb1"><inertial><origin xyz="-0.1 0.01 0"/><mass value="0.9"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial></link>
  <joint name="b2" type="prismatic"><parent link="lb1"/><child link="lb2"/>
    <origin xyz="-0.15 0 0" rpy="0 0 0.4"/><axis xyz="1 0 0"/>
    <limit effort="10" velocity="5" lower="-1" upper="1"/></joint>
  <link name="lb2"><inertial><origin xyz="-0.02 0.03 0.01"/><mass value="0.3"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial></link>
</robot>"#;

fn models() -> Vec<(String, Model)> {
    let mut out = Vec::new();
    for (name, m) in all_models() {
        out.push((
            format!("{name}, no gravity"),
            m.clone().with_gravity(Vector3::zeros()),
        ));
        // a gravity with components in every direction
        out.push((
            format!("{name}, tilted gravity"),
            m.clone().with_gravity(Vector3::new(1.3, -2.1, -9.3)),
        ));
        out.push((name, m));
    }
    let robot = parse_urdf_str(BRANCHED, Path::new("branched.urdf"), &Default::default()).unwrap();
    for root in [RootJoint::Fixed, RootJoint::Floating, RootJoint::Planar] {
        let m = Model::new(&robot, root).unwrap();
        out.push((
            format!("branched ({root:?}, no gravity)"),
            m.clone().with_gravity(Vector3::zeros()),
        ));
        out.push((format!("branched ({root:?})"), m));
    }
    out
}

#[test]
fn analytical_rnea_derivatives_equal_the_dual_pass() {
    let mut rng = Lcg::new(71);
    let mut worst: f64 = 0.0;
    let mut count = 0;
    for (name, model) in models() {
        let nv = model.nv;
        for trial in 0..8 {
            let mut q = random_q(&model, &mut rng);
            if model.root == RootJoint::Floating && trial % 2 == 1 {
                // the rotation is that of the normalised quaternion
                for i in 3..7 {
                    q[i] *= 1.4;
                }
            }
            let v = rng.vector(nv, 2.5);
            let a = rng.vector(nv, 4.0);
            let got = rnea_derivatives(&model, q.as_slice(), v.as_slice(), a.as_slice()).unwrap();
            let want = rnea_partials_dual(&model, q.as_slice(), v.as_slice(), a.as_slice());
            let e_tau = (&got.tau - &want.tau)
                .abs()
                .zip_map(&want.tau, |d, t| d / (1.0 + t.abs()))
                .max();
            let e_q = rel_err(&got.dq, &want.dq);
            let e_v = rel_err(&got.dv, &want.dv);
            let e_m = rel_err(&got.mass, &want.mass);
            let e = e_tau.max(e_q).max(e_v).max(e_m);
            worst = worst.max(e);
            count += 1;
            assert!(
                e < 1e-10,
                "{name} trial {trial}: tau {e_tau:e}, dq {e_q:e}, dv {e_v:e}, M {e_m:e}\n\
                 dq analytical {}\ndq dual {}\ndv analytical {}\ndv dual {}",
                got.dq,
                want.dq,
                got.dv,
                want.dv
            );
        }
    }
    println!("{count} states, worst relative difference analytical vs dual: {worst:e}");
}

#[test]
fn analytical_rnea_derivatives_check_lengths() {
    let model = model("planar_satellite.urdf", RootJoint::Planar);
    let (nq, nv) = (model.nq, model.nv);
    assert!(matches!(
        rnea_derivatives(&model, &vec![0.0; nq + 1], &vec![0.0; nv], &vec![0.0; nv]),
        Err(ModelError::Dimension { .. })
    ));
    assert!(matches!(
        rnea_derivatives(&model, &vec![0.0; nq], &vec![0.0; nv - 1], &vec![0.0; nv]),
        Err(ModelError::Dimension { .. })
    ));
}
