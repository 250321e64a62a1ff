//! Reference preview and the first-order reference trajectory.
//!
//! Two forms, equal for a constant setpoint (`w(t+j) = r - alpha^j (r - y(t))`):
//! - [`filtered`] (MAC, DMC, GPC, EPSAC, EHAC): `w(t) = y(t)`,
//!   `w(t+j) = alpha w(t+j-1) + (1 - alpha) r(t+j)`, the previewed setpoint through a first-order
//!   filter started at the measured output;
//! - [`exponential`] (PFC): `w(t+j) = r(t+j) - alpha^j (r(t) - y(t))`, the present error decaying
//!   exponentially around the previewed setpoint (a ramp setpoint is followed without lag).
//!
//! `alpha = 0` gives the setpoint preview itself.

/// Fills `out[j - n1] = w(t+j)`, `j = n1 ..= n2`, of the filtered form; `r(j)` is the setpoint
/// `j` samples ahead, `y` the measured output.
#[inline]
pub fn filtered(
    alpha: f64,
    y: f64,
    r: impl Fn(usize) -> f64,
    n1: usize,
    n2: usize,
    out: &mut [f64],
) {
    if alpha == 0.0 {
        for j in n1..=n2 {
            out[j - n1] = r(j);
        }
        return;
    }
    let mut w = y;
    for j in 1..=n2 {
        w = alpha * w + (1.0 - alpha) * r(j);
        if j >= n1 {
            out[j - n1] = w;
        }
    }
}

/// `w(t+j) = r_j - alpha^j (r_0 - y)` of the exponential form.
#[inline]
pub fn exponential(alpha: f64, y: f64, r_0: f64, r_j: f64, j: usize) -> f64 {
    r_j - alpha.powi(j as i32) * (r_0 - y)
}
