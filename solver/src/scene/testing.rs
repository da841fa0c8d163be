//! What the scene module's unit tests share: the asset scenes, a valid scene with one capsule, and helpers
//! that collect the errors of a text.

use serde_json::{json, Value};

use super::{Scene, SceneError};

/// The paper's channel without a capsule, every field spelled out.
pub(super) const NO_CAPSULE: &str = include_str!("../../../assets/scenes/no-capsule.json");
/// The straight channel of the steady Poiseuille check.
pub(super) const STRAIGHT: &str = include_str!("../../../assets/scenes/straight.json");

/// A change to a scene's JSON.
pub(super) type Mutation = fn(&mut Value);

/// The no-capsule scene with one small circular capsule upstream of the throat: valid, and exercising the
/// capsule checks.
pub(super) fn base() -> Value {
    let mut v: Value = serde_json::from_str(NO_CAPSULE).unwrap();
    v["capsules"] = json!([{
        "shape": { "kind": "circle", "diameter_mm": 0.3 },
        "centre_mm": [0.6, 0.0],
        "membrane": { "law": "paper", "modulus_n_per_m": 0.05 }
    }]);
    v
}

/// Every problem `Scene::from_json_str` finds in `v`; none for a valid scene.
pub(super) fn errors_of(v: &Value) -> Vec<SceneError> {
    match Scene::from_json_str(&v.to_string()) {
        Ok(_) => Vec::new(),
        Err(e) => e.0,
    }
}

/// The one problem in `text`.
///
/// # Panics
/// When the text parses or has more than one problem.
pub(super) fn parse_error(text: &str) -> SceneError {
    let errors = Scene::from_json_str(text).expect_err("should not parse").0;
    assert_eq!(errors.len(), 1, "{errors:?}");
    errors.into_iter().next().unwrap()
}
