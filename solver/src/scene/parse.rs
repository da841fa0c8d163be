//! Reading a scene file into a [`Scene`], collecting every parse error rather than stopping at the first.
//!
//! The text is parsed to a `serde_json::Value` first: a file that is not JSON gives one error with its line and
//! column. The `Value` is then deserialised into the typed [`Scene`] (through serde_path_to_error, for the JSON
//! path of an error) again and again: each time an entry is rejected (an unknown field, a wrongly typed value, an
//! unknown kind or variant), the error is recorded with its path, the value and the entry's position in the
//! file, the entry is taken out of the `Value`, and the deserialisation is tried again, at most [`MAX_ROUNDS`]
//! times. A rejected optional entry takes its default, and a required field that is missing (or was taken out)
//! takes the object holding it out too, up to the first optional one (a capsule's list; the channel, fluid and
//! inflow are required, so a problem there ends the reading). The range checks then run on the rest of the
//! file, and their problems are listed together with the parse errors. Keys that occur twice in one object
//! (which a `Value` reduces to the last) are reported too.

use serde_json::Value;

use super::error::{message, SceneError};
use super::path::{JsonPath, Positions, Step};
use super::Scene;

/// The most entries taken out of one file before giving up; far more than a file written by hand has wrong.
const MAX_ROUNDS: usize = 100;

/// The longest value text quoted in an error (characters); longer ones are cut with "...".
const MAX_VALUE_CHARS: usize = 60;

/// The scene in `text`, if one could be read, and every parse error found, in the order found.
pub(super) fn read(text: &str) -> (Option<Scene>, Vec<SceneError>) {
    let mut value: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        // Also catches text after the closing brace, e.g. two scenes pasted into one file.
        Err(e) => return (None, vec![SceneError::malformed(&e)]),
    };
    let positions = Positions::of(text);
    let mut errors: Vec<SceneError> = positions
        .duplicates
        .iter()
        .map(|(path, offset)| {
            let (line, column) = positions.offset_line_column(*offset, text);
            let key = match path.0.last() {
                Some(Step::Field(key)) => key.as_str(),
                _ => "",
            };
            SceneError {
                path: path.to_string(),
                value: String::new(),
                message: format!("duplicate field `{key}` (a key may occur once in an object)"),
                line: Some(line),
                column: Some(column),
            }
        })
        .collect();
    // The members taken out so far: a required one among them is missing next time, which is no new problem.
    let mut removed: Vec<JsonPath> = Vec::new();
    for _ in 0..MAX_ROUNDS {
        let e = match serde_path_to_error::deserialize::<_, Scene>(&value) {
            Ok(scene) => return (Some(scene), errors),
            Err(e) => e,
        };
        let message = message(e.inner());
        let mut path = JsonPath::from_serde(e.path());
        // serde reports a missing field (and an unknown one found by the tagged-object conversions) on the
        // enclosing object; naming the field itself points straight at what to add or remove.
        let missing = named_field(&message, "missing field `").is_some();
        if let Some(field) =
            named_field(&message, "missing field `").or_else(|| named_field(&message, "unknown field `"))
        {
            if !path.ends_with_field(field) {
                path = path.join(field);
            }
        }
        if !missing || !removed.contains(&path) {
            let (line, column) = positions.line_column(&path, text).unzip();
            let value = path.get(&value).map(quote).unwrap_or_default();
            errors.push(SceneError { path: path.to_string(), value, message, line, column });
        }
        // A missing field cannot be taken out: its object goes instead, and so on up to an optional one.
        let take_out = if missing { path.parent() } else { Some(path) };
        match take_out.and_then(|p| p.remove_member(&mut value)) {
            Some(member) => removed.push(member),
            None => return (None, errors),
        }
    }
    (None, errors)
}

/// The field named in a serde message that starts with `prefix` (up to a backtick), e.g. `colour` in
/// "unknown field `colour`, expected ...".
fn named_field<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    message.strip_prefix(prefix).and_then(|rest| rest.split('`').next()).filter(|field| !field.is_empty())
}

