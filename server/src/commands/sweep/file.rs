//! The sweep file: which cases to run, each a scene with overrides, and which figures to draw.
//!
//! ```json
//! {
//!   "version": 1,
//!   "name": "table1",
//!   "cases": [
//!     {"name": "C4", "scene": "assets/scenes/c4.json"},
//!     {"name": "C4-tanh", "scene": "assets/scenes/c4.json", "overrides": {"inflow.ramp.kind": "tanh"}},
//!     {"name": "no-capsule", "scene": "assets/scenes/no-capsule.json"}
//!   ],
//!   "figures": [
//!     {"file": "ramps.svg", "quantity": "pressure-drop", "title": "C4 under both ramps",
//!      "cases": ["C4", "C4-tanh", "no-capsule"]}
//!   ]
//! }
//! ```
//!
//! [`load`] reads the file, applies each case's preset (`"preset": "fine"`, the mesh and step of
//! [`capflow_solver::scene::Preset`]) and then its overrides to its scene's JSON (a dotted path names a field, a
//! number an element of a list: `capsules.0.membrane.modulus_n_per_m`), validates the scenes, and picks each
//! case's no-capsule baseline. It reports every problem found, each with the JSON path of the field at fault.

use capflow_solver::scene::Scene;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// The only sweep format this build reads.
pub const SWEEP_VERSION: u32 = 1;

/// The content of a sweep file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Format version; must equal [`SWEEP_VERSION`].
    pub version: u32,
    /// Short name, for the default output folder `runs/sweep-<name>`; the file's stem when missing.
    #[serde(default)]
    pub name: Option<String>,
    /// What the sweep is for (free text).
    #[serde(default)]
    pub description: String,
    /// The cases, run and reported in this order.
    pub cases: Vec<CaseSpec>,
    /// The figures to draw; when missing, `dp.svg` (every case) and `area.svg` (every case with a capsule).
    #[serde(default)]
    pub figures: Option<Vec<FigureSpec>>,
}

/// One case of a sweep.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    /// Name of the case and of its run folder: letters, digits, `-`, `_`, `.`.
    pub name: String,
    /// The scene file, relative to the sweep file's folder or to a folder above it (the repository root).
    pub scene: PathBuf,
    /// A resolution preset (`draft`, `paper`, `standard`, `fine`, `reference`) whose mesh and step replace the
    /// scene's, before the overrides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<capflow_solver::scene::Preset>,
    /// Changes to the scene: dotted JSON path -> new value.
    #[serde(default)]
    pub overrides: BTreeMap<String, Value>,
    /// The no-capsule case its pressure is compared with; by default the first no-capsule case of the sweep
    /// with the same channel, fluid, inflow and walls (a no-capsule case is its own baseline).
    #[serde(default)]
    pub baseline: Option<String>,
}

/// What a figure shows over time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quantity {
    /// The pressure drop dp(t) (Pa).
    PressureDrop,
    /// The area change of capsule 1 (%).
    AreaChange,
    /// The area the exact end-of-step area constraint has made up for capsule 1 so far (%): the fluid the plain
    /// constraint `dA/dt = 0` would have let through the membrane.
    RestoredArea,
    /// Not over time: what accuracy costs. The listed cases form series, each a run of consecutive cases of the
    /// same scene file from the coarsest to the finest; each case is a point at its wall time (s) and the error
    /// of its peak dp against its series' last (finest) case (%), on log-log axes.
    PeakErrorVsWallTime,
}

/// One figure (SVG) written next to the results.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureSpec {
    /// File name in the output folder, ending in `.svg`.
    pub file: String,
    /// What it shows.
    pub quantity: Quantity,
    /// Its title.
    #[serde(default)]
    pub title: String,
    /// The cases drawn, by name; a no-capsule case is drawn dashed.
    pub cases: Vec<String>,
}

/// A case ready to run: its scene with the overrides applied and validated.
#[derive(Clone, Debug)]
pub struct Case {
    /// Its name (and run folder's).
    pub name: String,
    /// The scene file it came from.
    pub scene_path: PathBuf,
    /// The scene to run.
    pub scene: Scene,
    /// Index of its no-capsule baseline case, if any.
    pub baseline: Option<usize>,
}

impl Case {
    /// True when the scene has at least one capsule.
    pub fn has_capsule(&self) -> bool {
        !self.scene.capsules.is_empty()
    }
}

/// A loaded sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The file as read.
    pub file: SweepFile,
    /// Its name (the file's stem when it has none).
    pub name: String,
    /// The cases in order.
    pub cases: Vec<Case>,
    /// The figures (the defaults when the file lists none).
    pub figures: Vec<FigureSpec>,
}

