//! Structure-aware URDF documents for the fuzzers: a valid chain or tree of links and joints,
//! then element-level mutations (removed, duplicated, swapped, renamed, numbers replaced by
//! extreme or non-finite ones, deep nesting, cycles, dangling references, huge sizes).

use proptest::prelude::*;

/// Numbers a parser and a validator must cope with.
pub const NASTY_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "1e308",
    "-1e308",
    "1e400",
    "-1e400",
    "1e-320",
    "5e-324",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "infinity",
    "",
    " ",
    "x",
    "1 2",
    "0x10",
    "+5",
    "1e",
    "--1",
    "1,5",
    "3.4028235e38",
    "9007199254740993",
    "1e-9",
    "1e9",
];

/// Names: ordinary, empty, unicode, markup-like, long.
pub const NASTY_NAMES: &[&str] = &[
    "a",
    "",
    " ",
    "j\u{e9}",
    "\u{1f916}",
    "\u{202e}evil",
    "a.b",
    "a/b",
    "q",
    "base",
    "world",
    "&amp;",
    "x\u{0}y",
    "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa",
];

const KINDS: &[&str] = &[
    "revolute",
    "continuous",
    "prismatic",
    "fixed",
    "floating",
    "planar",
    "spherical",
    "",
];

/// One link, with or without inertial, visual and collision.
fn link(name: &str, mass: &str, diag: &str, shape: usize) -> String {
    let geometry = match shape % 5 {
        0 => "<box size=\"0.1 0.2 0.3\"/>".to_string(),
        1 => "<cylinder radius=\"0.05\" length=\"0.4\"/>".to_string(),
        2 => "<sphere radius=\"0.1\"/>".to_string(),
        3 => format!("<box size=\"{diag} {diag} {diag}\"/>"),
        _ => "<mesh filename=\"missing.stl\"/>".to_string(),
    };
    format!(
        "<link name=\"{name}\"><inertial><origin xyz=\"0 0 0.1\" rpy=\"0 0 0\"/><mass value=\"{mass}\"/>\
         <inertia ixx=\"{diag}\" ixy=\"0\" ixz=\"0\" iyy=\"{diag}\" iyz=\"0\" izz=\"{diag}\"/></inertial>\
         <collision><geometry>{geometry}</geometry></collision></link>"
    )
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, axis: &str, limit: &str) -> String {
    format!(
        "<joint name=\"{name}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
         <origin xyz=\"0 0 0.2\" rpy=\"0 0 0\"/><axis xyz=\"{axis}\"/>\
         <limit effort=\"{limit}\" velocity=\"10\" lower=\"-1\" upper=\"1\"/><dynamics damping=\"0.1\" friction=\"0\"/></joint>"
    )
}

/// A valid robot of `n` links (a chain, or a tree when `tree`), as top-level elements.
pub fn valid_elements(n: usize, tree: bool, kinds: &[usize]) -> Vec<String> {
    let mut out = vec![link("l0", "1", "0.1", 0)];
    for i in 1..n {
        let parent = if tree { (i - 1) / 2 } else { i - 1 };
        out.push(link(&format!("l{i}"), "1", "0.1", i));
        let kind = ["revolute", "continuous", "prismatic", "fixed"][kinds[i % kinds.len()] % 4];
        out.push(joint(
            &format!("j{i}"),
            kind,
            &format!("l{parent}"),
            &format!("l{i}"),
            ["1 0 0", "0 1 0", "0 0 1", "1 1 0"][i % 4],
            "5",
        ));
    }
    out
}

/// Wraps top-level elements into a URDF document.
pub fn document(elements: &[String]) -> String {
    format!(
        "<?xml version=\"1.0\"?>\n<robot name=\"fuzz\">\n{}\n</robot>\n",
        elements.join("\n")
    )
}

/// One mutation of a document's elements.
#[derive(Debug, Clone)]
pub enum Mutation {
    Remove(usize),
    Duplicate(usize),
    Swap(usize, usize),
    /// Replace the k-th quoted attribute value of element i by a nasty number.
    Number(usize, usize, usize),
    /// Replace the k-th quoted attribute value of element i by a nasty name.
    Name(usize, usize, usize),
    /// A joint of the given kind index between two links (a cycle or a second parent when
    /// the child already has one; dangling when an index is out of range).
    Joint(usize, usize, usize),
    /// Nest element i this deep inside `<group>` elements.
    Nest(usize, usize),
    /// Truncate the document's text at this fraction (per mille).
    Truncate(usize),
    /// Append many links (a huge robot).
    Many(usize),
    /// An element of unknown name.
    Unknown,
}

