use super::*;

fn dv(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

/// Central differences of the discrete step (or of `f` when `dt` is `None`).
fn differenced(
    m: &Unicycle,
    x: &[f64],
    u: &[f64],
    dt: Option<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let eval = |x: &DVector<f64>, u: &DVector<f64>| match dt {
        Some(dt) => m.step(x, u, dt).unwrap(),
        None => m.f(x, u).unwrap(),
    };
    let h = 1e-6;
    let mut a = DMatrix::zeros(3, 3);
    let mut b = DMatrix::zeros(3, 2);
    for j in 0..3 {
        let (mut p, mut n) = (dv(x), dv(x));
        p[j] += h;
        n[j] -= h;
        a.set_column(j, &((eval(&p, &dv(u)) - eval(&n, &dv(u))) / (2.0 * h)));
    }
    for j in 0..2 {
        let (mut p, mut n) = (dv(u), dv(u));
        p[j] += h;
        n[j] -= h;
        b.set_column(j, &((eval(&dv(x), &p) - eval(&dv(x), &n)) / (2.0 * h)));
    }
    (a, b)
}

#[test]
fn euler_linearisation_is_the_papers_a_and_b() {
    let m = Unicycle::new(UnicycleMethod::Euler);
    let (t, th, v): (f64, f64, f64) = (0.1, 0.7, 0.4);
    let lin = m
        .linearize(&dv(&[1.0, -2.0, th]), &dv(&[v, 0.3]), Some(t))
        .unwrap();
    let a = DMatrix::from_row_slice(
        3,
        3,
        &[
            1.0,
            0.0,
            -v * th.sin() * t,
            0.0,
            1.0,
            v * th.cos() * t,
            0.0,
            0.0,
            1.0,
        ],
    );
    let b = DMatrix::from_row_slice(3, 2, &[th.cos() * t, 0.0, th.sin() * t, 0.0, 0.0, t]);
    assert!((lin.a - a).amax() < 1e-15);
    assert!((lin.b - b).amax() < 1e-15);
}

#[test]
fn jacobians_match_central_differences() {
    for method in [UnicycleMethod::Euler, UnicycleMethod::Rk4] {
        let m = Unicycle::new(method);
        for (x, u) in [
            ([0.0, 0.0, 0.0], [0.5, 0.0]),
            ([1.0, -1.0, 2.5], [0.3, -0.9]),
            ([-3.0, 2.0, -7.0], [-0.2, 1.7]),
        ] {
            for dt in [None, Some(0.1), Some(0.5)] {
                let lin = m.linearize(&dv(&x), &dv(&u), dt).unwrap();
                let (a, b) = differenced(&m, &x, &u, dt);
                assert!((&lin.a - a).amax() < 1e-8, "{method:?} {dt:?} A");
                assert!((&lin.b - b).amax() < 1e-8, "{method:?} {dt:?} B");
                let next = match dt {
                    Some(dt) => m.step(&dv(&x), &dv(&u), dt).unwrap(),
                    None => m.f(&dv(&x), &dv(&u)).unwrap(),
                };
                assert_eq!(lin.f0, next);
            }
        }
    }
}

/// With the input held the unicycle moves on a circular arc of radius `v / omega`.
#[test]
fn rk4_step_follows_the_exact_arc() {
    let (v, w, th, t): (f64, f64, f64, f64) = (0.5, 0.9, 0.4, 0.1);
    let exact = [
        v / w * ((th + w * t).sin() - th.sin()),
        -v / w * ((th + w * t).cos() - th.cos()),
        th + w * t,
    ];
    let rk4 = Unicycle::new(UnicycleMethod::Rk4)
        .step(&dv(&[0.0, 0.0, th]), &dv(&[v, w]), t)
        .unwrap();
    let euler = Unicycle::new(UnicycleMethod::Euler)
        .step(&dv(&[0.0, 0.0, th]), &dv(&[v, w]), t)
        .unwrap();
    let err = |s: &DVector<f64>| (0..3).map(|i| (s[i] - exact[i]).abs()).fold(0.0, f64::max);
    // RK4's local error is O(T^5); Euler's O(T^2) (about v w T^2 / 2).
    assert!(err(&rk4) < 1e-8, "{}", err(&rk4));
    let euler_bound = v * w * t * t / 2.0;
    assert!(err(&euler) > 0.5 * euler_bound && err(&euler) < 1.5 * euler_bound);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let m = Unicycle::new(UnicycleMethod::Rk4);
    assert!(matches!(
        m.step(&dv(&[0.0, f64::NAN, 0.0]), &dv(&[0.0, 0.0]), 0.1),
        Err(ModelError::NonFinite { .. })
    ));
    assert!(matches!(
        m.f(&dv(&[0.0, 0.0]), &dv(&[0.0, 0.0])),
        Err(ModelError::Dimension { .. })
    ));
    assert!(matches!(
        m.linearize(&dv(&[0.0, 0.0, 0.0]), &dv(&[0.0]), None),
        Err(ModelError::Dimension { .. })
    ));
}
