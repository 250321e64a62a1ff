//! Robot files as ROS packages ship them: `package://` found through ROS_PACKAGE_PATH, the
//! `share/<pkg>` of install prefixes and the URDF's ancestor folders; `file://` and relative
//! paths; geometry needed only where it is used (the model never, the plant's colliders only with
//! a ground, the report's view with a fallback); massless dummy links as frames.

use mpc_testbed::model::{Model, RootJoint};
use mpc_testbed::plant::{Ground, InitialState, Plant, PlantConfig};
use mpc_testbed::report::geometry::parts;
use mpc_testbed::robot::package::PackagePaths;
use mpc_testbed::robot::{load_urdf, Geometry, LoadOptions};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::process::Command;

const STL: &str = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0.1\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n";

/// A one-joint arm whose link `arm` has a visual and a collision mesh at `uri`, a massless
/// `tool` frame and a massless `world` root.
fn arm_urdf(uri: &str) -> String {
    format!(
        r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="world"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="j" type="revolute"><parent link="world"/><child link="arm"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="1"/></joint>
  <link name="arm">
    <inertial><origin xyz="0 0 -0.5"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="{uri}"/></geometry></visual>
    <collision><origin xyz="0 0 -0.5"/><geometry><box size="0.1 0.1 1"/></geometry></collision>
    <collision><geometry><mesh filename="{uri}"/></geometry></collision>
  </link>
  <joint name="t" type="fixed"><parent link="arm"/><child link="tool"/><origin xyz="0 0 -1"/></joint>
  <link name="tool"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
</robot>
"#
    )
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

fn package_xml(name: &str) -> String {
    format!("<?xml version=\"1.0\"?>\n<package format=\"3\"><name>{name}</name><version>1.0.0</version></package>\n")
}

fn options(paths: PackagePaths) -> LoadOptions {
    LoadOptions {
        packages: Some(paths),
        ..Default::default()
    }
}

/// The file the visual mesh of link `arm` resolved to, or the unresolved message.
fn visual(file: &Path, paths: PackagePaths) -> Result<PathBuf, String> {
    let robot = load_urdf(file, &options(paths)).unwrap();
    let arm = &robot.links[robot.link_index("arm").unwrap()];
    match &arm.visuals[0].geometry {
        Geometry::Mesh { path, .. } => path.clone().map_err(|u| u.to_string()),
        g => panic!("{g:?}"),
    }
}

fn same(a: &Path, b: &Path) -> bool {
    a.canonicalize().unwrap() == b.canonicalize().unwrap()
}

#[test]
fn package_uris_resolve_as_ros_tools_resolve_them() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    // A workspace on ROS_PACKAGE_PATH: the package two levels down, its folder not named after it.
    let ws_mesh = t.join("ws/src/arm-checkout/meshes/arm.stl");
    write(
        &t.join("ws/src/arm-checkout/package.xml"),
        &package_xml("arm_pkg"),
    );
    write(&ws_mesh, STL);
    // An install prefix with share/arm_pkg.
    let share_mesh = t.join("install/share/arm_pkg/meshes/arm.stl");
    write(&share_mesh, STL);
    // The URDF inside a folder named after the package (no package.xml), outside both.
    let urdf = t.join("src/arm_pkg/urdf/arm.urdf");
    write(&urdf, &arm_urdf("package://arm_pkg/meshes/arm.stl"));
    let own_mesh = t.join("src/arm_pkg/meshes/arm.stl");
    write(&own_mesh, STL);

    let ros = PackagePaths {
        ros_package_path: vec![t.join("ws")],
        prefixes: vec![t.join("install")],
    };
    assert!(same(&visual(&urdf, ros).unwrap(), &ws_mesh));
    let prefix = PackagePaths {
        ros_package_path: vec![],
        prefixes: vec![t.join("nowhere"), t.join("install")],
    };
    assert!(same(&visual(&urdf, prefix).unwrap(), &share_mesh));
    assert!(same(
        &visual(&urdf, PackagePaths::default()).unwrap(),
        &own_mesh
    ));

    // An ancestor holding the package's package.xml, whatever its folder is called.
    let urdf2 = t.join("checkout/robots/urdf/arm.urdf");
    write(
        &t.join("checkout/robots/package.xml"),
        &package_xml("arm_pkg"),
    );
    write(&urdf2, &arm_urdf("package://arm_pkg/meshes/arm.stl"));
    write(&t.join("checkout/robots/meshes/arm.stl"), STL);
    assert!(visual(&urdf2, PackagePaths::default()).is_ok());

    // file:// (absolute) and a plain relative path.
    let abs = t.join("abs.urdf");
    write(&abs, &arm_urdf(&format!("file://{}", own_mesh.display())));
    assert!(same(
        &visual(&abs, PackagePaths::default()).unwrap(),
        &own_mesh
    ));
    let rel = t.join("src/arm_pkg/urdf/rel.urdf");
    write(&rel, &arm_urdf("../meshes/arm.stl"));
    assert!(same(
        &visual(&rel, PackagePaths::default()).unwrap(),
        &own_mesh
    ));
}

