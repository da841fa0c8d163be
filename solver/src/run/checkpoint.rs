//! A run's checkpoint: everything the next step depends on, written into the run folder so that a run cut
//! off (killed, stopped, failed, or only ended at its end time) can be continued by
//! [`Simulation::from_checkpoint`] as if it had never stopped.
//!
//! ## What is kept
//!
//! The scene and the plan as run (to refuse a checkpoint of another scene, or of a capflow that derives
//! another plan from it); the fluid's history (up to three solutions and their times, the last step's size:
//! BDF2 and the predictor need all of them); the size of the next step (the controller's choice, or a fixed
//! step on its way back after a halving); each capsule whole (positions at `t_n` and `t_{n-1}`, reference
//! labels and perimeter, law, initial area, refinement bounds, centroid velocity, wall contacts, restored
//! area, when it left through the outlet) and its pressure `p_c`; the reference pressure drop and whether it
//! has been solved for; the statistics (steps, peak, extra pressure, extremes, the wall time so far) and the
//! work counters, so the log and the summary go on counting. Nothing that is rebuilt is kept: the mesh, the
//! operators and the factorisations are made again from the scene; the capsules' diagnostics are computed
//! again from the state (the same function of the same numbers).
//!
//! ## The file
//!
//! `checkpoint.json` in the run folder ([`CHECKPOINT_FILE`]), compact JSON of [`Checkpoint`], with a format
//! version ([`CHECKPOINT_VERSION`]). serde_json writes every `f64` as its shortest round-trip decimal and,
//! with its `float_roundtrip` feature (the workspace turns it on), reads it back to the same bits, so the
//! state read back is the state written. Every value is finite: a step whose solution is not is refused.
//! It is written through a temporary file, synced, then renamed, so a reader (or a resume after a kill)
//! sees a whole checkpoint or the previous one, never half of one.
//!
//! ## When
//!
//! The run folder ([`crate::output::RunFolder`]) writes it after the first step (so that a run cut off in its
//! first seconds has one too), then with the running summary, every
//! [`SUMMARY_INTERVAL`](crate::output::log::SUMMARY_INTERVAL) of wall time, so that a killed run's summary
//! says where its checkpoint is; but only once [`CHECKPOINT_COST_FACTOR`](crate::output::log::CHECKPOINT_COST_FACTOR)
//! times the last write's wall time has passed since it, so that writing costs at most about 1% of a run
//! whatever the size of its state. A wall-time cadence rather than a step count, because a step costs from
//! milliseconds to seconds from one mesh to another: it bounds both the work a kill loses and the cost.
//! Measured on C4 (7698 unknowns, a membrane of 384 points at 0.3 s): 0.53 MB, 3 ms a write with its sync
//! (1 ms of it the serialisation), against 50 ms a step: every 2 s, 0.2% of the run. And at the end of every
//! run, whatever its outcome: a failed or stopped run's state is then that of its last accepted step
//! ([`Simulation::step`] leaves it so), the last good one.
//!
//! ## What a resume guarantees
//!
//! The resumed run takes the same steps on the same numbers, with factorisations made again of the same
//! matrices: its log continues the uninterrupted run's bit for bit. Measured on C4 to 0.3 s, resumed at
//! 0.15 s and after a kill: every cell of every row of `log.csv` but the wall time is the same text (a
//! difference of 0 in every logged number), the summaries' steps, time, peak, final and extra pressure drop
//! and capsule figures are the same numbers, and so are the VTK files of a run resumed at a frame, byte for
//! byte (`tests/resume.rs`; in the server, `tests/restart.rs`). The work counters may differ: the resumed
//! run analyses and factorises its matrices again where the uninterrupted one kept them (C4 to 0.3 s resumed at
//! 0.15 s: the same counters), and a failed run resumed counts again the tries that failed after its
//! checkpoint.

