//! JSON paths (`capsules[0].shape.diameter_mm`): their steps, their text, the entry they name in a
//! `serde_json::Value`, and where that entry starts in the file's text (line and column).
//!
//! The scene is deserialised from a `Value` (so that a bad entry can be taken out and the rest read on, see
//! [`super::parse`]), and a `Value` keeps no positions; [`Positions`] finds them again with one pass over the
//! text, which has already been checked to be JSON. It also finds the keys that occur twice in one object, which
//! a `Value` silently reduces to the last.

use std::collections::{HashMap, HashSet};
use std::fmt::{self, Display};

use serde_json::Value;

/// One step of a JSON path.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(super) enum Step {
    /// A member of an object, by key.
    Field(String),
    /// An element of an array, by index.
    Index(usize),
}

/// A path from the document's root to one entry; empty for the root itself.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub(super) struct JsonPath(pub(super) Vec<Step>);

impl Display for JsonPath {
    /// `a.b[0].c`, as serde_path_to_error writes it, and "" for the root.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, step) in self.0.iter().enumerate() {
            match step {
                Step::Field(key) if i == 0 => write!(f, "{key}")?,
                Step::Field(key) => write!(f, ".{key}")?,
                Step::Index(index) => write!(f, "[{index}]")?,
            }
        }
        Ok(())
    }
}

impl JsonPath {
    /// The path from serde_path_to_error's, without the steps it could not name (`?`, a key it never got to
    /// read) and the enum variants (not entries of the document).
    pub(super) fn from_serde(path: &serde_path_to_error::Path) -> Self {
        use serde_path_to_error::Segment;
        JsonPath(
            path.iter()
                .filter_map(|segment| match segment {
                    Segment::Seq { index } => Some(Step::Index(*index)),
                    Segment::Map { key } => Some(Step::Field(key.clone())),
                    Segment::Enum { .. } | Segment::Unknown => None,
                })
                .collect(),
        )
    }

    /// The path with `field` appended.
    pub(super) fn join(&self, field: &str) -> Self {
        let mut steps = self.0.clone();
        steps.push(Step::Field(field.to_string()));
        JsonPath(steps)
    }

    /// The path of the entry that holds this one; `None` for the root.
    pub(super) fn parent(&self) -> Option<Self> {
        let (_, steps) = self.0.split_last()?;
        Some(JsonPath(steps.to_vec()))
    }

    /// True when the last step is the member `field`.
    pub(super) fn ends_with_field(&self, field: &str) -> bool {
        matches!(self.0.last(), Some(Step::Field(key)) if key == field)
    }

    /// The entry this path names in `value`, if there is one.
    pub(super) fn get<'v>(&self, value: &'v Value) -> Option<&'v Value> {
        self.0.iter().try_fold(value, |v, step| match step {
            Step::Field(key) => v.get(key),
            Step::Index(index) => v.get(index),
        })
    }

    /// Removes the object member that holds this path's entry (the entry itself when it is a member; the whole
    /// array when it is inside an array, so that the indices of its other elements, which errors name, stay
    /// as in the file). Returns the path of what was removed, or `None` when nothing could be (the root).
    pub(super) fn remove_member(&self, value: &mut Value) -> Option<JsonPath> {
        let last_field = self.0.iter().rposition(|step| matches!(step, Step::Field(_)))?;
        let member = JsonPath(self.0[..=last_field].to_vec());
        let Step::Field(key) = &self.0[last_field] else { return None };
        let parent = JsonPath(self.0[..last_field].to_vec());
        let mut v = value;
        for step in &parent.0 {
            v = match step {
                Step::Field(k) => v.get_mut(k)?,
                Step::Index(i) => v.get_mut(*i)?,
            };
        }
        v.as_object_mut()?.remove(key).map(|_| member)
    }
}

