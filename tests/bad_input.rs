//! A table of bad URDF and world files: each must exit with code 2 and a message that names the
//! file and the problem, and none may panic.

use std::path::Path;
use std::process::Command;

const GOOD_LINK: &str = r#"<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;

fn urdf(body: &str) -> String {
    format!("<?xml version=\"1.0\"?>\n<robot name=\"bad\">\n{body}\n</robot>\n")
}

fn link(name: &str) -> String {
    format!("<link name=\"{name}\">{GOOD_LINK}</link>")
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
    format!("<joint name=\"{name}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{child}\"/>{extra}</joint>")
}

/// A world around `bad.urdf` with a few extra lines.
fn world(extra_robot: &str, rest: &str) -> String {
    format!(
        "[robot]\nurdf = \"bad.urdf\"\nroot = \"fixed\"\n{extra_robot}\n[physics]\ndt = 0.001\n\n[sim]\nduration = 0.05\ncontrol_period = 0.01\n\n[controller]\nkind = \"pid\"\n\n[[controller.pid.loop]]\nmeasured = \"j.q\"\njoint = \"j\"\nkp = 1.0\n{rest}"
    )
}

/// A linear world (the Camacho-Bordons plant) with a controller table.
fn lin(rest: &str) -> String {
    format!(
        "[physics]\ndt = 1.0\n\n[sim]\nduration = 5.0\ncontrol_period = 1.0\n\n[plant]\nkind = \"linear\"\n\n[plant.linear]\ninputs = [\"u\"]\noutputs = [\"y\"]\n\n[[plant.linear.tf]]\noutput = \"y\"\ninput = \"u\"\nb = [0.4, 0.6]\na = [1.0, -0.8]\n\n[reference.y.y]\nkind = \"constant\"\nvalue = 1.0\n\n[controller]\nkind = \"gpc\"\n\n{rest}"
    )
}

const GPC_MODEL: &str = "model = { tf = [[{ b = [0.4, 0.6], a = [1.0, -0.8], delay = 1 }]] }";

fn gpc(extra: &str) -> String {
    lin(&format!("[controller.gpc]\n{extra}\n{GPC_MODEL}\n"))
}

fn good_urdf() -> String {
    urdf(&format!(
        "<link name=\"base\"/>{}{}",
        joint(
            "j",
            "revolute",
            "base",
            "arm",
            r#"<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="1"/>"#
        ),
        link("arm")
    ))
}

struct Case {
    name: &'static str,
    urdf: String,
    world: String,
    args: Vec<&'static str>,
    expect: Vec<&'static str>,
}

fn case(name: &'static str, urdf: String, world: String, expect: &[&'static str]) -> Case {
    Case {
        name,
        urdf,
        world,
        args: vec![],
        expect: expect.to_vec(),
    }
}

fn urdf_case(name: &'static str, body: String, expect: &[&'static str]) -> Case {
    let mut e = vec!["bad.urdf"];
    e.extend(expect);
    case(name, urdf(&body), world("", ""), &e)
}

fn world_case(name: &'static str, world: String, expect: &[&'static str]) -> Case {
    let mut e = vec!["world.toml"];
    e.extend(expect);
    case(name, good_urdf(), world, &e)
}

