//! The world-file schema: plain serde structs, unknown keys rejected. See docs/worlds.md.

use crate::plant::Preset;
use crate::robot::mismatch::Mismatch;
use crate::robot::RootJoint;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A map keyed by signal name written as two-level TOML keys: `pole.q = 0.1` or
/// `[reference.cart.q]` give the signal `pole.q` / `cart.q`.
pub type SignalMap<T> = BTreeMap<String, BTreeMap<String, T>>;

/// Flattens a [`SignalMap`] to `("a.b", value)` pairs in name order.
pub fn flatten<T: Clone>(m: &SignalMap<T>) -> Vec<(String, T)> {
    m.iter()
        .flat_map(|(a, inner)| {
            inner
                .iter()
                .map(move |(b, v)| (format!("{a}.{b}"), v.clone()))
        })
        .collect()
}

impl WorldFile {
    /// The robot's root joint (`fixed` for a linear plant).
    pub fn root(&self) -> RootJoint {
        self.robot.as_ref().map_or(RootJoint::Fixed, |r| r.root)
    }
}

/// The whole world file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// Name used for output folders; default: the file stem.
    #[serde(default)]
    pub name: Option<String>,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// The robot (required unless `[plant] kind = "linear"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotTable>,
    #[serde(default)]
    pub physics: PhysicsTable,
    pub sim: SimTable,
    #[serde(default)]
    pub plant: PlantTable,
    #[serde(default)]
    pub model: ModelTable,
    #[serde(default)]
    pub sensors: SensorsTable,
    pub controller: super::controller::ControllerTable,
    /// Reference per tracked signal.
    #[serde(default)]
    pub reference: SignalMap<ProfileSpec>,
    #[serde(default, rename = "disturbance")]
    pub disturbances: Vec<DisturbanceSpec>,
    #[serde(default)]
    pub failure: FailureTable,
    /// Faults injected on purpose (`[faults]`, see [`super::faults`]).
    #[serde(default, skip_serializing_if = "super::faults::FaultsTable::is_empty")]
    pub faults: super::faults::FaultsTable,
    /// A manoeuvre planned by trajectory optimisation before the run; its trajectory becomes
    /// reference channels (see `crate::plan`).
    #[serde(default)]
    pub plan: Option<PlanTable>,
    /// The identification experiment of `mpc-testbed identify`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identify: Option<super::identify::IdentifySpec>,
    /// A paper's figures per controller kind, shown beside ours by `compare`.
    #[serde(default)]
    pub paper: BTreeMap<String, PaperFigures>,
}

/// `[plan]`: a fixed-final-time manoeuvre from the world's initial state.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlanTable {
    /// `shooting`, `trapezoidal` (default) or `hermite_simpson`.
    #[serde(default)]
    pub method: mpc_controllers::plan::Method,
    /// Final time (s).
    pub duration: f64,
    /// Knots including both ends (default 21, as in the free-floating space manipulator paper,
    /// docs/references.md).
    #[serde(default = "default_knots")]
    pub knots: usize,
    /// Bound on |u| per actuated joint: one value or one per joint (default the effort limits).
    #[serde(default)]
    pub u_max: Vec<f64>,
    /// Terminal conditions on model outputs or states: `[plan.terminal] tip.x = 1.0`.
    pub terminal: SignalMap<f64>,
    /// Allowed deviation of each terminal condition (default 0.01).
    #[serde(default = "default_plan_tolerance")]
    pub tolerance: f64,
    /// SQP iteration cap (default 100).
    #[serde(default = "default_plan_iterations")]
    pub max_iterations: usize,
    /// Model steps per shooting interval (default 10).
    #[serde(default = "default_shooting_substeps")]
    pub shooting_substeps: usize,
    /// Which robot the planner uses: `model` (default: the controller's model, after
    /// `[model.mismatch]`) or `urdf` (the robot file as written: one nominal plan for worlds that
    /// differ only by their mismatch).
    #[serde(default)]
    pub robot: PlanRobot,
    /// Plan columns that become reference channels (default: every state and model output).
    #[serde(default)]
    pub reference: Option<Vec<String>>,
    /// Also give the planned efforts as reference channels `<joint>.u` (feed-forward; default true).
    #[serde(default = "yes")]
    pub feedforward: bool,
    /// Read the plan from this CSV (written by `mpc-testbed plan`, relative to the world file)
    /// instead of planning.
    #[serde(default)]
    pub file: Option<String>,
    /// After the plan's end the reference goes on with the planning model's unforced motion
    /// (zero efforts) for this long (s; default the plan's duration), so a controller that
    /// previews past the end sees a motion the robot can follow (a rest-to-rest manoeuvre stays
    /// at rest; a rendezvous drifts on with its final velocity). 0 = hold the last sample.
    #[serde(default)]
    pub coast: Option<f64>,
}

/// The robot a `[plan]` is computed on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanRobot {
    #[default]
    Model,
    Urdf,
}

