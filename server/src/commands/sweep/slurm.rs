//! `capflow sweep FILE --scheduler slurm`: the cases handed to Slurm as one job array, one task per case, each
//! task a `capflow run` into the same `DIR/<case>/` folder the local pool writes, so that `--report-only` builds
//! the same report from them. `--status` says where each case is, from its folder and from `squeue`/`sacct`;
//! `--resume` resubmits the failed and missing ones only.
//!
//! Files, under `DIR/slurm/`: `scenes/<k>.json` (case `k`'s scene, its overrides and `--end-time-s` applied),
//! `sweep.sbatch` (the script), `jobs.txt` (the job ids submitted, one per line), `logs/<k>.out` (each task's
//! output).

use super::file::{Case, Sweep};
use crate::cli::ClusterArgs;
use anyhow::Context;
use capflow_solver::plan::{Plan, TimeTreatment};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

/// The wall time of one step of C4 on its 7,698 unknowns (s), `capflow bench capsule`'s standard case.
const STEP_S_AT_C4: f64 = 0.032;
/// Unknowns of C4's mesh.
const C4_UNKNOWNS: f64 = 7698.0;
/// How a step's cost grows with the unknowns: paper-x2 (30,266 unknowns) costs 8.0 times the paper mesh's step.
const COST_EXPONENT: f64 = 1.52;
/// Peak memory of C4 on paper-x4 (119k unknowns) in MB, and how it grows with the unknowns.
const MEMORY_MB_AT_X4: f64 = 2300.0;
const X4_UNKNOWNS: f64 = 119_000.0;
const MEMORY_EXPONENT: f64 = 1.2;

/// The folder of the Slurm files of sweep folder `out`.
pub fn slurm_dir(out: &Path) -> PathBuf {
    out.join("slurm")
}

/// The unknowns of a case's flow problem: two velocity components per Q2 node, three pressures per element.
fn unknowns(case: &Case) -> f64 {
    let (nx, ny) = case.scene.numerics.mesh.elements();
    (2 * (2 * nx + 1) * (2 * ny + 1) + 3 * nx * ny) as f64
}

/// The case's expected wall time (s): its steps at the measured cost per step, scaled to its mesh.
pub fn expected_wall_s(case: &Case) -> f64 {
    let plan = Plan::from_scene(&case.scene);
    let steps = match (plan.time, plan.time_step) {
        (TimeTreatment::Steady, _) => 1.0,
        (_, capflow_solver::scene::TimeStepSpec::Fixed { dt_s }) => plan.end_time_s / dt_s,
        // An adaptive step takes about 2.3 ms in C4's throat (the README's measure).
        (_, _) => plan.end_time_s / 2.3e-3,
    };
    steps * STEP_S_AT_C4 * (unknowns(case) / C4_UNKNOWNS).powf(COST_EXPONENT)
}

/// The time limit asked for a task: three times the longest case's expected time and ten minutes more (a
/// shared node may be slower than this machine), in Slurm's minutes.
pub fn default_time_limit(cases: &[&Case]) -> String {
    let longest = cases.iter().map(|c| expected_wall_s(c)).fold(0.0, f64::max);
    format!("{}", ((3.0 * longest + 600.0) / 60.0).ceil() as u64)
}

/// The case's expected peak memory (MB), scaled from C4's on paper-x4.
pub fn expected_memory_mb(case: &Case) -> f64 {
    MEMORY_MB_AT_X4 * (unknowns(case) / X4_UNKNOWNS).powf(MEMORY_EXPONENT)
}

/// The memory asked for a task: twice the largest case's expected peak, at least 1 GB, in Slurm's megabytes.
pub fn default_memory(cases: &[&Case]) -> String {
    let largest = cases.iter().map(|c| expected_memory_mb(c)).fold(0.0, f64::max);
    format!("{}M", (2.0 * largest).max(1000.0).ceil() as u64)
}

