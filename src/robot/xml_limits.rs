//! Bounds on hostile XML before it reaches a parser: the URDF parsers recurse per element, so a
//! deeply nested document would overflow the stack, and a huge one would exhaust memory.

/// Largest URDF accepted, in bytes (public robot descriptions are well under 1 MiB).
pub const MAX_URDF_BYTES: u64 = 64 * 1024 * 1024;

/// Deepest element nesting accepted (URDF needs 5: robot / link / visual / geometry / mesh).
pub const MAX_XML_DEPTH: usize = 64;

/// Most links accepted (public robot descriptions have well under 100; each link is a body of
/// the plant and of the model).
pub const MAX_URDF_LINKS: usize = 1000;

/// The first limit the text breaks, as a message; `None` when it is within both.
///
/// A scan of the markup only: comments, CDATA, processing instructions and declarations are
/// skipped, quoted attribute values may hold `>`; well-formedness is left to the parser.
pub fn check(text: &str) -> Option<String> {
    if text.len() as u64 > MAX_URDF_BYTES {
        return Some(format!(
            "{} bytes, more than the limit of {MAX_URDF_BYTES}",
            text.len()
        ));
    }
    let b = text.as_bytes();
    let mut depth = 0usize;
    let mut i = 0;
    while let Some(off) = b[i..].iter().position(|&c| c == b'<') {
        i += off;
        let rest = &b[i..];
        let skip_to = |end: &[u8]| {
            rest.windows(end.len())
                .position(|w| w == end)
                .map(|p| p + end.len())
        };
        let len = if rest.starts_with(b"<!--") {
            skip_to(b"-->")
        } else if rest.starts_with(b"<![CDATA[") {
            skip_to(b"]]>")
        } else if rest.starts_with(b"<?") {
            skip_to(b"?>")
        } else if rest.starts_with(b"<!") {
            skip_to(b">")
        } else {
            let end = tag_end(rest);
            if let Some(e) = end {
                if rest.starts_with(b"</") {
                    depth = depth.saturating_sub(1);
                } else if rest[e - 2] != b'/' {
                    depth += 1;
                    if depth > MAX_XML_DEPTH {
                        let line = 1 + b[..i].iter().filter(|&&c| c == b'\n').count();
                        return Some(format!(
                            "elements nested more than {MAX_XML_DEPTH} deep (line {line})"
                        ));
                    }
                }
            }
            end
        };
        match len {
            Some(n) => i += n,
            None => return None,
        }
    }
    None
}

/// Length of the tag at the start of `s` up to and including its `>`, outside quotes.
fn tag_end(s: &[u8]) -> Option<usize> {
    let mut quote = None;
    for (k, &c) in s.iter().enumerate().skip(1) {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == b'"' || c == b'\'' => quote = Some(c),
            None if c == b'>' => return Some(k + 1),
            None => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nested(d: usize) -> String {
        format!(
            "<robot name=\"r\">{}{}</robot>",
            "<a>".repeat(d - 1),
            "</a>".repeat(d - 1)
        )
    }

    #[test]
    fn depth_is_counted_as_a_parser_would() {
        assert_eq!(check(&nested(MAX_XML_DEPTH)), None);
        let msg = check(&nested(MAX_XML_DEPTH + 1)).expect("one level too deep");
        assert!(msg.contains("nested more than 64"), "{msg}");
    }

    #[test]
    fn self_closing_comments_and_quotes_do_not_nest() {
        let mut t = String::from("<?xml version=\"1.0\"?><robot name=\"a>b\">");
        for _ in 0..200 {
            t.push_str("<link name=\"x\"/><!-- <a><a><a> --><![CDATA[<a><a>]]>");
        }
        t.push_str("</robot>");
        assert_eq!(check(&t), None);
    }
}