/// Where each entry of a JSON text starts, and the keys found twice in one object.
#[derive(Debug, Default)]
pub(super) struct Positions {
    /// Byte offset of each entry: the key of an object member, the first character of an array element.
    starts: HashMap<JsonPath, usize>,
    /// Line starts (byte offsets), for turning an offset into a line and column.
    lines: Vec<usize>,
    /// Paths of the members whose key occurs again later in the same object, each with the offset of the repeat.
    pub(super) duplicates: Vec<(JsonPath, usize)>,
    text_len: usize,
}

impl Positions {
    /// The positions in `text`, which must be valid JSON (serde_json has parsed it); on anything else the scan
    /// stops, and the entries after that point have no position.
    pub(super) fn of(text: &str) -> Self {
        let mut scan = Scan { bytes: text.as_bytes(), text, at: 0, path: Vec::new(), out: Positions::default() };
        scan.value();
        let mut out = scan.out;
        out.lines = std::iter::once(0).chain(text.match_indices('\n').map(|(i, _)| i + 1)).collect();
        out.text_len = text.len();
        out
    }

    /// The line and column (1-based, columns in characters) of the entry at `path`, or of the nearest enclosing
    /// entry found in the text (a missing field is placed at its object); `None` for the root.
    pub(super) fn line_column(&self, path: &JsonPath, text: &str) -> Option<(usize, usize)> {
        let offset = (0..=path.0.len()).rev().find_map(|n| self.starts.get(&JsonPath(path.0[..n].to_vec())))?;
        Some(self.offset_line_column(*offset, text))
    }

    /// The line and column of a byte offset into `text`.
    pub(super) fn offset_line_column(&self, offset: usize, text: &str) -> (usize, usize) {
        let offset = offset.min(self.text_len);
        let line = self.lines.partition_point(|&start| start <= offset);
        let start = self.lines[line - 1];
        (line, text[start..offset].chars().count() + 1)
    }
}

/// A recursive-descent pass over valid JSON that records where each entry starts.
struct Scan<'t> {
    bytes: &'t [u8],
    text: &'t str,
    at: usize,
    path: Vec<Step>,
    out: Positions,
}

