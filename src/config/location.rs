//! Finding where a key of a TOML file is, for error messages: `file:line: key.path: message`.
//!
//! Key paths are written as in the messages, `sensors[1].trajectory.file`; they are looked up in
//! the span-carrying parse of `toml::de::DeTable`. Lines are 1-based.

use std::ops::Range;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// One step of a key path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Segment {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
}

/// Splits `a.b[2].c` into segments (an index that does not parse is kept as a key).
pub fn parse_path(path: &str) -> Vec<Segment> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut rest = part;
        if let Some(open) = rest.find('[') {
            let key = &rest[..open];
            if !key.is_empty() {
                out.push(Segment::Key(key.to_string()));
            }
            rest = &rest[open..];
            while let Some(stripped) = rest.strip_prefix('[') {
                let Some(close) = stripped.find(']') else { break };
                match stripped[..close].parse::<usize>() {
                    Ok(i) => out.push(Segment::Index(i)),
                    Err(_) => out.push(Segment::Key(stripped[..close].to_string())),
                }
                rest = &stripped[close + 1..];
            }
        } else if !rest.is_empty() {
            out.push(Segment::Key(rest.to_string()));
        }
    }
    out
}

/// Formats segments back as `a.b[2].c`.
pub fn format_path(segments: &[Segment]) -> String {
    let mut s = String::new();
    for seg in segments {
        match seg {
            Segment::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Segment::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// 1-based line of byte `offset` of `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// A parsed document that answers "where is this key".
pub struct KeyLocator<'i> {
    text: &'i str,
    root: Option<Spanned<DeTable<'i>>>,
}

impl<'i> KeyLocator<'i> {
    /// Parses `text` (a document that does not parse locates nothing).
    pub fn new(text: &'i str) -> Self {
        Self { text, root: DeTable::parse(text).ok() }
    }

    /// Span of the deepest existing prefix of `path`: of the key itself when it exists (its key
    /// span, or its array element's span), else of its nearest parent.
    pub fn span(&self, path: &[Segment]) -> Option<Range<usize>> {
        let root = self.root.as_ref()?;
        let mut best = None;
        let mut table: Option<&DeTable> = Some(root.get_ref());
        let mut array: Option<&[Spanned<DeValue>]> = None;
        for seg in path {
            let next = match seg {
                Segment::Key(k) => {
                    let Some(t) = table else { break };
                    let Some((key, v)) = t.iter().find(|(key, _)| key.get_ref().as_ref() == k.as_str()) else {
                        break;
                    };
                    best = Some(key.span());
                    v
                }
                Segment::Index(i) => {
                    let Some(v) = array.and_then(|a| a.get(*i)) else { break };
                    best = Some(v.span());
                    v
                }
            };
            table = None;
            array = None;
            match next.get_ref() {
                DeValue::Table(t) => table = Some(t),
                DeValue::Array(a) => array = Some(a.as_ref()),
                _ => {}
            }
        }
        best
    }

    /// 1-based line of `path` (or of its nearest existing parent).
    pub fn line(&self, path: &[Segment]) -> Option<usize> {
        self.span(path).map(|s| line_of(self.text, s.start))
    }

    /// The deepest key path whose key or value span contains `offset` (tables are searched
    /// whole, since a `[table]`'s own span may cover only its header).
    pub fn path_at(&self, offset: usize) -> Vec<Segment> {
        fn in_value(v: &Spanned<DeValue>, offset: usize, path: &mut Vec<Segment>) -> bool {
            match v.get_ref() {
                DeValue::Table(t) => in_table(t, offset, path),
                DeValue::Array(a) => {
                    for (i, e) in a.iter().enumerate() {
                        path.push(Segment::Index(i));
                        if in_value(e, offset, path) || e.span().contains(&offset) {
                            return true;
                        }
                        path.pop();
                    }
                    false
                }
                _ => false,
            }
        }
        fn in_table(t: &DeTable, offset: usize, path: &mut Vec<Segment>) -> bool {
            for (key, v) in t.iter() {
                path.push(Segment::Key(key.get_ref().to_string()));
                if in_value(v, offset, path) || key.span().contains(&offset) || v.span().contains(&offset) {
                    return true;
                }
                path.pop();
            }
            false
        }
        let mut out = Vec::new();
        if let Some(root) = self.root.as_ref() {
            if !in_table(root.get_ref(), offset, &mut out) {
                out.clear();
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_round_trip() {
        let p = parse_path("sensors[1].trajectory.file");
        assert_eq!(
            p,
            vec![
                Segment::Key("sensors".into()),
                Segment::Index(1),
                Segment::Key("trajectory".into()),
                Segment::Key("file".into())
            ]
        );
        assert_eq!(format_path(&p), "sensors[1].trajectory.file");
    }

    #[test]
    fn finds_lines_of_keys() {
        let text = "a = 1\n[[s]]\nname = 'x'\n[[s]]\nname = 'y'\nsub = { f = 2 }\n[b]\nc = 3\n";
        let loc = KeyLocator::new(text);
        assert_eq!(loc.line(&parse_path("a")), Some(1));
        assert_eq!(loc.line(&parse_path("s[1].name")), Some(5));
        assert_eq!(loc.line(&parse_path("s[1].sub.f")), Some(6));
        assert_eq!(loc.line(&parse_path("b.c")), Some(8));
        // a missing key falls back to its parent
        let element = loc.line(&parse_path("s[0]")).unwrap();
        assert!(element == 2 || element == 3, "{element}");
        assert_eq!(loc.line(&parse_path("s[0].missing")), Some(element));
        let off = text.find("c = 3").unwrap();
        assert_eq!(format_path(&loc.path_at(off)), "b.c");
    }
}