#[test]
fn a_missing_mesh_names_the_uri_and_every_place_searched() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let urdf = t.join("robot/urdf/arm.urdf");
    write(&urdf, &arm_urdf("package://ghost_pkg/meshes/arm.stl"));
    let paths = PackagePaths {
        ros_package_path: vec![t.join("ws")],
        prefixes: vec![t.join("opt")],
    };
    let message = visual(&urdf, paths.clone()).unwrap_err();
    for part in [
        "package://ghost_pkg/meshes/arm.stl",
        "ROS_PACKAGE_PATH entry",
        "opt/share/ghost_pkg",
        "ancestors of",
    ] {
        assert!(message.contains(part), "{message} lacks {part}");
    }

    // dynamics needs no geometry: the model builds, with the massless links as frames.
    let robot = load_urdf(&urdf, &options(paths)).unwrap();
    let model = Model::new(&robot, RootJoint::Fixed).unwrap();
    assert_eq!(model.nv, 1);
    assert_eq!((model.total_mass() - 1.0).abs() < 1e-12, true);
    let tool = model.frame_index("tool").unwrap();
    assert!(model.frames[tool].extra);

    // A plant without a ground builds no colliders, so needs no mesh; with one it is an error
    // naming the file, the link and the URI.
    let cfg = |ground| PlantConfig {
        root: RootJoint::Fixed,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        dt: 1e-3,
        solver_iterations: 4,
        solver: Default::default(),
        ground,
    };
    assert!(Plant::new(&robot, &cfg(None), &InitialState::zero(1)).is_ok());
    let ground = Some(Ground {
        height: -2.0,
        friction: 0.5,
    });
    let err = Plant::new(&robot, &cfg(ground), &InitialState::zero(1))
        .err()
        .expect("a collider needs its mesh")
        .to_string();
    for part in [
        "arm.urdf",
        "link 'arm'",
        "collision mesh 'package://ghost_pkg",
    ] {
        assert!(err.contains(part), "{err} lacks {part}");
    }

    // The report's view draws the link by its readable collision shape and says so.
    let view = parts(&robot);
    let arm = view.iter().find(|l| l.name == "arm").unwrap();
    assert_eq!(arm.parts.len(), 1, "the box collision stands in");
    assert_eq!(arm.parts[0].kind, "box");
    assert!(arm.unread.iter().any(|w| w.contains("arm.urdf")
        && w.contains("visual mesh 'package://ghost_pkg")
        && w.contains("collision shapes instead")));
}

/// ROS_PACKAGE_PATH read from the environment of a `run`: the ground makes the collision mesh
/// needed, and the package is only on that path.
#[test]
fn run_reads_ros_package_path_from_the_environment() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    write(&t.join("pkgs/arm_pkg/package.xml"), &package_xml("arm_pkg"));
    write(&t.join("pkgs/arm_pkg/meshes/arm.stl"), STL);
    write(
        &t.join("robot/arm.urdf"),
        &arm_urdf("package://arm_pkg/meshes/arm.stl"),
    );
    let world = t.join("robot/world.toml");
    write(
        &world,
        "[robot]\nurdf = \"arm.urdf\"\nroot = \"fixed\"\n[physics]\ndt = 0.001\n[physics.ground]\nheight = -2.0\n[sim]\nduration = 0.05\ncontrol_period = 0.01\n[controller]\nkind = \"pid\"\n[[controller.pid.loop]]\nmeasured = \"j.q\"\njoint = \"j\"\nkp = 1.0\n",
    );
    let run = |ros: Option<&Path>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"));
        c.arg("run").arg(&world).arg("--out").arg(t.join("out"));
        c.env_remove("ROS_PACKAGE_PATH")
            .env_remove("AMENT_PREFIX_PATH")
            .env_remove("CMAKE_PREFIX_PATH");
        if let Some(p) = ros {
            c.env("ROS_PACKAGE_PATH", p);
        }
        c.output().unwrap()
    };
    let out = run(None);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("package://arm_pkg/meshes/arm.stl")
            && err.contains("ROS_PACKAGE_PATH (unset)"),
        "{err}"
    );
    let out = run(Some(&t.join("pkgs")));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