use super::{RunStatistics, Simulation};
use crate::coupling::Capsule;
use crate::fluid::time::History;
use crate::plan::{Plan, WorkCounters};
use crate::scene::Scene;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The checkpoint's file name in a run folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.json";

/// The format version this build writes and reads; a checkpoint of another version is refused with a message,
/// never read as if it were this one.
pub const CHECKPOINT_VERSION: u32 = 1;

/// What the `format` field of every checkpoint says, to tell a checkpoint from any other JSON file.
const FORMAT: &str = "capflow checkpoint";

/// The state of a run after an accepted step (or at its start): everything its next step depends on. SI
/// units, as in the solver.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Always `"capflow checkpoint"`.
    pub format: String,
    /// The format version, [`CHECKPOINT_VERSION`] when written by this build.
    pub version: u32,
    /// Simulated time of the state (s), the history's newest time (here for people and for the server's
    /// messages).
    pub time_s: f64,
    /// Accepted steps up to the state (also in the statistics).
    pub steps: u64,
    /// The scene as run.
    pub scene: Scene,
    /// The plan as run.
    pub plan: Plan,
    /// The size of the next step to try (s).
    pub dt_s: f64,
    /// The fluid's solution history: velocity and pressure dofs (SI) at up to three times.
    pub history: History,
    /// Every capsule of the scene, those that have left through the outlet included.
    pub capsules: Vec<Capsule>,
    /// Each capsule's own pressure `p_c` at the state (Pa).
    pub capsule_pressures_pa: Vec<f64>,
    /// Steps accepted in a row without a refusal, for a shortened fixed step's recovery.
    #[serde(default)]
    pub calm_steps: u32,
    /// The steady no-capsule pressure drop of the channel (Pa), once solved for.
    pub reference_pressure_drop_pa: Option<f64>,
    /// The reference has been solved for, or is not needed.
    pub reference_done: bool,
    /// Steps, peak, extra pressure, extremes; `earlier_wall_time_s` is the run's whole wall time up to the
    /// state (s).
    pub statistics: RunStatistics,
    /// The work counters up to the state.
    pub counters: WorkCounters,
}

/// Why a checkpoint cannot be read, or does not fit the scene it is to continue.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// There is no checkpoint file.
    #[error("there is no checkpoint {}: the run kept none (it was cut off before its first, or ran with a capflow that did not write them)", .0.display())]
    Missing(PathBuf),
    /// The file could not be read.
    #[error("cannot read the checkpoint {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a checkpoint, or not a whole one.
    #[error("{} is not a capflow checkpoint: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint of another format version.
    #[error("{} is a checkpoint of format version {found}; this capflow reads version {CHECKPOINT_VERSION} only (resume it with the capflow that wrote it)", path.display())]
    Version {
        /// The file.
        path: PathBuf,
        /// Its version.
        found: u32,
    },
    /// The scene to continue is not the checkpoint's (besides its end time).
    #[error("the scene differs from the checkpoint's at {at}: {scene} against {checkpoint} in the checkpoint")]
    SceneMismatch {
        /// Where, as a path of the scene's fields (`numerics.time_step.dt_s`).
        at: String,
        /// The value in the scene.
        scene: String,
        /// The value in the checkpoint.
        checkpoint: String,
    },
    /// This build derives another plan from the scene than the one the checkpoint was run with.
    #[error("the plan this capflow derives from the scene differs from the checkpoint's at {at}: {scene} against {checkpoint} in the checkpoint (it was written by another version of capflow)")]
    PlanMismatch {
        /// Where, as a path of the plan's fields.
        at: String,
        /// The value derived from the scene.
        scene: String,
        /// The value in the checkpoint.
        checkpoint: String,
    },
    /// The state does not fit the scene's problem (sizes, or values no run can have).
    #[error("the checkpoint does not fit the scene's problem: {0}")]
    Invalid(String),
    /// The scene's end time is before the checkpoint's time.
    #[error("the end time {end_time_s} s is before the checkpoint's time {time_s} s")]
    EndBeforeCheckpoint {
        /// The scene's end time (s).
        end_time_s: f64,
        /// The checkpoint's time (s).
        time_s: f64,
    },
}

