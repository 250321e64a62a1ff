//! Fuzzing the URDF loader in process: valid documents mutated element by element (see
//! tests/fuzz/urdf_gen.rs), each parsed, validated, built into a model for every root and into a
//! plant stepped a few times. A case passes unless something panics (an abort or a stack
//! overflow ends the test binary, which fails it too).
//!
//! Quick run: `cargo test --release --test fuzz_urdf` (a few thousand cases). Campaign:
//! `FUZZ_CASES=1000000 cargo test --release --test fuzz_urdf -- --ignored --test-threads 1`.

mod fuzz;

use fuzz::urdf_gen::{mutate, urdf_text, valid_elements, Mutation};
use proptest::prelude::*;

proptest! {
    #![proptest_config(fuzz::config(3000))]
    #[test]
    fn mutated_urdf_never_panics(text in urdf_text(4)) {
        fuzz::check_urdf(&text);
    }
}

proptest! {
    #![proptest_config(fuzz::campaign(1_000_000))]
    #[test]
    #[ignore]
    fn campaign_mutated_urdf_never_panics(text in urdf_text(8)) {
        fuzz::check_urdf(&text);
    }
}

#[test]
fn the_unmutated_documents_load() {
    use mpc_testbed::robot::{parse_urdf_str, LoadOptions};
    for tree in [false, true] {
        let text = mutate(valid_elements(6, tree, &[0, 1, 2, 3]), &[]);
        let robot = parse_urdf_str(&text, &fuzz::fake_urdf_path(), &LoadOptions::default())
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(robot.links.len(), 6);
    }
}

#[test]
fn more_links_than_the_limit_are_refused_with_the_count() {
    use mpc_testbed::robot::{parse_urdf_str, xml_limits::MAX_URDF_LINKS, LoadOptions};
    let text = mutate(
        valid_elements(1, false, &[0]),
        &[Mutation::Many(MAX_URDF_LINKS)],
    );
    let e = parse_urdf_str(&text, &fuzz::fake_urdf_path(), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains(&format!("{} links", MAX_URDF_LINKS + 1)), "{e}");
    let ok = mutate(
        valid_elements(1, false, &[0]),
        &[Mutation::Many(MAX_URDF_LINKS - 1)],
    );
    parse_urdf_str(&ok, &fuzz::fake_urdf_path(), &LoadOptions::default()).unwrap();
}

#[test]
fn kept_regression_inputs_never_panic() {
    for path in fuzz::regressions("urdf") {
        let text = std::fs::read_to_string(&path).unwrap();
        fuzz::check_urdf(&text);
    }
}