/// A value that goes into the script: letters, digits and `allowed` only, so that nothing in it is shell.
fn checked<'a>(option: &str, value: &'a str, allowed: &str, what: &str) -> Result<&'a str, String> {
    if !value.is_empty() && value.chars().all(|c| c.is_ascii_alphanumeric() || allowed.contains(c)) {
        Ok(value)
    } else {
        Err(format!("{option} {value:?}: {what}"))
    }
}

/// A string in single quotes for bash.
fn quoted(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The job-array script for the cases `indices` of `sweep`, run by the `capflow` binary at `exe`.
///
/// # Errors
/// An option whose value is not what Slurm takes (named, with what it takes).
pub fn script(sweep: &Sweep, out: &Path, indices: &[usize], args: &ClusterArgs, exe: &Path) -> Result<String, String> {
    let chosen: Vec<&Case> = indices.iter().map(|&k| &sweep.cases[k]).collect();
    let time = match &args.time_limit {
        Some(t) => {
            checked("--time-limit", t, ":-", "Slurm's time format: minutes, MM:SS, HH:MM:SS or D-HH:MM:SS")?.to_string()
        }
        None => default_time_limit(&chosen),
    };
    let memory = match &args.memory {
        Some(m) => {
            checked("--memory", m, "", "Slurm's memory format: a number with K, M, G or T, e.g. 4G")?.to_string()
        }
        None => default_memory(&chosen),
    };
    let dir = slurm_dir(out);
    let array: Vec<String> = indices.iter().map(ToString::to_string).collect();
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# capflow sweep {}: {} case(s), one array task each (written by capflow).",
        sweep.name,
        indices.len()
    );
    let _ = writeln!(s, "#SBATCH --job-name={}", quoted(&format!("capflow-{}", sweep.name)));
    let _ = writeln!(s, "#SBATCH --array={}", array.join(","));
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    // The solver runs on one core, as the local pool's cases do.
    let _ = writeln!(s, "#SBATCH --cpus-per-task=1");
    let _ = writeln!(s, "#SBATCH --time={time}");
    let _ = writeln!(s, "#SBATCH --mem={memory}");
    if let Some(p) = &args.partition {
        let _ = writeln!(s, "#SBATCH --partition={}", checked("--partition", p, "_.-,", "a partition's name")?);
    }
    let _ = writeln!(s, "#SBATCH --output={}", dir.join("logs").join("%a.out").display());
    // One array asks the same of every task: the most any case needs; each case's own estimate is here.
    for &k in indices {
        let c = &sweep.cases[k];
        let _ = writeln!(
            s,
            "# case {k} {}: {:.0} unknowns, expected {:.0} s and {:.0} MB",
            c.name.replace('\n', " "),
            unknowns(c),
            expected_wall_s(c),
            expected_memory_mb(c)
        );
    }
    s.push_str("set -euo pipefail\n");
    s.push_str("case \"$SLURM_ARRAY_TASK_ID\" in\n");
    for &k in indices {
        let case = &sweep.cases[k];
        let scene = dir.join("scenes").join(format!("{k}.json"));
        let _ = writeln!(
            s,
            "  {k}) exec {} run {} --out {} --quiet ;;",
            quoted(&exe.display().to_string()),
            quoted(&scene.display().to_string()),
            quoted(&out.join(&case.name).display().to_string())
        );
    }
    s.push_str("  *) echo \"capflow: no case for array task $SLURM_ARRAY_TASK_ID\" >&2; exit 2 ;;\nesac\n");
    Ok(s)
}

