//! A robustness test as a user of the library writes one: the satellite rendezvous with the
//! controller's model given a base mass from 0.5x to 2x the true one. nmpc (offset-free, the
//! model's error estimated each step) keeps the tip within a fraction of a millimetre across the
//! grid; ampc (re-linearised, no disturbance model) degrades by an order of magnitude more.
//!
//! Measured on this grid: nmpc's mean tip error 1.7e-6 m at the true mass, 9.5e-5 m at the worst
//! (0.5x); ampc's 1.4e-4 m true, 2.1e-3 m worst. The bounds below keep a factor of two.

use mpc_testbed::report::summarize;
use mpc_testbed::study::Study;
use mpc_testbed::sweep::{self, Axis, Options, SweepDef, SweepRow};
use mpc_testbed::world::ControllerKind;
use std::path::Path;

const KEY: &str = "model.mismatch.link.base.mass";

fn tip_error(rows: &[SweepRow], controller: &str) -> Vec<(f64, f64, f64)> {
    rows.iter()
        .filter(|r| r.controller == controller)
        .map(|r| {
            assert!(
                r.ok(),
                "{} at {:?}: {} {:?}",
                controller,
                r.params,
                r.status,
                r.detail
            );
            let m = r.metrics.as_ref().unwrap();
            assert_eq!(m.signal.as_deref(), Some("tip_position"));
            (
                r.params[0].1.parse().unwrap(),
                m.error_mean.unwrap(),
                m.error_max.unwrap(),
            )
        })
        .collect()
}

#[test]
fn nmpc_holds_the_tip_under_base_mass_mismatch_and_ampc_degrades_more() {
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/satellite_rendezvous.toml");
    let def = SweepDef {
        world: world.clone(),
        controllers: vec!["nmpc".into(), "ampc".into()],
        set: vec![],
        axes: vec![Axis::Values {
            key: KEY.into(),
            values: ["0.5", "1.0", "2.0"].map(String::from).to_vec(),
        }],
        monte_carlo: None,
        metric: "error_mean".into(),
    };
    let result = sweep::run(&def, &Options::default()).unwrap();
    assert_eq!(result.rows.len(), 6);
    let nmpc = tip_error(&result.rows, "nmpc");
    let ampc = tip_error(&result.rows, "ampc");
    for &(mass, mean, max) in &nmpc {
        assert!(
            mean < 2e-4 && max < 1e-3,
            "nmpc at base mass x{mass}: {mean} {max}"
        );
    }
    let at = |v: &[(f64, f64, f64)], m: f64| v.iter().find(|x| x.0 == m).unwrap().1;
    let worst = |v: &[(f64, f64, f64)]| v.iter().map(|x| x.1).fold(0.0, f64::max);
    let growth_nmpc = worst(&nmpc) - at(&nmpc, 1.0);
    let growth_ampc = worst(&ampc) - at(&ampc, 1.0);
    assert!(
        growth_ampc > 5.0 * growth_nmpc,
        "ampc's error grows by {growth_ampc} m, nmpc's by {growth_nmpc} m"
    );

    // A second way to the same row: the world loaded with the override and run directly.
    let study = Study::load(&world, &[format!("{KEY}=2.0")]).unwrap();
    let direct = summarize(&study, &study.run(ControllerKind::Ampc).unwrap());
    let direct = direct.tracking_error.positions["tip_position"].mean_norm;
    assert_eq!(direct, at(&ampc, 2.0));
}
