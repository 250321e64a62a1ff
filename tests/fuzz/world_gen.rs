//! World-file mutations for the fuzzers: a shipped world with one or more keys given a value of
//! the wrong type, an extreme or non-finite number, removed, or joined by an unknown key; and
//! `--set` strings, well-formed or not.

use proptest::prelude::*;
use toml_edit::{DocumentMut, Item, Value};

/// Values of every TOML type, extreme numbers among them.
pub const VALUES: &[&str] = &[
    "0",
    "-1",
    "1",
    "1e308",
    "-1e308",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "5e-324",
    "1e-9",
    "1e9",
    "9223372036854775807",
    "-9223372036854775808",
    "0.5",
    "true",
    "false",
    "\"\"",
    "\"x\"",
    "\"\u{1f916}\"",
    "\"../../../../etc/passwd\"",
    "[]",
    "[1, 2]",
    "[nan]",
    "[[1], [2]]",
    "[\"a\", 1]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
    "[1e308, -1e308, inf]",
    "\"fixed\"",
    "\"floating\"",
    "\"step\"",
];

/// Override strings that are not well-formed, or hostile.
pub const BAD_SETS: &[&str] = &[
    "",
    "=",
    "a",
    "=1",
    "a=",
    "a.=1",
    ".a=1",
    "a..b=1",
    "sim.duration",
    "sim.duration==1",
    "sim.duration=[",
    "sim.duration={",
    "sim.duration=\"",
    "sim.duration=1 2",
    "sim.\u{1f916}=1",
    "\u{0}=1",
    "sim.duration=1e999",
    "sim=1",
    "sim.duration.x=1",
    "controller.kind=\"nope\"",
    "robot.urdf=\"/dev/zero\"",
    "robot.urdf=\"/\"",
    "a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p=1",
];

/// The dotted paths of every leaf value of a TOML document (array-of-table entries as
/// `name[i]`, which `--set` does not address; the fuzzers edit those through the document).
pub fn leaf_paths(doc: &DocumentMut) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    walk(doc.as_item(), &mut Vec::new(), &mut out);
    out
}

fn walk(item: &Item, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match item {
        Item::Table(t) => {
            for (k, v) in t.iter() {
                path.push(k.to_string());
                walk(v, path, out);
                path.pop();
            }
        }
        Item::Value(Value::InlineTable(t)) => {
            for (k, v) in t.iter() {
                path.push(k.to_string());
                walk(&Item::Value(v.clone()), path, out);
                path.pop();
            }
        }
        Item::Value(_) => out.push(path.clone()),
        Item::ArrayOfTables(a) => {
            for (i, t) in a.iter().enumerate() {
                path.push(format!("#{i}"));
                walk(&Item::Table(t.clone()), path, out);
                path.pop();
            }
        }
        Item::None => {}
    }
}

/// The item at `path` (walking into array-of-table entries `#i`), created as a table when
/// missing on the way.
fn item_at<'a>(doc: &'a mut Item, path: &[String]) -> Option<&'a mut Item> {
    let Some((first, rest)) = path.split_first() else {
        return Some(doc);
    };
    if let Some(i) = first.strip_prefix('#') {
        let i: usize = i.parse().ok()?;
        let t = doc.as_array_of_tables_mut()?.get_mut(i)?;
        return item_at_table(t, rest);
    }
    if let Item::Value(Value::InlineTable(t)) = doc {
        *doc = Item::Table(t.clone().into_table());
    }
    let next = match doc {
        Item::Table(t) => t.entry(first).or_insert(Item::None),
        _ => return None,
    };
    item_at(next, rest)
}

fn item_at_table<'a>(t: &'a mut toml_edit::Table, path: &[String]) -> Option<&'a mut Item> {
    let (first, rest) = path.split_first()?;
    item_at(t.entry(first).or_insert(Item::None), rest)
}

/// One edit of a world document.
#[derive(Debug, Clone)]
pub enum Edit {
    /// Leaf `i` (mod the count) set to value `v`.
    Set(usize, usize),
    /// Leaf `i` removed.
    Remove(usize),
    /// An unknown key beside leaf `i`.
    Unknown(usize),
    /// The table of leaf `i` replaced by value `v`.
    Parent(usize, usize),
}

pub fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        4 => (any::<usize>(), 0..VALUES.len()).prop_map(|(i, v)| Edit::Set(i, v)),
        1 => any::<usize>().prop_map(Edit::Remove),
        1 => any::<usize>().prop_map(Edit::Unknown),
        1 => (any::<usize>(), 0..VALUES.len()).prop_map(|(i, v)| Edit::Parent(i, v)),
    ]
}

fn parse_value(v: &str) -> Value {
    v.parse::<Value>().unwrap_or_else(|_| Value::from(v))
}

/// `text` after the edits (the document as TOML text again).
pub fn apply(text: &str, edits: &[Edit]) -> String {
    let Ok(mut doc) = text.parse::<DocumentMut>() else {
        return text.to_string();
    };
    for e in edits {
        let leaves = leaf_paths(&doc);
        if leaves.is_empty() {
            break;
        }
        let pick = |i: usize| leaves[i % leaves.len()].clone();
        let root = doc.as_item_mut();
        match *e {
            Edit::Set(i, v) => {
                if let Some(item) = item_at(root, &pick(i)) {
                    *item = Item::Value(parse_value(VALUES[v]));
                }
            }
            Edit::Remove(i) => {
                if let Some(item) = item_at(root, &pick(i)) {
                    *item = Item::None;
                }
            }
            Edit::Unknown(i) => {
                let mut p = pick(i);
                p.pop();
                p.push("no_such_key".into());
                if let Some(item) = item_at(root, &p) {
                    *item = Item::Value(Value::from(1));
                }
            }
            Edit::Parent(i, v) => {
                let mut p = pick(i);
                if p.len() > 1 {
                    p.pop();
                }
                if let Some(item) = item_at(root, &p) {
                    *item = Item::Value(parse_value(VALUES[v]));
                }
            }
        }
    }
    doc.to_string()
}

/// A `--set` string: a key of the world with a value of any type, or a malformed one.
pub fn set_string(keys: Vec<String>) -> impl Strategy<Value = String> {
    let n = keys.len().max(1);
    prop_oneof![
        3 => (0..n, 0..VALUES.len()).prop_map(move |(k, v)| {
            format!("{}={}", keys.get(k).cloned().unwrap_or_default(), VALUES[v])
        }),
        1 => (0..BAD_SETS.len()).prop_map(|i| BAD_SETS[i].to_string()),
        1 => "\\PC{0,40}".prop_map(|s| s),
    ]
}
