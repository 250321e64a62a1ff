//! `[sensors.imu]`: an IMU on the floating base of a planar balancing robot (rate gyro about the
//! body's y axis and a two-axis accelerometer in the body's x-z plane, each with a constant bias
//! and seeded Gaussian noise) and the complementary filter that turns them into the tilt the
//! laws read, in place of the measured `base.pitch` and `base.wy`.
//!
//! Every control sample (period `T`), from the true signals:
//! - gyro `g = wy + b_g + n_g`;
//! - specific force in the world `f = a + (0, 0, g0)`, `a` the base's acceleration as the
//!   difference of `(vx, vz)` over the sample (zero at the first), in the body frame
//!   `f_x = f . (cos p, -sin p)`, `f_z = f . (sin p, cos p)` for the pitch `p`, plus bias and
//!   noise on each axis; the accelerometer's tilt `p_a = atan2(-f_x, f_z)` (exact at rest);
//! - the filter: `p^- = p^ + T (g - b^)`, `e = p_a - p^-`, `p^ = p^- + (T / tau) e`, and with
//!   `estimate_bias` the gyro bias estimate `b^ -= (T / (4 tau^2)) e` (critically damped error
//!   dynamics, `k_i = k_p^2 / 4`), which removes a constant bias from the tilt. Without it a
//!   gyro bias `b` leaves the steady tilt error `b tau (1 - T / tau)`.
//!
//! `base.pitch` reads `p^`, `base.wy` reads `g - b^`. The first sample starts the filter at the
//! accelerometer's tilt.

use crate::rig::Rig;
pub use crate::world::schema::ImuSpec;
use crate::world::{Scenario, WorldError};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The IMU and its filter in a run.
pub struct Imu {
    spec: ImuSpec,
    period: f64,
    gravity: f64,
    /// Signal indices: pitch, wy, vx, vz.
    at: [usize; 4],
    gyro: Option<Normal<f64>>,
    accel: Option<Normal<f64>>,
    rng: ChaCha8Rng,
    last_v: Option<(f64, f64)>,
    tilt: f64,
    bias: f64,
}

