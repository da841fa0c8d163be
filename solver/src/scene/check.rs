//! The validation helpers: a [`Checker`] that collects every problem with its path, value and limit, and the
//! formatting of numbers for messages.

use serde::Serialize;

use super::error::{SceneError, SceneErrors};
use super::MM_PER_M;

/// Collects validation errors.
#[derive(Default)]
pub(super) struct Checker {
    errors: Vec<SceneError>,
}

impl Checker {
    /// Records a problem at `path` with the offending value and what is allowed.
    pub(super) fn push(&mut self, path: impl Into<String>, value: impl ToString, message: impl Into<String>) {
        self.errors.push(SceneError::new(path, value.to_string(), message));
    }

    /// True when `v` is finite; reports it otherwise.
    pub(super) fn finite(&mut self, path: impl Into<String>, v: f64) -> bool {
        if !v.is_finite() {
            self.push(path, num(v), "must be a finite number");
        }
        v.is_finite()
    }

    /// True when `v` is finite and satisfies `ok`; reports `rule` otherwise.
    pub(super) fn num(
        &mut self,
        path: impl Into<String>,
        v: f64,
        ok: impl FnOnce(f64) -> bool,
        rule: impl Into<String>,
    ) -> bool {
        let path = path.into();
        if !self.finite(path.clone(), v) {
            return false;
        }
        if !ok(v) {
            self.push(path, num(v), rule);
            return false;
        }
        true
    }

    /// True when the count `v` is at least `min` and at most `max` (if given); reports the limits and what is
    /// counted otherwise.
    pub(super) fn int(
        &mut self,
        path: impl Into<String>,
        v: usize,
        min: usize,
        max: Option<usize>,
        what: &str,
    ) -> bool {
        let ok = v >= min && max.is_none_or(|max| v <= max);
        if !ok {
            let rule = match max {
                Some(max) => format!("must be in [{min}, {max}] ({what})"),
                None => format!("must be >= {min} ({what})"),
            };
            self.push(path, v, rule);
        }
        ok
    }

    /// All problems recorded, or `Ok` when there were none.
    pub(super) fn finish(self) -> Result<(), SceneErrors> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(SceneErrors(self.errors))
        }
    }
}

/// A number for messages: plain notation for everyday magnitudes, exponent notation for tiny or huge ones.
pub(super) fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The kebab-case JSON spelling of a unit enum value.
pub(super) fn kebab<T: Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(s)) => s,
        _ => String::new(),
    }
}

/// Metres to millimetres, rounded to 1 µm for messages.
pub(super) fn round_mm(v_m: f64) -> f64 {
    (v_m * MM_PER_M * 1e3).round() / 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_limits_in_messages() {
        assert_eq!(num(0.43), "0.43");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1e-7), "1e-7");
        assert_eq!(num(2.5e6), "2.5e6");
        assert_eq!(round_mm(1.2345678e-3), 1.235);
        let mut c = Checker::default();
        assert!(c.num("a", 1.0, |v| v > 0.0, "must be > 0"));
        assert!(!c.num("b", -1.0, |v| v > 0.0, "must be > 0"));
        assert!(!c.finite("c", f64::INFINITY));
        assert!(!c.int("d", 20, 1, Some(16), "factor"));
        assert!(!c.int("e", 1, 2, None, "elements"));
        let errors = c.finish().unwrap_err();
        let lines: Vec<String> = errors.errors().iter().map(ToString::to_string).collect();
        assert_eq!(
            lines,
            [
                "b = -1: must be > 0",
                "c = inf: must be a finite number",
                "d = 20: must be in [1, 16] (factor)",
                "e = 1: must be >= 2 (elements)"
            ]
        );
    }
}
