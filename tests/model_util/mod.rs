//! Shared helpers of the model tests: robots, a tiny deterministic generator, comparisons.
#![allow(dead_code)]

use mpc_testbed::model::{rnea, Data, Model, RneaPartials, RootJoint};
use mpc_testbed::robot::{load_urdf, parse_urdf_str, RobotDescription};
use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use std::path::{Path, PathBuf};

pub fn asset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

pub fn robot(name: &str) -> RobotDescription {
    load_urdf(&asset(name), &Default::default()).expect("asset loads")
}

pub fn model(name: &str, root: RootJoint) -> Model {
    Model::new(&robot(name), root).expect("model builds")
}

/// tests/data/double_pendulum.urdf: planar double pendulum hanging along -z, joints about y.
pub fn double_pendulum() -> RobotDescription {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/double_pendulum.urdf"),
    )
    .expect("test URDF");
    parse_urdf_str(
        &text,
        Path::new("tests/data/double_pendulum.urdf"),
        &Default::default(),
    )
    .expect("parses")
}

/// A small deterministic linear congruential generator (Knuth's MMIX constants).
pub struct Lcg(u64);

impl Lcg {
    pub fn new(seed: u64) -> Self {
        Lcg(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407))
    }
    /// Uniform in [0, 1).
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    pub fn vector(&mut self, n: usize, scale: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform(-scale, scale))
    }
}

/// A random configuration: joints in [-pi, pi], a random unit quaternion and position for a
/// floating root, random x, y, yaw for a planar one.
pub fn random_q(model: &Model, rng: &mut Lcg) -> DVector<f64> {
    let mut q = rng.vector(model.nq, std::f64::consts::PI);
    if model.root == RootJoint::Floating {
        let n = q.rows(3, 4).norm();
        for i in 3..7 {
            q[i] /= n;
        }
    }
    q
}

/// Largest absolute entry of `a - b`.
pub fn max_abs_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).abs().max()
}

pub fn max_abs_diff_v(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    assert_eq!(a.len(), b.len());
    (a - b).abs().max()
}

/// Every (robot, root) pair the identity tests run on.
pub fn all_models() -> Vec<(String, Model)> {
    let mut out = Vec::new();
    for (file, roots) in [
        (
            "cart_pendulum.urdf",
            &[RootJoint::Fixed, RootJoint::Floating][..],
        ),
        ("pendulum.urdf", &[RootJoint::Fixed][..]),
        (
            "planar_satellite.urdf",
            &[RootJoint::Fixed, RootJoint::Floating, RootJoint::Planar][..],
        ),
        (
            "spatial_satellite.urdf",
            &[RootJoint::Fixed, RootJoint::Floating, RootJoint::Planar][..],
        ),
    ] {
        for &root in roots {
            if file == "cart_pendulum.urdf" && root == RootJoint::Floating {
                // the massless rail cannot float
                continue;
            }
            out.push((format!("{file} ({root:?})"), model(file, root)));
        }
    }
    for (file, roots) in [
        (
            "ros/ur5_description/urdf/ur5.urdf",
            &[RootJoint::Fixed, RootJoint::Floating][..],
        ),
        (
            "ros/rrbot_description/urdf/rrbot.urdf",
            &[RootJoint::Fixed][..],
        ),
        ("ros/leg_description/urdf/leg.urdf", &[RootJoint::Fixed][..]),
    ] {
        for &root in roots {
            out.push((format!("{file} ({root:?})"), model(file, root)));
        }
    }
    out.push((
        "double pendulum (Fixed)".into(),
        Model::new(&double_pendulum(), RootJoint::Fixed).unwrap(),
    ));
    out
}

/// Max over entries of |a - b| / (1 + |b|).
pub fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    a.zip_map(b, |x, y| (x - y).abs() / (1.0 + y.abs())).max()
}

/// The reference for the analytical RNEA derivatives: num-dual's `Dual64` through the generic
/// inverse dynamics [`rnea`], one direction per pass, seeding each `q`, `v` and `a` entry in
/// turn (`dtau/da` is the mass matrix). Independent of the analytical pass and of CRBA.
pub fn rnea_partials_dual(model: &Model, q: &[f64], v: &[f64], a: &[f64]) -> RneaPartials {
    let (nq, nv) = (model.nq, model.nv);
    let mut data = Data::<Dual64>::new(model);
    let mut tau = vec![Dual64::from_re(0.0); nv];
    // column `c` of [q, v, a]: the derivative of tau along it, and tau itself
    let mut column = |c: usize| {
        let seed = |x: &[f64], off: usize| -> Vec<Dual64> {
            x.iter()
                .enumerate()
                .map(|(i, &xi)| Dual64::new(xi, if off + i == c { 1.0 } else { 0.0 }))
                .collect()
        };
        let (qd, vd, ad) = (seed(q, 0), seed(v, nq), seed(a, nq + nv));
        rnea(model, &mut data, &qd, &vd, &ad, None, &mut tau).expect("lengths checked");
        (
            DVector::from_fn(nv, |r, _| tau[r].eps),
            DVector::from_fn(nv, |r, _| tau[r].re),
        )
    };
    let cols: Vec<(DVector<f64>, DVector<f64>)> = (0..nq + 2 * nv).map(&mut column).collect();
    let block = |from: usize, n: usize| DMatrix::from_fn(nv, n, |r, c| cols[from + c].0[r]);
    RneaPartials {
        tau: cols[0].1.clone(),
        dq: block(0, nq),
        dv: block(nq, nv),
        mass: block(nq + nv, nv),
    }
}