/// The fields read first, to refuse another file or another version before reading the rest.
#[derive(Deserialize)]
struct Head {
    #[serde(default)]
    format: String,
    #[serde(default)]
    version: Option<u32>,
}

/// Where a checkpoint is, read without its state ([`Checkpoint::read_head`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheckpointHead {
    /// Simulated time of its state (s).
    pub time_s: f64,
    /// Accepted steps up to its state.
    pub steps: u64,
    /// The largest pressure drop of those steps (Pa) and its time (s).
    pub peak: Option<(f64, f64)>,
}

/// The fields of a [`CheckpointHead`] as the checkpoint has them.
#[derive(Deserialize)]
struct HeadFields {
    time_s: f64,
    steps: u64,
    statistics: PeakField,
}

#[derive(Deserialize)]
struct PeakField {
    peak: Option<(f64, f64)>,
}

impl Checkpoint {
    /// The checkpoint of `sim` in its current state.
    pub fn of(sim: &Simulation) -> Checkpoint {
        let mut statistics = sim.stats.clone();
        statistics.earlier_wall_time_s = sim.stats.wall_time_s();
        Checkpoint {
            format: FORMAT.into(),
            version: CHECKPOINT_VERSION,
            time_s: sim.time(),
            steps: sim.stats.steps,
            scene: sim.scene.clone(),
            plan: sim.plan.clone(),
            dt_s: sim.dt_s,
            history: sim.history.clone(),
            capsules: sim.capsules.clone(),
            capsule_pressures_pa: sim.capsule_pressures.clone(),
            calm_steps: sim.calm_steps,
            reference_pressure_drop_pa: sim.reference_dp,
            reference_done: sim.reference_done,
            statistics,
            counters: sim.counters(),
        }
    }