/// One problem with a sweep file: the JSON path of the field at fault and what is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SweepError {
    /// e.g. `cases[2].overrides["inflow.ramp.kind"]`; "" for the file as a whole.
    pub path: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl fmt::Display for SweepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

#[derive(Default)]
struct Problems(Vec<SweepError>);

impl Problems {
    fn push(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.0.push(SweepError { path: path.into(), message: message.into() });
    }
}

/// Reads, checks and resolves a sweep file; `end_time_s` replaces every scene's end time.
///
/// # Errors
/// Every problem found: malformed JSON (with line and column), unknown or missing fields, a bad case name, a
/// scene that cannot be read or is invalid after the overrides, an override that does not fit the scene, an
/// unknown or unsuitable baseline, a figure naming an unknown case.
pub fn load(path: &Path, end_time_s: Option<f64>) -> Result<Sweep, Vec<SweepError>> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        vec![SweepError { path: String::new(), message: format!("cannot read {}: {e}", path.display()) }]
    })?;
    let file = parse(&text).map_err(|e| vec![e])?;
    let mut problems = Problems::default();
    if file.version != SWEEP_VERSION {
        problems.push("version", format!("is {}, must be {SWEEP_VERSION}", file.version));
    }
    if file.cases.is_empty() {
        problems.push("cases", "lists no case");
    }
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "sweep".into());
    let name = file.name.clone().unwrap_or(stem);
    if !is_folder_name(&name) {
        problems.push("name", format!("{name:?} must be a folder name: letters, digits, '-', '_', '.'"));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut cases = Vec::new();
    for (i, spec) in file.cases.iter().enumerate() {
        let at = format!("cases[{i}]");
        if !is_folder_name(&spec.name) {
            problems.push(
                format!("{at}.name"),
                format!("{:?} must be a folder name: letters, digits, '-', '_', '.', not starting with '.'", spec.name),
            );
        } else if file.cases[..i].iter().any(|c| c.name == spec.name) {
            problems.push(format!("{at}.name"), format!("{:?} is used by an earlier case", spec.name));
        }
        if let Some((scene_path, scene)) = resolve_scene(&at, spec, base, end_time_s, &mut problems) {
            cases.push(Case { name: spec.name.clone(), scene_path, scene, baseline: None });
        }
    }
    if cases.len() == file.cases.len() {
        pick_baselines(&file, &mut cases, &mut problems);
    }
    let figures = file.figures.clone().unwrap_or_else(|| default_figures(&file, &cases));
    check_figures(&file, &cases, &figures, &mut problems);
    if problems.0.is_empty() {
        Ok(Sweep { file, name, cases, figures })
    } else {
        Err(problems.0)
    }
}

/// Deserializes with the JSON path and position of a type error or an unknown field.
fn parse(text: &str) -> Result<SweepFile, SweepError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let file: SweepFile = serde_path_to_error::deserialize(&mut de).map_err(|e| SweepError {
        path: e.path().to_string().trim_start_matches('.').to_string(),
        message: e.inner().to_string(),
    })?;
    de.end().map_err(|e| SweepError { path: String::new(), message: e.to_string() })?;
    Ok(file)
}

