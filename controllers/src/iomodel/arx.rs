//! Least-squares ARX identification: `A(z^-1) y(t) = z^-d B(z^-1) u(t) + e(t)` of a stated order
//! `(na, nb)` and delay `d` from input/output samples.
//!
//! Regression `y(t) = phi(t)' theta + e(t)` with
//! `phi(t) = [-y(t-1) .. -y(t-na), u(t-d) .. u(t-d-nb+1)]`, `theta = [a_1 .. a_na, b_0 .. b_(nb-1)]`,
//! over every `t` whose regressor lies inside the record; solved by the normal equations
//! (`Phi'Phi theta = Phi'y`, one pass over the data, Cholesky). The fit reports the one-step
//! residuals and two normalised RMS errors, `|y - y^| / |y - mean(y)|` of the one-step prediction
//! and of the simulation of the fitted model from the measured initial outputs (0 is a perfect
//! fit; the "fit %" of other tools is `100 (1 - nrmse)`).

use super::{ModelError, TransferFunction};
use nalgebra::{DMatrix, DVector};

/// The result of [`fit_arx`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArxFit {
    /// The fitted model `z^-d B / A`.
    pub model: TransferFunction,
    /// `[a_1 .. a_na, b_0 .. b_(nb-1)]`.
    pub theta: Vec<f64>,
    /// One-step residuals `e(t) = y(t) - phi(t)' theta`, `t = first ..` (see `first`).
    pub residual: Vec<f64>,
    /// First sample of the regression (`max(na, d + nb - 1)`).
    pub first: usize,
    /// RMS of the residuals.
    pub residual_rms: f64,
    /// Normalised RMS error of the one-step prediction.
    pub nrmse_prediction: f64,
    /// Normalised RMS error of the simulated fitted model.
    pub nrmse_simulation: f64,
}

/// Fits an ARX model with `na >= 0` denominator and `nb >= 1` numerator coefficients, delay
/// `delay >= 1`, to the samples `u`, `y` (same length). Errors name `na`, `nb`, `delay`, `u` or
/// `y`.
pub fn fit_arx(
    u: &[f64],
    y: &[f64],
    na: usize,
    nb: usize,
    delay: usize,
) -> Result<ArxFit, ModelError> {
    if nb == 0 {
        return Err(ModelError::new("nb", "must be >= 1"));
    }
    if delay == 0 {
        return Err(ModelError::new(
            "delay",
            "must be >= 1 (the input acts one sample later at the earliest)",
        ));
    }
    if u.len() != y.len() {
        return Err(ModelError::new(
            "u",
            format!("{} input samples for {} output samples", u.len(), y.len()),
        ));
    }
    if let Some(i) = u.iter().position(|v| !v.is_finite()) {
        return Err(ModelError::new("u", format!("sample {i} is not finite")));
    }
    if let Some(i) = y.iter().position(|v| !v.is_finite()) {
        return Err(ModelError::new("y", format!("sample {i} is not finite")));
    }
    let p = na + nb;
    let first = na.max(delay + nb - 1);
    let n = y.len();
    if n < first + p {
        return Err(ModelError::new(
            "y",
            format!(
                "{n} samples are too few for {p} parameters starting at sample {first} (need at least {})",
                first + p
            ),
        ));
    }
    let mut phi = vec![0.0; p];
    let fill = |t: usize, phi: &mut [f64]| {
        for i in 0..na {
            phi[i] = -y[t - 1 - i];
        }
        for k in 0..nb {
            phi[na + k] = u[t - delay - k];
        }
    };
    // Normal equations: lower triangle accumulated in one pass.
    let mut m = DMatrix::<f64>::zeros(p, p);
    let mut v = DVector::<f64>::zeros(p);
    for (t, &yt) in y.iter().enumerate().skip(first) {
        fill(t, &mut phi);
        for i in 0..p {
            let pi = phi[i];
            v[i] += pi * yt;
            for j in 0..=i {
                m[(i, j)] += pi * phi[j];
            }
        }
    }
    for i in 0..p {
        for j in 0..i {
            m[(j, i)] = m[(i, j)];
        }
    }
    let chol = m.cholesky().ok_or_else(|| {
        ModelError::new(
            "u",
            "the data do not determine the parameters (the input is not persistently exciting for this order, or the record is constant)",
        )
    })?;
    let theta = chol.solve(&v);
    let theta: Vec<f64> = theta.iter().copied().collect();
    let mean = y[first..].iter().sum::<f64>() / (n - first) as f64;
    let spread = y[first..]
        .iter()
        .map(|v| (v - mean).powi(2))
        .sum::<f64>()
        .sqrt();
    let mut residual = Vec::with_capacity(n - first);
    let mut sse = 0.0;
    for (t, &yt) in y.iter().enumerate().skip(first) {
        fill(t, &mut phi);
        let e = yt - phi.iter().zip(&theta).map(|(a, b)| a * b).sum::<f64>();
        sse += e * e;
        residual.push(e);
    }
    // Simulation from the measured initial outputs.
    let mut ys = y.to_vec();
    let mut sse_sim = 0.0;
    for t in first..n {
        let mut v = 0.0;
        for i in 0..na {
            v -= theta[i] * ys[t - 1 - i];
        }
        for k in 0..nb {
            v += theta[na + k] * u[t - delay - k];
        }
        ys[t] = v;
        sse_sim += (y[t] - v).powi(2);
    }
    let norm = |s: f64| {
        if spread > 0.0 {
            s.sqrt() / spread
        } else {
            f64::INFINITY
        }
    };
    let mut a = vec![1.0];
    a.extend_from_slice(&theta[..na]);
    Ok(ArxFit {
        model: TransferFunction {
            b: theta[na..].to_vec(),
            a,
            delay,
        },
        residual_rms: (sse / (n - first) as f64).sqrt(),
        nrmse_prediction: norm(sse),
        nrmse_simulation: norm(sse_sim),
        theta,
        residual,
        first,
    })
}
