//! The run manager: every simulation on its own OS thread (never on the async runtime's workers), under pause,
//! resume and stop, at most `max_active` at once with the others queued in order, each in its own folder.
//!
//! Entry points: [`RunManager::open`] reads the data directory back, [`RunManager::submit`] queues a run and
//! starts it when a slot is free, [`RunManager::pause`], [`RunManager::resume`], [`RunManager::stop`],
//! [`RunManager::delete`]. Each [`Run`] publishes its frames through a latest-value channel
//! ([`tokio::sync::watch`]): the solver thread replaces the value and never waits for a reader, so a slow
//! client, or none, cannot slow it down; a client that connects late reads the current frame at once.
//!
//! Pausing is done on the solver thread itself: after an accepted step, the frame publisher (an observer of the
//! simulation) writes the run's checkpoint and blocks on a condition variable while the run is paused, so the
//! solver's state stays exactly as it was and resuming is a notification. `run.json` records the pause, so a
//! restart finds the run paused. A stop is a flag the solver reads between two steps and between two
//! iterations of its solves. A run cut off by a stop of the server (a kill, a crash, a shutdown) is
//! `interrupted`; resumed, it continues from the checkpoint its run folder keeps
//! (`capflow_solver::run::checkpoint`), as does a paused one read back after a restart; one without a
//! checkpoint runs again from t = 0 ([`restore`]).
//!
//! On disk ([`persist`]): deletes are marked before anything is removed ([`trash`]), zips are streamed from a
//! temporary file ([`archive`]), and new runs are refused while the data folder is over its limit ([`disk`]).
//!
//! ```no_run
//! use capflow_server::runs::{request, RunManager};
//! let manager = RunManager::open("runs".as_ref(), 2).unwrap();
//! let run = manager.submit(request::parse_submission(r#"{"modulus_n_per_m": 0.02}"#).unwrap()).unwrap();
//! println!("{} is {:?}", run.id, run.status);
//! ```

pub mod archive;
pub mod disk;
pub mod history;
pub mod limits;
pub mod persist;
mod publisher;
pub mod request;
pub mod restore;
pub mod trash;

use bytes::Bytes;
use capflow_solver::output::RunFolder;
use capflow_solver::run::{Checkpoint, CheckpointError, RunOutcome, RunStatus, Simulation, CHECKPOINT_FILE};
use capflow_solver::scene::Scene;
use history::FrameHistory;
use persist::{Ended, RunRecord};
use request::Submission;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock, PoisonError};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Where a run is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    /// Waiting for a free slot.
    Queued,
    /// On its thread.
    Running,
    /// On its thread, waiting to be resumed.
    Paused,
    /// Asked to stop, on its thread until the solver's next check: between two iterations, so at once unless
    /// a factorisation is running (the reference solve's LU of a paper-x4 mesh takes about 8 s, and the
    /// sparse LU cannot be interrupted).
    Stopping,
    /// Reached its end time.
    Completed,
    /// Stopped on request.
    Stopped,
    /// The solver failed; the reason says why.
    Failed,
    /// Cut off by a stop of the server (a kill, a crash, a shutdown); its log so far is kept, and it can be
    /// resumed, from its checkpoint when it has one.
    Interrupted,
}

impl RunState {
    /// True once the run can no longer change.
    pub fn is_final(self) -> bool {
        !matches!(self, RunState::Queued | RunState::Running | RunState::Paused | RunState::Stopping)
    }

    /// The name used in the API (`queued`, `running`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            RunState::Queued => "queued",
            RunState::Running => "running",
            RunState::Paused => "paused",
            RunState::Stopping => "stopping",
            RunState::Completed => "completed",
            RunState::Stopped => "stopped",
            RunState::Failed => "failed",
            RunState::Interrupted => "interrupted",
        }
    }
}

/// How far a run has got.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Simulated time reached (s).
    pub time_s: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Largest pressure drop so far (Pa), 0 before the first step.
    pub peak_pressure_drop_pa: f64,
    /// When it was reached (s).
    pub peak_time_s: f64,
}

