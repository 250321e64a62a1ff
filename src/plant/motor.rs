//! A DC motor with gearbox between an actuated joint and its command (`[plant.motor.<joint>]`):
//! the joint's effort is then a normalised drive command `d` in `[-1, 1]` (a PWM duty), not a
//! torque. Per physics step of `dt`, with the joint speed `w` held:
//!
//! - armature voltage `V = d * voltage`, motor speed `w_m = ratio * w`;
//! - current from `L di/dt = V - R i - k w_m`, solved exactly over the step
//!   (`i_inf = (V - k w_m) / R`, `i <- i_inf + (i - i_inf) exp(-dt R / L)`; `L = 0`: `i = i_inf`),
//!   then clipped at `+-current_limit` (the driver's current limit);
//! - joint torque `ratio * efficiency * k * i`.
//!
//! So the torque limit is `ratio * efficiency * k * current_limit` and the speed limit the
//! no-load speed `voltage / (k * ratio)`, where back EMF cancels the supply; between the two the
//! speed-torque line of the motor shapes the response. The same `k` (N m/A = V s/rad) is the
//! torque and the back-EMF constant (SI units).

use serde::{Deserialize, Serialize};

/// `[plant.motor.<joint>]`: one DC motor and its gearbox.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DcMotor {
    /// Supply voltage at full command (V).
    pub voltage: f64,
    /// Armature resistance (ohm).
    pub resistance: f64,
    /// Armature inductance (H, default 0: the current follows the voltage at once).
    #[serde(default)]
    pub inductance: f64,
    /// Torque and back-EMF constant (N m/A).
    pub torque_constant: f64,
    /// Gear ratio (motor turns per joint turn).
    pub ratio: f64,
    /// Gearbox efficiency in (0, 1] (default 1).
    #[serde(default = "one")]
    pub efficiency: f64,
    /// Driver current limit (A, default none).
    #[serde(default = "infinite")]
    pub current_limit: f64,
}

fn one() -> f64 {
    1.0
}
fn infinite() -> f64 {
    f64::INFINITY
}

impl DcMotor {
    /// The first key whose value is out of range, with what is wrong.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        let positive = [
            ("voltage", self.voltage),
            ("resistance", self.resistance),
            ("torque_constant", self.torque_constant),
            ("ratio", self.ratio),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, "must be a positive number"));
            }
        }
        if !(self.inductance.is_finite() && self.inductance >= 0.0) {
            return Err(("inductance", "must be a number >= 0"));
        }
        if !(self.efficiency > 0.0 && self.efficiency <= 1.0) {
            return Err(("efficiency", "must be in (0, 1]"));
        }
        if self.current_limit.is_nan() || self.current_limit <= 0.0 {
            return Err(("current_limit", "must be positive"));
        }
        Ok(())
    }

    /// Joint torque at the current limit (N m).
    pub fn torque_limit(&self) -> f64 {
        self.ratio * self.efficiency * self.torque_constant * self.current_limit
    }

    /// Joint speed at which back EMF cancels the full supply (rad/s).
    pub fn no_load_speed(&self) -> f64 {
        self.voltage / (self.torque_constant * self.ratio)
    }
}

/// A motor and its armature current.
#[derive(Debug, Clone, Copy)]
pub struct MotorState {
    pub motor: DcMotor,
    /// Armature current (A).
    pub current: f64,
}

impl MotorState {
    pub fn new(motor: DcMotor) -> Self {
        MotorState {
            motor,
            current: 0.0,
        }
    }

    /// Advances the current over `dt` under `command` (already within `[-1, 1]`) at joint speed
    /// `speed`; returns the joint torque for the step.
    pub fn torque(&mut self, command: f64, speed: f64, dt: f64) -> f64 {
        let m = &self.motor;
        let v = command * m.voltage;
        let steady = (v - m.torque_constant * m.ratio * speed) / m.resistance;
        let i = if m.inductance > 0.0 {
            steady + (self.current - steady) * (-dt * m.resistance / m.inductance).exp()
        } else {
            steady
        };
        self.current = i.clamp(-m.current_limit, m.current_limit);
        m.ratio * m.efficiency * m.torque_constant * self.current
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motor() -> DcMotor {
        DcMotor {
            voltage: 24.0,
            resistance: 0.5,
            inductance: 0.0,
            torque_constant: 0.07,
            ratio: 12.0,
            efficiency: 0.9,
            current_limit: 20.0,
        }
    }

    #[test]
    fn stall_no_load_and_current_limit() {
        let mut s = MotorState::new(motor());
        // Half command at stall: 12 V / 0.5 ohm = 24 A, clipped at 20 A.
        let t = s.torque(0.5, 0.0, 1e-3);
        assert!((t - 12.0 * 0.9 * 0.07 * 20.0).abs() < 1e-12);
        // A quarter: 12 A, below the limit.
        let t = s.torque(0.25, 0.0, 1e-3);
        assert!((t - 12.0 * 0.9 * 0.07 * 12.0).abs() < 1e-12);
        // At the no-load speed the full command gives no torque.
        let w0 = motor().no_load_speed();
        assert!((w0 - 24.0 / (0.07 * 12.0)).abs() < 1e-12);
        assert!(s.torque(1.0, w0, 1e-3).abs() < 1e-12);
        // Faster than that the motor brakes.
        assert!(s.torque(1.0, 1.1 * w0, 1e-3) < 0.0);
    }

    #[test]
    fn inductance_gives_the_first_order_rise() {
        let m = DcMotor {
            inductance: 1e-3,
            current_limit: f64::INFINITY,
            ..motor()
        };
        let mut s = MotorState::new(m);
        let dt = 1e-4;
        let steps = 20;
        for _ in 0..steps {
            s.torque(0.1, 0.0, dt);
        }
        let tau = m.inductance / m.resistance;
        let expect = 2.4 / 0.5 * (1.0 - (-(steps as f64) * dt / tau).exp());
        assert!((s.current - expect).abs() < 1e-9, "{} {expect}", s.current);
    }

    #[test]
    fn bad_values_name_their_key() {
        let bad = DcMotor {
            ratio: 0.0,
            ..motor()
        };
        assert_eq!(bad.check().unwrap_err().0, "ratio");
        let bad = DcMotor {
            efficiency: 1.5,
            ..motor()
        };
        assert_eq!(bad.check().unwrap_err().0, "efficiency");
    }
}
