//! What each run folder is after a restart, read back by [`load`]. In order of precedence:
//!
//! 1. `run.json` says how it ended (stopped while queued, or while paused after a restart): that.
//! 2. `run.json` says it is paused: `paused` again. Resuming it ([`super::RunManager::resume`]) continues it
//!    from its checkpoint (written when it was paused), or, without one, runs it again from t = 0; its summary
//!    is rewritten to say which.
//! 3. The summary says `running`: the server stopped while it went (a kill, a crash). It is `interrupted`, as
//!    far as that summary says (the run folder rewrites it every [`SUMMARY_INTERVAL`], with the checkpoint),
//!    its log kept; the summary is rewritten to say `interrupted`, why, and from where a resume continues it,
//!    the rest of it kept.
//! 4. The summary says how it ended: that (an `interrupted` one read back again included, and one the
//!    server's shutdown interrupted).
//! 5. No summary: it never reached the solver, so it was waiting for a slot: `queued` again, and it runs.

use super::persist::{self, RunRecord, LAST_ID_FILE, SUMMARY_FILE};
use super::{archive, trash, Progress, RunState};
use capflow_solver::output::log::SUMMARY_INTERVAL;
use capflow_solver::run::{Checkpoint, CHECKPOINT_FILE};
use capflow_solver::scene::Scene;
use serde::Deserialize;
use std::io;
use std::path::{Path, PathBuf};

/// A run read back from its folder.
#[derive(Debug)]
pub struct StoredRun {
    /// Run number.
    pub number: u64,
    /// Its folder.
    pub dir: PathBuf,
    /// `run.json`.
    pub record: RunRecord,
    /// Its state now (see the module's documentation).
    pub state: RunState,
    /// How far it got.
    pub progress: Progress,
    /// Why it ended, or why it waits.
    pub reason: Option<String>,
    /// Its scene, if `scene.json` is readable.
    pub scene: Option<Scene>,
}

/// The part of the solver's `summary.json` read back: its outcome's status, reason and progress (the scene,
/// plan and sizes beside them are not needed). The status is the server's own spelling, a superset of the
/// solver's (`interrupted` and `paused` are written by [`load`]).
#[derive(Debug, Deserialize)]
struct SummaryHead {
    status: RunState,
    #[serde(default)]
    reason: String,
    #[serde(default)]
    time_s: f64,
    #[serde(default)]
    steps: u64,
    #[serde(default)]
    peak_pressure_drop_pa: f64,
    #[serde(default)]
    peak_time_s: f64,
}

/// Reads every run folder under `data_dir` (created if missing), oldest first, and the last id handed out,
/// after finishing the deletes and removing the temporary zips a crash left ([`trash::sweep`]). Folders that
/// are not run folders are left alone; unreadable ones are skipped with a warning.
///
/// # Errors
/// When `data_dir` cannot be created or listed.
pub fn load(data_dir: &Path) -> io::Result<(Vec<StoredRun>, u64)> {
    std::fs::create_dir_all(data_dir)?;
    trash::sweep(data_dir, |name| persist::parse_id(name).is_some(), archive::TEMP_PREFIX)?;
    let mut last_id = std::fs::read_to_string(data_dir.join(LAST_ID_FILE))
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
        .unwrap_or(0);
    let mut runs = Vec::new();
    for entry in std::fs::read_dir(data_dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let Some(number) = name.to_str().and_then(persist::parse_id) else { continue };
        let dir = entry.path();
        last_id = last_id.max(number);
        match load_one(number, &dir) {
            Ok(run) => runs.push(run),
            Err(e) => tracing::warn!("skipping the run folder {}: {e}", dir.display()),
        }
    }
    runs.sort_by_key(|r| r.number);
    Ok((runs, last_id))
}

fn load_one(number: u64, dir: &Path) -> io::Result<StoredRun> {
    let record = persist::read_record(dir)?;
    let scene = std::fs::read_to_string(dir.join("scene.json")).ok().and_then(|s| Scene::from_json_str(&s).ok());
    let summary: Option<SummaryHead> =
        std::fs::read(dir.join(SUMMARY_FILE)).ok().and_then(|b| serde_json::from_slice(&b).ok());
    let progress = summary.as_ref().map_or_else(Progress::default, |s| Progress {
        time_s: s.time_s,
        steps: s.steps,
        peak_pressure_drop_pa: s.peak_pressure_drop_pa,
        peak_time_s: s.peak_time_s,
    });
    let rewrite = |state: RunState, reason: &str| {
        if let Err(e) = persist::rewrite_summary(dir, state, reason) {
            tracing::warn!("cannot rewrite the summary of {}: {e}", dir.display());
        }
    };
    // What a resume does, for the reason of a run that can be resumed.
    let resume = || match Checkpoint::read_head(&dir.join(CHECKPOINT_FILE)) {
        Ok(at) => format!("resuming continues it from its checkpoint at t = {:.6} s", at.time_s),
        Err(e) => {
            if dir.join(CHECKPOINT_FILE).exists() {
                tracing::warn!("the checkpoint of {} cannot be read: {e}", dir.display());
            }
            "it has no checkpoint, so resuming runs it again from t = 0".to_string()
        }
    };
    let (state, reason, progress) = match (&record.ended, record.paused, &summary) {
        (Some(ended), _, _) => (ended.status, ended.reason.clone(), progress),
        // Where it waited, as the solver thread recorded it (the summary may be up to 2 s older).
        (None, Some(at), _) => {
            let reason = format!(
                "paused when the server stopped, at t = {:.6} s after {} steps; {}",
                at.time_s,
                at.steps,
                resume()
            );
            if summary.as_ref().is_some_and(|s| s.status != RunState::Paused || s.reason != reason) {
                rewrite(RunState::Paused, &reason);
            }
            (RunState::Paused, reason, at)
        }
        (None, None, Some(s)) if s.status == RunState::Running => {
            let reason = format!(
                "the server stopped while this run was going; its summary, rewritten every {} s, last said t = \
                 {:.6} s after {} steps; its log so far is kept; {}",
                SUMMARY_INTERVAL.as_secs_f64(),
                s.time_s,
                s.steps,
                resume()
            );
            rewrite(RunState::Interrupted, &reason);
            (RunState::Interrupted, reason, progress)
        }
        (None, None, Some(s)) if s.status.is_final() => (s.status, s.reason.clone(), progress),
        // No summary (or one of a paused run resumed since, whose output is cleared before it runs again).
        (None, None, _) => (RunState::Queued, "queued again after a restart of the server".into(), Progress::default()),
    };
    Ok(StoredRun { number, dir: dir.to_path_buf(), record, state, progress, reason: Some(reason), scene })
}
