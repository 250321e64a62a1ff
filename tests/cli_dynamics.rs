//! `mpc-testbed dynamics`: JSON a third party can compare with, against closed-form numbers.

use std::process::Command;

fn dynamics(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("dynamics")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn pendulum_dynamics_match_the_closed_form() {
    let (code, out, err) = dynamics(&[
        "assets/pendulum.urdf",
        "--root",
        "fixed",
        "--q",
        "0.5",
        "--v",
        "1.0",
        "--tau",
        "2.0",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (m, l, g, b, i) = (1.0, 1.0, 9.81, 0.3, 1e-5);
    let inertia = m * l * l + i;
    assert!((j["mass_matrix"][0][0].as_f64().unwrap() - inertia).abs() < 1e-12);
    assert!((j["bias"][0].as_f64().unwrap() - m * g * l * 0.5f64.sin()).abs() < 1e-12);
    assert!((j["damping"][0].as_f64().unwrap() - b).abs() < 1e-15);
    let qdd = (2.0 - b * 1.0 - m * g * l * 0.5f64.sin()) / inertia;
    assert!(
        (j["forward_dynamics"][0].as_f64().unwrap() - qdd).abs() < 1e-10,
        "{}",
        j["forward_dynamics"]
    );
    for key in [
        "coordinates",
        "inverse_dynamics",
        "frames",
        "jacobians",
        "centroidal_momentum",
        "center_of_mass",
    ] {
        assert!(j.get(key).is_some(), "no {key}");
    }
}

#[test]
fn world_mismatch_is_applied_and_bad_vectors_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("w.toml");
    let urdf = format!("{}/assets/pendulum.urdf", env!("CARGO_MANIFEST_DIR"));
    std::fs::write(&world, format!("[robot]\nurdf = \"{urdf}\"\nroot = \"fixed\"\n[physics]\ngravity = [0.0, 0.0, -9.8]\n[sim]\nduration = 1.0\ncontrol_period = 0.01\n[controller]\nkind = \"pid\"\n[model.mismatch.link.arm]\nmass = 2.0\n")).unwrap();
    let (code, out, err) =
        dynamics(&[&urdf, "--root", "fixed", "--world", world.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        (j["mass_matrix"][0][0].as_f64().unwrap() - (2.0 + 1e-5)).abs() < 1e-12,
        "mass scales m l^2, the inertia about the centre keeps its own scale"
    );
    let (code, _, err) = dynamics(&["assets/pendulum.urdf", "--root", "fixed", "--q", "0.5,1"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("expected 1 entries, got 2"), "{err}");
    for (flag, value) in [("--q", "nan"), ("--v", "inf"), ("--tau", "-inf")] {
        let (code, _, err) = dynamics(&["assets/pendulum.urdf", "--root", "fixed", flag, value]);
        assert_eq!(code, Some(2), "{flag} {value}: {err}");
        assert!(err.contains("not a finite number"), "{flag} {value}: {err}");
    }
    let (code, _, err) = dynamics(&["assets/missing.urdf", "--root", "fixed"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("missing.urdf"), "{err}");
}

#[test]
fn non_finite_state_from_the_library_is_an_error_not_a_hang() {
    use mpc_testbed::model::{report_for_model, Model};
    use mpc_testbed::robot::{load_urdf, RootJoint};
    let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/pendulum.urdf");
    let robot = load_urdf(&urdf, &Default::default()).unwrap();
    let model = Model::new(&robot, RootJoint::Fixed).unwrap();
    let err = report_for_model(&model, &[f64::NAN], &[0.0], &[0.0]).unwrap_err();
    assert!(err.to_string().contains("q: entry 0 is NaN"), "{err}");
}

#[test]
fn deeply_nested_urdf_is_refused_without_a_stack_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("deep.urdf");
    let depth = 100_000;
    let text = format!(
        "<robot name=\"r\"><link name=\"base\"/>{}{}</robot>",
        "<a>".repeat(depth),
        "</a>".repeat(depth)
    );
    std::fs::write(&path, text).unwrap();
    let (code, _, err) = dynamics(&[path.to_str().unwrap(), "--root", "fixed"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("deep.urdf") && err.contains("nested more than 64 deep"),
        "{err}"
    );
}
