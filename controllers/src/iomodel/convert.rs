//! Conversions: transfer function to step and impulse response; step <-> impulse.

use super::{poly, TransferFunction};

/// Step response `g_1 .. g_n` of `z^-d B / A`: the series of `z^-d B / (A Delta)` from `z^-1` on.
pub fn step_coefficients(tf: &TransferFunction, n: usize) -> Vec<f64> {
    let den = poly::mul(&tf.a, &poly::DELTA);
    poly::series(&tf.delayed_b(), &den, n + 1)[1..].to_vec()
}

/// Impulse response `h_1 .. h_n` of `z^-d B / A`: the series of `z^-d B / A` from `z^-1` on.
pub fn impulse_coefficients(tf: &TransferFunction, n: usize) -> Vec<f64> {
    poly::series(&tf.delayed_b(), &tf.a, n + 1)[1..].to_vec()
}

/// `h_k = g_k - g_(k-1)` (`g_0 = 0`).
pub fn step_to_impulse(g: &[f64]) -> Vec<f64> {
    let mut prev = 0.0;
    g.iter()
        .map(|&v| {
            let h = v - prev;
            prev = v;
            h
        })
        .collect()
}

/// `g_k = h_1 + ... + h_k`.
pub fn impulse_to_step(h: &[f64]) -> Vec<f64> {
    let mut acc = 0.0;
    h.iter()
        .map(|&v| {
            acc += v;
            acc
        })
        .collect()
}
