//! Regression tests of two gaps a new user met: linear MPC and adaptive MPC track the model's
//! task-space outputs (`[model] outputs`) through the linearised output map, as nmpc does; and a
//! floating-root robot linearised with no `model.x0` starts from the identity quaternion (it
//! panicked on the all-zero default), while a zero quaternion given in the world is exit 2
//! naming the key.

use mpc_testbed::report::summarize;
use mpc_testbed::sim::RunStatus;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::path::Path;
use std::process::Command;

fn rrbot_world() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/rrbot_joint_step.toml")
}

/// The RRBot world's camera_link circle (3 cm radius) tracked in task space by mpc and ampc with
/// the same weights as nmpc: each follows it to within 15 % of the radius on average (an output
/// map taken without its constant term would miss by the frame's whole position, 0.6 m), and
/// ampc, whose output map and dynamics are linearised again each step, closer than mpc's single
/// linearisation.
#[test]
fn mpc_and_ampc_track_task_space_outputs() {
    let tracked = "[\"camera_link.x\", \"camera_link.z\"]";
    let mut mean = Vec::new();
    for kind in ["nmpc", "mpc", "ampc"] {
        let mut set = vec![
            format!("model.outputs={tracked}"),
            format!("controller.{kind}.np=10"),
            format!("controller.{kind}.nc=3"),
            format!("controller.{kind}.track={tracked}"),
            format!("controller.{kind}.q=[1e4]"),
            format!("controller.{kind}.r=[0.0]"),
            format!("controller.{kind}.r_du=[1e-4]"),
        ];
        if kind != "nmpc" {
            set.push(format!("controller.{kind}.terminal=\"stage\""));
            set.push(format!(
                "controller.{kind}.model={{ source = \"linearize\", x0 = [3.141592653589793, 0.6, 0.0, 0.0] }}"
            ));
        }
        if kind == "ampc" {
            set.push("controller.ampc.adapt=\"linearize\"".into());
        }
        let study = Study::load(&rrbot_world(), &set).unwrap_or_else(|e| panic!("{kind}: {e}"));
        let k = match kind {
            "nmpc" => ControllerKind::Nmpc,
            "mpc" => ControllerKind::Mpc,
            _ => ControllerKind::Ampc,
        };
        let log = study.run(k).unwrap_or_else(|e| panic!("{kind}: {e}"));
        assert_eq!(log.status, RunStatus::Ok, "{kind}");
        let s = summarize(&study, &log);
        let e = &s.tracking_error.positions["camera_link_position"];
        println!(
            "{kind:<5} camera_link mean {:.2e} m, max {:.2e} m",
            e.mean_norm, e.max_norm
        );
        assert!(e.mean_norm < 0.15 * 0.03, "{kind}: {e:?}");
        mean.push(e.mean_norm);
    }
    assert!(mean[2] < mean[1], "ampc {} vs mpc {}", mean[2], mean[1]);
}

fn run(world: &str, controller: &str) -> (Option<i32>, String) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("float.toml");
    std::fs::write(&file, world).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("run")
        .arg(&file)
        .args(["--controller", controller, "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn floating_world(x0: &str) -> String {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/spatial_satellite.urdf");
    format!(
        "[robot]\nurdf = \"{}\"\nroot = \"floating\"\n[physics]\ngravity = [0.0, 0.0, 0.0]\n\
         [sim]\nduration = 0.2\ncontrol_period = 0.01\n[controller]\nkind = \"mpc\"\n\
         [reference.joint1.q]\nkind = \"constant\"\nvalue = 0.1\n\
         [controller.mpc]\nnp = 5\ntrack = [\"joint1.q\"]\nmodel = {{ source = \"linearize\"{x0} }}\n\
         [controller.ampc]\nadapt = \"linearize\"\nnp = 5\ntrack = [\"joint1.q\"]\n\
         model = {{ source = \"linearize\"{x0} }}\n",
        urdf.display()
    )
}

#[test]
fn floating_root_linearises_at_the_identity_quaternion_by_default() {
    for controller in ["mpc", "ampc"] {
        let (code, err) = run(&floating_world(""), controller);
        assert_eq!(code, Some(0), "{controller}: {err}");
    }
    let zeros = format!(", x0 = [{}]", vec!["0.0"; 7 + 3 + 9].join(", "));
    let (code, err) = run(&floating_world(&zeros), "mpc");
    assert_eq!(code, Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("controller.mpc") && err.contains("model.x0"),
        "{err}"
    );
    assert!(err.contains("zero quaternion"), "{err}");
}