/// A run as the API shows it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunInfo {
    /// Its id, e.g. `r-000007`.
    pub id: String,
    /// Its name.
    pub name: String,
    /// Where it is.
    pub status: RunState,
    /// Place in the queue (1 = next), `None` unless queued.
    pub queue_position: Option<usize>,
    /// Creation time (seconds since 1970).
    pub created_unix_s: f64,
    /// Simulated time reached (s).
    pub time_s: f64,
    /// Simulated time asked for (s).
    pub end_time_s: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Largest pressure drop so far (Pa).
    pub peak_pressure_drop_pa: f64,
    /// When it was reached (s).
    pub peak_time_s: f64,
    /// Why it ended (or why it waits); while it runs, `None`, or from where it was resumed.
    pub reason: Option<String>,
    /// What a running run does before its first step ([`SETTING_UP`], [`FIRST_STEP`]); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<String>,
    /// Membrane modulus E of the first capsule (N/m).
    pub modulus_n_per_m: Option<f64>,
    /// Diameter of the first capsule (mm).
    pub diameter_mm: Option<f64>,
    /// Inflow ramp.
    pub ramp: String,
    /// Mesh resolution.
    pub resolution: String,
    /// The resolution preset whose mesh and step the run has, if any (`standard` for case C4).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
}

/// What a stream watches to send status messages: the state, the place in the queue and the set-up phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StatusKey {
    /// The state.
    pub state: RunState,
    /// The place in the queue.
    pub queue_position: Option<usize>,
    /// What a running run does before its first step ([`SETTING_UP`], [`FIRST_STEP`]).
    pub phase: Option<&'static str>,
}

/// The phase of a run between its start and the end of `Simulation::new` (or of reading its checkpoint): the mesh,
/// the operators and their analysis, seconds on the finest meshes.
pub const SETTING_UP: &str = "setting up: the mesh, the operators and their factorisation";
/// The phase between the end of the set-up and the first accepted step: the steady no-capsule reference flow and
/// the first step's factorisation (23 s together on paper-x4, where the page had shown nothing but its t = 0
/// frame).
pub const FIRST_STEP: &str = "the first step: the steady no-capsule reference flow and the step's factorisation";

/// One encoded frame, shared by every client.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Frame number in the run.
    pub seq: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// The binary message (see [`crate::stream`]).
    pub bytes: Bytes,
}