fn cases() -> Vec<Case> {
    let rev = r#"<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="1"/>"#;
    let inertia = |m: &str, ixx: &str, iyy: &str, izz: &str| {
        format!(
            r#"<inertial><mass value="{m}"/><inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>"#
        )
    };
    let arm_with = |inertial: String| {
        format!(
            "<link name=\"base\"/>{}<link name=\"arm\">{inertial}</link>",
            joint("j", "revolute", "base", "arm", rev)
        )
    };
    vec![
        urdf_case("no root: two links parent each other", format!("{}{}{}{}", link("a"), link("b"), joint("j", "revolute", "a", "b", rev), joint("k", "revolute", "b", "a", rev)), &["no root link"]),
        urdf_case("several roots", format!("{}{}{}", link("a"), link("b"), link("c")) + &joint("j", "revolute", "a", "b", rev), &["several root links", "c"]),
        urdf_case("cycle below the root", format!("<link name=\"base\"/>{}{}{}{}{}", link("a"), link("b"), joint("j", "revolute", "base", "a", rev), joint("k", "revolute", "a", "b", rev), joint("l", "revolute", "b", "a", rev)), &["joint 'l'", "already the child"]),
        urdf_case("joint names a missing link", format!("<link name=\"base\"/>{}", joint("j", "revolute", "base", "ghost", rev)), &["joint 'j'", "child link 'ghost' does not exist"]),
        urdf_case("zero mass on a moving link", arm_with(inertia("0", "0.1", "0.1", "0.1")), &["link 'arm'", "mass must be positive"]),
        urdf_case("negative mass", arm_with(inertia("-2", "0.1", "0.1", "0.1")), &["link 'arm'", "mass must be positive"]),
        urdf_case("inertia not positive definite", arm_with(inertia("1", "0.1", "-0.1", "0.1")), &["link 'arm'", "not positive definite"]),
        urdf_case("inertia breaks the triangle inequality", arm_with(inertia("1", "0.1", "0.1", "0.5")), &["link 'arm'", "triangle inequality"]),
        urdf_case("zero joint axis", format!("<link name=\"base\"/>{}{}", joint("j", "revolute", "base", "arm", r#"<axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="5" velocity="1"/>"#), link("arm")), &["joint 'j'", "axis is zero"]),
        urdf_case("lower limit above upper", format!("<link name=\"base\"/>{}{}", joint("j", "revolute", "base", "arm", r#"<axis xyz="0 1 0"/><limit lower="1" upper="-1" effort="5" velocity="1"/>"#), link("arm")), &["joint 'j'", "greater than upper"]),
        urdf_case("NaN in an origin", format!("<link name=\"base\"/>{}{}", joint("j", "revolute", "base", "arm", r#"<origin xyz="0 NaN 0"/><axis xyz="0 1 0"/><limit effort="5" velocity="1"/>"#), link("arm")), &["joint 'j'", "finite"]),
        urdf_case("infinite mass", arm_with(inertia("inf", "0.1", "0.1", "0.1")), &["link 'arm'", "finite"]),
        case("missing collision mesh on a plant with a ground", urdf(&format!("<link name=\"base\"/>{}<link name=\"arm\">{GOOD_LINK}<collision><geometry><mesh filename=\"package://bad/meshes/arm.stl\"/></geometry></collision></link>", joint("j", "revolute", "base", "arm", rev))), world("", "[physics.ground]\nheight = -1.0\n"), &["bad.urdf", "link 'arm'", "collision mesh 'package://bad/meshes/arm.stl' not found", "ROS_PACKAGE_PATH", "ancestors of", "[physics.ground]"]),
        case("wheel without collision geometry on a plant with a ground", urdf(&format!("<link name=\"base\">{GOOD_LINK}</link>{}<link name=\"arm\">{GOOD_LINK}</link>", joint("j", "continuous", "base", "arm", r#"<axis xyz="0 1 0"/><limit effort="5" velocity="1"/>"#))), world("", "[physics.ground]\nheight = 0.0\nfriction = 0.8\n").replace("root = \"fixed\"", "root = \"floating\""), &["bad.urdf", "link 'arm'", "continuous joint 'j'", "no <collision>", "[physics.ground]"]),
        world_case("negative ground friction", world("", "[physics.ground]\nheight = 0.0\nfriction = -0.1\n"), &["physics.ground.friction", "must not be negative"]),
        world_case("motor on an unknown joint", world("", "[plant.motor.k]\nvoltage = 24.0\nresistance = 0.5\ntorque_constant = 0.07\nratio = 12.0\n"), &["plant.motor.k", "no actuated joint 'k'"]),
        world_case("motor with zero resistance", world("", "[plant.motor.j]\nvoltage = 24.0\nresistance = 0.0\ntorque_constant = 0.07\nratio = 12.0\n"), &["plant.motor.j.resistance", "positive"]),
        world_case("cascade loop feeding an earlier loop", world("", "[[controller.pid.loop]]\nmeasured = \"j.v\"\ninner = [0]\nkp = 1.0\n"), &["pid loop 1", "inner loop 0", "later loop"]),
        urdf_case("mimic joint", format!("<link name=\"base\"/>{}{}{}{}", joint("j", "revolute", "base", "arm", rev), link("arm"), joint("k", "revolute", "arm", "finger", &format!("{rev}<mimic joint=\"j\" multiplier=\"2\"/>")), link("finger")), &["joint 'k'", "<mimic joint=\"j\">", "not supported", "cannot couple"]),
        urdf_case("massless link moved by a joint", arm_with(inertia("0", "0", "0", "0")), &["link 'arm'", "zero mass and inertia but moves", "joint 'j'"]),
        urdf_case("moving link without inertial", format!("<link name=\"base\"/>{}<link name=\"arm\"/>", joint("j", "revolute", "base", "arm", rev)), &["link 'arm'", "has no <inertial>"]),
        urdf_case("malformed XML", "<link name=\"base\">".into(), &["not a valid URDF"]),
        urdf_case("spherical joint", format!("<link name=\"base\"/>{}{}", joint("j", "spherical", "base", "arm", ""), link("arm")), &["joint 'j'", "spherical"]),
        urdf_case("duplicate link name", format!("<link name=\"base\"/>{}{}", link("base"), link("arm")), &["link 'base'", "used twice"]),
        urdf_case("negative damping", format!("<link name=\"base\"/>{}{}", joint("j", "revolute", "base", "arm", r#"<axis xyz="0 1 0"/><limit effort="5" velocity="1"/><dynamics damping="-1"/>"#), link("arm")), &["joint 'j'", "must not be negative"]),
        urdf_case("non-positive box size", format!("<link name=\"base\"/>{}<link name=\"arm\">{GOOD_LINK}<collision><geometry><box size=\"0.1 0 0.1\"/></geometry></collision></link>", joint("j", "revolute", "base", "arm", rev)), &["link 'arm'", "box size must be positive"]),
        world_case("unknown key", world("", "").replace("duration = 0.05", "duration = 0.05\nlength = 3"), &[":10:", "sim", "unknown field `length`"]),
        world_case("wrong type", world("", "").replace("duration = 0.05", "duration = \"ten\""), &[":9:", "sim.duration", "invalid type"]),
        world_case("missing required key", world("", "").replace("control_period = 0.01\n", ""), &["sim", "missing field `control_period`"]),
        world_case("period not a whole number of steps", world("", "").replace("control_period = 0.01", "control_period = 0.0105"), &[":10:", "sim.control_period", "whole number of physics steps"]),
        world_case("negative physics dt", world("", "").replace("dt = 0.001", "dt = -0.001"), &[":6:", "physics.dt", "positive"]),
        world_case("initial state of an unknown joint", world("[robot.initial.q]\nelbow = 0.3\n", ""), &["robot.initial.q.elbow", "no moving joint 'elbow'"]),
        world_case("unknown controller kind", world("", "").replace("kind = \"pid\"", "kind = \"magic\""), &["controller.kind", "unknown controller 'magic'"]),
        world_case("controller without its table", world("", "").replace("kind = \"pid\"", "kind = \"open_loop\""), &["controller.open_loop", "no [controller.open_loop] table"]),
        world_case("URDF file missing", world("", "").replace("bad.urdf", "nowhere.urdf"), &["robot.urdf", "nowhere.urdf", "cannot read"]),
        world_case("reference of an unknown signal", world("", "[reference.wrist.q]\nkind = \"constant\"\nvalue = 1.0\n"), &["reference.wrist.q", "no signal 'wrist.q'"]),
        world_case("negative sensor noise", world("", "[sensors.noise]\nj.q = -0.1\n"), &["sensors.noise.j.q", "standard deviation"]),
        world_case("disturbance on a missing link", world("", "[[disturbance]]\nkind = \"impulse\"\nlink = \"ghost\"\ntime = 0.01\nimpulse = [1.0, 0.0, 0.0]\n"), &["disturbance.0.link", "no link named 'ghost'"]),
        world_case("negative mismatch factor", world("", "[model.mismatch]\nmass = -1.0\n"), &["model.mismatch", "must be a factor in"]),
        world_case("run too long for the log", world("", "").replace("duration = 0.05", "duration = 1e12"), &["sim.duration", "beyond the limits"]),
        world_case("gpc horizon beyond the limit", gpc("n2 = 1000000\nnu = 1"), &["controller.gpc.n2", "longest horizon of 2000"]),
        world_case("huge mismatch factor", world("", "[plant.mismatch]\nmass = 1e308\n"), &["plant.mismatch", "mass must be a factor in [1e-6, 1e6], got 1e308"]),
        world_case("per-link factor out of range with the global one", world("", "[model.mismatch]\nmass = 1e4\n[model.mismatch.link.arm]\nmass = 1e4\n"), &["model.mismatch", "link.arm.mass", "times the global factor"]),
        world_case("centre-of-mass shift too far", world("", "[model.mismatch]\ncom_shift = [1e9, 0.0, 0.0]\n"), &["model.mismatch", "com_shift", "within"]),
        world_case("mismatch of an unknown link", world("", "[plant.mismatch.link.ghost]\nmass = 1.3\n"), &["plant.mismatch", "no link named 'ghost'"]),
        world_case("pid loop on an unknown signal", world("", "").replace("measured = \"j.q\"", "measured = \"k.q\""), &["controller.pid", "no measured signal 'k.q'"]),
        world_case("effort limit on a passive joint", world("", "[plant.effort_limit]\nghost = 1.0\n"), &["plant.effort_limit.ghost", "no actuated joint"]),
        world_case("negative failure bound", world("", "[failure.max_abs]\nj.q = -1.0\n"), &["failure.max_abs.j.q", "positive bound"]),
        world_case("reference CSV file missing", world("", "[reference.j.q]\nkind = \"csv\"\nfile = \"missing.csv\"\ncolumn = \"j.q\"\n"), &["reference.j.q", "missing.csv"]),
        world_case("unknown profile kind", world("", "[reference.j.q]\nkind = \"square\"\n"), &["reference", "unknown variant `square`"]),
        world_case("fixed root with a base velocity", world("[robot.initial]\nbase_linear_velocity = [1.0, 0.0, 0.0]\n", ""), &["base_linear_velocity", "fixed root"]),
        world_case("sensor delay of an unknown signal", world("", "[sensors.delay]\nk.q = 2\n"), &["sensors.delay.k.q", "no signal 'k.q'"]),
        world_case("failure bound on an unknown signal", world("", "[failure.max_abs]\nk.q = 1.0\n"), &["failure.max_abs.k.q", "no signal 'k.q'"]),
        world_case("model output of an unknown frame", world("", "[model]\noutputs = [\"ghost.x\"]\n"), &["model.outputs", "unknown output 'ghost.x'"]),
        world_case("plan terminal of an unknown output", world("", "[plan]\nduration = 1.0\n[plan.terminal]\nghost.x = 1.0\n"), &["plan.terminal.ghost.x", "unknown output 'ghost.x'"]),
        world_case("plan reference of an unknown column", world("", "[plan]\nduration = 1.0\nreference = [\"ghost.x\"]\n[plan.terminal]\nj.q = 0.5\n"), &["plan.reference", "no column 'ghost.x'"]),
        world_case("pid loop on an unknown joint", world("", "").replace("joint = \"j\"", "joint = \"k\""), &["controller.pid.loop.0.joint", "no actuated joint 'k'"]),
        world_case("paper figures of an unknown controller", world("", "[paper.magic]\nsource = \"x\"\n"), &["paper.magic", "unknown controller 'magic'"]),
        world_case("dmc given an unstable step response", format!("{}[controller.dmc]\nn2 = 3\nnu = 1\nmodel = {{ g = [[[1.0, 2.0, 4.0, 8.0, 16.0, 32.0]]], settling = 3 }}\n", gpc("")), &["controller.dmc.model.settling", "not settled", "stable step response"]),
        world_case("mac given a growing impulse response", format!("{}[controller.mac]\nn2 = 3\nmodel = {{ h = [[[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]]], settling = 3 }}\n", gpc("")), &["controller.mac.model.settling", "not died out"]),
        world_case("gpc with Nu > N2", gpc("n2 = 3\nnu = 5"), &["controller.gpc.nu", "exceeds N2"]),
        world_case("gpc with N1 > N2", gpc("n1 = 4\nn2 = 3\nnu = 1"), &["controller.gpc.n1", "beyond N2"]),
        world_case("gpc with a non-monic A", lin("[controller.gpc]\nmodel = { tf = [[{ b = [0.4, 0.6], a = [2.0, -0.8], delay = 1 }]] }\n"), &["controller.gpc.model", "monic"]),
        world_case("gpc with delay 0", lin("[controller.gpc]\nmodel = { tf = [[{ b = [0.4, 0.6], a = [1.0, -0.8], delay = 0 }]] }\n"), &["controller.gpc.model", "delay", ">= 1"]),
        world_case("ehac with delay 0", format!("{}[controller.ehac]\nmodel = {{ b = [0.4], a = [1.0, -0.8], delay = 0 }}\n", gpc("")), &["controller.ehac.model", "delay"]),
        world_case("model file missing", lin("[controller.gpc]\nmodel = { file = \"nowhere.toml\" }\n"), &["controller.gpc.model.file", "nowhere.toml", "cannot read"]),
        world_case("linear plant with a non-monic A", gpc("").replace("a = [1.0, -0.8]\n\n[reference", "a = [2.0, -0.8]\n\n[reference"), &["plant.linear.tf.0.a", "monic"]),
        world_case("linear plant element on an unknown input", gpc("").replace("input = \"u\"", "input = \"v\""), &["plant.linear.tf.0.input", "no input named 'v'"]),
        world_case("linear plant with a robot", format!("[robot]\nurdf = \"bad.urdf\"\nroot = \"fixed\"\n{}", gpc("")), &["robot", "takes no [robot]"]),
        world_case("continuous element not strictly proper", gpc("").replace("[plant.linear]\n", "[plant.linear]\ncontinuous = true\n").replace("b = [0.4, 0.6]\na = [1.0, -0.8]\n\n[reference", "num = [1.0, 1.0]\nden = [2.0, 1.0]\n\n[reference"), &["plant.linear.tf.0.num", "strictly proper"]),
        world_case("dead time not a whole number of steps", gpc("").replace("[plant.linear]\n", "[plant.linear]\ncontinuous = true\n").replace("b = [0.4, 0.6]\na = [1.0, -0.8]\n\n[reference", "num = [1.0]\nden = [2.0, 1.0]\ndead_time = 1.5\n\n[reference"), &["plant.linear.tf.0.dead_time", "whole number"]),
        world_case("fault on a joint that is not actuated", world("", "[[faults.actuator]]\njoint = \"ghost\"\nkind = \"dead\"\n"), &["faults.actuator[0].joint", "not an actuated joint"]),
        world_case("saturation fault above the effort limit", world("", "[[faults.actuator]]\njoint = \"j\"\nkind = \"saturated\"\nvalue = 9.0\n"), &["faults.actuator[0].value", "below the joint's effort limit"]),
        world_case("saturation fault without its bound", world("", "[[faults.actuator]]\njoint = \"j\"\nkind = \"saturated\"\n"), &["faults.actuator[0].value", "needs the bound"]),
        world_case("dead actuator given a value", world("", "[[faults.actuator]]\njoint = \"j\"\nkind = \"dead\"\nvalue = 1.0\n"), &["faults.actuator[0].value", "leave value out"]),
        world_case("stuck actuator at a non-finite effort", world("", "[[faults.actuator]]\njoint = \"j\"\nkind = \"stuck\"\nvalue = nan\n"), &["faults.actuator[0].value", "finite effort"]),
        world_case("fault starting at a negative time", world("", "[[faults.actuator]]\njoint = \"j\"\nkind = \"dead\"\nstart = -1.0\n"), &["faults.actuator[0].start", "finite time >= 0"]),
        world_case("sensor fault of an unknown signal", world("", "[[faults.sensor]]\nsignal = \"k.q\"\nkind = \"dropout\"\n"), &["faults.sensor[0].signal", "not a signal of the plant"]),
        world_case("sensor bias without a value", world("", "[[faults.sensor]]\nsignal = \"j.q\"\nkind = \"bias\"\n"), &["faults.sensor[0].value", "needs value"]),
        world_case("sensor delay beyond its limit", world("", "[[faults.sensor]]\nsignal = \"j.q\"\nkind = \"delay\"\nsamples = 1000000\n"), &["faults.sensor[0].samples", "1..=10000"]),
        world_case("sensor spike every 0 readings", world("", "[[faults.sensor]]\nsignal = \"j.q\"\nkind = \"spike\"\nvalue = 1.0\nevery = 0\n"), &["faults.sensor[0].every", "at least 1"]),
        world_case("sensor fault of zero length", world("", "[[faults.sensor]]\nsignal = \"j.q\"\nkind = \"dropout\"\nduration = 0.0\n"), &["faults.sensor[0].duration", "positive time"]),
        world_case("unknown fault kind", world("", "[[faults.sensor]]\nsignal = \"j.q\"\nkind = \"melted\"\n"), &["faults", "unknown variant `melted`"]),
        world_case("deadline every 0 steps", world("", "[faults]\ndeadline_every = 0\n"), &["faults.deadline_every", "at least 1"]),
        world_case("solver cap on a controller without a solver", world("", "[faults]\nsolver_iterations = 1\n"), &["faults.solver_iterations", "no QP solver"]),
        world_case("physics solver iterations beyond the limit", world("", "").replace("dt = 0.001", "dt = 0.001\nsolver_iterations = 100000000"), &["physics.solver_iterations", "at most 1000"]),
        world_case("PGS iterations of zero", world("", "").replace("dt = 0.001", "dt = 0.001\npgs_iterations = 0"), &["physics.pgs_iterations", "at least 1"]),
        world_case("URDF that is a device with no end", world("", "").replace("\"bad.urdf\"", "\"/dev/zero\""), &["/dev/zero", "longer than the limit"]),
        world_case("URDF that is a folder", world("", "").replace("\"bad.urdf\"", "\"/\""), &["robot.urdf", "folder"]),
        world_case("reference CSV that never ends", world("", "[reference.j.q]\nkind = \"csv\"\nfile = \"/dev/zero\"\ncolumn = \"j.q\"\n"), &["reference.j.q", "longer than the limit"]),
        urdf_case("more links than the limit", (0..1001).map(|i| link(&format!("l{i}"))).collect::<String>(), &["1001 links", "limit of 1000"]),
        world_case("plan longer than the limit", world("", "[plan]\nduration = 1e300\n[plan.terminal]\nj.q = 0.5\n"), &["plan.duration", "beyond the limit"]),
        world_case("tuning experiment longer than the limit", world("", "[controller.pid.tune]\nloop = 0\namplitude = 0.3\nduration = 1e300\n"), &["controller.pid.tune.duration", "beyond the limit"]),
        world_case("dead time of 1e308 s", gpc("").replace("[plant.linear]\n", "[plant.linear]\ncontinuous = true\n").replace("b = [0.4, 0.6]\na = [1.0, -0.8]\n\n[reference", "num = [1.0]\nden = [2.0, 1.0]\ndead_time = 1e308\n\n[reference"), &["plant.linear.tf.0.dead_time", "more than the limit of 1e6"]),
        world_case("plant delay of i64::MAX samples", gpc("").replace("a = [1.0, -0.8]\n\n[reference", "a = [1.0, -0.8]\ndelay = 9223372036854775807\n\n[reference"), &["plant.linear.tf.0.delay", "limit of 10000"]),
        world_case("model delay beyond the limit", gpc("").replace("delay = 1 }", "delay = 10001 }"), &["controller.gpc.model", "delay", "limit of 10000"]),
        Case { name: "empty override", urdf: good_urdf(), world: world("", ""), args: vec!["--set", "="], expect: vec!["--set =", "empty key segment"] },
        Case { name: "override without '='", urdf: good_urdf(), world: world("", ""), args: vec!["--set", "sim.duration"], expect: vec!["sim.duration", "key.path=value"] },
        Case { name: "override with a float of 300 digits", urdf: good_urdf(), world: world("", ""), args: vec!["--set", "physics.solver_iterations=1e300"], expect: vec!["physics.solver_iterations", "floating point `1e300`, expected usize"] },
        Case { name: "override with a wrong type", urdf: good_urdf(), world: world("", ""), args: vec!["--set", "sim.control_period=fast"], expect: vec!["sim.control_period", "invalid type"] },
    ]
}

#[test]
fn bad_files_exit_2_with_a_clear_message() {
    let cases = cases();
    assert!(
        cases.len() >= 80,
        "the table must hold at least 80 cases, has {}",
        cases.len()
    );
    let mut failures = Vec::new();
    for c in &cases {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("bad.urdf"), &c.urdf).unwrap();
        std::fs::write(dir.path().join("world.toml"), &c.world).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
            .arg("run")
            .arg(dir.path().join("world.toml"))
            .arg("--out")
            .arg(dir.path().join("out"))
            .args(&c.args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let mut problems = Vec::new();
        if out.status.code() != Some(2) {
            problems.push(format!("exit code {:?}", out.status.code()));
        }
        if stderr.contains("panicked") {
            problems.push("panicked".into());
        }
        for e in &c.expect {
            if !stderr.contains(e) {
                problems.push(format!("message lacks '{e}'"));
            }
        }
        if Path::new(&dir.path().join("out")).exists() {
            problems.push("left output behind".into());
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{}: {} -- stderr: {}",
                c.name,
                problems.join("; "),
                stderr.trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases wrong:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// Sizes that would exhaust memory are refused at load, on the shipped worlds too.
#[test]
fn hostile_sizes_on_a_real_world_exit_2() {
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/cart_pendulum_step.toml");
    for (controller, set, expect) in [
        (
            "mpc",
            "controller.mpc.np=1000000",
            "longest horizon of 2000",
        ),
        (
            "nmpc",
            "controller.nmpc.np=1000000",
            "longest horizon of 2000",
        ),
        ("mpc", "sim.duration=1e12", "beyond the limits"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
            .arg("run")
            .arg(&world)
            .args(["--controller", controller, "--set", set, "--out"])
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {stderr}");
        assert!(stderr.contains(expect), "{set}: {stderr}");
        assert!(
            !dir.path().join("out").exists(),
            "{set}: left output behind"
        );
    }
}

/// The driven robot's own checks, on the shipped mobile world: a wheel joint that is not
/// continuous, a caster without collision geometry, a motor on a driven wheel, a reference
/// shorter than the run.
#[test]
fn bad_mobile_robot_exits_2_naming_the_key() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let world = root.join("worlds/mobile_n10.toml");
    let good = std::fs::read_to_string(root.join("assets/diff_drive.urdf")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let revolute = good.replacen(
        "<joint name=\"left_wheel\" type=\"continuous\">",
        "<joint name=\"left_wheel\" type=\"revolute\">",
        1,
    );
    let revolute = revolute.replacen(
        "<limit effort=\"1.5\" velocity=\"20\"/>",
        "<limit lower=\"-3\" upper=\"3\" effort=\"1.5\" velocity=\"20\"/>",
        1,
    );
    let ball = "<collision><geometry><sphere radius=\"0.025\"/></geometry></collision>";
    assert!(good.contains(ball));
    let no_caster = good.replace(ball, "");
    for (file, text) in [("revolute.urdf", &revolute), ("no_caster.urdf", &no_caster)] {
        std::fs::write(dir.path().join(file), text).unwrap();
    }
    let urdf = |f: &str| format!("robot.urdf={}", dir.path().join(f).display());
    for (set, expect) in [
        (
            urdf("revolute.urdf"),
            vec!["plant.drive.left", "'left_wheel'", "Revolute", "continuous"],
        ),
        (
            urdf("no_caster.urdf"),
            vec!["plant.drive.casters[0]", "'caster_ball'", "no <collision>"],
        ),
        (
            "plant.motor.left_wheel={ voltage = 24.0, resistance = 0.5, torque_constant = 0.07, ratio = 12.0 }".to_string(),
            vec!["plant.motor.left_wheel", "a wheel of [plant.drive]", "no [plant.motor]"],
        ),
        (
            "sim.duration=80".to_string(),
            vec!["reference.base.x", "ends at t = 72", "sim.duration = 80"],
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
            .arg("run")
            .arg(&world)
            .args(["--set", &set, "--out"])
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {stderr}");
        for e in expect {
            assert!(stderr.contains(e), "{set}: '{e}' not in {stderr}");
        }
    }
}

/// Sweep sizes and arguments that would exhaust memory or never end are refused at once.
#[test]
fn hostile_sweep_arguments_exit_2() {
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/cart_pendulum_step.toml");
    let limit = mpc_testbed::sweep::MAX_SWEEP_CASES;
    let cases: &[(&[&str], &str)] = &[
        (
            &["--grid", "sim.seed=0:1:100000000000"],
            "beyond the largest sweep of 1000000",
        ),
        (
            // The product of the axes overflows 64 bits.
            &[
                "--grid",
                "sim.seed=0:1:10000000000",
                "--grid",
                "plant.mismatch.mass=1:2:10000000000",
            ],
            "more than 2^64 cases",
        ),
        (
            &[
                "--monte-carlo",
                "1000000000000",
                "--dist",
                "plant.mismatch.mass=uniform(0.9,1.1)",
            ],
            "1000000000000 cases",
        ),
        (
            &["--grid", "sim.seed=0:1:2", "--case-timeout", "nan"],
            "--case-timeout",
        ),
        (&["--grid", "sim.seed=nan:1:2"], "not a finite number"),
        (&["--grid", "sim.seed=0:1:0"], "not a count >= 1"),
        (
            &[
                "--dist",
                "plant.mismatch.mass=uniform(1,1)",
                "--monte-carlo",
                "3",
            ],
            "lo is not below hi",
        ),
        (&["--grid", "sim.seed=0:1:2", "--jobs", "0"], "0 jobs"),
    ];
    for (args, expect) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
            .arg("sweep")
            .arg(&world)
            .args(["--controllers", "lqr", "--set", "sim.duration=0.1"])
            .args(*args)
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert!(
            !dir.path().join("out").exists(),
            "{args:?}: left output behind"
        );
    }
    assert_eq!(limit, 1_000_000);
}

/// A shard folder whose sweep.json claims more cases than its definition (hand-edited) is
/// refused, not looped over.
#[test]
fn a_merge_of_a_doctored_sweep_json_exits_2() {
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/cart_pendulum_step.toml");
    let dir = tempfile::tempdir().unwrap();
    let shard = dir.path().join("s");
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("sweep")
        .arg(&world)
        .args([
            "--controllers",
            "lqr",
            "--set",
            "sim.duration=0.1",
            "--values",
            "sim.seed=1,2",
            "--out",
        ])
        .arg(&shard)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = shard.join("sweep.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["cases"] = serde_json::json!(u64::MAX);
    std::fs::write(&path, json.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("merge")
        .arg(&shard)
        .arg("--out")
        .arg(dir.path().join("merged"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("but the definition has 2"), "{stderr}");
    assert!(!dir.path().join("merged").exists());
}
