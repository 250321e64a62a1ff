//! The deliberate mismatch reaches the model (and only the side the world file names):
//! `[model.mismatch]` changes the controller's model and leaves the plant's robot as the URDF has
//! it; `[plant.mismatch]` the reverse. Paper 003's settings: base +30 % mass and inertia, links
//! -30 % (Table IX); the pendulum plant at m = 0.9, l = 1.1 (Table VIII).

mod model_util;

use model_util::*;
use mpc_controllers::model::{Dynamics, RigidBody};
use mpc_testbed::model::{Model, RigidBodyModel, RootJoint};
use mpc_testbed::robot::mismatch::{LinkMismatch, Mismatch};
use mpc_testbed::world::Scenario;
use nalgebra::DVector;
use std::io::Write;

fn base_mass(m: &Model) -> f64 {
    m.bodies[0].inertia.mass
}

fn body<'a>(m: &'a Model, link: &str) -> &'a mpc_testbed::model::Body {
    m.bodies.iter().find(|b| b.link == link).unwrap()
}

#[test]
fn base_mass_scale_reaches_the_model() {
    let urdf = robot("planar_satellite.urdf");
    let mut mm = Mismatch::default();
    mm.link.insert(
        "base".into(),
        LinkMismatch {
            mass: 1.3,
            inertia: 1.3,
            ..Default::default()
        },
    );
    mm.validate(&urdf).unwrap();
    let changed = mm.apply(&urdf);
    let nominal = Model::new(&urdf, RootJoint::Floating).unwrap();
    let model = Model::new(&changed, RootJoint::Floating).unwrap();
    assert!((base_mass(&model) - 1.3 * 12.9).abs() < 1e-12);
    assert!((model.bodies[0].inertia.i_com[(2, 2)] - 1.3 * 0.208).abs() < 1e-12);
    assert_eq!(base_mass(&nominal), 12.9);
    assert_eq!(
        body(&model, "link1").inertia,
        body(&nominal, "link1").inertia
    );
    // the description the plant is built from is untouched
    assert_eq!(
        urdf.links[urdf.link_index("base").unwrap()]
            .inertial
            .as_ref()
            .unwrap()
            .mass,
        12.9
    );
    // and the dynamics differ: the base block of M is the total mass
    let m = RigidBodyModel::new(model)
        .try_mass_matrix(nominal.neutral().as_slice())
        .unwrap();
    assert!((m[(0, 0)] - (1.3 * 12.9 + 4.5 + 1.5)).abs() < 1e-12);
}

#[test]
fn paper_003_table_ix_mismatch() {
    let urdf = robot("planar_satellite.urdf");
    let mm: Mismatch = toml::from_str(
        "[link.base]\nmass = 1.3\ninertia = 1.3\n[link.link1]\nmass = 0.7\ninertia = 0.7\n[link.link2]\nmass = 0.7\ninertia = 0.7\n",
    )
    .unwrap();
    mm.validate(&urdf).unwrap();
    let model = Model::new(&mm.apply(&urdf), RootJoint::Planar).unwrap();
    assert!((base_mass(&model) - 16.77).abs() < 1e-12);
    assert!((body(&model, "link1").inertia.mass - 3.15).abs() < 1e-12);
    assert!((body(&model, "link2").inertia.mass - 1.05).abs() < 1e-12);
    assert!((body(&model, "link2").inertia.i_com[(2, 2)] - 0.7 * 0.049).abs() < 1e-12);
    // centres of mass are not moved by mass scales
    assert_eq!(
        body(&model, "link1").inertia.com,
        nalgebra::Vector3::new(0.31, 0.0, 0.0)
    );
}

#[test]
fn pendulum_plant_mass_and_length_scale() {
    let urdf = robot("pendulum.urdf");
    let mm: Mismatch = toml::from_str("mass = 0.9\nlength = 1.1\n").unwrap();
    mm.validate(&urdf).unwrap();
    let rb = RigidBodyModel::new(Model::new(&mm.apply(&urdf), RootJoint::Fixed).unwrap());
    // (m l^2 + I) qdd = u - b v - m g l sin q with m = 0.9, l = 1.1
    let (m, l, i, b) = (0.9, 1.1, 1e-5, 0.3);
    let x = DVector::from_vec(vec![0.7, -0.4]);
    let xd = rb.f(&x, &DVector::from_vec(vec![1.5])).unwrap();
    let expect = (1.5 - b * x[1] - m * 9.81 * l * x[0].sin()) / (m * l * l + i);
    assert!((xd[1] - expect).abs() < 1e-10, "{} vs {expect}", xd[1]);
    // the bob frame moved out with the length scale
    let p = rb.frame_position("bob", &DVector::zeros(1)).unwrap();
    assert!((p.z + 1.1).abs() < 1e-12);
}