/// Writes the scenes and the script of cases `indices`; submits it when `submit`, printing the job id.
pub fn hand_over(
    sweep: &Sweep,
    out: &Path,
    indices: &[usize],
    args: &ClusterArgs,
    submit: bool,
) -> anyhow::Result<ExitCode> {
    let dir = slurm_dir(out);
    for sub in ["scenes", "logs"] {
        std::fs::create_dir_all(dir.join(sub)).with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
    }
    // The tasks run on other nodes, from anywhere: every path in the script is absolute.
    let out = std::path::absolute(out).with_context(|| format!("cannot resolve {}", out.display()))?;
    let dir = slurm_dir(&out);
    for &k in indices {
        let p = dir.join("scenes").join(format!("{k}.json"));
        std::fs::write(&p, sweep.cases[k].scene.to_json_pretty())
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    let exe = std::env::current_exe().context("cannot find the capflow binary for the script")?;
    let text = match script(sweep, &out, indices, args, &exe) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let path = dir.join("sweep.sbatch");
    std::fs::write(&path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    let names: Vec<&str> = indices.iter().map(|&k| sweep.cases[k].name.as_str()).collect();
    outln!("wrote {} ({} case(s): {})", path.display(), indices.len(), names.join(", "));
    if !submit {
        outln!("submit it with: sbatch {}   (or add --submit); then: capflow sweep ... --status", path.display());
        return Ok(ExitCode::SUCCESS);
    }
    let output = match Command::new("sbatch").arg("--parsable").arg(&path).output() {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!(
                "error: sbatch is not installed (not on PATH): install Slurm's client tools (Debian: slurm-client) on \
                 a machine of the cluster, or run the sweep here without --scheduler slurm"
            );
            return Ok(ExitCode::from(1));
        }
        Err(e) => anyhow::bail!("cannot run sbatch: {e}"),
    };
    if !output.status.success() {
        eprintln!(
            "error: sbatch refused {} ({}):\n{}",
            path.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
        return Ok(ExitCode::from(1));
    }
    // `--parsable` prints `jobid` or `jobid;cluster`.
    let id = String::from_utf8_lossy(&output.stdout).trim().split(';').next().unwrap_or_default().to_string();
    anyhow::ensure!(
        !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()),
        "sbatch printed no job id: {:?}",
        String::from_utf8_lossy(&output.stdout)
    );
    let jobs = dir.join("jobs.txt");
    let mut known = std::fs::read_to_string(&jobs).unwrap_or_default();
    let _ = writeln!(known, "{id}");
    std::fs::write(&jobs, known).with_context(|| format!("cannot write {}", jobs.display()))?;
    outln!("submitted job {id}");
    Ok(ExitCode::SUCCESS)
}

/// Where a case is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CaseState {
    /// `pending`, `running`, `completed`, `failed` or `missing`.
    pub state: &'static str,
    /// What says so.
    pub detail: String,
}

/// The array tasks Slurm knows of the jobs in `jobs.txt`: (task, state) from `squeue` (queued and running) and
/// `sacct` (ended, where accounting is kept); empty where neither is installed.
///
/// `None` when there is nothing to ask (no job submitted from this folder) or `squeue` cannot be run.
fn slurm_tasks(out: &Path) -> Option<Vec<(usize, String)>> {
    let ids: Vec<String> = std::fs::read_to_string(slurm_dir(out).join("jobs.txt"))
        .unwrap_or_default()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect();
    if ids.is_empty() {
        return None;
    }
    let mut tasks = Vec::new();
    // Later jobs (resubmissions) come last and win.
    for id in &ids {
        // squeue: `%i` is `jobid_task` for array tasks (`jobid_[0-2]` for pending ones not yet split).
        let o = Command::new("squeue").args(["-h", "-r", "-j", id, "-o", "%i %T"]).output().ok()?;
        {
            for line in String::from_utf8_lossy(&o.stdout).lines() {
                if let Some((job, state)) = line.split_once(' ') {
                    if let Some(task) = job.split_once('_').and_then(|(_, t)| t.parse().ok()) {
                        tasks.push((task, state.trim().to_string()));
                    }
                }
            }
        }
        if let Ok(o) = Command::new("sacct").args(["-n", "-P", "-X", "-j", id, "-o", "JobID,State"]).output() {
            for line in String::from_utf8_lossy(&o.stdout).lines() {
                if let Some((job, state)) = line.split_once('|') {
                    if let Some(task) = job.split_once('_').and_then(|(_, t)| t.parse().ok()) {
                        tasks.push((task, state.trim().to_string()));
                    }
                }
            }
        }
    }
    Some(tasks)
}