/// A rejected value as it appears in JSON, shortened.
fn quote(value: &Value) -> String {
    let text = value.to_string();
    if text.chars().count() <= MAX_VALUE_CHARS {
        text
    } else {
        format!("{}...", text.chars().take(MAX_VALUE_CHARS).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{base, errors_of, parse_error, Mutation, NO_CAPSULE};
    use super::super::Scene;
    use serde_json::json;

    #[test]
    fn malformed_json_reports_line_and_column() {
        let e = parse_error("{\n  \"version\": 1,\n  \"name\": \"x\"\n  \"channel\": {}\n}");
        assert_eq!((e.line, e.column), (Some(4), Some(3)), "{e}");
        assert_eq!(e.path, "");
        assert!(e.to_string().starts_with("line 4, column 3: "), "{e}");
        assert!(!e.message.contains("at line"), "{e}");

        let e = parse_error("{\"version\": 1,");
        assert!(e.line.is_some() && e.message.contains("EOF"), "{e}");

        let e = parse_error(&format!("{NO_CAPSULE}\n{{}}"));
        assert!(e.message.contains("trailing"), "{e}");
        assert_eq!(e.path, "");
    }

    #[test]
    fn type_errors_name_path_value_and_position() {
        let mut v = base();
        v["channel"]["throat"]["centre_mm"] = json!("middle");
        let text = serde_json::to_string_pretty(&v).unwrap();
        let e = parse_error(&text);
        assert_eq!(e.path, "channel.throat.centre_mm");
        assert_eq!(e.value, "\"middle\"");
        assert!(e.message.contains("invalid type"), "{e}");
        // The key's own line and column in the pretty text.
        let line = text.lines().position(|l| l.contains("\"centre_mm\": \"middle\"")).unwrap() + 1;
        assert_eq!((e.line, e.column), (Some(line), Some(7)), "{e}");

        let mut v = base();
        v["capsules"][0]["shape"]["diameter_mm"] = json!("big");
        let e = parse_error(&serde_json::to_string_pretty(&v).unwrap());
        assert_eq!(e.path, "capsules[0].shape.diameter_mm", "{e}");
        assert!(e.line.is_some(), "{e}");

        let mut v = base();
        v["fluid"]["model"] = json!("euler");
        let e = parse_error(&v.to_string());
        assert_eq!(e.path, "fluid.model");
        assert!(e.message.contains("unknown variant `euler`"), "{e}");

        let mut v = base();
        v["numerics"]["grad_div"] = json!("on");
        let e = parse_error(&v.to_string());
        assert_eq!(e.path, "numerics.grad_div");
        assert!(e.message.contains("expected \"auto\" or a number (gamma / mu), got \"on\""), "{e}");
    }

    #[test]
    fn unknown_fields_are_rejected_everywhere() {
        let cases: &[(Mutation, &str)] = &[
            (|v| v["colour"] = json!("red"), "colour"),
            (|v| v["channel"]["throat"]["width_mm"] = json!(1), "channel.throat.width_mm"),
            (|v| v["numerics"]["mesh"]["levels"] = json!(1), "numerics.mesh.levels"),
            (|v| v["numerics"]["time_step"]["safety"] = json!(0.9), "numerics.time_step.safety"),
            (|v| v["numerics"]["time_step"]["dt_s"] = json!(0.001), "numerics.time_step.dt_s"),
            (
                |v| v["numerics"]["time_step"] = json!({ "kind": "fixed", "dt_s": 0.001, "max_dt_s": 0.01 }),
                "numerics.time_step.max_dt_s",
            ),
            (|v| v["capsules"][0]["shape"]["radius_mm"] = json!(0.1), "capsules[0].shape.radius_mm"),
            (|v| v["capsules"][0]["shape"]["minor_axis_mm"] = json!(0.1), "capsules[0].shape.minor_axis_mm"),
            (|v| v["capsules"][0]["membrane"]["poisson"] = json!(0.5), "capsules[0].membrane.poisson"),
        ];
        for (mutate, path) in cases {
            let mut v = base();
            mutate(&mut v);
            let e = parse_error(&serde_json::to_string_pretty(&v).unwrap());
            assert_eq!(e.path, *path, "{e}");
            assert!(e.message.starts_with("unknown field"), "{e}");
            assert!(e.line.is_some() && e.column.is_some(), "{e}");
        }
    }

    #[test]
    fn missing_fields_are_named() {
        let cases: &[(Mutation, &str)] = &[
            (|v| drop(v.as_object_mut().unwrap().remove("version")), "version"),
            (|v| drop(v["channel"].as_object_mut().unwrap().remove("height_mm")), "channel.height_mm"),
            (|v| drop(v["channel"]["throat"].as_object_mut().unwrap().remove("centre_mm")), "channel.throat.centre_mm"),
            (|v| drop(v["capsules"][0]["shape"].as_object_mut().unwrap().remove("kind")), "capsules[0].shape.kind"),
            (
                |v| drop(v["capsules"][0]["shape"].as_object_mut().unwrap().remove("diameter_mm")),
                "capsules[0].shape.diameter_mm",
            ),
            (|v| v["numerics"]["time_step"] = json!({ "kind": "fixed" }), "numerics.time_step.dt_s"),
            (
                |v| drop(v["capsules"][0]["membrane"].as_object_mut().unwrap().remove("modulus_n_per_m")),
                "capsules[0].membrane.modulus_n_per_m",
            ),
        ];
        for (mutate, path) in cases {
            let mut v = base();
            mutate(&mut v);
            let e = parse_error(&v.to_string());
            assert_eq!(e.path, *path, "{e}");
            assert!(e.message.starts_with("missing field"), "{e}");
        }
    }

    #[test]
    fn parse_errors_and_range_checks_are_listed_together() {
        // An unknown field used to hide every other problem: now each is listed with its path.
        let mut v = base();
        v["fluid"]["colour"] = json!("blue");
        v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(-0.1);
        v["channel"]["constriction_ratio"] = json!(1.3);
        let errors = errors_of(&v);
        let found: Vec<(&str, &str)> = errors.iter().map(|e| (e.path.as_str(), e.value.as_str())).collect();
        assert_eq!(
            found,
            [
                ("fluid.colour", "\"blue\""),
                ("channel.constriction_ratio", "1.3"),
                ("capsules[0].membrane.modulus_n_per_m", "-0.1")
            ]
        );
        assert!(errors[0].message.starts_with("unknown field `colour`") && errors[0].line.is_some());
        assert!(errors[1].message.contains("(0, 1]"), "{}", errors[1]);
        assert!(errors[2].message.contains("> 0"), "{}", errors[2]);
    }

    #[test]
    fn every_rejected_entry_is_listed_then_the_checks_run() {
        let mut v = base();
        v["colour"] = json!("red");
        v["fluid"]["model"] = json!("euler");
        v["numerics"]["end_time_s"] = json!("long");
        v["numerics"]["time_step"] = json!({ "kind": "fixed", "dt_s": 2e-3, "tolerance": 1e-3 });
        v["capsules"][0]["shape"]["radius_mm"] = json!(0.1);
        v["inflow"]["flow_rate_mm2_per_s"] = json!(-1);
        let errors = errors_of(&v);
        let mut paths: Vec<&str> = errors.iter().map(|e| e.path.as_str()).collect();
        // The parse errors come in serde's order; the range check comes last.
        assert_eq!(paths.pop(), Some("inflow.flow_rate_mm2_per_s"));
        paths.sort_unstable();
        assert_eq!(
            paths,
            [
                "capsules[0].shape.radius_mm",
                "colour",
                "fluid.model",
                "numerics.end_time_s",
                "numerics.time_step.tolerance"
            ]
        );
        assert!(errors.iter().all(|e| !e.value.is_empty()), "{errors:#?}");
    }

    #[test]
    fn a_wrongly_typed_required_field_is_reported_once() {
        let mut v = base();
        v["capsules"][0]["centre_mm"] = json!([0.6, "up"]);
        v["colour"] = json!(1);
        let errors = errors_of(&v);
        let paths: Vec<&str> = errors.iter().map(|e| e.path.as_str()).collect();
        // The capsule list goes (a capsule needs its centre), the rest is read and checked.
        assert_eq!(paths, ["capsules[0].centre_mm[1]", "colour"], "{errors:#?}");
        v["colour"] = json!(null);
        v["fluid"]["viscosity_pa_s"] = json!(0);
        let paths: Vec<String> = errors_of(&v).into_iter().map(|e| e.path).collect();
        assert_eq!(paths, ["capsules[0].centre_mm[1]", "colour", "fluid.viscosity_pa_s"]);

        let mut v = base();
        v["channel"]["height_mm"] = json!("tall");
        v["fluid"]["viscosity_pa_s"] = json!(0);
        let paths: Vec<String> = errors_of(&v).into_iter().map(|e| e.path).collect();
        assert_eq!(paths, ["channel.height_mm"], "the channel is required: nothing is left to check");
    }

    #[test]
    fn repeated_keys_are_reported() {
        let text = NO_CAPSULE.replacen("\"version\": 1,", "\"version\": 1, \"version\": 1,", 1);
        assert_ne!(text, NO_CAPSULE);
        let e = parse_error(&text);
        assert_eq!(e.path, "version");
        assert!(e.message.starts_with("duplicate field") && e.line.is_some(), "{e}");
        assert!(Scene::from_json_str(NO_CAPSULE).is_ok());
    }
}