impl Scan<'_> {
    fn skip_whitespace(&mut self) {
        while self.bytes.get(self.at).is_some_and(|b| b.is_ascii_whitespace()) {
            self.at += 1;
        }
    }

    /// Reads one value; false when the text is not what valid JSON would have there.
    fn value(&mut self) -> bool {
        self.skip_whitespace();
        match self.bytes.get(self.at) {
            Some(b'{') => self.object(),
            Some(b'[') => self.array(),
            Some(b'"') => self.string().is_some(),
            Some(_) => {
                // A number, true, false or null: up to the next delimiter.
                while self.bytes.get(self.at).is_some_and(|b| !b",]}".contains(b) && !b.is_ascii_whitespace()) {
                    self.at += 1;
                }
                true
            }
            None => false,
        }
    }

    /// Reads a string token and returns its decoded text.
    fn string(&mut self) -> Option<String> {
        let start = self.at;
        self.at += 1;
        while let Some(&b) = self.bytes.get(self.at) {
            self.at += 1;
            match b {
                b'\\' => self.at += 1,
                b'"' => return serde_json::from_str(self.text.get(start..self.at)?).ok(),
                _ => {}
            }
        }
        None
    }

    /// Reads `expected` after optional whitespace.
    fn expect(&mut self, expected: u8) -> bool {
        self.skip_whitespace();
        let found = self.bytes.get(self.at) == Some(&expected);
        self.at += usize::from(found);
        found
    }

    fn object(&mut self) -> bool {
        self.at += 1;
        let mut seen = HashSet::new();
        if self.expect(b'}') {
            return true;
        }
        loop {
            self.skip_whitespace();
            let start = self.at;
            let Some(key) = self.string() else { return false };
            if !self.expect(b':') {
                return false;
            }
            self.path.push(Step::Field(key.clone()));
            let path = JsonPath(self.path.clone());
            if !seen.insert(key) {
                self.out.duplicates.push((path.clone(), start));
            }
            // A later duplicate wins, as it does in the `Value`.
            self.out.starts.insert(path, start);
            let ok = self.value();
            self.path.pop();
            if !ok {
                return false;
            }
            if self.expect(b'}') {
                return true;
            }
            if !self.expect(b',') {
                return false;
            }
        }
    }

    fn array(&mut self) -> bool {
        self.at += 1;
        if self.expect(b']') {
            return true;
        }
        for index in 0.. {
            self.skip_whitespace();
            self.path.push(Step::Index(index));
            self.out.starts.insert(JsonPath(self.path.clone()), self.at);
            let ok = self.value();
            self.path.pop();
            if !ok {
                return false;
            }
            if self.expect(b']') {
                return true;
            }
            if !self.expect(b',') {
                return false;
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(steps: &[Step]) -> JsonPath {
        JsonPath(steps.to_vec())
    }

    fn field(key: &str) -> Step {
        Step::Field(key.to_string())
    }

    #[test]
    fn paths_print_as_serde_path_to_error_does() {
        let p = path(&[field("capsules"), Step::Index(0), field("shape"), field("diameter_mm")]);
        assert_eq!(p.to_string(), "capsules[0].shape.diameter_mm");
        assert_eq!(JsonPath::default().to_string(), "");
        assert!(p.ends_with_field("diameter_mm"));
    }

    #[test]
    fn entries_are_found_at_their_line_and_column() {
        let text = "{\n  \"a\": {\"b\": [1, {\"c\\u0022\": true}]},\n  \"é\": \"x\", \"d\": 2\n}";
        let positions = Positions::of(text);
        let at = |p: &JsonPath| positions.line_column(p, text);
        assert_eq!(at(&path(&[field("a")])), Some((2, 3)));
        assert_eq!(at(&path(&[field("a"), field("b")])), Some((2, 9)));
        assert_eq!(at(&path(&[field("a"), field("b"), Step::Index(1)])), Some((2, 18)));
        assert_eq!(at(&path(&[field("a"), field("b"), Step::Index(1), field("c\"")])), Some((2, 19)));
        // Columns count characters, not bytes.
        assert_eq!(at(&path(&[field("d")])), Some((3, 13)));
        // A missing entry is placed at the nearest enclosing one.
        assert_eq!(at(&path(&[field("a"), field("missing")])), Some((2, 3)));
        assert_eq!(at(&JsonPath::default()), None);
        assert!(positions.duplicates.is_empty());
    }

    #[test]
    fn repeated_keys_are_found() {
        let text = r#"{"a": 1, "b": {"c": 1, "c": 2}, "a": 3}"#;
        let positions = Positions::of(text);
        let found: Vec<(String, usize)> = positions.duplicates.iter().map(|(p, at)| (p.to_string(), *at)).collect();
        assert_eq!(found, [("b.c".to_string(), 23), ("a".to_string(), 32)]);
    }

    #[test]
    fn members_are_removed_and_array_elements_by_their_array() {
        let mut v: Value = serde_json::from_str(r#"{"a": {"b": 1, "c": [1, {"d": 2}]}}"#).unwrap();
        let b = path(&[field("a"), field("b")]);
        assert_eq!(b.get(&v), Some(&Value::from(1)));
        assert_eq!(b.remove_member(&mut v), Some(b.clone()));
        assert_eq!(b.get(&v), None);
        let in_array = path(&[field("a"), field("c"), Step::Index(0)]);
        assert_eq!(in_array.remove_member(&mut v), Some(path(&[field("a"), field("c")])));
        assert_eq!(v, serde_json::json!({"a": {}}));
        assert_eq!(JsonPath::default().remove_member(&mut v), None);
        assert_eq!(path(&[field("x"), field("y")]).remove_member(&mut v), None);
    }
}