/// Each case's state, from its run folder's summary and from Slurm.
pub fn states(sweep: &Sweep, out: &Path) -> Vec<CaseState> {
    let known = slurm_tasks(out);
    let asked = known.is_some();
    let tasks = known.unwrap_or_default();
    let slurm = |k: usize| tasks.iter().rev().find(|(t, _)| *t == k).map(|(_, s)| s.clone());
    let active = |s: &str| {
        matches!(s, "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING" | "REQUEUED" | "RESIZING" | "SUSPENDED")
    };
    sweep
        .cases
        .iter()
        .enumerate()
        .map(|(k, case)| {
            let summary: Option<serde_json::Value> = std::fs::read_to_string(out.join(&case.name).join("summary.json"))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok());
            let status = summary.as_ref().and_then(|s| s["status"].as_str().map(String::from));
            let reason = summary.as_ref().and_then(|s| s["reason"].as_str().map(String::from)).unwrap_or_default();
            let task = slurm(k);
            match (status.as_deref(), task.as_deref()) {
                (Some("completed"), _) => CaseState { state: "completed", detail: reason },
                (Some("failed" | "stopped"), _) => CaseState { state: "failed", detail: reason },
                (Some("running"), Some(t)) if active(t) => {
                    CaseState { state: "running", detail: format!("Slurm: {t}") }
                }
                (Some("running"), Some(t)) => {
                    CaseState { state: "failed", detail: format!("Slurm: {t}; the run's summary stopped at running") }
                }
                // Slurm was asked and runs no task of it: killed, cancelled or timed out before its summary said so.
                (Some("running"), None) if asked => CaseState {
                    state: "failed",
                    detail: "its summary stopped at running and Slurm no longer runs it".into(),
                },
                (Some("running"), None) => CaseState { state: "running", detail: "its summary says running".into() },
                (_, Some(t)) if t == "PENDING" || t == "CONFIGURING" || t == "REQUEUED" => {
                    CaseState { state: "pending", detail: format!("Slurm: {t}") }
                }
                (_, Some(t)) if active(t) => CaseState { state: "running", detail: format!("Slurm: {t}") },
                (_, Some(t)) => CaseState { state: "failed", detail: format!("Slurm: {t}, no summary") },
                (_, None) => CaseState { state: "missing", detail: "no run folder summary and no Slurm task".into() },
            }
        })
        .collect()
}

/// Prints each case's state; exit code 0 when all completed, 3 otherwise.
pub fn print_status(sweep: &Sweep, out: &Path) -> ExitCode {
    let states = states(sweep, out);
    outln!("| case | state | detail |");
    outln!("|---|---|---|");
    for (case, s) in sweep.cases.iter().zip(&states) {
        outln!("| {} | {} | {} |", case.name, s.state, s.detail.replace('|', "/"));
    }
    let count = |name: &str| states.iter().filter(|s| s.state == name).count();
    outln!(
        "\n{} completed, {} running, {} pending, {} failed, {} missing",
        count("completed"),
        count("running"),
        count("pending"),
        count("failed"),
        count("missing")
    );
    if count("completed") == states.len() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    }
}

/// The cases to resubmit: failed and missing.
pub fn to_resume(sweep: &Sweep, out: &Path) -> Vec<usize> {
    states(sweep, out)
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.state, "failed" | "missing"))
        .map(|(k, _)| k)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_in_the_script_cannot_be_shell() {
        assert_eq!(quoted("it's"), r"'it'\''s'");
        assert!(checked("--partition", "gpu-a100", "_.-,", "").is_ok());
        for bad in ["a;b", "$(rm)", "a b", "", "x\ny"] {
            assert!(checked("--partition", bad, "_.-,", "a name").is_err(), "{bad:?}");
        }
        assert!(checked("--time-limit", "1-02:00:00", ":-", "").is_ok());
        assert!(checked("--memory", "4G", "", "").is_ok() && checked("--memory", "4 G", "", "").is_err());
    }
}
