//! The world file as text: `--set` overrides applied to the TOML document, parsing into the
//! schema with the key path of any error, and the line of a key in the document.

use super::{WorldError, WorldFile};
use std::path::Path;

pub(super) fn parse_world(text: &str, path: &Path) -> Result<WorldFile, WorldError> {
    let de =
        toml::Deserializer::parse(text).map_err(|e| toml_error(path, text, e, String::new()))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        toml_error(path, text, e.into_inner(), key)
    })
}

fn toml_error(path: &Path, text: &str, e: toml::de::Error, key: String) -> WorldError {
    let line = e.span().map(|s| line_of(text, s.start));
    let line = line.or_else(|| locate(text, &key));
    WorldError {
        file: path.to_path_buf(),
        line,
        key: if key.is_empty() || key == "." {
            "(document)".into()
        } else {
            key
        },
        message: readable_numbers(e.message().trim()),
    }
}

/// `message` with every number longer than 20 digits in scientific notation: the TOML parser
/// prints a float such as 1e300 in full in its type errors.
pub(crate) fn readable_numbers(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        out.push_str(&rest[..start]);
        let tail = &rest[start..];
        let int = tail
            .find(|c: char| !c.is_ascii_digit())
            .unwrap_or(tail.len());
        let frac = tail[int..]
            .strip_prefix('.')
            .map(|f| f.find(|c: char| !c.is_ascii_digit()).unwrap_or(f.len()))
            .filter(|&n| n > 0)
            .map_or(0, |n| n + 1);
        let number = &tail[..int + frac];
        match number.parse::<f64>() {
            Ok(v) if int > 20 => out.push_str(&format!("{v:e}")),
            _ => out.push_str(number),
        }
        rest = &tail[int + frac..];
    }
    out.push_str(rest);
    out
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Line of a dotted key path in the document (the deepest part of the path that exists).
pub(super) fn locate(text: &str, key: &str) -> Option<usize> {
    use toml_edit::TableLike;
    enum Node<'a> {
        Item(&'a toml_edit::Item),
        Table(&'a toml_edit::Table),
        Value(&'a toml_edit::Value),
    }
    type Found<'a> = Option<(Option<std::ops::Range<usize>>, &'a toml_edit::Item)>;
    fn keyed<'a>(t: &'a dyn TableLike, part: &str) -> Found<'a> {
        t.get_key_value(part)
            .map(|(k, v)| (k.span().or(v.span()), v))
    }
    let doc = toml_edit::Document::parse(text.to_string()).ok()?;
    let mut node = Node::Item(doc.as_item());
    let mut span = None;
    for part in key.split('.').filter(|p| !p.is_empty()) {
        let index = part.parse::<usize>().ok();
        let next = match (&node, index) {
            (Node::Item(i), Some(n)) => match (i.as_array_of_tables(), i.as_array()) {
                (Some(a), _) => a.get(n).map(|t| (t.span(), Node::Table(t))),
                (_, Some(a)) => a.get(n).map(|v| (v.span(), Node::Value(v))),
                _ => None,
            },
            (Node::Item(i), None) => i
                .as_table_like()
                .and_then(|t| keyed(t, part))
                .map(|(s, v)| (s, Node::Item(v))),
            (Node::Table(t), _) => keyed(*t, part).map(|(s, v)| (s, Node::Item(v))),
            (Node::Value(v), _) => v
                .as_inline_table()
                .and_then(|t| keyed(t, part))
                .map(|(s, v)| (s, Node::Item(v))),
        };
        let Some((s, n)) = next else { break };
        span = s.or(span);
        node = n;
    }
    span.map(|s| line_of(text, s.start))
}

/// An override that cannot be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {problem}")]
pub struct OverrideError {
    /// The override's key (or the whole override when it has no `=`).
    pub key: String,
    /// What is wrong.
    pub problem: String,
}

/// Applies `key.path=value` overrides to TOML text. Values are TOML (`5`, `[1, 2]`, `"mpc"`);
/// anything that does not parse as TOML is taken as a string.
pub fn apply_overrides<S: AsRef<str>>(
    text: &str,
    overrides: &[S],
) -> Result<String, OverrideError> {
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    let fail = |key: &str, problem: String| OverrideError {
        key: key.to_string(),
        problem,
    };
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| fail("(document)", e.to_string()))?;
    for o in overrides {
        let o = o.as_ref();
        // Errors about the override's form name it whole (its key may be empty).
        let whole = if o.trim().is_empty() {
            "(empty override)".to_string()
        } else {
            format!("--set {o}")
        };
        let (key, value) = o
            .split_once('=')
            .ok_or_else(|| fail(&whole, "an override is written key.path=value".into()))?;
        let key = key.trim();
        let value: toml_edit::Value = value
            .trim()
            .parse()
            .unwrap_or_else(|_| toml_edit::Value::from(value.trim()));
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(fail(&whole, "empty key segment in override".into()));
        }
        let mut table = doc.as_table_mut() as &mut dyn toml_edit::TableLike;
        for p in &parts[..parts.len() - 1] {
            if table.get(p).is_none() {
                table.insert(p, toml_edit::Item::Table(toml_edit::Table::new()));
            }
            table = table
                .get_mut(p)
                .and_then(|i| i.as_table_like_mut())
                .ok_or_else(|| fail(key, format!("'{p}' is not a table")))?;
        }
        table.insert(parts[parts.len() - 1], toml_edit::Item::Value(value));
    }
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::readable_numbers;

    #[test]
    fn long_numbers_are_shortened_and_short_ones_kept() {
        let huge = format!("floating point `1{}.0`, expected usize", "0".repeat(300));
        assert_eq!(
            readable_numbers(&huge),
            "floating point `1e300`, expected usize"
        );
        let plain = "line 16, column 3: invalid value 12345678901234567890.5 at 1.5";
        assert_eq!(readable_numbers(plain), plain);
        assert_eq!(readable_numbers("-1e308 and 7."), "-1e308 and 7.");
    }
}