/// Letters, digits, `-`, `_` and `.`, not empty and not starting with a dot: safe as a folder name anywhere.
fn is_folder_name(s: &str) -> bool {
    !s.is_empty() && !s.starts_with('.') && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Finds a relative scene path next to the sweep file or in a folder above it (the first that has it).
fn find_scene(scene: &Path, base: &Path) -> Option<PathBuf> {
    if scene.is_absolute() {
        return scene.is_file().then(|| scene.to_path_buf());
    }
    base.ancestors().map(|d| d.join(scene)).find(|p| p.is_file())
}

fn resolve_scene(
    at: &str,
    spec: &CaseSpec,
    base: &Path,
    end_time_s: Option<f64>,
    problems: &mut Problems,
) -> Option<(PathBuf, Scene)> {
    let Some(scene_path) = find_scene(&spec.scene, base) else {
        problems.push(
            format!("{at}.scene"),
            format!(
                "{} is neither in {} nor in a folder above it",
                spec.scene.display(),
                if base.as_os_str().is_empty() { Path::new(".") } else { base }.display()
            ),
        );
        return None;
    };
    let shown = scene_path.display();
    let text = match std::fs::read_to_string(&scene_path) {
        Ok(t) => t,
        Err(e) => {
            problems.push(format!("{at}.scene"), format!("cannot read {shown}: {e}"));
            return None;
        }
    };
    let mut json: Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            problems.push(format!("{at}.scene"), format!("{shown} is not valid JSON: {e}"));
            return None;
        }
    };
    let mut ok = true;
    let preset = spec.preset.map(|p| p.overrides());
    let preset = preset.as_ref().and_then(Value::as_object).into_iter().flatten();
    for (key, value) in preset.chain(&spec.overrides) {
        if let Err(message) = set_dotted(&mut json, key, value.clone()) {
            problems.push(format!("{at}.overrides[{key:?}]"), message);
            ok = false;
        }
    }
    if !ok {
        return None;
    }
    let what = match (spec.preset, spec.overrides.is_empty()) {
        (Some(p), true) => format!(" with the preset {}", p.name()),
        (Some(p), false) => format!(" with the preset {} and the overrides", p.name()),
        (None, false) => " with the overrides".to_string(),
        (None, true) => String::new(),
    };
    let mut scene = match Scene::from_json_str(&json.to_string()) {
        Ok(s) => s,
        Err(errors) => {
            for e in errors.errors() {
                // Positions refer to the rewritten JSON, not to the file: leave them out.
                let field = if e.path.is_empty() { String::new() } else { format!("{}: ", e.path) };
                let value = if e.value.is_empty() { String::new() } else { format!(" (value {})", e.value) };
                problems.push(format!("{at}.scene"), format!("{shown}{what}: {field}{}{value}", e.message));
            }
            return None;
        }
    };
    if let Some(t) = end_time_s {
        scene.numerics.end_time_s = t;
        if let Err(errors) = scene.validate() {
            for e in errors.errors() {
                problems.push("--end-time-s", format!("{t} makes {shown} invalid: {e}"));
            }
            return None;
        }
    }
    Some((scene_path, scene))
}

/// Sets the field at a dotted path (`inflow.ramp.kind`, `capsules.0.centre_mm`), creating missing objects on
/// the way; the scene's own checks then reject a field it does not know.
///
/// # Errors
/// A path that is empty, has an empty part, goes through a value that is neither an object nor a list, or
/// indexes past the end of a list.
pub fn set_dotted(root: &mut Value, path: &str, value: Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("must be a dotted path of field names such as \"inflow.ramp.kind\"".into());
    }
    let mut here = root;
    for (k, part) in parts.iter().enumerate() {
        here = slot(here, part, &parts[..k])?;
        if k + 1 < parts.len() && here.is_null() {
            *here = Value::Object(Default::default());
        }
    }
    *here = value;
    Ok(())
}

/// The place of `part` in `here` (a new `null` entry for a missing field of an object); `seen` is the path
/// that led to `here`, for the message.
fn slot<'a>(here: &'a mut Value, part: &str, seen: &[&str]) -> Result<&'a mut Value, String> {
    let seen = if seen.is_empty() { "the scene".to_string() } else { format!("\"{}\"", seen.join(".")) };
    match here {
        Value::Object(map) => Ok(map.entry(part.to_string()).or_insert(Value::Null)),
        Value::Array(list) => {
            let len = list.len();
            part.parse::<usize>()
                .ok()
                .and_then(|i| list.get_mut(i))
                .ok_or_else(|| format!("{seen} is a list of {len}: \"{part}\" must be an index below {len}"))
        }
        other => Err(format!("{seen} is {other}, not an object: it has no field \"{part}\"")),
    }
}

/// What makes two scenes the same flow: channel, fluid, inflow and walls (not numerics or output).
fn flow_key(scene: &Scene) -> Option<String> {
    serde_json::to_string(&(&scene.channel, &scene.fluid, &scene.inflow, &scene.walls)).ok()
}

fn pick_baselines(file: &SweepFile, cases: &mut [Case], problems: &mut Problems) {
    for i in 0..cases.len() {
        let at = format!("cases[{i}].baseline");
        cases[i].baseline = match &file.cases[i].baseline {
            Some(name) => match cases.iter().position(|c| &c.name == name) {
                None => {
                    problems.push(at, format!("{name:?} is not the name of a case of this sweep"));
                    None
                }
                Some(j) if cases[j].has_capsule() => {
                    problems.push(at, format!("{name:?} has a capsule; a baseline must be a no-capsule flow"));
                    None
                }
                Some(j) => Some(j),
            },
            None if !cases[i].has_capsule() => Some(i),
            None => {
                let key = flow_key(&cases[i].scene);
                cases.iter().position(|c| !c.has_capsule() && key.is_some() && flow_key(&c.scene) == key)
            }
        };
    }
}

