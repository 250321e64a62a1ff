//! What step- and impulse-response models share: a cube `c[output][input][k]` of sequences of
//! one length with a stated settling length `N`, and the check that a response has died out by
//! `N` (each model says what "died out" means for it).

use super::{check_cube, ModelError};

/// Checks the cube's shape (named `key`) and `1 <= settling <= len`.
pub(super) fn validate(c: &[Vec<Vec<f64>>], key: &str, settling: usize) -> Result<(), ModelError> {
    let (_, _, len) = check_cube(c, key)?;
    if settling < 1 || settling > len {
        return Err(ModelError::new(
            "settling",
            format!("must be in 1..={len} (the number of samples given), got {settling}"),
        ));
    }
    Ok(())
}

/// Checks every sequence has settled by sample `n`: `moved(s, n)`, how far it moves after `n`,
/// is at most `tolerance` times its largest `|value|`. Needs at least one sample past `n`; the
/// error names `settling` and says, for the pair `(j, i)` that failed, `failure(j, i, moved,
/// scale)`.
pub(super) fn check_settled(
    c: &[Vec<Vec<f64>>],
    n: usize,
    tolerance: f64,
    moved: impl Fn(&[f64], usize) -> f64,
    failure: impl Fn(usize, usize, f64, f64) -> String,
) -> Result<(), ModelError> {
    let len = c[0][0].len();
    if len <= n {
        return Err(ModelError::new(
            "settling",
            format!(
                "the response has {len} samples and the stated settling length is {n}: give samples past it so that settling can be checked"
            ),
        ));
    }
    for (i, row) in c.iter().enumerate() {
        for (j, s) in row.iter().enumerate() {
            let scale = s.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            let dev = moved(s, n);
            if dev > tolerance * scale {
                return Err(ModelError::new("settling", failure(j, i, dev, scale)));
            }
        }
    }
    Ok(())
}

/// The cube with `f` applied to each sequence.
pub(super) fn map(c: &[Vec<Vec<f64>>], f: impl Fn(&[f64]) -> Vec<f64>) -> Vec<Vec<Vec<f64>>> {
    c.iter()
        .map(|row| row.iter().map(|s| f(s)).collect())
        .collect()
}
