//! Fuzzing world files and `--set` overrides in process: every shipped world with keys given
//! values of the wrong type, extreme or non-finite numbers, removed or joined by unknown keys
//! (tests/fuzz/world_gen.rs); every case loads to a scenario or to an error that names the file
//! and a key, and a sample of the loaded ones runs a few control steps. Nothing may panic.
//!
//! Quick run: `cargo test --release --test fuzz_world`. Campaign:
//! `FUZZ_CASES=20000 cargo test --release --test fuzz_world -- --ignored --test-threads 1`.

mod common;
mod fuzz;

use fuzz::world_gen::{apply, edit, leaf_paths, set_string, Edit};
use mpc_testbed::study::Study;
use mpc_testbed::world::{Scenario, WorldError};
use proptest::prelude::*;
use std::path::PathBuf;
use std::sync::OnceLock;

/// The shipped worlds (path, text); the planning ones are left out of the runs (a plan takes
/// seconds), not out of the loads.
fn worlds() -> &'static [(PathBuf, String)] {
    static W: OnceLock<Vec<(PathBuf, String)>> = OnceLock::new();
    W.get_or_init(|| {
        common::world_files()
            .into_iter()
            .map(|p| {
                let t = std::fs::read_to_string(&p).unwrap();
                (p, t)
            })
            .collect()
    })
}

/// An error must say where and what.
fn check_error(e: &WorldError, file: &std::path::Path) {
    assert!(!e.message.trim().is_empty(), "empty message: {e:?}");
    assert!(!e.key.is_empty(), "no key: {e:?}");
    assert_eq!(e.file, file, "{e}");
}

/// Loads `text` as world `w`; when it loads, has no plan and `run` is set, runs its default
/// controller for a few steps.
fn check_world(w: usize, text: &str, sets: &[String], run: bool) {
    let (path, _) = &worlds()[w];
    match Scenario::from_text(text, path, sets) {
        Err(e) => check_error(&e, path),
        Ok(s) => {
            if !run || s.world.plan.is_some() {
                return;
            }
            let steps = format!("sim.duration={}", 3.0 * s.period);
            let mut all = sets.to_vec();
            all.push(steps);
            match Study::from_text(text, path, &all) {
                Err(e) => check_error(&e, path),
                Ok(study) => {
                    let _ = study.run(study.default_controller());
                }
            }
        }
    }
}

fn world_case(max_edits: usize) -> impl Strategy<Value = (usize, Vec<Edit>, bool)> {
    (
        0..worlds().len(),
        prop::collection::vec(edit(), 1..=max_edits),
        prop::bool::weighted(0.1),
    )
}

proptest! {
    #![proptest_config(fuzz::config(300))]
    #[test]
    fn mutated_worlds_load_or_fail_with_a_message((w, edits, run) in world_case(3)) {
        let text = apply(&worlds()[w].1, &edits);
        check_world(w, &text, &[], run);
    }

    #[test]
    fn set_strings_load_or_fail_with_a_message(
        (w, set) in (0..worlds().len()).prop_flat_map(|w| {
            let doc = worlds()[w].1.parse::<toml_edit::DocumentMut>().unwrap();
            let keys = leaf_paths(&doc)
                .into_iter()
                .filter(|p| !p.iter().any(|k| k.starts_with('#')))
                .map(|p| p.join("."))
                .collect();
            (Just(w), set_string(keys))
        })
    ) {
        check_world(w, &worlds()[w].1, &[set], false);
    }
}

proptest! {
    #![proptest_config(fuzz::campaign(20_000))]
    #[test]
    #[ignore]
    fn campaign_mutated_worlds((w, edits, run) in world_case(6)) {
        let text = apply(&worlds()[w].1, &edits);
        check_world(w, &text, &[], run);
    }
}

#[test]
fn kept_regression_worlds_never_panic() {
    // Each file: the world it mutates on the first line as `# world: <name>.toml`.
    for path in fuzz::regressions("toml") {
        let text = std::fs::read_to_string(&path).unwrap();
        let name = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# world: "))
            .unwrap_or_else(|| panic!("{}: no '# world:' line", path.display()));
        let w = worlds()
            .iter()
            .position(|(p, _)| p.file_name().is_some_and(|f| f == name.trim()))
            .unwrap_or_else(|| panic!("{}: no world {name}", path.display()));
        check_world(w, &text, &[], true);
    }
}

#[test]
fn kept_regression_set_strings_fail_with_a_message() {
    for path in fuzz::regressions("txt") {
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text
            .lines()
            .filter(|l| !l.starts_with('#') && !l.is_empty())
        {
            let (name, set) = line
                .split_once('\t')
                .unwrap_or_else(|| panic!("{}: no tab in '{line}'", path.display()));
            let w = worlds()
                .iter()
                .position(|(p, _)| p.file_name().is_some_and(|f| f == name))
                .unwrap_or_else(|| panic!("{}: no world {name}", path.display()));
            let (file, world) = &worlds()[w];
            match Scenario::from_text(world, file, &[set]) {
                Err(e) => check_error(&e, file),
                Ok(_) => panic!("{line}: loaded"),
            }
        }
    }
}