fn default_figures(file: &SweepFile, cases: &[Case]) -> Vec<FigureSpec> {
    let name = file.name.clone().unwrap_or_default();
    let mut figures = vec![FigureSpec {
        file: "dp.svg".into(),
        quantity: Quantity::PressureDrop,
        title: format!("Pressure drop {name}").trim_end().to_string(),
        cases: file.cases.iter().map(|c| c.name.clone()).collect(),
    }];
    let with_capsule: Vec<String> = cases.iter().filter(|c| c.has_capsule()).map(|c| c.name.clone()).collect();
    if !with_capsule.is_empty() {
        figures.push(FigureSpec {
            file: "area.svg".into(),
            quantity: Quantity::AreaChange,
            title: format!("Area change of the capsule {name}").trim_end().to_string(),
            cases: with_capsule,
        });
    }
    figures
}

fn check_figures(file: &SweepFile, cases: &[Case], figures: &[FigureSpec], problems: &mut Problems) {
    let reserved = ["results.md", "results.csv", "sweep-run.json"];
    for (i, f) in figures.iter().enumerate() {
        let at = format!("figures[{i}]");
        if !is_folder_name(&f.file) || !f.file.ends_with(".svg") || reserved.contains(&f.file.as_str()) {
            problems.push(format!("{at}.file"), format!("{:?} must be a plain file name ending in .svg", f.file));
        } else if figures[..i].iter().any(|g| g.file == f.file) {
            problems.push(format!("{at}.file"), format!("{:?} is used by an earlier figure", f.file));
        } else if file.cases.iter().any(|c| c.name == f.file) {
            problems.push(format!("{at}.file"), format!("{:?} is the name of a case's run folder", f.file));
        }
        if f.cases.is_empty() {
            problems.push(format!("{at}.cases"), "lists no case");
        }
        for (k, name) in f.cases.iter().enumerate() {
            match file.cases.iter().position(|c| &c.name == name) {
                None => problems.push(format!("{at}.cases[{k}]"), format!("{name:?} is not a case of this sweep")),
                Some(j) if f.quantity != Quantity::PressureDrop && cases.get(j).is_some_and(|c| !c.has_capsule()) => {
                    problems.push(format!("{at}.cases[{k}]"), format!("{name:?} has no capsule: no area to draw"))
                }
                Some(_) => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn dotted_paths_set_fields_and_list_elements() {
        let mut v = json!({"inflow": {"ramp": {"kind": "parabolic"}}, "capsules": [{"centre_mm": [0.45, 0.0]}]});
        set_dotted(&mut v, "inflow.ramp.kind", json!("tanh")).unwrap();
        set_dotted(&mut v, "capsules.0.centre_mm", json!([0.5, 0.0])).unwrap();
        set_dotted(&mut v, "numerics.end_time_s", json!(0.1)).unwrap();
        assert_eq!(v["inflow"]["ramp"]["kind"], "tanh");
        assert_eq!(v["capsules"][0]["centre_mm"], json!([0.5, 0.0]));
        assert_eq!(v["numerics"]["end_time_s"], 0.1);
        assert!(set_dotted(&mut v, "capsules.3.centre_mm", json!(1)).unwrap_err().contains("index below 1"));
        assert!(set_dotted(&mut v, "inflow.ramp.kind.x", json!(1)).unwrap_err().contains("not an object"));
        assert!(set_dotted(&mut v, "inflow..kind", json!(1)).is_err());
    }

    #[test]
    fn every_shipped_sweep_loads_and_a_preset_sets_the_mesh_and_the_step() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/sweeps");
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let sweep = load(&path, None).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
            assert!(!sweep.cases.is_empty(), "{}", path.display());
        }
        let sweep = load(&dir.join("table1-presets.json"), None).unwrap();
        let fine = sweep.cases.iter().find(|c| c.name == "C4-fine").unwrap();
        let mesh = &fine.scene.numerics.mesh;
        assert_eq!((mesh.elements(), mesh.grading.wall_ratio), ((52, 16), 4.0));
        assert_eq!(fine.scene.numerics.time_step, capflow_solver::scene::TimeStepSpec::Fixed { dt_s: 0.0025 });
    }

    #[test]
    fn unknown_fields_are_named() {
        let e = parse(r#"{"version": 1, "cases": [{"name": "a", "scene": "s.json", "colour": 1}]}"#).unwrap_err();
        assert_eq!(e.path, "cases[0].colour");
        assert!(e.message.contains("unknown field `colour`"), "{e}");
    }
}
