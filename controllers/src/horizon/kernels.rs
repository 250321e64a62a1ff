//! Dense kernels of the condensing: column-major matrix-vector products with fixed-size
//! inner loops, and the Hessian of the move responses by a backward sweep.

use super::problem::{DiscreteModel, MpcProblem};
use nalgebra::DMatrix;

/// `y = A x` (or `y += A x`) for a column-major `A` with `y.len()` rows; `A`'s first `x.len()`
/// columns are used.
#[inline]
pub(crate) fn gemv_cm(y: &mut [f64], a: &[f64], x: &[f64], accumulate: bool) {
    if !accumulate {
        y.fill(0.0);
    }
    // Short columns get loops of a fixed length (unrolled by the compiler).
    match y.len() {
        1 => gemv_fixed::<1>(y, a, x),
        2 => gemv_fixed::<2>(y, a, x),
        3 => gemv_fixed::<3>(y, a, x),
        4 => gemv_fixed::<4>(y, a, x),
        6 => gemv_fixed::<6>(y, a, x),
        rows => {
            for (col, &xv) in a.chunks_exact(rows).zip(x) {
                for (yv, &av) in y.iter_mut().zip(col) {
                    *yv += av * xv;
                }
            }
        }
    }
}

#[inline]
pub(crate) fn gemv_fixed<const R: usize>(y: &mut [f64], a: &[f64], x: &[f64]) {
    let y: &mut [f64; R] = y.try_into().expect("y has R entries");
    for (col, &xv) in a.chunks_exact(R).zip(x) {
        for (yv, &av) in y.iter_mut().zip(col) {
            *yv += av * xv;
        }
    }
}

/// `y += alpha A' x` for a column-major `A` with `x.len()` rows; `A`'s first `y.len()` columns.
#[inline]
pub(crate) fn gemv_t_cm(y: &mut [f64], a: &[f64], x: &[f64], alpha: f64) {
    // Short columns get loops of a fixed length (unrolled by the compiler).
    match x.len() {
        1 => gemv_t_fixed::<1>(y, a, x, alpha),
        2 => gemv_t_fixed::<2>(y, a, x, alpha),
        3 => gemv_t_fixed::<3>(y, a, x, alpha),
        4 => gemv_t_fixed::<4>(y, a, x, alpha),
        6 => gemv_t_fixed::<6>(y, a, x, alpha),
        _ => {
            for (yv, col) in y.iter_mut().zip(a.chunks_exact(x.len())) {
                *yv += alpha * col.iter().zip(x).map(|(c, v)| c * v).sum::<f64>();
            }
        }
    }
}

#[inline]
pub(crate) fn gemv_t_fixed<const R: usize>(y: &mut [f64], a: &[f64], x: &[f64], alpha: f64) {
    let x: &[f64; R] = x.try_into().expect("x has R entries");
    for (yv, col) in y.iter_mut().zip(a.chunks_exact(R)) {
        let mut v = 0.0;
        for (c, xv) in col.iter().zip(x) {
            v += c * xv;
        }
        *yv += alpha * v;
    }
}