#[test]
fn damping_scale_and_com_shift() {
    let urdf = robot("pendulum.urdf");
    let mm: Mismatch =
        toml::from_str("[link.arm]\ndamping = 2.0\ncom_shift = [0.1, 0.0, 0.0]\n").unwrap();
    mm.validate(&urdf).unwrap();
    let model = Model::new(&mm.apply(&urdf), RootJoint::Fixed).unwrap();
    assert!((model.damping[0] - 0.6).abs() < 1e-15);
    assert!(
        (body(&model, "arm").inertia.com - nalgebra::Vector3::new(0.1, 0.0, -1.0)).norm() < 1e-15
    );
}

#[test]
fn bad_mismatch_tables_are_errors() {
    let urdf = robot("planar_satellite.urdf");
    let bad: Mismatch = toml::from_str("[link.nolink]\nmass = 1.1\n").unwrap();
    assert!(bad
        .validate(&urdf)
        .unwrap_err()
        .to_string()
        .contains("no link named 'nolink'"));
    let bad: Mismatch = toml::from_str("[link.base]\nmass = -1.0\n").unwrap();
    assert!(bad
        .validate(&urdf)
        .unwrap_err()
        .to_string()
        .contains("mass must be a factor in [1e-6, 1e6], got -1.0"));
    assert!(
        toml::from_str::<Mismatch>("[link.base]\nmas = 1.1\n").is_err(),
        "a typo in a link table is rejected"
    );
    assert!(
        toml::from_str::<Mismatch>("mas = 1.1\n").is_err(),
        "a typo in the global table is rejected"
    );
    let ok: Mismatch = toml::from_str("mass = 1.1\n[link.base]\ninertia = 2.0\n").unwrap();
    assert_eq!((ok.all.mass, ok.link["base"].inertia), (1.1, 2.0));
}

fn world(dir: &tempfile::TempDir, side: &str) -> std::path::PathBuf {
    let path = dir.path().join(format!("{side}.toml"));
    let urdf = asset("planar_satellite.urdf");
    let text = format!(
        "[robot]\nurdf = \"{}\"\nroot = \"floating\"\n\n[physics]\ngravity = [0.0, 0.0, 0.0]\ndt = 1e-3\n\n[sim]\nduration = 0.1\ncontrol_period = 0.01\n\n[{side}.mismatch.link.base]\nmass = 1.3\ninertia = 1.3\n\n[controller]\nkind = \"open_loop\"\n",
        urdf.display()
    );
    std::fs::File::create(&path)
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    path
}

#[test]
fn world_model_mismatch_changes_the_model_not_the_plant() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(&world(&dir, "model"), mpc_testbed::world::NO_OVERRIDES).unwrap();
    let model = Model::new(&s.model_robot, s.world.root()).unwrap();
    let plant = Model::new(&s.plant_robot, RootJoint::Floating).unwrap();
    assert!((base_mass(&model) - 1.3 * 12.9).abs() < 1e-12);
    assert_eq!(base_mass(&plant), 12.9);
    let mass =
        |r: &mpc_testbed::robot::RobotDescription| r.links[r.root].inertial.as_ref().unwrap().mass;
    assert_eq!(mass(&s.plant_robot), 12.9);
}

#[test]
fn world_plant_mismatch_changes_the_plant_not_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(&world(&dir, "plant"), mpc_testbed::world::NO_OVERRIDES).unwrap();
    let model = Model::new(&s.model_robot, RootJoint::Floating).unwrap();
    assert_eq!(base_mass(&model), 12.9);
    let mass =
        |r: &mpc_testbed::robot::RobotDescription| r.links[r.root].inertial.as_ref().unwrap().mass;
    assert!((mass(&s.plant_robot) - 1.3 * 12.9).abs() < 1e-12);
}