/// Why an operation on the runs was refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum RunsError {
    /// No run has this id.
    #[error("no run with the id {0}")]
    NotFound(String),
    /// The run's state does not allow the operation.
    #[error("cannot {action} run {id}: it is {}", state.as_str())]
    Conflict {
        /// The run.
        id: String,
        /// Its state.
        state: RunState,
        /// What was asked (`pause`, `resume`, `stop`).
        action: &'static str,
    },
    /// Too many runs are waiting already.
    #[error("{0} runs are waiting for a free slot already, the most this server queues; stop or delete one, or wait")]
    QueueFull(usize),
    /// The data folder holds too much already.
    #[error(transparent)]
    DataFull(#[from] disk::DataFull),
    /// The data directory could not be written.
    #[error("{what}: {source}")]
    Io {
        /// What was being written.
        what: String,
        /// The cause.
        source: std::io::Error,
    },
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic on another thread cannot leave these plain values half-updated; go on with them.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The state that changes as a run goes.
#[derive(Debug)]
struct Live {
    state: RunState,
    queue_position: Option<usize>,
    progress: Progress,
    reason: Option<String>,
    /// True while a solver thread runs it (paused included); a run read back paused after a restart has none.
    thread: bool,
    /// Queued to continue from its checkpoint, for this reason (kept as its reason while it runs).
    resuming: Option<String>,
    /// The set-up phase, while the run's thread has not made its first step.
    phase: Option<&'static str>,
}

impl Live {
    fn new(state: RunState, progress: Progress, reason: Option<String>) -> Self {
        Live { state, queue_position: None, progress, reason, thread: false, resuming: None, phase: None }
    }
}

/// Pause and stop requests, read by the solver thread.
#[derive(Debug, Default)]
struct Control {
    /// Set to end the run: read by `Simulation::run` between two steps, and shared with the solver
    /// (`Simulation::cancel_with`) so that its solves stop between two iterations, in the set-up and in a long
    /// step alike; what is left is one factorisation (0.3 s on paper-x2, up to 8.4 s for the LU on paper-x4,
    /// see docs/fluid.md).
    stop: Arc<AtomicBool>,
    /// True while the run should wait.
    paused: Mutex<bool>,
    /// Notified on resume and stop.
    wake: Condvar,
}

/// One run: its record, folder, live state, controls and channels.
#[derive(Debug)]
pub struct Run {
    number: u64,
    /// Its id.
    pub id: String,
    dir: PathBuf,
    record: Mutex<RunRecord>,
    scene: Option<Scene>,
    live: Mutex<Live>,
    control: Control,
    frames: watch::Sender<Option<Frame>>,
    status: watch::Sender<StatusKey>,
    mesh: OnceLock<Option<Bytes>>,
    deleted: AtomicBool,
    /// The frames kept on disk, opened by the run's thread (or on the first request for them).
    history: Mutex<Option<FrameHistory>>,
}

impl Run {
    fn new(number: u64, dir: PathBuf, record: RunRecord, scene: Option<Scene>, live: Live) -> Self {
        let key = StatusKey { state: live.state, queue_position: live.queue_position, phase: None };
        Run {
            number,
            id: record.id.clone(),
            dir,
            record: Mutex::new(record),
            scene,
            live: Mutex::new(live),
            control: Control::default(),
            frames: watch::Sender::new(None),
            status: watch::Sender::new(key),
            mesh: OnceLock::new(),
            deleted: AtomicBool::new(false),
            history: Mutex::new(None),
        }
    }

    /// The run's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// True once the run has been deleted: its folder is going or gone, and nothing of it is served.
    pub fn is_deleted(&self) -> bool {
        self.deleted.load(Ordering::Relaxed)
    }

    /// The run as the API shows it.
    pub fn info(&self) -> RunInfo {
        let live = lock(&self.live);
        let record = lock(&self.record);
        let p = &record.parameters;
        RunInfo {
            id: self.id.clone(),
            name: record.name.clone(),
            status: live.state,
            queue_position: live.queue_position,
            created_unix_s: record.created_unix_s,
            time_s: live.progress.time_s,
            end_time_s: p.end_time_s(),
            steps: live.progress.steps,
            peak_pressure_drop_pa: live.progress.peak_pressure_drop_pa,
            peak_time_s: live.progress.peak_time_s,
            reason: live.reason.clone(),
            phase: live.phase.map(str::to_string),
            modulus_n_per_m: p.form.modulus_n_per_m,
            diameter_mm: p.form.diameter_mm,
            ramp: p.ramp(),
            resolution: p.resolution(),
            preset: p.form.preset.map(|p| p.name().to_string()),
        }
    }

    /// The current state.
    pub fn state(&self) -> RunState {
        lock(&self.live).state
    }

    /// The latest frame, and every later one.
    pub fn frames(&self) -> watch::Receiver<Option<Frame>> {
        self.frames.subscribe()
    }

    /// Changes of state and of place in the queue.
    pub fn status(&self) -> watch::Receiver<StatusKey> {
        self.status.subscribe()
    }

    /// The stream's first message (the mesh, JSON), built once from the scene; `None` when the run's scene
    /// could not be read back.
    pub fn mesh_message(&self) -> Option<Bytes> {
        self.mesh
            .get_or_init(|| {
                let scene = self.scene.as_ref()?;
                let mesh = scene.numerics.mesh.build(&scene.channel.geometry());
                serde_json::to_vec(&crate::stream::MeshMessage::new(&self.id, &mesh)).ok().map(Bytes::from)
            })
            .clone()
    }

    /// Sets the state (and the reason), telling the streams.
    fn set_state(&self, live: &mut Live, state: RunState, reason: Option<String>) {
        live.state = state;
        live.reason = reason;
        if state != RunState::Queued {
            live.queue_position = None;
        }
        let key = StatusKey { state, queue_position: live.queue_position, phase: live.phase };
        self.status.send_if_modified(|k| std::mem::replace(k, key) != key);
    }

    fn set_queue_position(&self, position: usize) {
        let mut live = lock(&self.live);
        live.queue_position = Some(position);
        let key = StatusKey { state: live.state, queue_position: Some(position), phase: live.phase };
        self.status.send_if_modified(|k| std::mem::replace(k, key) != key);
    }

    /// Changes `run.json` as `change` says and writes it. A failure is logged, not returned: the run goes on
    /// as asked, and only what a restart would find differs.
    fn update_record(&self, change: impl FnOnce(&mut RunRecord)) {
        let mut record = lock(&self.record);
        change(&mut record);
        if self.is_deleted() {
            return;
        }
        if let Err(e) = persist::write_record(&self.dir, &record) {
            tracing::warn!("cannot write run.json of {}: {e}", self.id);
        }
    }

    /// Called by the publisher after every accepted step.
    fn record_progress(&self, progress: Progress) {
        lock(&self.live).progress = progress;
        self.set_phase(None);
    }

    /// Sets the set-up phase, telling the streams when it changes.
    fn set_phase(&self, phase: Option<&'static str>) {
        let mut live = lock(&self.live);
        if live.phase == phase {
            return;
        }
        live.phase = phase;
        let key = StatusKey { state: live.state, queue_position: live.queue_position, phase };
        self.status.send_if_modified(|k| std::mem::replace(k, key) != key);
    }

    /// Publishes a frame; never waits for a reader.
    fn publish(&self, frame: Frame) {
        self.frames.send_replace(Some(frame));
    }

    /// Opens the run's frame history for a simulation at `sim_time_s` of a run to `end_time_s` keeping a frame
    /// every `interval_s`: the frames after `sim_time_s` (a run resumed from an older checkpoint) are dropped.
    fn open_history(&self, interval_s: f64, sim_time_s: f64, end_time_s: f64) {
        let opened = FrameHistory::open(&self.dir, interval_s, end_time_s, history::FRAME_BUDGET_BYTES)
            .and_then(|mut h| h.truncate_after(sim_time_s).map(|()| h));
        match opened {
            Ok(h) => *lock(&self.history) = Some(h),
            Err(e) => tracing::warn!("cannot open the frame history of {}, no frames are kept: {e}", self.id),
        }
    }

    /// Whether the frame history wants a frame at `time_s` (`last` for the run's final frame).
    fn history_wants(&self, time_s: f64, last: bool) -> bool {
        !self.is_deleted() && lock(&self.history).as_ref().is_some_and(|h| h.wants(time_s, last))
    }

    /// Keeps `frame` in the history; a failure to write is logged and ends the history (the run goes on).
    fn keep(&self, frame: &Frame) {
        let mut history = lock(&self.history);
        if let Some(h) = history.as_mut() {
            if let Err(e) = h.append(frame) {
                tracing::warn!("cannot write a frame of {} to its history, no more are kept: {e}", self.id);
                *history = None;
            }
        }
    }

    /// The frames kept on disk and the history's figures; read from the folder when no thread has opened it.
    ///
    /// # Errors
    /// When the history file cannot be read.
    pub fn history<T>(&self, read: impl FnOnce(&FrameHistory) -> T) -> std::io::Result<T> {
        let mut history = lock(&self.history);
        if history.is_none() {
            let (interval, end) = self
                .scene
                .as_ref()
                .map_or((f64::INFINITY, 0.0), |s| (s.output.frame_interval_s, s.numerics.end_time_s));
            *history = Some(FrameHistory::open(&self.dir, interval, end, history::FRAME_BUDGET_BYTES)?);
        }
        Ok(read(history.as_ref().expect("just opened")))
    }

    /// Blocks the solver thread while the run is paused (and not stopped), after recording in `run.json` where
    /// it waits (`at`, the step just accepted), for a restart to say.
    fn wait_while_paused(&self, at: Progress) {
        let mut paused = lock(&self.control.paused);
        if *paused && !self.control.stop.load(Ordering::Relaxed) {
            self.update_record(|r| r.paused = Some(at));
        }
        while *paused && !self.control.stop.load(Ordering::Relaxed) {
            paused = self.control.wake.wait(paused).unwrap_or_else(PoisonError::into_inner);
        }
    }

    fn is_pause_requested(&self) -> bool {
        *lock(&self.control.paused)
    }

    fn request_stop(&self) {
        self.control.stop.store(true, Ordering::Relaxed);
        *lock(&self.control.paused) = false;
        self.control.wake.notify_all();
    }

    /// Waits (asynchronously) until the run has ended or `timeout` has passed; returns its state then.
    pub async fn wait_until_final(&self, timeout: Duration) -> RunState {
        let mut rx = self.status.subscribe();
        let _ = tokio::time::timeout(timeout, rx.wait_for(|k| k.state.is_final())).await;
        self.state()
    }
}

/// The runs of one data directory.
#[derive(Clone, Debug)]
pub struct RunManager {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    data_dir: PathBuf,
    max_active: usize,
    /// The most runs waiting at once.
    max_queued: AtomicUsize,
    /// The most the data folder may hold before new runs are refused (GB); `None`: no limit.
    max_data_gb: Mutex<Option<f64>>,
    registry: Mutex<Registry>,
}

/// The most runs waiting at once, by default: each waits with its scene in memory and a folder on disk.
pub const MAX_QUEUED: usize = 64;

#[derive(Debug, Default)]
struct Registry {
    runs: BTreeMap<u64, Arc<Run>>,
    queue: VecDeque<u64>,
    active: usize,
    last_id: u64,
    shutting_down: bool,
}

fn unix_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

impl RunManager {
    /// The manager of `data_dir` (created if missing), with the runs found there, running at most `max_active`
    /// simulations at once (at least 1). Runs that were waiting when the server stopped are queued again, oldest
    /// first, and start at once when slots are free; see [`restore`] for what each folder becomes.
    ///
    /// # Errors
    /// When the data directory cannot be created or read.
    pub fn open(data_dir: &Path, max_active: usize) -> std::io::Result<Self> {
        let (stored, last_id) = restore::load(data_dir)?;
        let mut registry = Registry { last_id, ..Registry::default() };
        for s in stored {
            let mut live = Live::new(s.state, s.progress, s.reason);
            if s.scene.is_none() && matches!(s.state, RunState::Queued | RunState::Paused) {
                live = Live::new(RunState::Failed, s.progress, Some("its scene.json cannot be read".into()));
            }
            if live.state == RunState::Queued {
                registry.queue.push_back(s.number);
            }
            registry.runs.insert(s.number, Arc::new(Run::new(s.number, s.dir, s.record, s.scene, live)));
        }
        tracing::info!(
            "{} runs found in {}, {} of them queued again",
            registry.runs.len(),
            data_dir.display(),
            registry.queue.len()
        );
        let inner = Arc::new(Inner {
            data_dir: data_dir.to_path_buf(),
            max_active: max_active.max(1),
            max_queued: AtomicUsize::new(MAX_QUEUED),
            max_data_gb: Mutex::new(None),
            registry: Mutex::new(registry),
        });
        inner.start_queued(&mut lock(&inner.registry));
        Ok(RunManager { inner })
    }

    /// The same manager with at most `max_queued` runs waiting.
    pub fn with_max_queued(self, max_queued: usize) -> Self {
        self.inner.max_queued.store(max_queued, Ordering::Relaxed);
        self
    }

    /// The same manager refusing new runs while the data folder holds more than `gb` GB (10^9 bytes), the VTK
    /// output of the new run included ([`disk`]); without it there is no limit.
    pub fn with_max_data_gb(self, gb: f64) -> Self {
        *lock(&self.inner.max_data_gb) = Some(gb);
        self
    }

    /// The largest number of simulations run at once.
    pub fn max_active(&self) -> usize {
        self.inner.max_active
    }

    /// The data directory.
    pub fn data_dir(&self) -> &Path {
        &self.inner.data_dir
    }

    /// Creates the run's folder and queues it; it starts at once when a slot is free.
    ///
    /// # Errors
    /// [`RunsError::QueueFull`] when no slot is free and the queue is full; [`RunsError::DataFull`] when the
    /// data folder holds too much; [`RunsError::Io`] when the folder cannot be written.
    pub fn submit(&self, submission: Submission) -> Result<RunInfo, RunsError> {
        let Submission { scene, name, parameters } = submission;
        let max_data_gb = *lock(&self.inner.max_data_gb);
        if let Some(gb) = max_data_gb {
            let used = disk::usage(&self.inner.data_dir)
                .map_err(|source| RunsError::Io { what: "cannot measure the data folder".into(), source })?;
            disk::check(used, limits::vtk_bytes(&scene), limits::kept_frame_bytes(&scene), gb)?;
        }
        let mut reg = lock(&self.inner.registry);
        if reg.active >= self.inner.max_active && reg.queue.len() >= self.inner.max_queued.load(Ordering::Relaxed) {
            return Err(RunsError::QueueFull(reg.queue.len()));
        }
        let number = reg.last_id + 1;
        let id = persist::id_string(number);
        let dir = self.inner.data_dir.join(&id);
        let io = |what: &str| {
            let what = format!("{what} for run {id}");
            move |source| RunsError::Io { what, source }
        };
        persist::write_last_id(&self.inner.data_dir, number).map_err(io("cannot record the last id"))?;
        reg.last_id = number;
        std::fs::create_dir_all(&dir).map_err(io("cannot create the run folder"))?;
        let record =
            RunRecord { id: id.clone(), name, created_unix_s: unix_now(), parameters, ended: None, paused: None };
        persist::write_record(&dir, &record).map_err(io("cannot write run.json"))?;
        std::fs::write(dir.join("scene.json"), scene.to_json_pretty()).map_err(io("cannot write scene.json"))?;
        let live = Live::new(RunState::Queued, Progress::default(), None);
        let run = Arc::new(Run::new(number, dir, record, Some(scene), live));
        reg.runs.insert(number, run.clone());
        reg.queue.push_back(number);
        self.inner.start_queued(&mut reg);
        Ok(run.info())
    }

    /// The run with this id.
    ///
    /// # Errors
    /// [`RunsError::NotFound`] for an id that is not one, or names no run.
    pub fn get(&self, id: &str) -> Result<Arc<Run>, RunsError> {
        persist::parse_id(id)
            .and_then(|n| lock(&self.inner.registry).runs.get(&n).cloned())
            .ok_or_else(|| RunsError::NotFound(id.to_string()))
    }

    /// Every run, newest first.
    pub fn list(&self) -> Vec<RunInfo> {
        let runs: Vec<Arc<Run>> = lock(&self.inner.registry).runs.values().rev().cloned().collect();
        runs.iter().map(|r| r.info()).collect()
    }

    /// Pauses a running run after its current step.
    ///
    /// # Errors
    /// [`RunsError::Conflict`] unless it is running.
    pub fn pause(&self, id: &str) -> Result<RunInfo, RunsError> {
        let run = self.get(id)?;
        {
            let mut live = lock(&run.live);
            if live.state != RunState::Running {
                return Err(RunsError::Conflict { id: run.id.clone(), state: live.state, action: "pause" });
            }
            // Recorded under the lock the thread takes to record where it waits (`wait_while_paused`), which it
            // can do only after this, so this one never overwrites that.
            let mut paused = lock(&run.control.paused);
            *paused = true;
            run.update_record(|r| r.paused = Some(live.progress));
            drop(paused);
            run.set_state(&mut live, RunState::Paused, None);
        }
        Ok(run.info())
    }

    /// Resumes a paused run: on its thread, where it was. A run with no thread (read back paused after a
    /// restart, or interrupted by a stop of the server) is queued to continue from its checkpoint, or, without
    /// a readable one, to run again from t = 0 (its log and summary so far removed).
    ///
    /// # Errors
    /// [`RunsError::Conflict`] unless it is paused or interrupted (and its scene could be read back);
    /// [`RunsError::Io`] when the output of a run to be run again cannot be removed.
    pub fn resume(&self, id: &str) -> Result<RunInfo, RunsError> {
        let run = self.get(id)?;
        // Read before the locks are taken: a checkpoint of a fine mesh is tens of megabytes.
        let checkpoint = matches!(run.state(), RunState::Paused | RunState::Interrupted)
            .then(|| Checkpoint::read_head(&run.dir.join(CHECKPOINT_FILE)));
        let mut reg = lock(&self.inner.registry);
        let mut live = lock(&run.live);
        let resumable = match live.state {
            RunState::Paused => true,
            RunState::Interrupted => !live.thread && run.scene.is_some(),
            _ => false,
        };
        if !resumable {
            return Err(RunsError::Conflict { id: run.id.clone(), state: live.state, action: "resume" });
        }
        if live.thread {
            let mut paused = lock(&run.control.paused);
            *paused = false;
            run.update_record(|r| r.paused = None);
            drop(paused);
            run.control.wake.notify_all();
            run.set_state(&mut live, RunState::Running, None);
            drop((live, reg));
            return Ok(run.info());
        }
        let was_paused = live.state == RunState::Paused;
        match checkpoint {
            Some(Ok(at)) => {
                let reason = format!("resumed from the checkpoint at t = {:.6} s after {} steps", at.time_s, at.steps);
                let (peak_pressure_drop_pa, peak_time_s) = at.peak.unwrap_or((0.0, 0.0));
                live.progress = Progress { time_s: at.time_s, steps: at.steps, peak_pressure_drop_pa, peak_time_s };
                live.resuming = Some(reason.clone());
                run.update_record(|r| r.paused = None);
                if was_paused {
                    // A restart before it starts finds it interrupted, and resumable, rather than paused.
                    if let Err(e) = persist::rewrite_summary(&run.dir, RunState::Interrupted, &reason) {
                        tracing::warn!("cannot rewrite the summary of {}: {e}", run.id);
                    }
                }
                run.set_state(&mut live, RunState::Queued, Some(reason));
            }
            other => {
                persist::clear_output(&run.dir).map_err(|source| RunsError::Io {
                    what: format!("cannot clear the output of {}", run.id),
                    source,
                })?;
                run.update_record(|r| r.paused = None);
                live.progress = Progress::default();
                let why = match other {
                    Some(Err(e)) if !matches!(e, CheckpointError::Missing(_)) => {
                        format!("its checkpoint cannot be read ({e})")
                    }
                    _ => "it has no checkpoint".to_string(),
                };
                let when = if was_paused { " after a restart of the server" } else { "" };
                let reason = format!("resumed{when}: {why}, so it runs again from t = 0");
                run.set_state(&mut live, RunState::Queued, Some(reason));
            }
        }
        drop(live);
        reg.queue.push_back(run.number);
        self.inner.start_queued(&mut reg);
        drop(reg);
        Ok(run.info())
    }

    /// Stops a run: a queued one (or one read back paused after a restart) at once, one on its thread at the
    /// solver's next check, between two iterations (wait for it with [`Run::wait_until_final`]).
    ///
    /// # Errors
    /// [`RunsError::Conflict`] when it has already ended.
    pub fn stop(&self, id: &str) -> Result<Arc<Run>, RunsError> {
        let run = self.get(id)?;
        let mut reg = lock(&self.inner.registry);
        let state = run.state();
        match state {
            RunState::Queued => {
                reg.queue.retain(|&n| n != run.number);
                self.inner.renumber_queue(&reg);
                self.inner.end_unstarted(&run, RunState::Stopped, "stopped before it started".into());
            }
            RunState::Running | RunState::Paused if lock(&run.live).thread => {
                if state == RunState::Paused {
                    run.update_record(|r| r.paused = None);
                }
                run.request_stop();
                let mut live = lock(&run.live);
                // The thread may have ended the run already, between the request and here.
                if !live.state.is_final() {
                    run.set_state(&mut live, RunState::Stopping, None);
                }
            }
            RunState::Paused => {
                let at = lock(&run.live).progress;
                let reason = format!(
                    "stopped while paused after a restart of the server, at t = {:.6} s after {} steps",
                    at.time_s, at.steps
                );
                if let Err(e) = persist::rewrite_summary(&run.dir, RunState::Stopped, &reason) {
                    tracing::warn!("cannot rewrite the summary of {}: {e}", run.id);
                }
                self.inner.end_unstarted(&run, RunState::Stopped, reason);
            }
            _ => return Err(RunsError::Conflict { id: run.id.clone(), state, action: "stop" }),
        }
        Ok(run.clone())
    }

    /// Removes a run and its folder, stopping it first if it runs (its folder goes when its thread ends). The
    /// folder is marked as deleted on disk before anything else ([`trash`]), so a crash at any point cannot
    /// bring the run back: the next start removes a marked folder.
    ///
    /// # Errors
    /// [`RunsError::NotFound`]; [`RunsError::Io`] when the folder can be neither marked nor removed.
    pub fn delete(&self, id: &str) -> Result<(), RunsError> {
        let run = self.get(id)?;
        let io = |source| RunsError::Io { what: format!("cannot delete the folder of {}", run.id), source };
        let mut reg = lock(&self.inner.registry);
        if !reg.runs.contains_key(&run.number) {
            // Deleted by another request meanwhile.
            return Err(RunsError::NotFound(run.id.clone()));
        }
        trash::mark(&run.dir).map_err(io)?;
        run.deleted.store(true, Ordering::Relaxed);
        reg.runs.remove(&run.number);
        if reg.queue.contains(&run.number) {
            reg.queue.retain(|&n| n != run.number);
            self.inner.renumber_queue(&reg);
        }
        if lock(&run.live).thread {
            run.request_stop();
            return Ok(());
        }
        drop(reg);
        trash::remove(&run.dir).map_err(io)
    }

    /// Stops every run on a thread and waits up to `timeout` for their threads to end; queued runs stay queued
    /// on disk (those queued to resume from a checkpoint interrupted) and paused ones paused (`run.json`), and so
    /// they are after a restart ([`restore`]); the runs stopped are interrupted, their checkpoints written.
    pub fn shutdown(&self, timeout: Duration) {
        let active: Vec<Arc<Run>> = {
            let mut reg = lock(&self.inner.registry);
            reg.shutting_down = true;
            reg.queue.clear();
            reg.runs.values().filter(|r| lock(&r.live).thread).cloned().collect()
        };
        active.iter().for_each(|r| r.request_stop());
        let deadline = Instant::now() + timeout;
        while lock(&self.inner.registry).active > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Inner {
    /// Starts queued runs while slots are free, then tells the others their place.
    fn start_queued(self: &Arc<Self>, reg: &mut Registry) {
        while reg.active < self.max_active && !reg.shutting_down {
            let Some(number) = reg.queue.pop_front() else { break };
            let Some(run) = reg.runs.get(&number).cloned() else { continue };
            let Some(scene) = run.scene.clone() else { continue };
            reg.active += 1;
            let resuming = {
                let mut live = lock(&run.live);
                live.thread = true;
                let resuming = live.resuming.take();
                run.set_state(&mut live, RunState::Running, resuming.clone());
                resuming.is_some()
            };
            let inner = self.clone();
            let thread_run = run.clone();
            let spawned = std::thread::Builder::new()
                .name(format!("capflow {}", run.id))
                .stack_size(8 << 20)
                .spawn(move || inner.simulate(thread_run, scene, resuming));
            if let Err(e) = spawned {
                reg.active -= 1;
                let mut live = lock(&run.live);
                live.thread = false;
                run.set_state(&mut live, RunState::Failed, Some(format!("could not start its thread: {e}")));
            }
        }
        self.renumber_queue(reg);
    }

    fn renumber_queue(&self, reg: &Registry) {
        for (k, n) in reg.queue.iter().enumerate() {
            if let Some(run) = reg.runs.get(n) {
                run.set_queue_position(k + 1);
            }
        }
    }

    /// Records the end of a run that is on no thread (queued, or read back paused after a restart).
    fn end_unstarted(&self, run: &Run, state: RunState, reason: String) {
        run.update_record(|r| {
            r.ended = Some(Ended { status: state, reason: reason.clone() });
            r.paused = None;
        });
        let mut live = lock(&run.live);
        run.set_state(&mut live, state, Some(reason));
    }

    /// The body of a run's thread: the simulation (from t = 0, or from the run's checkpoint when `resuming`),
    /// watched by its run folder and its frame publisher, then the bookkeeping, whatever happened (a panic of
    /// the solver, or a checkpoint that does not fit the scene, is reported as a failure).
    fn simulate(self: Arc<Self>, run: Arc<Run>, scene: Scene, resuming: bool) {
        run.set_phase(Some(SETTING_UP));
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<RunOutcome, String> {
            let mut sim = if resuming {
                let path = run.dir.join(CHECKPOINT_FILE);
                Checkpoint::read(&path)
                    .and_then(|c| Simulation::from_checkpoint(scene, c))
                    .map_err(|e| format!("cannot resume from its checkpoint: {e}"))?
            } else {
                Simulation::new(scene)
            };
            sim.cancel_with(run.control.stop.clone());
            run.set_phase(Some(FIRST_STEP));
            run.open_history(sim.plan.frame_interval_s, sim.time(), sim.end_time());
            let mut folder = RunFolder::new(&run.dir, sim.plan.vtk, sim.plan.frame_interval_s);
            let mut publisher = publisher::Publisher::new(&run);
            Ok(sim.run(&mut [&mut folder, &mut publisher], Some(&*run.control.stop)))
        }));
        let (state, reason) = match result {
            Ok(Err(reason)) => {
                if let Err(e) = persist::rewrite_summary(&run.dir, RunState::Failed, &reason) {
                    tracing::warn!("cannot rewrite the summary of {}: {e}", run.id);
                }
                (RunState::Failed, reason)
            }
            Ok(Ok(outcome)) => {
                let state = match outcome.status {
                    RunStatus::Completed => RunState::Completed,
                    RunStatus::Stopped => RunState::Stopped,
                    RunStatus::Failed | RunStatus::Running => RunState::Failed,
                };
                (state, outcome.reason)
            }
            Err(panic) => {
                let what = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                (RunState::Failed, format!("the solver panicked: {what}"))
            }
        };
        let mut reg = lock(&self.registry);
        // The solver's summary says "stopped on request"; the request was the server's shutdown, which
        // interrupts the run: it can be resumed after the next start.
        let shut_down = state == RunState::Stopped && reg.shutting_down;
        let (state, reason) = if shut_down {
            let then =
                if run.dir.join(CHECKPOINT_FILE).exists() { "; resuming continues it from its checkpoint" } else { "" };
            let reason = format!("the server shut down: {reason}{then}");
            if !run.deleted.load(Ordering::Relaxed) {
                if let Err(e) = persist::rewrite_summary(&run.dir, RunState::Interrupted, &reason) {
                    tracing::warn!("cannot record the shutdown in the summary of {}: {e}", run.id);
                }
            }
            (RunState::Interrupted, reason)
        } else {
            (state, reason)
        };
        // A run paused when the shutdown stopped it stays paused for the next start; one that ended otherwise
        // (a pause asked for just after its last step) is no longer paused.
        let stays_paused = shut_down;
        if !stays_paused && lock(&run.record).paused.is_some() {
            run.update_record(|r| r.paused = None);
        }
        tracing::info!("{} {}: {reason}", run.id, state.as_str());
        {
            let mut live = lock(&run.live);
            live.thread = false;
            live.phase = None;
            run.set_state(&mut live, state, Some(reason));
        }
        reg.active -= 1;
        if run.deleted.load(Ordering::Relaxed) {
            if let Err(e) = trash::remove(&run.dir) {
                tracing::warn!("cannot remove the folder of the deleted run {}: {e}", run.id);
            }
        }
        self.start_queued(&mut reg);
    }
}
