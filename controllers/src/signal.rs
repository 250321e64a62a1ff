//! Time profiles: one mechanism for open-loop effort schedules and for reference signals.

/// How a table is read between its samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Interpolation {
    /// Straight line between samples.
    #[default]
    Linear,
    /// Hold the last sample (zero-order hold).
    Hold,
    /// Rest-to-rest between samples: the quintic `10 s^3 - 15 s^4 + 6 s^5` of the normalised time
    /// `s`, so velocity and acceleration are zero at every sample (waypoint paths with stops).
    Smooth,
}

/// A scalar function of time.
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    /// `value` at all times.
    Constant(f64),
    /// `before` until `time`, then `after`.
    Step {
        /// Switching time (s).
        time: f64,
        /// Value before.
        before: f64,
        /// Value from `time` on.
        after: f64,
    },
    /// `offset + amplitude sin(2 pi frequency t + phase)`.
    Sinusoid {
        /// Amplitude.
        amplitude: f64,
        /// Frequency (Hz).
        frequency: f64,
        /// Phase (rad).
        phase: f64,
        /// Offset.
        offset: f64,
    },
    /// Samples `(times[i], values[i])`, times strictly increasing; held constant outside.
    Table {
        /// Sample times (s), strictly increasing.
        times: Vec<f64>,
        /// Sample values.
        values: Vec<f64>,
        /// Interpolation between samples.
        interpolation: Interpolation,
    },
}

impl Profile {
    /// Checks a table is well formed (same lengths, at least one sample, increasing times).
    pub fn validate(&self) -> Result<(), String> {
        if let Profile::Table { times, values, .. } = self {
            if times.is_empty() || times.len() != values.len() {
                return Err(format!(
                    "a table needs as many times as values and at least one (got {} and {})",
                    times.len(),
                    values.len()
                ));
            }
            if let Some(w) = times.windows(2).find(|w| w[1] <= w[0]) {
                return Err(format!(
                    "table times must be strictly increasing ({} then {})",
                    w[0], w[1]
                ));
            }
            if times.iter().chain(values).any(|v| !v.is_finite()) {
                return Err("table entries must be finite".into());
            }
        }
        Ok(())
    }

    /// Value at time `t`.
    pub fn eval(&self, t: f64) -> f64 {
        match self {
            Profile::Constant(v) => *v,
            Profile::Step {
                time,
                before,
                after,
            } => {
                if t < *time {
                    *before
                } else {
                    *after
                }
            }
            Profile::Sinusoid {
                amplitude,
                frequency,
                phase,
                offset,
            } => offset + amplitude * (2.0 * std::f64::consts::PI * frequency * t + phase).sin(),
            Profile::Table {
                times,
                values,
                interpolation,
            } => {
                let n = times.len();
                if t <= times[0] {
                    return values[0];
                }
                if t >= times[n - 1] {
                    return values[n - 1];
                }
                let i = times.partition_point(|&s| s <= t) - 1;
                match interpolation {
                    Interpolation::Hold => values[i],
                    Interpolation::Linear => {
                        let w = (t - times[i]) / (times[i + 1] - times[i]);
                        values[i] + w * (values[i + 1] - values[i])
                    }
                    Interpolation::Smooth => {
                        let w = (t - times[i]) / (times[i + 1] - times[i]);
                        let w = w * w * w * (10.0 + w * (-15.0 + 6.0 * w));
                        values[i] + w * (values[i + 1] - values[i])
                    }
                }
            }
        }
    }

    /// For a step: (time, before, after); used by step-response metrics.
    pub fn as_step(&self) -> Option<(f64, f64, f64)> {
        match self {
            Profile::Step {
                time,
                before,
                after,
            } => Some((*time, *before, *after)),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_interpolates_and_holds() {
        let p = Profile::Table {
            times: vec![0.0, 1.0, 3.0],
            values: vec![0.0, 2.0, 0.0],
            interpolation: Interpolation::Linear,
        };
        assert_eq!(p.eval(-1.0), 0.0);
        assert!((p.eval(0.5) - 1.0).abs() < 1e-15);
        assert!((p.eval(2.0) - 1.0).abs() < 1e-15);
        assert_eq!(p.eval(9.0), 0.0);
        let h = Profile::Table {
            times: vec![0.0, 1.0],
            values: vec![1.0, 2.0],
            interpolation: Interpolation::Hold,
        };
        assert_eq!(h.eval(0.99), 1.0);
        assert_eq!(h.eval(1.0), 2.0);
    }

    #[test]
    fn sinusoid_and_step() {
        let s = Profile::Sinusoid {
            amplitude: 2.0,
            frequency: 0.5,
            phase: 0.0,
            offset: 0.0,
        };
        assert!((s.eval(0.5) - 2.0).abs() < 1e-12);
        let st = Profile::Step {
            time: 1.0,
            before: 0.0,
            after: 3.0,
        };
        assert_eq!(st.eval(0.999), 0.0);
        assert_eq!(st.eval(1.0), 3.0);
    }

    #[test]
    fn bad_tables_are_rejected() {
        let p = Profile::Table {
            times: vec![0.0, 0.0],
            values: vec![1.0, 2.0],
            interpolation: Interpolation::Linear,
        };
        assert!(p.validate().unwrap_err().contains("strictly increasing"));
        let q = Profile::Table {
            times: vec![0.0],
            values: vec![],
            interpolation: Interpolation::Linear,
        };
        assert!(q.validate().is_err());
    }
}