pub fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Remove),
        any::<usize>().prop_map(Mutation::Duplicate),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        (any::<usize>(), any::<usize>(), 0..NASTY_NUMBERS.len())
            .prop_map(|(a, b, c)| Mutation::Number(a, b, c)),
        (any::<usize>(), any::<usize>(), 0..NASTY_NAMES.len())
            .prop_map(|(a, b, c)| Mutation::Name(a, b, c)),
        (0..KINDS.len(), 0usize..12, 0usize..12).prop_map(|(k, p, c)| Mutation::Joint(k, p, c)),
        (any::<usize>(), 1usize..100).prop_map(|(a, d)| Mutation::Nest(a, d)),
        (0usize..1000).prop_map(Mutation::Truncate),
        // A few extra links, or more than the loader's limit.
        prop_oneof![1usize..40, 1000usize..1200].prop_map(Mutation::Many),
        Just(Mutation::Unknown),
    ]
}

/// Byte ranges of the quoted attribute values in `s`.
fn quoted(s: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, c) in s.char_indices() {
        if c == '"' {
            match open.take() {
                None => open = Some(i + 1),
                Some(start) => out.push((start, i)),
            }
        }
    }
    out
}

fn replace_attr(e: &mut String, k: usize, with: &str) {
    let q = quoted(e);
    if q.is_empty() {
        return;
    }
    let (a, b) = q[k % q.len()];
    e.replace_range(a..b, with);
}

/// The document after the mutations, as text.
pub fn mutate(mut el: Vec<String>, muts: &[Mutation]) -> String {
    let mut truncate = None;
    for m in muts {
        let n = el.len().max(1);
        match *m {
            Mutation::Remove(i) if !el.is_empty() => {
                el.remove(i % n);
            }
            Mutation::Duplicate(i) if !el.is_empty() => el.push(el[i % n].clone()),
            Mutation::Swap(a, b) if !el.is_empty() => el.swap(a % n, b % n),
            Mutation::Number(i, k, v) if !el.is_empty() => {
                replace_attr(&mut el[i % n], k, NASTY_NUMBERS[v])
            }
            Mutation::Name(i, k, v) if !el.is_empty() => {
                replace_attr(&mut el[i % n], k, NASTY_NAMES[v])
            }
            Mutation::Joint(k, p, c) => el.push(joint(
                &format!("extra{}", el.len()),
                KINDS[k],
                &format!("l{p}"),
                &format!("l{c}"),
                "0 0 1",
                "1",
            )),
            Mutation::Nest(i, d) if !el.is_empty() => {
                let i = i % n;
                el[i] = format!("{}{}{}", "<group>".repeat(d), el[i], "</group>".repeat(d));
            }
            Mutation::Truncate(f) => truncate = Some(f),
            Mutation::Many(count) => {
                let start = el.len();
                for i in start..start + count {
                    el.push(link(&format!("m{i}"), "1", "0.1", 0));
                    let parent = if i == start {
                        "l0".to_string()
                    } else {
                        format!("m{}", i - 1)
                    };
                    el.push(joint(
                        &format!("mj{i}"),
                        "revolute",
                        &parent,
                        &format!("m{i}"),
                        "0 0 1",
                        "1",
                    ));
                }
            }
            Mutation::Unknown => {
                el.push("<transmission name=\"t\"><type>x</type></transmission><gazebo/>".into())
            }
            _ => {}
        }
    }
    let mut text = document(&el);
    if let Some(f) = truncate {
        let mut at = text.len() * f / 1000;
        while !text.is_char_boundary(at) {
            at -= 1;
        }
        text.truncate(at);
    }
    text
}

/// A valid document, then up to `max_mutations` mutations.
pub fn urdf_text(max_mutations: usize) -> impl Strategy<Value = String> {
    (
        1usize..7,
        any::<bool>(),
        prop::collection::vec(0usize..4, 1..6),
        prop::collection::vec(mutation(), 0..=max_mutations),
    )
        .prop_map(|(n, tree, kinds, muts)| mutate(valid_elements(n, tree, &kinds), &muts))
}
