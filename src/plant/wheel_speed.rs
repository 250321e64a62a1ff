//! The differential drive of a wheeled robot: its inputs are the unicycle's `(v, omega)`; the
//! robot turns them into wheel-speed references with the radius and track it believes in
//! (`w_left = (v - omega b / 2) / r`, `w_right = (v + omega b / 2) / r`, the left wheel on the
//! chassis' +y side) and a PI wheel-velocity loop per wheel, run at every physics step, sets the
//! wheel torques. Slip, wheel inertia and this loop's lag are therefore the plant's: a kinematic
//! model of the robot knows none of them.

use serde::{Deserialize, Serialize};

/// The input names of a driven robot, in input order (`v.u`, `omega.u` are their feed-forward
/// reference channels).
pub const DRIVE_INPUTS: [&str; 2] = ["v", "omega"];

/// `[plant.drive]`: which joints are the driven wheels and how their speed loop is tuned.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSpec {
    /// Left wheel joint (on the chassis' +y side); continuous and actuated.
    pub left: String,
    /// Right wheel joint; continuous and actuated.
    pub right: String,
    /// Passive caster links; each needs collision geometry (it carries part of the weight).
    #[serde(default)]
    pub casters: Vec<String>,
    /// Wheel radius the drive converts with (m). Default: the left wheel's collision cylinder
    /// or sphere in the robot file as written (not the plant's mismatched copy).
    #[serde(default)]
    pub radius: Option<f64>,
    /// Track, the distance between the wheels (m). Default: between the two wheel joints'
    /// origins in the robot file as written.
    #[serde(default)]
    pub track: Option<f64>,
    /// Proportional gain of the wheel-velocity loop (N m s/rad).
    pub kp: f64,
    /// Integral gain (N m/rad); default 0.
    #[serde(default)]
    pub ki: f64,
    /// Bound on |v| (m/s): references beyond it are saturated (and reported as saturated).
    pub v_max: f64,
    /// Bound on |omega| (rad/s).
    pub omega_max: f64,
}

/// A resolved drive: indices into the plant and the numbers the loop uses.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelDrive {
    /// Index of each wheel (left, right) among the plant's moving joints (state order).
    pub state: [usize; 2],
    /// Index of each wheel among the actuated joints (effort order).
    pub effort: [usize; 2],
    /// Number of actuated joints of the plant.
    pub n_actuated: usize,
    /// Torque bound per actuated joint (N m).
    pub wheel_limits: Vec<f64>,
    pub radius: f64,
    pub track: f64,
    pub kp: f64,
    pub ki: f64,
    pub v_max: f64,
    pub omega_max: f64,
}

impl WheelDrive {
    /// Wheel-speed references (left, right) in rad/s for `(v, omega)`.
    pub fn wheel_references(&self, v: f64, omega: f64) -> [f64; 2] {
        let half = 0.5 * omega * self.track;
        [(v - half) / self.radius, (v + half) / self.radius]
    }
}

/// The state of the wheel-velocity loops (their integrators).
#[derive(Debug, Clone)]
pub struct WheelSpeedLoop {
    drive: WheelDrive,
    integral: [f64; 2],
    /// The last wheel-speed references (rad/s).
    reference: [f64; 2],
}

impl WheelSpeedLoop {
    /// Loops at rest.
    pub fn new(drive: WheelDrive) -> Self {
        WheelSpeedLoop {
            drive,
            integral: [0.0; 2],
            reference: [0.0; 2],
        }
    }

    /// The drive it runs.
    pub fn drive(&self) -> &WheelDrive {
        &self.drive
    }

    /// The wheel-speed references of the last step (left, right; rad/s).
    pub fn reference(&self) -> [f64; 2] {
        self.reference
    }

    /// The efforts of every actuated joint (zero but the wheels) for the input `u = (v, omega)`
    /// and the measured wheel speeds (left, right), and whether `v`, `omega` or a wheel torque
    /// was saturated. The integrator does not wind up: it holds while its torque is saturated.
    pub fn efforts(&mut self, u: &[f64], speeds: [f64; 2], dt: f64) -> (Vec<f64>, bool) {
        let d = &self.drive;
        let v_in = u.first().copied().unwrap_or(0.0);
        let w_in = u.get(1).copied().unwrap_or(0.0);
        let v = v_in.clamp(-d.v_max, d.v_max);
        let w = w_in.clamp(-d.omega_max, d.omega_max);
        let mut saturated = v != v_in || w != w_in;
        self.reference = d.wheel_references(v, w);
        let mut efforts = vec![0.0; d.n_actuated];
        for i in 0..2 {
            let e = self.reference[i] - speeds[i];
            let lim = d.wheel_limits[d.effort[i]];
            let trial = self.integral[i] + e * dt;
            let demand = d.kp * e + d.ki * trial;
            let tau = demand.clamp(-lim, lim);
            if tau == demand {
                self.integral[i] = trial;
            } else {
                saturated = true;
            }
            efforts[d.effort[i]] = tau;
        }
        (efforts, saturated)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive() -> WheelDrive {
        WheelDrive {
            state: [0, 1],
            effort: [0, 1],
            n_actuated: 2,
            wheel_limits: vec![1.0, 1.0],
            radius: 0.05,
            track: 0.2,
            kp: 0.1,
            ki: 1.0,
            v_max: 1.0,
            omega_max: 2.0,
        }
    }

    /// The references invert the rigid-body kinematics `v = r (w_l + w_r) / 2`,
    /// `omega = r (w_r - w_l) / b`.
    #[test]
    fn references_invert_the_wheel_kinematics() {
        let d = drive();
        let [l, r] = d.wheel_references(0.3, -0.7);
        assert!((d.radius * (l + r) / 2.0 - 0.3).abs() < 1e-15);
        assert!((d.radius * (r - l) / d.track + 0.7).abs() < 1e-15);
    }

    #[test]
    fn saturation_is_reported_and_the_integrator_holds() {
        let mut lp = WheelSpeedLoop::new(drive());
        let (e, sat) = lp.efforts(&[5.0, 0.0], [0.0, 0.0], 1e-3);
        assert!(sat);
        assert_eq!(lp.reference(), [20.0, 20.0]);
        // kp e = 0.1 * 20 = 2 > 1: saturated torque, integrator held at zero.
        assert_eq!(e, vec![1.0, 1.0]);
        assert_eq!(lp.integral, [0.0, 0.0]);
        let (e, sat) = lp.efforts(&[0.1, 0.0], [1.0, 1.0], 1e-3);
        assert!(!sat);
        // error 1 rad/s: 0.1 * 1 + 1.0 * 1e-3.
        assert!((e[0] - 0.101).abs() < 1e-15);
    }
}
