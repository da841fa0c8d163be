//! The results of a sweep, read back from its run folders: `log.csv` (columns found by name) and
//! `summary.json`, so that a report can be rebuilt from folders written earlier (`--report-only`).
//!
//! Per case: the peak pressure drop and its time; the extra pressure over the no-capsule run of the same flow
//! in time, `max_t [dp(t) - dp_0(t)]` with `dp_0` interpolated linearly in time from the baseline's log (the
//! solver's summary has another, the largest `dp - dp_steady` after the ramp, against one steady no-capsule
//! solve: both are reported); the area change of capsule 1; the final dp against the baseline's at the same
//! time; and the cost (steps, mean step wall time, numeric factorisations, wall time).

use super::file::Sweep;
use capflow_solver::output::log::{CapsuleRow, LogTable};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

/// One case's time series and summary, as read from its run folder.
#[derive(Clone, Debug, Default)]
pub struct CaseData {
    /// The case's name.
    pub name: String,
    /// `completed`, `failed`, `stopped`, `running` (cut off), or `missing` (no folder or no log).
    pub status: String,
    /// Why it ended (the summary's reason, or what could not be read).
    pub reason: String,
    /// Log column `time_s` (s).
    pub time_s: Vec<f64>,
    /// Log column `pressure_drop_pa` (Pa).
    pub dp_pa: Vec<f64>,
    /// Log column `capsule1_area_change_pct` (%), when the run has a capsule.
    pub area_change_pct: Option<Vec<f64>>,
    /// Log column `capsule1_restored_area_pct` at the last row (%): the area the exact end-of-step area
    /// constraint made up over the run, the leak the plain constraint would have had.
    pub restored_area_pct: Option<f64>,
    /// The same column over time (%), when the run has a capsule.
    pub restored_area_series: Option<Vec<f64>>,
    /// The summary's numbers (`None` when it could not be read).
    pub summary: Option<Value>,
    /// Log column `wall_time_s` at the last row (s).
    pub last_wall_time_s: Option<f64>,
    /// The case's heap peak (bytes), from [`MEMORY_FILE`] when the sweep that ran it wrote one.
    pub peak_heap_bytes: Option<u64>,
}

/// The file beside a case's summary with the most heap its thread held at once: `{"peak_heap_bytes": N}`.
pub const MEMORY_FILE: &str = "memory.json";

