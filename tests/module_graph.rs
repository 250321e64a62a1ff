//! The module graph of the library (src/, one node per top-level module) has no cycle: data
//! flows one way, world -> rig -> plan / tune -> sim -> study -> report. An edge `a -> b` is a
//! `crate::b` path in code (not in comments) of any file of module `a`.
//!
//! Print the graph: `cargo test --release --test module_graph -- --nocapture`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level modules named by `crate::` paths in `code` (`crate::a::b`, `crate::{a, b::c}`).
fn crate_paths(code: &str) -> Vec<String> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(inner) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item_start = true;
            for (k, c) in inner.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if c.is_whitespace() => {}
                    _ if item_start => {
                        out.push(ident(&inner[k..]));
                        item_start = false;
                    }
                    _ => {}
                }
            }
        } else {
            out.push(ident(rest));
        }
    }
    out
}

/// Edges between top-level modules of src/ (lib.rs and main.rs excluded).
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let module_of = |p: &Path| -> String {
        let rel = p.strip_prefix(&src).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        first.trim_end_matches(".rs").to_string()
    };
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let m = module_of(f);
        if m == "lib" || m == "main" {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let code: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let deps = g.entry(m.clone()).or_default();
        for d in crate_paths(&code) {
            if !d.is_empty() && d != m {
                deps.insert(d);
            }
        }
    }
    // Only edges to modules (a `crate::` path to an item of lib.rs would be none).
    let modules: BTreeSet<String> = g.keys().cloned().collect();
    for deps in g.values_mut() {
        deps.retain(|d| modules.contains(d));
    }
    g
}

/// A cycle of `g`, if it has one.
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for d in g.get(n).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                1 => {
                    let from = stack.iter().position(|s| s == d).unwrap();
                    let mut cycle = stack[from..].to_vec();
                    cycle.push(d.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(d, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in g.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(n, g, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn crate_paths_are_read_in_both_forms() {
    assert_eq!(
        crate_paths("use crate::plant::{Plant, X};\nlet a = crate::world::f();"),
        ["plant", "world"]
    );
    assert_eq!(
        crate_paths("use crate::{rig::Rig, sim::{self, factory}, tune};"),
        ["rig", "sim", "tune"]
    );
}

#[test]
fn the_module_graph_has_no_cycle() {
    let g = graph();
    // Layers: a module's layer is one more than the highest layer it depends on.
    let mut layer: BTreeMap<&str, usize> = BTreeMap::new();
    if let Some(c) = find_cycle(&g) {
        panic!("module cycle: {}", c.join(" -> "));
    }
    while layer.len() < g.len() {
        for (m, deps) in &g {
            if layer.contains_key(m.as_str()) {
                continue;
            }
            if deps.iter().all(|d| layer.contains_key(d.as_str())) {
                let l = deps
                    .iter()
                    .map(|d| layer[d.as_str()] + 1)
                    .max()
                    .unwrap_or(0);
                layer.insert(m, l);
            }
        }
    }
    let mut by_layer: Vec<(usize, &str)> = layer.iter().map(|(m, l)| (*l, *m)).collect();
    by_layer.sort();
    for (l, m) in by_layer {
        let deps: Vec<&str> = g[m].iter().map(String::as_str).collect();
        println!("{l}  {m:<8} -> {}", deps.join(", "));
    }
}