    /// The checkpoint as compact JSON.
    ///
    /// # Errors
    /// Only when serde_json fails, which the checkpoint's types (no maps, no custom serialisers) do not make it.
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        serde_json::to_vec(self)
    }

    /// Writes the checkpoint to `path`: to a temporary file beside it, synced, then renamed over it, so the
    /// file at `path` is always a whole checkpoint. Returns the bytes written.
    ///
    /// # Errors
    /// When the file cannot be written or renamed.
    pub fn write(&self, path: &Path) -> std::io::Result<usize> {
        let bytes = self.to_json().map_err(std::io::Error::other)?;
        let tmp = path.with_extension("json.tmp");
        {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, path)?;
        Ok(bytes.len())
    }

    /// Reads the checkpoint at `path`: its format marker and version first, then the whole of it.
    ///
    /// # Errors
    /// [`CheckpointError::Missing`] without the file, [`CheckpointError::Version`] for another format
    /// version, [`CheckpointError::Format`] for a file that is not a checkpoint, and
    /// [`CheckpointError::Io`].
    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        Self::read_as(path)
    }

    /// The time and step of the checkpoint at `path`, its format and version checked, its state not read into
    /// memory (for a list of runs).
    ///
    /// # Errors
    /// As [`Checkpoint::read`].
    pub fn read_head(path: &Path) -> Result<CheckpointHead, CheckpointError> {
        let h: HeadFields = Self::read_as(path)?;
        Ok(CheckpointHead { time_s: h.time_s, steps: h.steps, peak: h.statistics.peak })
    }

    fn read_as<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, CheckpointError> {
        let bytes = match std::fs::read(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(CheckpointError::Missing(path.into())),
            Err(source) => return Err(CheckpointError::Io { path: path.into(), source }),
            Ok(b) => b,
        };
        Checkpoint::parse(&bytes).map_err(|e| match e {
            ParseError::Format(message) => CheckpointError::Format { path: path.into(), message },
            ParseError::Version(found) => CheckpointError::Version { path: path.into(), found },
        })
    }

    fn parse<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ParseError> {
        let head: Head = serde_json::from_slice(bytes).map_err(|e| ParseError::Format(e.to_string()))?;
        if head.format != FORMAT {
            return Err(ParseError::Format(format!("its format is {:?}, not {FORMAT:?}", head.format)));
        }
        match head.version {
            Some(CHECKPOINT_VERSION) => {}
            Some(found) => return Err(ParseError::Version(found)),
            None => return Err(ParseError::Format("it has no version".into())),
        }
        serde_json::from_slice(bytes).map_err(|e| ParseError::Format(e.to_string()))
    }

    /// Checks that the checkpoint can continue `scene` (the same scene but for its end time, the same plan
    /// derived from it) on the problem `sim` built from that scene, and that its state fits that problem.
    fn check_fits(&self, sim: &Simulation) -> Result<(), CheckpointError> {
        /// As JSON without its end time (the scene's and the plan's), which a resume may move on.
        fn json<T: Serialize>(value: &T) -> Value {
            let mut v = serde_json::to_value(value).unwrap_or_default();
            for at in ["/numerics/end_time_s", "/end_time_s"] {
                if let Some(n) = v.pointer_mut(at) {
                    *n = Value::Null;
                }
            }
            v
        }
        if let Some((at, scene, checkpoint)) = first_difference(&json(&sim.scene), &json(&self.scene), "") {
            return Err(CheckpointError::SceneMismatch { at, scene, checkpoint });
        }
        if let Some((at, scene, checkpoint)) = first_difference(&json(&sim.plan), &json(&self.plan), "") {
            return Err(CheckpointError::PlanMismatch { at, scene, checkpoint });
        }
        let invalid = |m: String| Err(CheckpointError::Invalid(m));
        let n = sim.fluid.problem.n_dofs();
        if let Err(m) = self.history.check(n) {
            return invalid(m);
        }
        if self.history.time() != self.time_s || self.statistics.steps != self.steps {
            return invalid("its time or step count disagrees with its state".into());
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return invalid(format!("the next step size {} s is not a positive number", self.dt_s));
        }
        let count = sim.scene.capsules.len();
        for (what, n) in [
            ("capsules", self.capsules.len()),
            ("capsule pressures", self.capsule_pressures_pa.len()),
            ("capsule extremes", self.statistics.capsule_extremes.len()),
        ] {
            if n != count {
                return invalid(format!("it has {n} {what}, the scene {count} capsules"));
            }
        }
        for (i, c) in self.capsules.iter().enumerate() {
            if let Err(m) = check_capsule(c) {
                return invalid(format!("capsule {}: {m}", i + 1));
            }
        }
        if self.capsule_pressures_pa.iter().any(|p| !p.is_finite()) {
            return invalid("a capsule pressure is not finite".into());
        }
        Ok(())
    }
}

/// Why a checkpoint's bytes cannot be read; the caller adds the file.
enum ParseError {
    Format(String),
    Version(u32),
}

/// Why a capsule read back cannot be a membrane of a run: too few points, labels that do not increase or span
/// the perimeter, previous positions of another count, values not finite.
fn check_capsule(c: &Capsule) -> Result<(), String> {
    let m = &c.membrane;
    let (points, labels) = (m.points(), m.reference());
    if points.len() < 3 || labels.len() != points.len() {
        return Err(format!("{} points with {} reference labels", points.len(), labels.len()));
    }
    let finite = |p: &[[f64; 2]]| p.iter().flatten().all(|v| v.is_finite());
    if !finite(points) || !labels.iter().all(|s| s.is_finite()) || !c.initial_area_m2().is_finite() {
        return Err("a position or label is not finite".into());
    }
    if !labels.windows(2).all(|w| w[1] > w[0]) || m.reference_perimeter() <= labels[labels.len() - 1] - labels[0] {
        return Err("its reference labels do not increase strictly within one perimeter".into());
    }
    match c.previous() {
        Some(p) if p.len() != points.len() || !finite(p) => {
            Err(format!("{} previous positions for {} points", p.len(), points.len()))
        }
        _ => Ok(()),
    }
}