fn positive_or_zero(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

impl Imu {
    /// The world's IMU, if it has one; errors name the key.
    pub fn from_scenario(scenario: &Scenario, rig: &Rig) -> Result<Option<Imu>, WorldError> {
        let Some(spec) = &scenario.world.sensors.imu else {
            return Ok(None);
        };
        let key = |k: &str| format!("sensors.imu.{k}");
        let mut at = [0; 4];
        for (slot, name) in at
            .iter_mut()
            .zip(["base.pitch", "base.wy", "base.vx", "base.vz"])
        {
            *slot = rig.layout().index(name).ok_or_else(|| {
                scenario.error(
                    "sensors.imu",
                    format!("the IMU needs the signal '{name}' (a floating base)"),
                )
            })?;
        }
        for (k, v) in [
            ("gyro_noise", spec.gyro_noise),
            ("accel_noise", spec.accel_noise),
        ] {
            if !positive_or_zero(v) {
                return Err(scenario.error(&key(k), format!("{v} must be finite and >= 0")));
            }
        }
        let biases = [spec.gyro_bias, spec.accel_bias[0], spec.accel_bias[1]];
        if !biases.iter().all(|v| v.is_finite()) {
            return Err(scenario.error(&key("gyro_bias"), "biases must be finite"));
        }
        let tau = spec.time_constant;
        if !(tau.is_finite() && tau >= scenario.period) {
            return Err(scenario.error(
                &key("time_constant"),
                format!(
                    "{tau} s: must be at least the control period {} s",
                    scenario.period
                ),
            ));
        }
        let gravity = -scenario.world.physics.gravity[2];
        let seed = scenario.world.sim.seed.wrapping_add(0x1f0);
        Ok(Some(Imu::new(
            spec.clone(),
            scenario.period,
            gravity,
            at,
            seed,
        )))
    }

    /// An IMU reading the signals at `at` (pitch, wy, vx, vz) every `period` s.
    pub fn new(spec: ImuSpec, period: f64, gravity: f64, at: [usize; 4], seed: u64) -> Imu {
        let normal = |s: f64| (s > 0.0).then(|| Normal::new(0.0, s).ok()).flatten();
        Imu {
            gyro: normal(spec.gyro_noise),
            accel: normal(spec.accel_noise),
            spec,
            period,
            gravity,
            at,
            rng: ChaCha8Rng::seed_from_u64(seed),
            last_v: None,
            tilt: 0.0,
            bias: 0.0,
        }
    }

    fn noise(dist: Option<Normal<f64>>, rng: &mut ChaCha8Rng) -> f64 {
        dist.map(|d| d.sample(rng)).unwrap_or(0.0)
    }

    /// This sample's filter update from the true signals; writes the filtered tilt and the
    /// bias-corrected rate into `measured`.
    pub fn update(&mut self, truth: &DVector<f64>, measured: &mut DVector<f64>) {
        let [ip, iw, ivx, ivz] = self.at;
        let (p, t) = (truth[ip], self.period);
        let v = (truth[ivx], truth[ivz]);
        let first = self.last_v.is_none();
        let (ax, az) = self
            .last_v
            .map(|(x, z)| ((v.0 - x) / t, (v.1 - z) / t))
            .unwrap_or((0.0, 0.0));
        self.last_v = Some(v);
        let (fx, fz) = (ax, az + self.gravity);
        let (s, c) = p.sin_cos();
        let bias = self.spec.accel_bias;
        let bx = fx * c - fz * s + bias[0] + Self::noise(self.accel, &mut self.rng);
        let bz = fx * s + fz * c + bias[1] + Self::noise(self.accel, &mut self.rng);
        let accel_tilt = (-bx).atan2(bz);
        let gyro = truth[iw] + self.spec.gyro_bias + Self::noise(self.gyro, &mut self.rng);
        let rate = gyro - self.bias;
        if first {
            self.tilt = accel_tilt;
        } else {
            let tau = self.spec.time_constant;
            let predicted = self.tilt + t * rate;
            let e = accel_tilt - predicted;
            self.tilt = predicted + (t / tau) * e;
            if self.spec.estimate_bias {
                self.bias -= t / (4.0 * tau * tau) * e;
            }
        }
        measured[ip] = self.tilt;
        measured[iw] = rate;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(bias: f64, estimate_bias: bool) -> ImuSpec {
        ImuSpec {
            gyro_noise: 0.0,
            gyro_bias: bias,
            accel_noise: 0.0,
            accel_bias: [0.0, 0.0],
            time_constant: 0.5,
            estimate_bias,
        }
    }

    /// The filter's tilt error after `n` samples of a body held still at `pitch`.
    fn still(s: ImuSpec, pitch: f64, n: usize) -> f64 {
        let mut imu = Imu::new(s, 0.01, 9.81, [0, 1, 2, 3], 1);
        let truth = DVector::from_vec(vec![pitch, 0.0, 0.0, 0.0]);
        let mut y = truth.clone();
        for _ in 0..n {
            imu.update(&truth, &mut y);
        }
        y[0] - pitch
    }

    #[test]
    fn at_rest_the_accelerometer_gives_the_tilt() {
        for p in [-0.3, 0.0, 0.1, 0.7] {
            assert!(still(spec(0.0, true), p, 1).abs() < 1e-15);
            assert!(still(spec(0.0, true), p, 500).abs() < 1e-14);
        }
    }

    #[test]
    fn a_gyro_bias_leaves_its_closed_form_error_or_is_removed() {
        let (b, tau, t) = (0.05, 0.5, 0.01);
        let e = still(spec(b, false), 0.1, 3000);
        let closed = b * tau * (1.0 - t / tau);
        assert!((e - closed).abs() < 1e-9 * closed, "{e} vs {closed}");
        let e = still(spec(b, true), 0.1, 3000);
        assert!(e.abs() < 1e-6, "bias not removed: {e}");
    }
}
