//! Tests of the transcriptions' helpers.

use super::*;

/// The envelope Cholesky test agrees with nalgebra's dense Cholesky on banded, arrow-shaped
/// and dense symmetric matrices, definite and indefinite, with and without `rho g`.
#[test]
fn envelope_cholesky_agrees_with_the_dense_one() {
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let n = 30;
    let mut agreed = [0usize; 2];
    for case in 0..60 {
        let band = [2, 5, n][case % 3];
        let arrow = case % 4 == 0;
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut g = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for j in 0..=i {
                if i - j <= band || (arrow && i >= n - 3) {
                    let v = rnd();
                    a[(i, j)] = v;
                    a[(j, i)] = v;
                    if i - j <= band / 2 {
                        g[(i, j)] = rnd();
                    }
                }
            }
        }
        // Shift the diagonal around the definiteness boundary.
        let shift = (case % 5) as f64 * 0.6;
        for i in 0..n {
            a[(i, i)] += shift;
        }
        // g g' keeps the band of g (lower, half the width).
        let gg = &g * g.transpose();
        let rho = 0.1 * (case % 3) as f64;
        let dense = (&a + &gg * rho).cholesky().is_some();
        let first = envelope(n, &[&a, &gg]);
        let mut work = vec![0.0; n * n];
        let env = positive_definite(&a, Some((&gg, rho)), &first, &mut work);
        assert_eq!(env, dense, "case {case}");
        agreed[dense as usize] += 1;
    }
    // Both verdicts occurred.
    assert!(agreed[0] > 5 && agreed[1] > 5, "{agreed:?}");
}
