//! What the binary carries: the page (`web/`, embedded at compile time so the binary is the whole program), the
//! scenes the server starts from, and the no-capsule reference curves.

use rust_embed::RustEmbed;
use serde::{Deserialize, Serialize};

/// The browser page: plain HTML, CSS and ES modules, no build step. `allow_missing` lets the server build
/// before the page exists; `GET /` then says so.
#[derive(RustEmbed)]
#[folder = "../web/"]
#[allow_missing = true]
struct Web;

/// Case C4 of the paper's Table 1: the run the server starts with, and the base of the short form.
pub const C4_SCENE: &str = include_str!("../../assets/scenes/c4.json");

/// The paper's channel without a capsule.
pub const NO_CAPSULE_SCENE: &str = include_str!("../../assets/scenes/no-capsule.json");

/// The resolution presets as `capflow study accuracy` measured them (`assets/presets.json`).
const PRESETS: &str = include_str!("../../assets/presets.json");

/// The measured presets, as `assets/presets.json` holds them.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PresetTable {
    /// The file's format version.
    pub version: u32,
    /// The case measured (`c4`).
    pub case: String,
    /// The command that wrote the file.
    pub command: String,
    /// Simulated time of every run (s).
    pub simulated_s: f64,
    /// The converged peak dp the errors are against (Pa), and how it was obtained.
    pub converged_peak_dp_pa: f64,
    /// How the converged value was estimated.
    pub converged_from: String,
    /// One row per preset run, from the cheapest.
    pub presets: Vec<PresetRow>,
}

/// One preset's measurement.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PresetRow {
    /// The preset's name (`fine`).
    pub name: String,
    /// Its settings in words.
    pub settings: String,
    /// The run's status.
    pub status: String,
    /// Its peak dp (Pa).
    pub peak_dp_pa: f64,
    /// |peak / converged - 1| (%).
    pub peak_error_pct: f64,
    /// Its wall time (s), one core, the study's runs sharing the machine.
    pub wall_time_s: f64,
    /// Wall time per simulated second (s).
    pub wall_s_per_simulated_s: f64,
    /// The most heap the run held at once (MiB).
    #[serde(default)]
    pub peak_heap_mib: Option<f64>,
}

/// The presets' measurements the binary carries, or `None` if the embedded file does not parse (a test checks
/// it does).
pub fn presets() -> Option<PresetTable> {
    serde_json::from_str(PRESETS).ok()
}

const REFERENCE_PARABOLIC: &str = include_str!("../../assets/reference/no-capsule-parabolic.csv");
const REFERENCE_TANH: &str = include_str!("../../assets/reference/no-capsule-tanh.csv");

/// A file of the page: its bytes and content type.
pub struct WebFile {
    /// The content.
    pub bytes: std::borrow::Cow<'static, [u8]>,
    /// Its MIME type, from the extension.
    pub content_type: String,
}

/// The page's file at `path` (relative, e.g. `app.js`), if the binary has it.
pub fn web_file(path: &str) -> Option<WebFile> {
    let file = Web::get(path)?;
    let content_type = file.metadata.mimetype().to_string();
    Some(WebFile { bytes: file.data, content_type })
}

/// The no-capsule pressure drop over time, as the page overlays it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Reference {
    /// Inflow ramp of the curve.
    pub ramp: &'static str,
    /// How it was made (the CSV's comment line).
    pub source: String,
    /// Times (s).
    pub time_s: Vec<f64>,
    /// Pressure drops (Pa).
    pub pressure_drop_pa: Vec<f64>,
}

/// The embedded no-capsule curve for `ramp` (`parabolic` or `tanh`).
pub fn no_capsule_reference(ramp: &str) -> Option<Reference> {
    let (ramp, text) = match ramp {
        "parabolic" => ("parabolic", REFERENCE_PARABOLIC),
        "tanh" => ("tanh", REFERENCE_TANH),
        _ => return None,
    };
    let mut r = Reference { ramp, source: String::new(), time_s: Vec::new(), pressure_drop_pa: Vec::new() };
    for line in text.lines() {
        if let Some(comment) = line.strip_prefix('#') {
            r.source = comment.trim().to_string();
            continue;
        }
        let mut cells = line.split(',').map(|c| c.trim().parse::<f64>());
        if let (Some(Ok(t)), Some(Ok(dp))) = (cells.next(), cells.next()) {
            r.time_s.push(t);
            r.pressure_drop_pa.push(dp);
        }
    }
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_curves_rise_and_settle_to_the_steady_drop() {
        for ramp in ["parabolic", "tanh"] {
            let r = no_capsule_reference(ramp).unwrap();
            assert!(r.time_s.len() > 100, "{ramp}: {} rows", r.time_s.len());
            assert_eq!(r.time_s.len(), r.pressure_drop_pa.len());
            assert!(r.time_s.windows(2).all(|w| w[1] > w[0]));
            assert!((r.time_s.last().unwrap() - 1.0).abs() < 1e-9);
            // The steady no-capsule drop of the scenes' mesh, 52 x 13 with rows graded 4:1 (0.2365148 Pa on the
            // paper's uniform mesh, docs/fluid.md).
            let last = *r.pressure_drop_pa.last().unwrap();
            assert!((last - 0.2365253).abs() < 1e-6, "{ramp}: {last}");
            assert!(r.source.contains("capflow run"));
        }
        assert!(no_capsule_reference("linear").is_none());
    }
}