/// `H_v`, the moves' block of the condensed Hessian (`1/2 v'Hv`), by a backward recursion over
/// the horizon instead of the dense product `2 S'WS` of the stacked maps.
///
/// On `xi_t = [x_t; U_{t-1}]` (zero at `t = 0` for the quadratic part) the moves give
/// `xi_{t+1} = F xi_t + G v_t` (`t < Nc`, `F = [[A - BK, 0], [-K, 0]]`, `G = [B; I]`) and the
/// held inputs `xi_{t+1} = F_h xi_t` (`F_h = [[A, B], [0, I]]`). The cost of a move stage is
/// `xi'Q xi + 2 v'S xi + v'(R + R_du) v` with `U_t = L xi + v`, `U_t - U_{t-1} = D xi + v`
/// (`L = [-K, 0]`, `D = [-K, -I]`: `Q = diag(W, 0) + L'RL + D'R_du D`, `S = RL + R_du D`), of a
/// held stage `diag(W, 0) + diag(0, R)`, of `Np` `diag(P or W, 0)`. With the cost-to-go
/// `P_t = Q_t + F_t' P_{t+1} F_t`: `H_rr / 2 = R + R_du + G'P_{r+1}G` and, for `s < r`,
/// `H_rs / 2 = (S + G'P_{r+1}F) F^{r-s-1} G`, where `F^k G = [W_x(k); W_u(k)]` (the maps' blocks).
/// Cost `O(Np (nx + nu)^3 + Nc^2 (nx + nu) nu^2)` against `O(Np nx Nc^2 nu^2)` for the product.
#[allow(clippy::too_many_arguments)]
pub(crate) fn move_hessian(
    p: &MpcProblem,
    m: &DiscreteModel,
    k: &DMatrix<f64>,
    acl: &DMatrix<f64>,
    weight_x: &DMatrix<f64>,
    wx: &DMatrix<f64>,
    wu: &DMatrix<f64>,
    h: &mut DMatrix<f64>,
) {
    let (nx, nu, np, nc) = (p.nx(), p.nu(), p.np, p.nc);
    let na = nx + nu;
    let mut f = DMatrix::<f64>::zeros(na, na);
    f.view_mut((0, 0), (nx, nx)).copy_from(acl);
    f.view_mut((nx, 0), (nu, nx)).copy_from(&(-k));
    let mut fh = DMatrix::<f64>::zeros(na, na);
    fh.view_mut((0, 0), (nx, nx)).copy_from(&m.a);
    fh.view_mut((0, nx), (nx, nu)).copy_from(&m.b);
    fh.view_mut((nx, nx), (nu, nu)).fill_with_identity();
    let mut g = DMatrix::<f64>::zeros(na, nu);
    g.view_mut((0, 0), (nx, nu)).copy_from(&m.b);
    g.view_mut((nx, 0), (nu, nu)).fill_with_identity();
    let mut l = DMatrix::<f64>::zeros(nu, na);
    l.view_mut((0, 0), (nu, nx)).copy_from(&(-k));
    let mut d = l.clone();
    for i in 0..nu {
        d[(i, nx + i)] = -1.0;
    }
    let embed = |w: &DMatrix<f64>| {
        let mut e = DMatrix::<f64>::zeros(na, na);
        e.view_mut((0, 0), (nx, nx)).copy_from(w);
        e
    };
    let q_move = embed(weight_x) + l.tr_mul(&(&p.r * &l)) + d.tr_mul(&(&p.r_du * &d));
    let mut q_held = embed(weight_x);
    {
        let mut blk = q_held.view_mut((nx, nx), (nu, nu));
        blk += &p.r;
    }
    let s_move = &p.r * &l + &p.r_du * &d;
    let r_move = &p.r + &p.r_du;
    let mut pk = embed(p.terminal.as_ref().unwrap_or(weight_x));
    // Column-major slices from here on (small matrices: plain loops on contiguous columns beat
    // the generic products).
    let n = h.nrows();
    let h = h.as_mut_slice();
    let (f, fh, g) = (f.as_slice(), fh.as_slice(), g.as_slice());
    let (q_move, q_held) = (q_move.as_slice(), q_held.as_slice());
    let (s_move, r_move) = (s_move.as_slice(), r_move.as_slice());
    // Rows of [W_x; W_u] (the blocks F^k G side by side), contiguous: wrow[a nv + c] = W[a, c].
    let nv = nc * nu;
    let mut wrow = vec![0.0; na * nv];
    for c in 0..nv {
        for a in 0..nx {
            wrow[a * nv + c] = wx[(a, c)];
        }
        for a in 0..nu {
            wrow[(nx + a) * nv + c] = wu[(a, c)];
        }
    }
    let parts = HessianParts {
        nx,
        nu,
        np,
        nc,
        f,
        fh,
        g,
        q_move,
        q_held,
        s_move,
        r_move,
        wrow: &wrow,
    };
    // Small fixed sizes get their own copy of the loops (unrolled by the compiler).
    let pk = pk.as_mut_slice();
    match na {
        2 => hessian_sweep::<2>(&parts, pk, h, n),
        3 => hessian_sweep::<3>(&parts, pk, h, n),
        4 => hessian_sweep::<4>(&parts, pk, h, n),
        5 => hessian_sweep::<5>(&parts, pk, h, n),
        6 => hessian_sweep::<6>(&parts, pk, h, n),
        _ => hessian_sweep::<0>(&parts, pk, h, n),
    }
}

/// The fixed data of [`move_hessian`]'s sweep (column-major slices).
pub(crate) struct HessianParts<'a> {
    pub(crate) nx: usize,
    pub(crate) nu: usize,
    pub(crate) np: usize,
    pub(crate) nc: usize,
    pub(crate) f: &'a [f64],
    pub(crate) fh: &'a [f64],
    pub(crate) g: &'a [f64],
    pub(crate) q_move: &'a [f64],
    pub(crate) q_held: &'a [f64],
    pub(crate) s_move: &'a [f64],
    pub(crate) r_move: &'a [f64],
    pub(crate) wrow: &'a [f64],
}

