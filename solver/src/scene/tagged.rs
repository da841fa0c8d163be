//! Reading a tagged object (`{"kind": "fixed", "dt_s": 0.001}`) through one flat struct of all its kinds'
//! fields.
//!
//! serde buffers an internally tagged enum before choosing the variant, which loses the JSON path of the errors
//! inside it; reading every kind's fields into one flat struct (`#[serde(try_from = "Raw...")]`) keeps it, and
//! [`TaggedFields`] then rejects the fields that belong to another kind and hands out the kind's own.

/// The number fields of a tagged object, read flat, checked against the ones its kind has.
pub(super) struct TaggedFields<'a> {
    kind: &'a str,
    fields: &'a [(&'static str, Option<f64>)],
}

impl<'a> TaggedFields<'a> {
    /// The fields `(name, value if present)` of an object of kind `kind`, whose own fields are `own`.
    ///
    /// # Errors
    /// The first present field that is not among `own`, worded like serde's unknown-field error (so that the
    /// error's path gets the field appended, see [`super::parse`]).
    pub(super) fn of_kind(
        kind: &'a str,
        own: &[&str],
        fields: &'a [(&'static str, Option<f64>)],
    ) -> Result<Self, String> {
        if let Some((field, _)) = fields.iter().find(|(name, value)| value.is_some() && !own.contains(name)) {
            let names: Vec<String> = own.iter().map(|f| format!("`{f}`")).collect();
            let expected = match names.as_slice() {
                [one] => one.clone(),
                _ => format!("one of {}", names.join(", ")),
            };
            return Err(format!("unknown field `{field}` for kind `{kind}`, expected {expected}"));
        }
        Ok(TaggedFields { kind, fields })
    }

    fn get(&self, field: &str) -> Option<f64> {
        self.fields.iter().find(|(name, _)| *name == field).and_then(|(_, value)| *value)
    }

    /// The value of a field the kind needs.
    ///
    /// # Errors
    /// When it is absent, worded like serde's missing-field error.
    pub(super) fn required(&self, field: &str) -> Result<f64, String> {
        self.get(field).ok_or_else(|| format!("missing field `{field}` (needed by kind `{}`)", self.kind))
    }

    /// The value of an optional field, or `default`.
    pub(super) fn or(&self, field: &str, default: f64) -> f64 {
        self.get(field).unwrap_or(default)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_of_another_kind_are_rejected_and_required_ones_named() {
        let fields = [("dt_s", Some(1e-3)), ("tolerance", None), ("max_dt_s", Some(0.1))];
        let e = TaggedFields::of_kind("fixed", &["dt_s"], &fields).err().unwrap();
        assert_eq!(e, "unknown field `max_dt_s` for kind `fixed`, expected `dt_s`");
        let e = TaggedFields::of_kind("adaptive", &["tolerance", "max_dt_s"], &fields).err().unwrap();
        assert_eq!(e, "unknown field `dt_s` for kind `adaptive`, expected one of `tolerance`, `max_dt_s`");

        let fields = [("dt_s", None), ("tolerance", Some(1e-3))];
        let adaptive = TaggedFields::of_kind("adaptive", &["tolerance"], &fields).unwrap();
        assert_eq!(adaptive.or("tolerance", 1e-4), 1e-3);
        let fixed = TaggedFields::of_kind("fixed", &["dt_s"], &[("dt_s", None)]).unwrap();
        assert_eq!(fixed.required("dt_s").unwrap_err(), "missing field `dt_s` (needed by kind `fixed`)");
        assert_eq!(fixed.or("dt_s", 2e-3), 2e-3);
    }
}
