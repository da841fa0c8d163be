//! What `POST /api/runs` accepts: a whole scene (it has a `"version"` field) or the short form, which is laid
//! over the embedded case C4. Both are validated by the scene's own rules, then against the server's tighter
//! limits; every problem names its field (short-form fields under their short names), the value and the limit.

use super::limits;
use super::persist::Parameters;
use crate::assets;
use crate::error::{ApiError, FieldError};
use axum::http::StatusCode;
use capflow_solver::scene::{CouplingKind, RampKind, Resolution, Scene, ShapeSpec};
use serde::Deserialize;

// The limits live in `limits.rs`, one set for the short form and for whole scenes; named here too for callers.
pub use super::limits::{MAX_ELEMENTS, MAX_END_TIME_S, MAX_NAME_CHARS};

/// The short form of a run: E, d, ramp, resolution, end time; whatever is missing keeps case C4's value.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShortForm {
    /// A name for the run list.
    pub name: Option<String>,
    /// Membrane modulus E (N/m).
    pub modulus_n_per_m: Option<f64>,
    /// Capsule diameter d (mm).
    pub diameter_mm: Option<f64>,
    /// Inflow ramp: parabolic, tanh or none.
    pub ramp: Option<RampKind>,
    /// Mesh: paper, paper-x2, paper-x4.
    pub resolution: Option<Resolution>,
    /// Simulated time (s).
    pub end_time_s: Option<f64>,
    /// Fluid-membrane coupling: implicit or explicit.
    pub coupling: Option<CouplingKind>,
}

/// A request turned into a scene, with the name and parameters the run list shows.
#[derive(Debug)]
pub struct Submission {
    /// The scene to run.
    pub scene: Scene,
    /// The run's name.
    pub name: String,
    /// The headline parameters.
    pub parameters: Parameters,
}

/// Reads a request body: 400 for malformed JSON (with line and column), 422 for a valid JSON document that is
/// not an acceptable run.
///
/// # Errors
/// [`ApiError`] listing every problem found.
pub fn parse_submission(body: &str) -> Result<Submission, ApiError> {
    let value: serde_json::Value = serde_json::from_str(body).map_err(|e| ApiError {
        status: StatusCode::BAD_REQUEST,
        errors: vec![FieldError {
            path: String::new(),
            value: String::new(),
            message: e.to_string(),
            line: Some(e.line()),
            column: Some(e.column()),
        }],
    })?;
    let Some(object) = value.as_object() else {
        return Err(invalid(vec![FieldError::new(
            "",
            short_text(&value.to_string()),
            "must be a JSON object: a scene (with \"version\") or the short form {\"modulus_n_per_m\", \"diameter_mm\", ...}",
        )]));
    };
    let (scene, short) = if object.contains_key("version") {
        (limits::whole_scene(body).map_err(invalid)?, false)
    } else {
        let nulls = limits::short_form_nulls(object);
        if !nulls.is_empty() {
            return Err(invalid(nulls));
        }
        (short_form_scene(body)?, true)
    };
    let mut errors = limits::check(&scene);
    if short {
        errors.iter_mut().for_each(|e| to_short_form(e, &scene));
    }
    if !errors.is_empty() {
        return Err(invalid(errors));
    }
    let parameters = Parameters::of(&scene);
    let name = if scene.name.trim().is_empty() { parameters.label() } else { scene.name.clone() };
    Ok(Submission { scene, name, parameters })
}

fn invalid(errors: Vec<FieldError>) -> ApiError {
    ApiError { status: StatusCode::UNPROCESSABLE_ENTITY, errors }
}

fn short_text(s: &str) -> String {
    s.chars().take(80).collect()
}

