//! The run folders on disk: `DATA_DIR/<id>/` holds the solver's `scene.json`, `log.csv` and `summary.json`
//! (written by `capflow_solver::output::RunFolder` as the run goes) and the server's own `run.json` (id, name,
//! creation time, headline parameters, whether it is paused, and how it ended when the solver's summary does
//! not say). `DATA_DIR/last-id` holds the last id handed out, so ids keep increasing across restarts even when
//! runs are deleted. How the folders are read back after a restart is [`super::restore`]'s.

use super::request::{kebab, ShortForm};
use super::{Progress, RunState};
use capflow_solver::scene::Scene;
use serde::{Deserialize, Serialize};
use std::io::{self, Write};
use std::path::Path;

/// The server's file in each run folder.
pub const RECORD_FILE: &str = "run.json";
/// The solver's summary in each run folder (`capflow_solver::output::RunFolder` writes it).
pub const SUMMARY_FILE: &str = "summary.json";
/// The last id handed out, in the data folder.
pub const LAST_ID_FILE: &str = "last-id";

/// The headline parameters of a run, for the run list: the short form that describes its scene, and what the
/// short form cannot say (how many capsules, a mesh that is not a named resolution).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Parameters {
    /// E and d of the first capsule (`None` without one), ramp, named resolution, end time, coupling; no name
    /// (the record has it).
    #[serde(flatten)]
    pub form: ShortForm,
    /// Elements along and across, when the mesh is not a named resolution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elements: Option<[usize; 2]>,
    /// Number of capsules.
    pub capsules: usize,
}

impl Parameters {
    /// The parameters of `scene`.
    pub fn of(scene: &Scene) -> Self {
        let form = ShortForm::of(scene);
        let (nx, ny) = scene.numerics.mesh.elements();
        let elements = form.resolution.is_none().then_some([nx, ny]);
        Parameters { form, elements, capsules: scene.capsules.len() }
    }

    /// The mesh: its named resolution (`paper`, `paper-x2`, ...) or `NXxNY` elements.
    pub fn resolution(&self) -> String {
        match (self.form.resolution, self.elements) {
            (Some(r), _) => kebab(&r),
            (None, Some([nx, ny])) => format!("{nx}x{ny}"),
            (None, None) => String::new(),
        }
    }

    /// The inflow ramp as the scene file spells it.
    pub fn ramp(&self) -> String {
        self.form.ramp.map(|r| kebab(&r)).unwrap_or_default()
    }

    /// Simulated time asked for (s).
    pub fn end_time_s(&self) -> f64 {
        self.form.end_time_s.unwrap_or_default()
    }

    /// A short description, e.g. `E = 0.01 N/m, d = 0.7 mm, parabolic ramp, paper mesh, 1 s`.
    pub fn label(&self) -> String {
        let mut parts = Vec::new();
        if let Some(e) = self.form.modulus_n_per_m {
            parts.push(format!("E = {e} N/m"));
        }
        if let Some(d) = self.form.diameter_mm {
            parts.push(format!("d = {d} mm"));
        }
        if self.capsules == 0 {
            parts.push("no capsule".into());
        }
        parts.push(format!("{} ramp", self.ramp()));
        parts.push(format!("{} mesh", self.resolution()));
        if let Some(p) = self.form.preset.filter(|_| self.form.resolution.is_none()) {
            parts.push(format!("{} preset", p.name()));
        }
        parts.push(format!("{} s", self.end_time_s()));
        parts.join(", ")
    }
}

/// How a run ended without a summary of the solver's (stopped while queued).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Ended {
    /// The final status.
    pub status: RunState,
    /// Why.
    pub reason: String,
}

/// The content of `run.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunRecord {
    /// The run's id, e.g. `r-000007`.
    pub id: String,
    /// Its name.
    pub name: String,
    /// When it was created (seconds since 1970).
    pub created_unix_s: f64,
    /// Headline parameters.
    pub parameters: Parameters,
    /// Set when the run ended without the solver's summary saying so: stopped while queued, or while paused
    /// after a restart.
    #[serde(default)]
    pub ended: Option<Ended>,
    /// While the run is paused, how far it had got, so that a restart finds it paused and says where (its solver
    /// state is in the checkpoint the pause wrote).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paused: Option<Progress>,
}

/// The folder name of run number `n`.
pub fn id_string(n: u64) -> String {
    format!("r-{n:06}")
}

/// The run number of an id, if it is one as [`id_string`] writes it (`r-` and at least 6 digits, no other
/// spelling of the same number); the id is only ever looked up, never used as a path.
pub fn parse_id(id: &str) -> Option<u64> {
    let digits = id.strip_prefix("r-")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n = digits.parse().ok()?;
    (id_string(n) == id).then_some(n)
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a reader never sees half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(tmp, path)
}

/// Writes a run's `run.json`.
pub fn write_record(dir: &Path, record: &RunRecord) -> io::Result<()> {
    let text = serde_json::to_vec_pretty(record).map_err(io::Error::other)?;
    write_atomic(&dir.join(RECORD_FILE), &text)
}

