//! Helpers shared by the integration tests: loading the asset scenes and editing them as JSON.
#![allow(dead_code)]

use capflow_solver::scene::Scene;
use serde_json::Value;
use std::path::PathBuf;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// An asset scene as JSON.
pub fn scene_json(name: &str) -> Value {
    let text = std::fs::read_to_string(root().join("assets/scenes").join(name)).expect("asset scene");
    serde_json::from_str(&text).expect("asset scene is JSON")
}

/// Sets `value` at the dotted `path` (e.g. "numerics.end_time_s") of `json`.
pub fn set(json: &mut Value, path: &str, value: Value) {
    let mut v = json;
    let parts: Vec<&str> = path.split('.').collect();
    for p in &parts[..parts.len() - 1] {
        v = v.get_mut(*p).unwrap_or_else(|| panic!("no field {p} in {path}"));
    }
    v[parts[parts.len() - 1]] = value;
}

/// Parses and validates an edited scene.
pub fn scene(json: &Value) -> Scene {
    Scene::from_json_str(&json.to_string()).unwrap_or_else(|e| panic!("scene invalid: {e}"))
}