fn default_knots() -> usize {
    21
}
fn default_plan_tolerance() -> f64 {
    0.01
}
fn default_plan_iterations() -> usize {
    100
}
fn default_shooting_substeps() -> usize {
    10
}
fn yes() -> bool {
    true
}

/// What a paper reports for one controller on this scenario (`[paper.<kind>]`).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PaperFigures {
    /// Where the figures come from, e.g. "Rybus et al. 2017, Table XI (MATLAB)" (the papers:
    /// docs/references.md).
    pub source: String,
    /// Run time of the whole simulation (s).
    #[serde(default)]
    pub run_time_s: Option<f64>,
    /// Mean tracking error (same quantity as our `error mean` column).
    #[serde(default)]
    pub error_mean: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotTable {
    /// URDF path, relative to the world file.
    pub urdf: String,
    /// How the root link is attached: fixed, floating or planar.
    pub root: RootJoint,
    #[serde(default)]
    pub initial: InitialTable,
    /// Inertial for moving links that have none in the URDF.
    #[serde(default)]
    pub default_inertial: Option<DefaultInertial>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DefaultInertial {
    pub mass: f64,
    /// Principal moments about the link origin's axes (kg m^2).
    pub inertia: [f64; 3],
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InitialTable {
    /// Joint positions by joint name (rad or m); joints not named start at 0.
    #[serde(default)]
    pub q: BTreeMap<String, f64>,
    /// Joint velocities by joint name.
    #[serde(default)]
    pub v: BTreeMap<String, f64>,
    #[serde(default)]
    pub base_position: [f64; 3],
    /// Base orientation as roll, pitch, yaw (rad), fixed axes x-y-z.
    #[serde(default)]
    pub base_rpy: [f64; 3],
    /// World-frame linear velocity of the base frame origin.
    #[serde(default)]
    pub base_linear_velocity: [f64; 3],
    /// World-frame angular velocity of the base.
    #[serde(default)]
    pub base_angular_velocity: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsTable {
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// Physics step (s).
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// The solver settings by name; the keys below override the preset's values.
    #[serde(default)]
    pub preset: Preset,
    /// rapier solver iterations (its substeps) per physics step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_iterations: Option<usize>,
    /// rapier's projected Gauss-Seidel iterations per substep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pgs_iterations: Option<usize>,
    /// rapier's stabilisation iterations per substep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stabilization_iterations: Option<usize>,
    /// Warm-start rapier's joint impulses from the previous step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warmstart_joints: Option<bool>,
    #[serde(default)]
    pub ground: Option<GroundTable>,
}

impl Default for PhysicsTable {
    fn default() -> Self {
        PhysicsTable {
            gravity: default_gravity(),
            dt: default_dt(),
            preset: Preset::default(),
            solver_iterations: None,
            pgs_iterations: None,
            stabilization_iterations: None,
            warmstart_joints: None,
            ground: None,
        }
    }
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// Default physics step (s). rapier's error is first order in its substep `dt / iterations`;
/// `physics.preset` sets the iterations.
pub const DEFAULT_DT: f64 = 1e-3;

fn default_dt() -> f64 {
    DEFAULT_DT
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GroundTable {
    #[serde(default)]
    pub height: f64,
    #[serde(default = "default_friction")]
    pub friction: f64,
}

fn default_friction() -> f64 {
    0.8
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimTable {
    /// Simulated time (s).
    pub duration: f64,
    /// Control period (s): a whole number of physics steps.
    pub control_period: f64,
    /// Seed of sensor noise (and of anything random in a run).
    #[serde(default)]
    pub seed: u64,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlantTable {
    /// `rapier` (default: the robot in the physics engine) or `linear` (`[plant.linear]`).
    #[serde(default)]
    pub kind: PlantKind,
    /// The linear plant (with `kind = "linear"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear: Option<crate::plant::LinearPlantSpec>,
    #[serde(default)]
    pub mismatch: Mismatch,
    /// A differential drive (`[plant.drive]`): the inputs become `(v, omega)`, turned into wheel
    /// torques by a wheel-velocity loop on the plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive: Option<crate::plant::DriveSpec>,
    /// Effort bound per joint (N or N m), overriding the URDF's `<limit effort>`.
    #[serde(default)]
    pub effort_limit: BTreeMap<String, f64>,
    /// A DC motor with gearbox per actuated joint (`[plant.motor.<joint>]`): the joint's effort
    /// becomes the motor's drive command (`crate::plant::motor`).
    #[serde(default)]
    pub motor: BTreeMap<String, crate::plant::motor::DcMotor>,
    /// Control samples between the controller's command and the plant (default 0): the command
    /// of period k acts in period k + input_delay, zero before.
    #[serde(default)]
    pub input_delay: usize,
}

/// Which plant a world runs on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// The robot of `[robot]` in rapier3d.
    #[default]
    Rapier,
    /// The transfer functions or state space of `[plant.linear]`.
    Linear,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelTable {
    /// What the controller's model is (default `rigid_body`, built from the URDF).
    #[serde(default)]
    pub kind: ModelKind,
    /// Discretisation of a `unicycle` model (default `euler`; `rk4`).
    #[serde(default)]
    pub integrator: mpc_controllers::models::UnicycleMethod,
    #[serde(default)]
    pub mismatch: Mismatch,
    /// Outputs `y = g(x)` of the controller's model, by name: a state (`joint1.q`) or a frame
    /// coordinate `<frame>.x|y|z|vx|vy|vz` (e.g. `tip.x`); controllers track them by these names.
    #[serde(default)]
    pub outputs: Vec<String>,
    /// RK4 substeps of the model's discrete step per control period (default 1).
    #[serde(default = "one")]
    pub substeps: usize,
}

/// The controller's model of a world.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// The robot's rigid-body dynamics from the URDF (after `[model.mismatch]`).
    #[default]
    RigidBody,
    /// The unicycle kinematics of a driven robot ([`mpc_controllers::models::Unicycle`]): state
    /// `base.x`, `base.y`, `base.yaw`, inputs `(v, omega)`; needs `[plant.drive]`.
    Unicycle,
}

fn one() -> usize {
    1
}

impl Default for ModelTable {
    fn default() -> Self {
        ModelTable {
            kind: ModelKind::default(),
            integrator: Default::default(),
            mismatch: Mismatch::default(),
            outputs: Vec::new(),
            substeps: 1,
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsTable {
    /// Standard deviation of additive Gaussian noise per signal.
    #[serde(default)]
    pub noise: SignalMap<f64>,
    /// Delay in control samples per signal.
    #[serde(default)]
    pub delay: SignalMap<u32>,
    /// Links whose full pose is measured as `<link>.x|y|z|qw|qx|qy|qz` (frames' positions always are).
    #[serde(default)]
    pub links: Vec<String>,
    /// An IMU and complementary filter whose tilt replaces `base.pitch` and `base.wy`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imu: Option<ImuSpec>,
}

/// `[sensors.imu]` an IMU on the floating base and its complementary filter (src/sim/imu.rs).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSpec {
    /// Standard deviation of the gyro's noise (rad/s, default 0).
    #[serde(default)]
    pub gyro_noise: f64,
    /// The gyro's constant bias (rad/s, default 0).
    #[serde(default)]
    pub gyro_bias: f64,
    /// Standard deviation of each accelerometer axis' noise (m/s^2, default 0).
    #[serde(default)]
    pub accel_noise: f64,
    /// The accelerometer's constant bias on its x and z axes (m/s^2, default 0).
    #[serde(default)]
    pub accel_bias: [f64; 2],
    /// The filter's time constant `tau` (s): below it the accelerometer's tilt, above it the
    /// integrated gyro.
    pub time_constant: f64,
    /// Estimate and remove the gyro's bias (default true).
    #[serde(default = "yes")]
    pub estimate_bias: bool,
}

/// A scalar signal of time (effort schedules and references).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ProfileSpec {
    Constant {
        value: f64,
    },
    Step {
        time: f64,
        #[serde(default)]
        before: f64,
        after: f64,
    },
    Sinusoid {
        amplitude: f64,
        /// Hz.
        frequency: f64,
        #[serde(default)]
        phase: f64,
        #[serde(default)]
        offset: f64,
    },
    Piecewise {
        times: Vec<f64>,
        values: Vec<f64>,
        #[serde(default)]
        interpolation: InterpolationSpec,
    },
    /// A column of a CSV file (relative to the world file) with a `t` column.
    Csv {
        file: String,
        column: String,
        #[serde(default)]
        interpolation: InterpolationSpec,
    },
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InterpolationSpec {
    #[default]
    Linear,
    Hold,
    /// Rest-to-rest quintic between samples (zero velocity and acceleration at each sample).
    Smooth,
}

/// A disturbance on a named link.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceSpec {
    /// An impulse (N s) and angular impulse (N m s), world frame, at a point of the link (link frame).
    Impulse {
        link: String,
        time: f64,
        #[serde(default)]
        impulse: [f64; 3],
        #[serde(default)]
        angular_impulse: [f64; 3],
        #[serde(default)]
        point: [f64; 3],
    },
    /// A constant force (N) and torque (N m), world frame, on `[start, start + duration)`.
    Force {
        link: String,
        #[serde(default)]
        start: f64,
        #[serde(default = "forever")]
        duration: f64,
        #[serde(default)]
        force: [f64; 3],
        #[serde(default)]
        torque: [f64; 3],
        #[serde(default)]
        point: [f64; 3],
    },
}

fn forever() -> f64 {
    f64::INFINITY
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FailureTable {
    /// A run fails when |signal| exceeds its bound (true plant state).
    #[serde(default)]
    pub max_abs: SignalMap<f64>,
}