/// The scene of a short-form request: case C4 with the given fields replaced.
fn short_form_scene(body: &str) -> Result<Scene, ApiError> {
    let mut de = serde_json::Deserializer::from_str(body);
    let form: ShortForm = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let mut message = inner.to_string();
        let suffix = format!(" at line {} column {}", inner.line(), inner.column());
        if let Some(m) = message.strip_suffix(&suffix) {
            message = m.to_string();
        }
        // An unknown field is reported on the object that holds it; name the field itself.
        let path = match message.strip_prefix("unknown field `").and_then(|r| r.split('`').next()) {
            Some(field) => field.to_string(),
            None if path == "." => String::new(),
            None => path,
        };
        invalid(vec![FieldError {
            path,
            value: String::new(),
            message,
            line: Some(inner.line()),
            column: Some(inner.column()),
        }])
    })?;
    let mut scene = Scene::from_json_str(assets::C4_SCENE)
        .map_err(|e| ApiError::internal("the embedded C4 scene is invalid", e))?;
    // An empty name is replaced by the parameters' label.
    scene.name = form.name.clone().unwrap_or_default();
    let capsule = scene.capsules.first_mut().ok_or_else(|| ApiError::internal("the C4 scene", "has no capsule"))?;
    if let Some(e) = form.modulus_n_per_m {
        capsule.membrane.modulus_n_per_m = e;
    }
    if let Some(d) = form.diameter_mm {
        capsule.shape = ShapeSpec::Circle { diameter_mm: d };
    }
    if let Some(ramp) = form.ramp {
        scene.inflow.ramp.kind = ramp;
    }
    if let Some(r) = form.resolution {
        scene.numerics.mesh.resolution = Some(r);
        scene.numerics.mesh.elements_along = None;
        scene.numerics.mesh.elements_across = None;
        scene.numerics.mesh.refinement = 1;
    }
    if let Some(t) = form.end_time_s {
        scene.numerics.end_time_s = t;
        // A run shorter than C4's fixed step takes one step of its whole length.
        if let capflow_solver::scene::TimeStepSpec::Fixed { dt_s } = &mut scene.numerics.time_step {
            if t > 0.0 && *dt_s > t {
                *dt_s = t;
            }
        }
    }
    if let Some(c) = form.coupling {
        scene.numerics.coupling = c;
    }
    scene.description = format!(
        "Case C4 of the paper with the short-form parameters of the server's form: {}",
        Parameters::of(&scene).label()
    );
    let mut errors = limits::validate(&scene);
    if errors.is_empty() {
        Ok(scene)
    } else {
        errors.iter_mut().for_each(|e| to_short_form(e, &scene));
        Err(invalid(errors))
    }
}

/// Reports a scene error under the short-form field it came from, with that field's value, so the form can
/// show it beside the field: "does not fit in the channel" is reported on the capsule's centre, but the
/// short form only sets its diameter.
fn to_short_form(e: &mut FieldError, scene: &Scene) {
    let capsule = scene.capsules.first();
    let (short, value) = if e.path == "capsules[0].membrane.modulus_n_per_m" {
        ("modulus_n_per_m", capsule.map(|c| c.membrane.modulus_n_per_m.to_string()))
    } else if e.path.starts_with("capsules[0]") {
        let diameter = capsule.and_then(|c| match c.shape {
            ShapeSpec::Circle { diameter_mm } => Some(diameter_mm.to_string()),
            _ => None,
        });
        ("diameter_mm", diameter)
    } else if e.path == "numerics.end_time_s" {
        ("end_time_s", Some(scene.numerics.end_time_s.to_string()))
    } else if e.path.starts_with("numerics.mesh") {
        ("resolution", scene.numerics.mesh.resolution.map(|r| Parameters::kebab(&r)))
    } else if e.path.starts_with("inflow.ramp") {
        ("ramp", Some(Parameters::kebab(&scene.inflow.ramp.kind)))
    } else if e.path == "numerics.coupling" {
        ("coupling", Some(Parameters::kebab(&scene.numerics.coupling)))
    } else {
        return;
    };
    e.path = short.to_string();
    if let Some(v) = value {
        e.value = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_empty_short_form_is_case_c4() {
        let s = parse_submission("{}").unwrap();
        let c4 = Scene::from_json_str(assets::C4_SCENE).unwrap();
        assert_eq!(s.scene.capsules, c4.capsules);
        assert_eq!(s.scene.numerics, c4.numerics);
        assert_eq!(s.parameters.modulus_n_per_m, Some(0.01));
        assert_eq!(s.parameters.diameter_mm, Some(0.7));
        assert_eq!(s.parameters.resolution, "paper");
    }

    #[test]
    fn short_form_errors_name_the_short_field() {
        let e = parse_submission(r#"{"modulus_n_per_m": 0}"#).unwrap_err();
        assert_eq!(e.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(e.errors[0].path, "modulus_n_per_m");
        let e = parse_submission(r#"{"diameter_mm": 2.0}"#).unwrap_err();
        assert!(e.errors.iter().all(|e| e.path == "diameter_mm" && e.value == "2"), "{e:?}");
        assert!(e.errors.iter().any(|e| e.message.contains("does not fit")), "{e:?}");
        let e = parse_submission(r#"{"end_time_s": 100}"#).unwrap_err();
        assert_eq!(e.errors[0].path, "end_time_s");
        let e = parse_submission(r#"{"resolution": "paper-x8"}"#).unwrap_err();
        assert_eq!((e.errors[0].path.as_str(), e.errors[0].value.as_str()), ("resolution", "paper-x8"));
    }
}
