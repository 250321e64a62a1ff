//! The condensing of a time-varying horizon problem: with the linearised dynamics
//! `dx_{k+1} = A_k dx_k + B_k dU_j(k) + c_k`, `dx_0 = 0` and move blocking `j(k)`, the states as
//! affine functions of the free moves, `dx_k = S_k dU + f_k`, through
//! `S_{k+1} = A_k S_k + B_k E_j(k)`, `f_{k+1} = A_k f_k + c_k`.

use nalgebra::{DMatrix, DVector};

/// The sensitivities `S_k` (nx x `Nc nu`) and free responses `f_k`, k = 0..=Np.
#[derive(Debug, Clone)]
pub struct Sensitivities {
    /// `S_k`.
    pub sx: Vec<DMatrix<f64>>,
    /// `f_k`.
    pub fx: Vec<DVector<f64>>,
}

/// The sensitivities of `a[k]`, `b[k]`, `c[k]` (k = 0..Np-1) with `nc` free moves; sample `k`
/// uses move `block(k)`.
pub fn sensitivities(
    a: &[DMatrix<f64>],
    b: &[DMatrix<f64>],
    c: &[DVector<f64>],
    nc: usize,
    block: impl Fn(usize) -> usize,
) -> Sensitivities {
    let np = a.len();
    let (nx, nu) = b.first().map_or((0, 0), |b| b.shape());
    let nv = nc * nu;
    let mut sx: Vec<DMatrix<f64>> = Vec::with_capacity(np + 1);
    let mut fx: Vec<DVector<f64>> = Vec::with_capacity(np + 1);
    sx.push(DMatrix::zeros(nx, nv));
    fx.push(DVector::zeros(nx));
    for k in 0..np {
        let j = block(k);
        let mut s = &a[k] * &sx[k];
        {
            let mut blk = s.view_mut((0, j * nu), (nx, nu));
            blk += &b[k];
        }
        sx.push(s);
        fx.push(&a[k] * &fx[k] + &c[k]);
    }
    Sensitivities { sx, fx }
}