/// Reads a case's run folder; a folder or file that is missing or unreadable gives status `missing` and the
/// reason, never an error, so one bad folder does not stop the report of the others.
pub fn read_case(dir: &Path, name: &str) -> CaseData {
    let mut data = CaseData { name: name.to_string(), status: "missing".into(), ..Default::default() };
    let summary = std::fs::read_to_string(dir.join("summary.json"))
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str::<Value>(&t).map_err(|e| e.to_string()));
    match summary {
        Ok(s) => {
            data.status = s["status"].as_str().unwrap_or("unknown").to_string();
            data.reason = s["reason"].as_str().unwrap_or_default().to_string();
            data.summary = Some(s);
        }
        Err(e) => data.reason = format!("no summary.json in {}: {e}", dir.display()),
    }
    data.peak_heap_bytes = std::fs::read_to_string(dir.join(MEMORY_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .and_then(|v| v["peak_heap_bytes"].as_u64());
    let path = dir.join("log.csv");
    match LogTable::read(&path) {
        Ok(log) => take_log(&log, &mut data),
        Err(e) => {
            data.status = "missing".into();
            data.reason = if e.kind() == std::io::ErrorKind::NotFound {
                format!("no log.csv in {}: {e}", dir.display())
            } else {
                format!("{}: {e}", path.display())
            };
        }
    }
    data
}

/// The series the report needs, from the log; capsule 1's numbers are NaN where it has left the channel.
fn take_log(log: &LogTable, data: &mut CaseData) {
    data.time_s = log.rows.iter().map(|r| r.time_s).collect();
    data.dp_pa = log.rows.iter().map(|r| r.pressure_drop_pa).collect();
    if log.capsules > 0 {
        let first = |value: fn(&CapsuleRow) -> f64| -> Vec<f64> {
            log.rows.iter().map(|r| r.capsules[0].as_ref().map_or(f64::NAN, value)).collect()
        };
        data.area_change_pct = Some(first(|c| c.area_change_pct));
        let restored = first(|c| c.restored_area_pct);
        // The last value in the channel is the final one.
        data.restored_area_pct = restored.iter().rev().copied().find(|v| v.is_finite());
        data.restored_area_series = Some(restored);
    }
    data.last_wall_time_s = log.rows.last().map(|r| r.wall_time_s);
}

/// A baseline curve `dp_0(t)`, linear between its samples; one sample (a steady run) is constant in time.
/// `None` outside its time range: no extrapolation.
pub fn interpolate(time_s: &[f64], values: &[f64], t: f64) -> Option<f64> {
    match time_s.len() {
        0 => None,
        1 => Some(values[0]),
        n => {
            // First sample later than t.
            let k = time_s.partition_point(|&s| s <= t);
            if k == 0 {
                return None;
            }
            let i = k - 1;
            if time_s[i] == t {
                return Some(values[i]);
            }
            if k == n {
                return None;
            }
            let w = (t - time_s[i]) / (time_s[k] - time_s[i]);
            Some(values[i] + w * (values[k] - values[i]))
        }
    }
}

/// One row of the results table. `None` where a number does not apply or could not be computed.
#[derive(Clone, Debug, Default)]
pub struct Row {
    pub case: String,
    pub baseline: Option<String>,
    pub status: String,
    pub reason: String,
    pub end_time_s: Option<f64>,
    pub peak_dp_pa: Option<f64>,
    pub peak_time_s: Option<f64>,
    pub extra_dp_pa: Option<f64>,
    pub extra_dp_time_s: Option<f64>,
    pub summary_extra_dp_pa: Option<f64>,
    pub summary_reference_dp_pa: Option<f64>,
    pub final_area_change_pct: Option<f64>,
    pub max_abs_area_change_pct: Option<f64>,
    pub restored_area_pct: Option<f64>,
    pub final_dp_vs_baseline_pct: Option<f64>,
    pub steps: Option<u64>,
    pub rejected_steps: Option<u64>,
    pub mean_step_wall_ms: Option<f64>,
    pub numeric_factorisations: Option<u64>,
    pub wall_time_s: Option<f64>,
    pub peak_heap_mib: Option<f64>,
}

/// Largest finite value and its index.
fn arg_max(values: impl Iterator<Item = f64>) -> Option<(usize, f64)> {
    values.enumerate().filter(|(_, v)| v.is_finite()).fold(None, |best, (i, v)| match best {
        Some((_, b)) if b >= v => best,
        _ => Some((i, v)),
    })
}

/// The table's rows, one per case in the sweep's order.
pub fn rows(sweep: &Sweep, data: &[CaseData]) -> Vec<Row> {
    sweep
        .cases
        .iter()
        .zip(data)
        .enumerate()
        .map(|(i, (case, d))| {
            let base = case.baseline.map(|j| &data[j]);
            let summary = d.summary.as_ref();
            let get = |k: &str| summary.and_then(|s| s[k].as_f64());
            let peak = arg_max(d.dp_pa.iter().copied());
            // dp(t) - dp_0(t) at the case's own times, where the baseline's log covers them.
            // A no-capsule case is its own baseline: its extra is 0 by the same computation, at no particular time.
            let own = case.baseline == Some(i);
            let extra = base.and_then(|b| {
                let diff = d
                    .time_s
                    .iter()
                    .zip(&d.dp_pa)
                    .map(|(&t, &dp)| interpolate(&b.time_s, &b.dp_pa, t).map_or(f64::NAN, |dp0| dp - dp0));
                arg_max(diff).map(|(i, v)| (v, d.time_s[i]))
            });
            let last = d.time_s.len().checked_sub(1);
            let final_vs = last.zip(base).and_then(|(i, b)| {
                interpolate(&b.time_s, &b.dp_pa, d.time_s[i]).map(|dp0| 100.0 * (d.dp_pa[i] / dp0 - 1.0))
            });
            let area = d.area_change_pct.as_deref().filter(|a| !a.is_empty());
            let steps =
                summary.and_then(|s| s["steps"].as_u64()).or(Some(d.time_s.len() as u64)).filter(|_| last.is_some());
            // A cut-off run's summary still has its starting wall time (0): take the log's then.
            let wall =
                if d.status == "running" { d.last_wall_time_s } else { get("wall_time_s").or(d.last_wall_time_s) };
            Row {
                case: case.name.clone(),
                baseline: base.map(|b| b.name.clone()),
                status: d.status.clone(),
                reason: d.reason.clone(),
                end_time_s: last.map(|i| d.time_s[i]),
                peak_dp_pa: peak.map(|p| p.1),
                peak_time_s: peak.map(|p| d.time_s[p.0]),
                extra_dp_pa: extra.map(|e| e.0),
                extra_dp_time_s: extra.filter(|_| !own).map(|e| e.1),
                summary_extra_dp_pa: get("extra_pressure_pa"),
                summary_reference_dp_pa: get("reference_pressure_drop_pa"),
                final_area_change_pct: area.and_then(|a| a.last().copied()),
                max_abs_area_change_pct: area.and_then(|a| arg_max(a.iter().map(|v| v.abs())).map(|m| m.1)),
                restored_area_pct: d.restored_area_pct,
                final_dp_vs_baseline_pct: final_vs,
                steps,
                rejected_steps: summary.and_then(|s| s["counters"]["steps_rejected"].as_u64()),
                mean_step_wall_ms: wall.zip(steps).filter(|(_, n)| *n > 0).map(|(w, n)| 1e3 * w / n as f64),
                numeric_factorisations: summary.and_then(|s| s["counters"]["numeric_factorisations"].as_u64()),
                wall_time_s: wall,
                peak_heap_mib: d.peak_heap_bytes.map(|b| b as f64 / (1024.0 * 1024.0)),
            }
        })
        .collect()
}

/// The columns: CSV name (units in the name), Markdown heading (units in brackets), and the value as text
/// with the Markdown's precision (`None`: full precision for the CSV).
struct Column {
    csv: &'static str,
    md: &'static str,
    value: fn(&Row, Option<usize>) -> String,
}

fn num(v: Option<f64>, digits: Option<usize>) -> String {
    match (v, digits) {
        (Some(v), Some(d)) if v.is_finite() => {
            let s = format!("{v:.d$}");
            // -0.000 (a tiny negative number) reads as a sign that matters: show 0.000.
            if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
                s[1..].to_string()
            } else {
                s
            }
        }
        // Shortest text that reads back exactly; exponent notation for tiny and huge values.
        (Some(v), None) if v.is_finite() => format!("{v:?}"),
        (Some(v), _) => format!("{v}"),
        (None, _) => String::new(),
    }
}