/// The backward sweep of [`move_hessian`] from `pk = P_Np` (overwritten), writing `h` (`n x n`).
/// `NA` is `nx + nu` when known at compile time, 0 otherwise.
pub(crate) fn hessian_sweep<const NA: usize>(
    hp: &HessianParts,
    pk: &mut [f64],
    h: &mut [f64],
    n: usize,
) {
    let HessianParts {
        nx,
        nu,
        np,
        nc,
        f,
        fh,
        g,
        q_move,
        q_held,
        s_move,
        r_move,
        wrow,
    } = *hp;
    let na = if NA == 0 { nx + nu } else { NA };
    debug_assert_eq!(na, nx + nu);
    let nv = nc * nu;
    let mut pf = vec![0.0; na * na];
    let mut pg = vec![0.0; na * nu];
    // (S + G'P F)', na x nu.
    let mut mt = vec![0.0; na * nu];
    let mut y = vec![0.0; nv];
    // out = a b (a: na x na, b: na x cols, column-major).
    let mul = |out: &mut [f64], a: &[f64], b: &[f64]| {
        for (oc, bc) in out.chunks_exact_mut(na).zip(b.chunks_exact(na)) {
            let mut cols = a.chunks_exact(na).zip(bc);
            if let Some((ac, &bv)) = cols.next() {
                for (o, &av) in oc.iter_mut().zip(ac) {
                    *o = av * bv;
                }
            }
            for (ac, &bv) in cols {
                for (o, &av) in oc.iter_mut().zip(ac) {
                    *o += av * bv;
                }
            }
        }
    };
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    for t in (1..=np).rev() {
        // Here pk = P_t.
        if t <= nc {
            let r = t - 1;
            mul(&mut pg, pk, g);
            // Diagonal block R + R_du + G'P G (symmetrised; lower triangle mirrored).
            for j in 0..nu {
                for i in j..nu {
                    let gi = &g[i * na..(i + 1) * na];
                    let gj = &g[j * na..(j + 1) * na];
                    let pgi = &pg[i * na..(i + 1) * na];
                    let pgj = &pg[j * na..(j + 1) * na];
                    let v =
                        (r_move[j * nu + i] + r_move[i * nu + j]) + (dot(gi, pgj) + dot(gj, pgi));
                    h[(r * nu + j) * n + r * nu + i] = v;
                    h[(r * nu + i) * n + r * nu + j] = v;
                }
            }
            if r > 0 {
                // mt = (S + (P G)' F)' = S' + F' P G (P symmetric).
                for i in 0..nu {
                    let pgi = &pg[i * na..(i + 1) * na];
                    for (a, fa) in f.chunks_exact(na).enumerate() {
                        mt[i * na + a] = s_move[a * nu + i] + dot(fa, pgi);
                    }
                }
                // Row i of H_rs / 2 for all s < r at once: y = mt_i' [W(0) .. W(r-1)].
                let len = r * nu;
                for i in 0..nu {
                    let m_i = &mt[i * na..(i + 1) * na];
                    let y = &mut y[..len];
                    for (yc, &wv) in y.iter_mut().zip(&wrow[..len]) {
                        *yc = m_i[0] * wv;
                    }
                    for (a, &ma) in m_i.iter().enumerate().skip(1) {
                        for (yc, &wv) in y.iter_mut().zip(&wrow[a * nv..a * nv + len]) {
                            *yc += ma * wv;
                        }
                    }
                    for s in 0..r {
                        for j in 0..nu {
                            let v = 2.0 * y[(r - s - 1) * nu + j];
                            let (row, col) = (r * nu + i, s * nu + j);
                            h[col * n + row] = v;
                            h[row * n + col] = v;
                        }
                    }
                }
            }
        }
        if t > 1 {
            // P_{t-1} = Q + F' P_t F (lower triangle computed, mirrored). The moves' F has zero
            // columns for U_prev: F'PF lives in the leading nx x nx block.
            let (q, ft, cols) = if t - 1 < nc {
                (q_move, f, nx)
            } else {
                (q_held, fh, na)
            };
            mul(&mut pf[..na * cols], pk, &ft[..na * cols]);
            pk.copy_from_slice(q);
            for (j, pfj) in pf[..na * cols].chunks_exact(na).enumerate() {
                for (i, fi) in ft[..na * cols].chunks_exact(na).enumerate().skip(j) {
                    let v = q[j * na + i] + dot(fi, pfj);
                    pk[j * na + i] = v;
                    pk[i * na + j] = v;
                }
            }
        }
    }
}

/// The upper triangle of `H[..c, ..c] += s M' W M` for a column-major `M` (`r` rows, its first
/// `c` columns used) and a symmetric `W` (`r x r`), `H` column-major with `ld` rows; `wm` is a
/// workspace of at least `r c` entries. Only the leading `c` columns are touched, so the zero
/// tail of a move response costs nothing.
#[allow(clippy::too_many_arguments)]
pub(crate) fn add_congruence_upper(
    h: &mut [f64],
    ld: usize,
    m: &[f64],
    r: usize,
    c: usize,
    w: &[f64],
    s: f64,
    wm: &mut [f64],
) {
    if r == 0 || c == 0 {
        return;
    }
    let wm = &mut wm[..r * c];
    for (out, col) in wm.chunks_exact_mut(r).zip(m.chunks_exact(r)) {
        gemv_cm(out, w, col, false);
    }
    for (j, wj) in wm.chunks_exact(r).enumerate() {
        gemv_t_cm(&mut h[j * ld..j * ld + j + 1], m, wj, s);
    }
}