/// The first place where two JSON values differ, as a dotted path (`numerics.time_step.dt_s`, `capsules[0]`)
/// with both values; `None` when they are equal.
fn first_difference(a: &Value, b: &Value, at: &str) -> Option<(String, String, String)> {
    let join = |key: &str| if at.is_empty() { key.to_string() } else { format!("{at}.{key}") };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let (va, vb) = (x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null));
                first_difference(va, vb, &join(k))
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            x.iter().zip(y).enumerate().find_map(|(i, (va, vb))| first_difference(va, vb, &format!("{at}[{i}]")))
        }
        _ if a == b => None,
        _ => Some((if at.is_empty() { "the top".into() } else { at.into() }, a.to_string(), b.to_string())),
    }
}

impl Simulation {
    /// The checkpoint of the current state ([`Checkpoint::of`]).
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint::of(self)
    }

    /// The simulation of `scene` in the state of `checkpoint`: its next step is the one the run that wrote
    /// the checkpoint would have taken. `scene` must be the checkpoint's but for its end time, which may be
    /// moved on (not back before the checkpoint); everything that is not state (mesh, operators,
    /// factorisations) is built anew.
    ///
    /// # Errors
    /// [`CheckpointError::SceneMismatch`], [`CheckpointError::PlanMismatch`], [`CheckpointError::Invalid`],
    /// [`CheckpointError::EndBeforeCheckpoint`].
    pub fn from_checkpoint(scene: Scene, checkpoint: Checkpoint) -> Result<Simulation, CheckpointError> {
        // As [`Simulation::is_finished`] has it: steps that land on the end time do so to round-off.
        if checkpoint.time_s - scene.numerics.end_time_s > 1e-6 * checkpoint.dt_s {
            return Err(CheckpointError::EndBeforeCheckpoint {
                end_time_s: scene.numerics.end_time_s,
                time_s: checkpoint.time_s,
            });
        }
        let mut sim = Simulation::new(scene);
        checkpoint.check_fits(&sim)?;
        let Checkpoint {
            dt_s,
            history,
            capsules,
            capsule_pressures_pa,
            calm_steps,
            reference_pressure_drop_pa,
            reference_done,
            mut statistics,
            counters,
            ..
        } = checkpoint;
        statistics.started = std::time::Instant::now();
        sim.dt_s = dt_s;
        sim.history = history;
        sim.capsules = capsules;
        sim.capsule_pressures = capsule_pressures_pa;
        sim.calm_steps = calm_steps;
        sim.reference_dp = reference_pressure_drop_pa;
        sim.reference_done = reference_done;
        sim.stats = statistics;
        sim.fluid.problem.counters = counters;
        sim.capsule_diagnostics = sim.current_capsule_diagnostics();
        Ok(sim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// C4 to 0.02 s: past the first steps (BDF2 with three states, a refined membrane with previous positions).
    fn c4(end_time_s: f64) -> Scene {
        let mut scene = Scene::from_json_str(include_str!("../../../assets/scenes/c4.json")).unwrap();
        scene.numerics.end_time_s = end_time_s;
        scene
    }

    #[test]
    fn a_checkpoint_reads_back_to_the_same_bits_and_continues_the_run_exactly() {
        let mut sim = Simulation::new(c4(0.05));
        for _ in 0..4 {
            sim.step().unwrap();
        }
        let written = sim.checkpoint();
        let bytes = written.to_json().unwrap();
        let mut read: Checkpoint = Checkpoint::parse(&bytes).map_err(|_| "unreadable").unwrap();
        // The wall clock's start is this process's, not kept.
        read.statistics.started = written.statistics.started;
        // Debug prints every f64 as its shortest round-trip text, and every field of every type in it: equal
        // texts are equal bits, and a field added later that the checkpoint does not carry shows here.
        assert_eq!(format!("{read:?}"), format!("{written:?}"));
        assert_eq!(read.to_json().unwrap(), bytes);
        // A number no shorter decimal names: the last bit matters.
        let x: f64 = 0.1 + 0.2;
        assert_eq!(serde_json::from_str::<f64>(&serde_json::to_string(&x).unwrap()).unwrap().to_bits(), x.to_bits());

        let mut resumed = Simulation::from_checkpoint(c4(0.05), read).unwrap();
        assert_eq!(format!("{:?}", resumed.capsule_diagnostics()), format!("{:?}", sim.capsule_diagnostics()));
        for _ in 0..3 {
            let (a, b) = (sim.step().unwrap(), resumed.step().unwrap());
            assert_eq!((a.step, a.time_s.to_bits()), (b.step, b.time_s.to_bits()));
            assert_eq!(a.pressure_drop_pa.to_bits(), b.pressure_drop_pa.to_bits());
            assert_eq!(format!("{:?}", a.capsules), format!("{:?}", b.capsules));
        }
        assert_eq!(sim.solution(), resumed.solution());
        assert_eq!(format!("{:?}", sim.capsules()), format!("{:?}", resumed.capsules()));
    }

    #[test]
    fn a_checkpoint_of_another_scene_version_or_size_is_refused_with_the_reason() {
        let sim = Simulation::new(c4(0.05));
        let checkpoint = sim.checkpoint();
        let mut other = c4(0.05);
        other.capsules[0].membrane.modulus_n_per_m = 0.02;
        let e = Simulation::from_checkpoint(other, checkpoint.clone()).err().unwrap().to_string();
        assert_eq!(e, "the scene differs from the checkpoint's at capsules[0].membrane.modulus_n_per_m: 0.02 against 0.01 in the checkpoint");
        // Its end time may move on, not back before the checkpoint.
        assert!(Simulation::from_checkpoint(c4(2.0), checkpoint.clone()).is_ok());
        let mut later = checkpoint.clone();
        later.time_s = 0.1;
        let e = Simulation::from_checkpoint(c4(0.05), later).err().unwrap().to_string();
        assert_eq!(e, "the end time 0.05 s is before the checkpoint's time 0.1 s");
        let mut bad = checkpoint.clone();
        bad.capsule_pressures_pa.push(0.0);
        let e = Simulation::from_checkpoint(c4(0.05), bad).err().unwrap().to_string();
        assert_eq!(
            e,
            "the checkpoint does not fit the scene's problem: it has 2 capsule pressures, the scene 1 capsules"
        );

        let mut v: Value = serde_json::from_slice(&checkpoint.to_json().unwrap()).unwrap();
        v["version"] = 2.into();
        let parse = |bytes: &[u8]| Checkpoint::parse::<Checkpoint>(bytes);
        assert!(matches!(parse(&serde_json::to_vec(&v).unwrap()), Err(ParseError::Version(2))));
        assert!(matches!(parse(b"{\"version\": 1}"), Err(ParseError::Format(_))));
        let dir = std::env::temp_dir().join(format!("capflow-checkpoint-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(CHECKPOINT_FILE);
        assert!(matches!(Checkpoint::read(&path), Err(CheckpointError::Missing(_))));
        std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
        let e = Checkpoint::read(&path).err().unwrap().to_string();
        assert!(e.ends_with("checkpoint.json is a checkpoint of format version 2; this capflow reads version 1 only (resume it with the capflow that wrote it)"), "{e}");
        let size = checkpoint.write(&path).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len() as usize, size);
        assert!(Checkpoint::read(&path).is_ok());
        assert_eq!(Checkpoint::read_head(&path).unwrap(), CheckpointHead { time_s: 0.0, steps: 0, peak: None });
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
