//! `dynamics_report`: the JSON of `mpc-testbed dynamics`, its keys, its numbers against the model
//! functions, and clear errors for wrong vector lengths.

mod model_util;

use model_util::*;
use mpc_testbed::model::{dynamics_report, ModelError, RootJoint};
use serde_json::Value;

fn num(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn report_has_every_key_and_consistent_numbers() {
    let robot = robot("pendulum.urdf");
    let r = dynamics_report(&robot, RootJoint::Fixed, &[0.5], &[1.0], &[2.0]).unwrap();
    for key in [
        "coordinates",
        "mass_matrix",
        "bias",
        "damping",
        "forward_dynamics",
        "inverse_dynamics",
        "frames",
        "jacobians",
        "centroidal_momentum",
        "center_of_mass",
    ] {
        assert!(r.get(key).is_some(), "missing {key}");
    }
    assert_eq!(r["coordinates"]["q"][0], "pendulum.q");
    let j = 1.0 + 1e-5;
    let m = r["mass_matrix"][0][0].as_f64().unwrap();
    assert!((m - j).abs() < 1e-12);
    let h = num(&r["bias"])[0];
    assert!((h - 9.81 * 0.5f64.sin()).abs() < 1e-12);
    assert_eq!(num(&r["damping"]), [0.3]);
    let qdd = num(&r["forward_dynamics"])[0];
    assert!((qdd - (2.0 - 0.3 - h) / j).abs() < 1e-12);
    // inverse dynamics of that acceleration gives back tau minus the damping force
    assert!((num(&r["inverse_dynamics"])[0] - 1.7).abs() < 1e-12);
    let bob = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["name"] == "bob")
        .unwrap();
    let p = num(&bob["position"]);
    assert!((p[0] + 0.5f64.sin()).abs() < 1e-12 && (p[2] + 0.5f64.cos()).abs() < 1e-12);
    assert_eq!(r["jacobians"]["bob"].as_array().unwrap().len(), 6);
    assert_eq!(num(&r["center_of_mass"]).len(), 3);
}

#[test]
fn floating_report_documents_the_base_coordinates() {
    let robot = robot("planar_satellite.urdf");
    let q = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.3, -0.2];
    let r = dynamics_report(&robot, RootJoint::Floating, &q, &[0.0; 8], &[0.0; 8]).unwrap();
    assert_eq!(r["coordinates"]["v"][0], "base.vx");
    assert!(r["coordinates"]["base_velocity_frame"]
        .as_str()
        .unwrap()
        .contains("world"));
    assert_eq!(r["mass_matrix"].as_array().unwrap().len(), 8);
    let lin = num(&r["centroidal_momentum"]["linear"]);
    assert!(lin.iter().all(|x| x.abs() < 1e-15));
}

#[test]
fn wrong_lengths_give_clear_errors() {
    let robot = robot("planar_satellite.urdf");
    let err =
        dynamics_report(&robot, RootJoint::Planar, &[0.0; 4], &[0.0; 5], &[0.0; 5]).unwrap_err();
    match &err {
        ModelError::Dimension {
            what,
            expected,
            got,
        } => {
            assert_eq!((*expected, *got), (5, 4));
            assert!(what.contains("base.yaw"), "{what}");
        }
        e => panic!("unexpected {e}"),
    }
    assert!(err.to_string().contains("expected 5 entries, got 4"));
    assert!(dynamics_report(&robot, RootJoint::Planar, &[0.0; 5], &[0.0; 5], &[0.0; 3]).is_err());
    // nu efforts are accepted as well as nv generalized forces
    let a = dynamics_report(&robot, RootJoint::Planar, &[0.0; 5], &[0.0; 5], &[1.0, 2.0]).unwrap();
    let b = dynamics_report(
        &robot,
        RootJoint::Planar,
        &[0.0; 5],
        &[0.0; 5],
        &[0.0, 0.0, 0.0, 1.0, 2.0],
    )
    .unwrap();
    assert_eq!(a["forward_dynamics"], b["forward_dynamics"]);
    assert!(dynamics_report(&robot, RootJoint::Fixed, &[0.0; 2], &[0.0; 3], &[0.0; 2]).is_err());
}