fn count(v: Option<u64>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

const COLUMNS: &[Column] = &[
    Column { csv: "case", md: "case", value: |r, _| r.case.clone() },
    Column { csv: "status", md: "status", value: |r, _| r.status.clone() },
    Column { csv: "end_time_s", md: "t end (s)", value: |r, d| num(r.end_time_s, d.map(|_| 3)) },
    Column { csv: "peak_dp_pa", md: "peak dp (Pa)", value: |r, d| num(r.peak_dp_pa, d.map(|_| 5)) },
    Column { csv: "peak_time_s", md: "peak at t (s)", value: |r, d| num(r.peak_time_s, d.map(|_| 3)) },
    Column {
        csv: "extra_dp_vs_no_capsule_run_pa",
        md: "extra dp vs no-capsule run (Pa)",
        value: |r, d| num(r.extra_dp_pa, d.map(|_| 5)),
    },
    Column {
        csv: "extra_dp_vs_no_capsule_run_time_s",
        md: "its t (s)",
        value: |r, d| num(r.extra_dp_time_s, d.map(|_| 3)),
    },
    Column {
        csv: "extra_dp_vs_steady_pa",
        md: "extra dp vs steady (Pa)",
        value: |r, d| num(r.summary_extra_dp_pa, d.map(|_| 5)),
    },
    Column {
        csv: "final_area_change_pct",
        md: "final area change (%)",
        value: |r, d| num(r.final_area_change_pct, d.map(|_| 3)),
    },
    Column {
        csv: "max_abs_area_change_pct",
        md: "max abs area change (%)",
        value: |r, d| num(r.max_abs_area_change_pct, d.map(|_| 3)),
    },
    Column { csv: "restored_area_pct", md: "area made up (%)", value: |r, d| num(r.restored_area_pct, d.map(|_| 3)) },
    Column {
        csv: "final_dp_vs_no_capsule_pct",
        md: "final dp vs no-capsule (%)",
        value: |r, d| num(r.final_dp_vs_baseline_pct, d.map(|_| 3)),
    },
    Column { csv: "steps", md: "steps", value: |r, _| count(r.steps) },
    Column { csv: "rejected_steps", md: "refused steps", value: |r, _| count(r.rejected_steps) },
    Column { csv: "mean_step_wall_ms", md: "mean step (ms)", value: |r, d| num(r.mean_step_wall_ms, d.map(|_| 1)) },
    Column {
        csv: "numeric_factorisations",
        md: "numeric factorisations",
        value: |r, _| count(r.numeric_factorisations),
    },
    Column { csv: "wall_time_s", md: "wall (s)", value: |r, d| num(r.wall_time_s, d.map(|_| 1)) },
    Column { csv: "peak_heap_mib", md: "peak heap (MiB)", value: |r, d| num(r.peak_heap_mib, d.map(|_| 1)) },
    Column { csv: "baseline", md: "no-capsule baseline", value: |r, _| r.baseline.clone().unwrap_or_default() },
];

/// `results.csv`: a header with units in the names, one row per case, numbers at full precision, empty where
/// a number does not apply.
pub fn csv(rows: &[Row]) -> String {
    let mut s = COLUMNS.iter().map(|c| c.csv).collect::<Vec<_>>().join(",");
    s.push('\n');
    for r in rows {
        let cells: Vec<String> = COLUMNS.iter().map(|c| (c.value)(r, None)).collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

/// What the sweep run itself took, when known (not for a report rebuilt from older folders without it).
pub struct SweepTiming {
    /// Wall time of the whole sweep (s).
    pub wall_time_s: f64,
    /// Cases run at once.
    pub jobs: usize,
    /// The `--end-time-s` given, if any.
    pub end_time_s: Option<f64>,
}

/// `results.md`: the table, the total wall time, the definitions, and the reasons of runs that did not
/// complete.
pub fn markdown(sweep: &Sweep, rows: &[Row], timing: Option<&SweepTiming>, figures: &[String]) -> String {
    let mut s = format!("# Sweep {}\n\n", sweep.name);
    if !sweep.file.description.is_empty() {
        let _ = writeln!(s, "{}\n", sweep.file.description);
    }
    let _ = writeln!(s, "| {} |", COLUMNS.iter().map(|c| c.md).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(COLUMNS.len()));
    for r in rows {
        let cells: Vec<String> =
            COLUMNS.iter().map(|c| (c.value)(r, Some(0))).map(|v| if v.is_empty() { "-".into() } else { v }).collect();
        let _ = writeln!(s, "| {} |", cells.join(" | "));
    }
    s.push('\n');
    match timing {
        Some(t) => {
            let _ = write!(s, "Total sweep wall time: {:.1} s ({} case(s) at once", t.wall_time_s, t.jobs);
            if let Some(e) = t.end_time_s {
                let _ = write!(s, ", every end time set to {e} s by --end-time-s");
            }
            s.push_str(").");
        }
        None => {
            s.push_str("Total sweep wall time: not recorded (report rebuilt from run folders without sweep-run.json).")
        }
    }
    let sum: f64 = rows.iter().filter_map(|r| r.wall_time_s).sum();
    let _ = writeln!(s, " Sum of the cases' wall times: {sum:.1} s.\n");
    let mut steady: Vec<String> = Vec::new();
    for r in rows {
        if let Some(v) = r.summary_reference_dp_pa.map(|v| format!("{v:.5} Pa")) {
            if !steady.contains(&v) {
                steady.push(v);
            }
        }
    }
    let steady = if steady.is_empty() { String::new() } else { format!("; here dp_steady = {}", steady.join(", ")) };
    let _ = write!(
        s,
        "- **extra dp vs no-capsule run**: max over t of dp(t) - dp_0(t), with dp_0 the pressure drop of the \
         no-capsule case named in the last column (same channel, fluid and inflow ramp), interpolated linearly in \
         time at the case's own times (only where the baseline's log covers them); its t is the time of that \
         maximum. A no-capsule case is its own baseline (0).\n\
         - **extra dp vs steady**: the solver's `extra_pressure_pa` in `summary.json`: the largest dp - dp_steady \
         after the inflow ramp has ended, with dp_steady one steady no-capsule solve at full inflow (cases with a \
         capsule only){steady}.\n\
         - **area change**: log column `capsule1_area_change_pct`, the area of capsule 1 against t = 0; final is \
         the last step's, max abs the largest |change| over the run. **area made up**: log column \
         `capsule1_restored_area_pct` at the end: with `capsules[].points.conserve_area` the capsule's pressure \
         holds its area exactly at the end of every step, and this is what that made up against the plain \
         constraint dA/dt = 0, summed in absolute value over the steps: the leak the plain constraint would have \
         had.\n\
         - **final dp vs no-capsule**: 100 (dp(t_end) / dp_0(t_end) - 1).\n\
         - **mean step**: wall time / steps; **numeric factorisations**: of the step's matrix (`L D L^T` or LU).\n"
    );
    if !figures.is_empty() {
        let _ =
            writeln!(s, "\nFigures: {}.", figures.iter().map(|f| format!("[{f}]({f})")).collect::<Vec<_>>().join(", "));
    }
    let unfinished: Vec<&Row> = rows.iter().filter(|r| r.status != "completed").collect();
    if !unfinished.is_empty() {
        s.push_str("\nRuns that did not complete:\n");
        for r in unfinished {
            let _ = writeln!(s, "- {} ({}): {}", r.case, r.status, r.reason);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use capflow_solver::output::log::{log_header, LogRow};

    #[test]
    fn interpolation_is_exact_at_samples_and_linear_between() {
        let t = [0.0, 1.0, 3.0];
        let v = [1.0, 3.0, 7.0];
        assert_eq!(interpolate(&t, &v, 1.0), Some(3.0));
        assert_eq!(interpolate(&t, &v, 3.0), Some(7.0));
        assert_eq!(interpolate(&t, &v, 2.0), Some(5.0));
        assert_eq!(interpolate(&t, &v, -0.1), None);
        assert_eq!(interpolate(&t, &v, 3.1), None);
        assert_eq!(interpolate(&[0.0], &[2.0], 5.0), Some(2.0), "a steady run is constant");
    }

    #[test]
    fn a_case_is_read_from_the_log_the_run_folder_writes() {
        let dir = std::env::temp_dir().join(format!("capflow-sweep-case-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let capsule = |area: f64, restored: f64| {
            Some(CapsuleRow { area_change_pct: area, restored_area_pct: restored, ..CapsuleRow::default() })
        };
        let rows = [
            (0.125, 0.5, capsule(-0.25, 0.5)),
            (0.25, 0.75, capsule(-0.5, 1.5)),
            // Capsule 1 has left through the outlet.
            (0.375, 0.625, None),
        ];
        let mut log = format!("{}\n", log_header(1)).into_bytes();
        for (k, (t, dp, c)) in rows.into_iter().enumerate() {
            let row = LogRow {
                time_s: t,
                step: k as u64 + 1,
                pressure_drop_pa: dp,
                wall_time_s: 2.0 * t,
                capsules: vec![c],
                ..LogRow::default()
            };
            row.write(&mut log).unwrap();
        }
        std::fs::write(dir.join("log.csv"), log).unwrap();
        let d = read_case(&dir, "case");
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!((d.time_s, d.dp_pa), (vec![0.125, 0.25, 0.375], vec![0.5, 0.75, 0.625]));
        let area = d.area_change_pct.unwrap();
        assert_eq!(area[..2], [-0.25, -0.5]);
        assert!(area[2].is_nan(), "no area once the capsule has left: {area:?}");
        assert_eq!(d.restored_area_pct, Some(1.5), "the last value in the channel");
        assert_eq!(d.last_wall_time_s, Some(0.75));
        // No summary.json was written: the case says so, but its log is read.
        assert_eq!(d.status, "missing");
        assert!(d.reason.contains("no summary.json"), "{}", d.reason);
    }
}
