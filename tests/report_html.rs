//! report.html's data against independent reads: the replayed link poses of the base and of the
//! tip frame equal the plant signals `base.x|y` and `tip.x|y` logged through the signal layout,
//! the reference path is the logged reference, the page is one document whose only `</script>`
//! tags close its four scripts, and a mesh is drawn as the box of its vertices.

use mpc_testbed::report::figure::Runs;
use mpc_testbed::report::{geometry, html};
use mpc_testbed::robot::{parse_urdf_str, LoadOptions};
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::path::Path;

#[test]
fn replay_poses_match_the_logged_signals() {
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/satellite_rendezvous.toml");
    let study = Study::load(&world, &["sim.duration=1"]).unwrap();
    let log = study.run(ControllerKind::InverseDynamics).unwrap();
    let runs = Runs {
        study: &study,
        runs: vec![("inverse_dynamics".into(), &log)],
    };
    let replay = html::replay(&runs);
    assert_eq!(replay.t.len(), log.records.len());
    assert!(replay.planar);
    let link = |n: &str| log.links.iter().position(|l| l == n).unwrap();
    let signal = |n: &str| log.signals.iter().position(|s| s == n).unwrap();
    let reference = |n: &str| log.reference.iter().position(|s| s == n).unwrap();
    assert_eq!(replay.tracked, link("tip"));
    let poses = &replay.runs[0].poses;
    for (k, r) in log.records.iter().enumerate() {
        for (owner, l) in [("base", link("base")), ("tip", link("tip"))] {
            for (axis, c) in ["x", "y"].iter().enumerate() {
                let logged = r.truth[signal(&format!("{owner}.{c}"))];
                // Poses are rounded to 1e-5 m in the page.
                assert!(
                    (poses[k][l][axis] - logged).abs() <= 6e-6,
                    "{owner}.{c} at step {k}: pose {} vs signal {logged}",
                    poses[k][l][axis]
                );
            }
        }
        let path = replay.reference_path[k];
        assert!((path[0] - r.reference[reference("tip.x")]).abs() <= 6e-6);
        assert!((path[1] - r.reference[reference("tip.y")]).abs() <= 6e-6);
    }
    let table = html::Table {
        header: vec!["k".into(), "v".into()],
        rows: vec![vec!["</script><b>".into(), "x".into()]],
    };
    let text = html::render(&html::page(&runs, &table));
    assert_eq!(
        text.matches("</script>").count(),
        4,
        "a script closed early"
    );
    assert!(text.starts_with("<!DOCTYPE html>") && text.trim_end().ends_with("</html>"));
    assert!(!text.contains("{{"), "a template placeholder left");
}

#[test]
fn a_mesh_is_drawn_as_the_box_of_its_vertices() {
    let dir = tempfile::tempdir().unwrap();
    // A tetrahedron spanning [-1, 2] x [0, 3] x [1, 5] before the scale.
    std::fs::write(
        dir.path().join("tet.obj"),
        "v -1 0 1\nv 2 0 1\nv 0 3 1\nv 0 0 5\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 1 3 4\n",
    )
    .unwrap();
    let urdf = r#"<robot name="m"><link name="a">
        <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
        <visual><origin xyz="0.5 0 0" rpy="0 0 0"/><geometry><mesh filename="tet.obj" scale="2 1 0.5"/></geometry></visual>
        </link></robot>"#;
    let robot = parse_urdf_str(urdf, &dir.path().join("m.urdf"), &LoadOptions::default()).unwrap();
    let parts = geometry::parts(&robot);
    let p = &parts[0].parts[0];
    assert_eq!(p.kind, "box");
    let expect_size = [3.0 * 2.0, 3.0, 4.0 * 0.5];
    let expect_centre = [0.5 + 0.5 * 2.0, 1.5, 3.0 * 0.5];
    for a in 0..3 {
        assert!(
            (p.size[a] - expect_size[a]).abs() < 1e-6,
            "size {:?}",
            p.size
        );
        assert!(
            (p.origin[a] - expect_centre[a]).abs() < 1e-6,
            "origin {:?}",
            p.origin
        );
    }
}