/// Remembers the last id handed out.
pub fn write_last_id(data_dir: &Path, n: u64) -> io::Result<()> {
    write_atomic(&data_dir.join(LAST_ID_FILE), n.to_string().as_bytes())
}

/// Removes what the solver wrote into a run folder (`log.csv`, `summary.json`, `checkpoint.json`, `vtk/`),
/// before the run is run again from t = 0; `run.json` and `scene.json` stay.
///
/// # Errors
/// When a file is there but cannot be removed.
pub fn clear_output(dir: &Path) -> io::Result<()> {
    let gone = |r: io::Result<()>| match r {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    };
    gone(std::fs::remove_file(dir.join("log.csv")))?;
    gone(std::fs::remove_file(dir.join(SUMMARY_FILE)))?;
    gone(std::fs::remove_file(dir.join(capflow_solver::run::CHECKPOINT_FILE)))?;
    gone(std::fs::remove_dir_all(dir.join("vtk")))
}

/// Sets the `status` and `reason` of a run's `summary.json`, keeping the rest of it (the outcome so far, the
/// scene, the plan); `Ok(false)` when the run has no summary.
///
/// # Errors
/// When the summary cannot be read, is not JSON, or cannot be written.
pub fn rewrite_summary(dir: &Path, status: RunState, reason: &str) -> io::Result<bool> {
    let path = dir.join(SUMMARY_FILE);
    let bytes = match std::fs::read(&path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(false),
        read => read?,
    };
    let mut summary: serde_json::Value = serde_json::from_slice(&bytes).map_err(io::Error::other)?;
    let object = summary.as_object_mut().ok_or_else(|| io::Error::other("summary.json is not an object"))?;
    object.insert("status".into(), status.as_str().into());
    object.insert("reason".into(), reason.into());
    write_atomic(&path, &serde_json::to_vec_pretty(&summary).map_err(io::Error::other)?)?;
    Ok(true)
}

/// Reads `run.json`. Records written before the parameters were a short form spelt a mesh that is not a named
/// resolution `NXxNY` under `resolution`; such a record is read with the counts under `elements`.
pub fn read_record(dir: &Path) -> io::Result<RunRecord> {
    let mut value: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join(RECORD_FILE))?).map_err(io::Error::other)?;
    if let Some(p) = value.get_mut("parameters").and_then(serde_json::Value::as_object_mut) {
        let counts = p.get("resolution").and_then(serde_json::Value::as_str).and_then(|r| {
            let (nx, ny) = r.split_once('x')?;
            Some([nx.parse::<usize>().ok()?, ny.parse::<usize>().ok()?])
        });
        if let Some(counts) = counts {
            p.remove("resolution");
            p.insert("elements".into(), serde_json::json!(counts));
        }
    }
    serde_json::from_value(value).map_err(io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_read_back_in_the_current_and_the_earlier_spelling() {
        let dir = std::env::temp_dir().join(format!("capflow-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scene = Scene::from_json_str(crate::assets::C4_SCENE).unwrap();
        let record = RunRecord {
            id: id_string(3),
            name: "c4".into(),
            created_unix_s: 1.5,
            parameters: Parameters::of(&scene),
            ended: None,
            paused: Some(Progress { time_s: 0.25, steps: 50, peak_pressure_drop_pa: 0.5, peak_time_s: 0.125 }),
        };
        write_record(&dir, &record).unwrap();
        assert_eq!(read_record(&dir).unwrap(), record);
        assert_eq!(
            record.parameters.label(),
            "E = 0.01 N/m, d = 0.7 mm, parabolic ramp, 52x13 mesh, standard preset, 1 s"
        );
        // Before the parameters were a short form, a mesh given by its element counts was spelt `NXxNY`.
        let earlier = r#"{"id": "r-000004", "name": "fine", "created_unix_s": 2.0,
            "parameters": {"modulus_n_per_m": null, "diameter_mm": null, "ramp": "tanh", "resolution": "104x26",
                           "end_time_s": 0.5, "capsules": 0}}"#;
        std::fs::write(dir.join(RECORD_FILE), earlier).unwrap();
        let p = read_record(&dir).unwrap().parameters;
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            (p.elements, p.resolution(), p.ramp(), p.end_time_s()),
            (Some([104, 26]), "104x26".into(), "tanh".into(), 0.5)
        );
        assert_eq!(p.label(), "no capsule, tanh ramp, 104x26 mesh, 0.5 s");
    }

    #[test]
    fn ids_are_never_paths() {
        assert_eq!(parse_id("r-000007"), Some(7));
        assert_eq!(parse_id(&id_string(1_234_567)), Some(1_234_567));
        for bad in ["r-", "r-../x", "../r-1", "r-1/..", "x-1", "r-1a", "r--1", "r-+1", "r-7", "r-0000007"] {
            assert_eq!(parse_id(bad), None, "{bad}");
        }
    }
}
