//! `capflow study accuracy`: what the peak dp's accuracy costs, ladder by ladder.
//!
//! Four ladders of one Table 1 case, each refined by halves from its coarsest setting while the others stay at
//! the scene's: the time step, the membrane's point spacing (`points.max_segment_fraction`), the uniform mesh,
//! and the mesh graded towards the walls (`numerics.mesh.grading.wall_ratio` 3). The wall repulsion's range is
//! the scene's, a length (by default 1/26 of the throat's gap), so the contact model is the same on every mesh;
//! in element heights it would shrink with the elements and the peak would not converge (`docs/capsule.md`).
//!
//! The cases run as a sweep (`DIR/accuracy-sweep.json`, then the sweep's own `results.md` and run folders).
//! For each ladder the finest three levels `f1, f2, f3` give the observed order `p = log2((f1 - f2) / (f2 -
//! f3))` and Richardson's estimate `f3 + (f3 - f2) / (2^p - 1)` of the converged value, when the differences
//! shrink; each level's error is against that estimate (against the finest level when there is none, and the
//! report says so). Written: `accuracy.csv` (one row per run), `accuracy.md` (a table per ladder, the
//! estimates and orders, the Pareto front of error against wall time) and `accuracy.svg` (the same, log-log).
//! Each run's heap peak is its sweep thread's ([`crate::alloc`]), read from the run folder's `memory.json`.

mod presets;

use crate::cli::SweepArgs;
use anyhow::Context;
use plotters::prelude::*;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The time at which each run's pressure drop is also compared (s): C4's capsule entering the throat. The
/// columns' names in [`COLUMNS`] say it.
const DP_PROBE_TIME_S: f64 = 0.3;

/// The graded ladder's rows at the axis over its rows at the walls: C4's peak on the paper mesh's counts is
/// then 3.3% above the converged value (18.75 against 18.16 Pa, 5 ms steps; with the capsule's pressure on the
/// step's starting polygon, ratios 3, 4 and 5 gave 18.94, 18.59 and 18.54 Pa, so beyond 4:1 the grading moved it
/// by 0.3%).
const GRADED_WALL_RATIO: f64 = 4.0;

/// The end time of `--quick` (s): past C4's peak at the throat (about 0.36 s).
const QUICK_END_TIME_S: f64 = 0.45;

/// One ladder: its name, what it varies, and its levels from the coarsest (label, overrides).
struct Ladder {
    name: &'static str,
    varies: &'static str,
    levels: Vec<(String, Value)>,
    /// The level that is the scene's own setting, if the ladder has it.
    base: Option<usize>,
    /// The earlier ladder whose estimate this one's errors are against, when not its own: the graded meshes
    /// converge to the uniform meshes' value, and their coarse levels are too far from it for their own
    /// three levels to extrapolate.
    reference: Option<&'static str>,
}

/// The ladders, coarsest level first, for a scene whose own step is `dt_s` (fixed, if it is), point spacing
/// `fraction`, and mesh `elements` graded `wall_ratio` towards the walls.
fn ladders(quick: bool, dt_s: Option<f64>, fraction: f64, elements: (usize, usize), wall_ratio: f64) -> Vec<Ladder> {
    // Quick starts at 5 ms: 10 / 5 / 2.5 ms are not yet in the asymptotic range (C4: differences 2.31, 1.37,
    // 0.36 Pa down to 1.25 ms).
    let steps: &[f64] = if quick { &[0.005, 0.0025, 0.00125] } else { &[0.01, 0.005, 0.0025, 0.00125] };
    let fractions: &[f64] = if quick { &[0.5, 0.25, 0.125] } else { &[0.5, 0.25, 0.125, 0.0625] };
    // The quick mesh ladder is coarser than the paper's (52 x 13), so that its finest level is affordable.
    let meshes: &[(usize, usize)] =
        if quick { &[(24, 6), (48, 12), (96, 24)] } else { &[(52, 13), (104, 26), (208, 52)] };
    vec![
        Ladder {
            name: "step",
            varies: "numerics.time_step.dt_s (fixed step)",
            levels: steps
                .iter()
                .map(|&dt| {
                    (format!("{} ms", dt * 1e3), json!({ "numerics.time_step": { "kind": "fixed", "dt_s": dt } }))
                })
                .collect(),
            base: steps.iter().position(|&dt| Some(dt) == dt_s),
            reference: None,
        },
        Ladder {
            name: "points",
            varies: "capsules.0.points.max_segment_fraction (longest segment / element size)",
            levels: fractions
                .iter()
                .map(|&f| (format!("{f}"), json!({ "capsules.0.points.max_segment_fraction": f })))
                .collect(),
            base: fractions.iter().position(|&f| f == fraction),
            reference: None,
        },
        mesh_ladder("mesh", "numerics.mesh elements (along x across), uniform", meshes, 1.0, (elements, wall_ratio)),
        Ladder {
            reference: Some("mesh"),
            ..mesh_ladder(
                "graded",
                "numerics.mesh elements (along x across), rows graded 4:1 towards the walls; errors against the \
                 uniform meshes' estimate",
                meshes,
                GRADED_WALL_RATIO,
                (elements, wall_ratio),
            )
        },
    ]
}

/// A ladder of meshes `meshes` graded `wall_ratio` towards the walls; the level with the elements and grading
/// of `own` is the scene's own.
fn mesh_ladder(
    name: &'static str,
    varies: &'static str,
    meshes: &[(usize, usize)],
    wall_ratio: f64,
    own: ((usize, usize), f64),
) -> Ladder {
    Ladder {
        name,
        varies,
        levels: meshes
            .iter()
            .map(|&(nx, ny)| {
                let mut mesh = json!({ "elements_along": nx, "elements_across": ny, "refinement": 1 });
                if wall_ratio != 1.0 {
                    mesh["grading"] = json!({ "wall_ratio": wall_ratio });
                }
                (format!("{nx} x {ny}"), json!({ "numerics.mesh": mesh }))
            })
            .collect(),
        base: meshes.iter().position(|&m| (m, wall_ratio) == own),
        reference: None,
    }
}

/// What one run gave.
struct Run {
    ladder: &'static str,
    level: String,
    case: String,
    status: String,
    peak_dp_pa: f64,
    peak_time_s: f64,
    centroid_x_mm: f64,
    dp_probe_pa: f64,
    wall_time_s: f64,
    steps: u64,
    factorisations: u64,
    /// The run's heap peak (MiB), NaN when its folder has no record of it.
    peak_heap_mib: f64,
    error_pct: f64,
}

/// A ladder's estimate of the converged peak: Richardson's from its finest three levels (with the observed
/// order), or the finest level's value when the differences do not shrink by half ([`richardson`]).
struct Estimate {
    peak_dp_pa: f64,
    order: Option<f64>,
    centroid_x_mm: f64,
}

/// The lowest observed order that [`richardson`] extrapolates: first order, the lowest of the method's in the
/// step and the mesh. Below it the levels are not in the asymptotic range, and the extrapolation, which adds the
/// last difference times `1 / (2^p - 1)`, would add more than that difference: C4's uniform meshes 52 x 13 /
/// 104 x 26 / 208 x 52 (21.01 / 19.28 / 18.03 Pa, observed order 0.47) extrapolated to 14.8 Pa, 18% below every
/// fine mesh.
pub const MIN_OBSERVED_ORDER: f64 = 1.0;

/// Richardson's extrapolation of `f1, f2, f3` (coarse to fine, ratio 2): the estimate and the observed order,
/// or `None` when the differences do not shrink at least as fast as [`MIN_OBSERVED_ORDER`] says.
pub fn richardson(f1: f64, f2: f64, f3: f64) -> Option<(f64, f64)> {
    let r = (f1 - f2) / (f2 - f3);
    (r.is_finite() && r >= MIN_OBSERVED_ORDER.exp2()).then(|| (f3 + (f3 - f2) / (r - 1.0), r.log2()))
}

/// Runs the study of `assets/scenes/<case>.json` into `out` (default `runs/study-accuracy-<case>`), `jobs` runs at
/// once, each to `end_time_s` (or 0.45 s with `quick`, or the scene's end time), and writes its report. Exit code 0 when the report is written, whatever the runs did (a failed run is
/// listed as such); 1 or 2 when the sweep could not be read or written.
pub fn accuracy(
    case: &str,
    quick: bool,
    end_time_s: Option<f64>,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    report_only: bool,
    cluster: crate::cli::ClusterArgs,
) -> anyhow::Result<ExitCode> {
    let scene = super::find_asset(&Path::new("assets/scenes").join(format!("{case}.json")))?;
    let out = out.unwrap_or_else(|| Path::new("runs").join(format!("study-accuracy-{case}")));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let own = capflow_solver::scene::Scene::from_json_str(&std::fs::read_to_string(&scene)?)
        .map_err(|e| anyhow::anyhow!("{} is not a valid scene: {e}", scene.display()))?;
    let dt_s = match own.numerics.time_step {
        capflow_solver::scene::TimeStepSpec::Fixed { dt_s } => Some(dt_s),
        capflow_solver::scene::TimeStepSpec::Adaptive { .. } => None,
    };
    let fraction = own.capsules.first().map_or(f64::NAN, |c| c.points.max_segment_fraction);
    let ladders = ladders(quick, dt_s, fraction, own.numerics.mesh.elements(), own.numerics.mesh.grading.wall_ratio);
    // The presets first: their wall times are what the page shows, so they run while the machine is quietest.
    let mut cases = Vec::new();
    for p in presets::presets(quick) {
        let (name, overrides) = presets::case(p);
        cases.push(json!({ "name": name, "scene": scene, "overrides": overrides }));
    }
    if !quick {
        let (name, overrides) = presets::diagonal_middle();
        cases.push(json!({ "name": name, "scene": scene, "overrides": overrides }));
    }
    for l in &ladders {
        for (k, (_, overrides)) in l.levels.iter().enumerate() {
            cases.push(json!({ "name": format!("{}-{}", l.name, k + 1), "scene": scene, "overrides": overrides }));
        }
    }
    let sweep = json!({
        "version": 1,
        "name": format!("accuracy-{case}"),
        "description": format!(
            "What accuracy costs for {case}: ladders of the time step, the membrane's point spacing, the uniform and the graded mesh, \
             each halved from its coarsest level{}.",
            end_time_s.or(quick.then_some(QUICK_END_TIME_S)).map_or(String::new(), |t| format!(", to {t} s"))
        ),
        "cases": cases,
    });
    let sweep_path = out.join("accuracy-sweep.json");
    std::fs::write(&sweep_path, serde_json::to_string_pretty(&sweep)?)?;
    let end_time_s = end_time_s.or(quick.then_some(QUICK_END_TIME_S));
    let code = super::sweep::sweep(SweepArgs {
        sweep: sweep_path,
        out: Some(out.clone()),
        jobs,
        end_time_s,
        report_only,
        cluster: cluster.clone(),
    })?;
    if code == ExitCode::from(2) || code == ExitCode::from(1) {
        return Ok(code);
    }
    // Handed to Slurm, or asked where the runs are: the runs are not done here, and the report waits for a
    // later --report-only.
    if !report_only && (cluster.status || cluster.scheduler == crate::cli::Scheduler::Slurm) {
        return Ok(code);
    }

    let mut runs = Vec::new();
    let mut estimates = Vec::new();
    for l in &ladders {
        let mut these = Vec::new();
        for (k, (label, _)) in l.levels.iter().enumerate() {
            these.push(read_run(&out, l.name, label, &format!("{}-{}", l.name, k + 1))?);
        }
        let estimate = estimate(&these);
        let against = l
            .reference
            .and_then(|name| ladders.iter().position(|o| o.name == name))
            .and_then(|k| estimates.get(k))
            .map_or(estimate.peak_dp_pa, |e: &Estimate| e.peak_dp_pa);
        for r in &mut these {
            r.error_pct = 100.0 * (r.peak_dp_pa / against - 1.0).abs();
        }
        runs.extend(these);
        estimates.push(estimate);
    }
    let mut preset_runs = Vec::new();
    for p in presets::presets(quick) {
        preset_runs.push(read_run(&out, "presets", p.name(), &presets::case(p).0)?);
    }
    let converged = if quick {
        presets::converged_quick(&runs)
    } else {
        let middle = read_run(&out, "diagonal", "52 x 13, 2.5 ms", &presets::diagonal_middle().0)?;
        let converged = match (preset_runs.first(), preset_runs.last()) {
            (Some(draft), Some(reference)) => presets::converged_on_the_diagonal(draft, &middle, reference),
            _ => (f64::NAN, "no presets".into()),
        };
        preset_runs.push(middle);
        converged
    };
    for mut run in preset_runs {
        run.error_pct = 100.0 * (run.peak_dp_pa / converged.0 - 1.0).abs();
        runs.push(run);
    }
    let simulated_s = end_time_s.unwrap_or(own.numerics.end_time_s);
    let table = presets::table(case, command(case, quick, end_time_s), simulated_s, converged, &runs);
    let table_json = serde_json::to_string_pretty(&table)? + "\n";
    std::fs::write(out.join("presets.json"), &table_json)?;
    if !quick {
        // The full study's measurements are the ones the page and the README show.
        let assets = scene.parent().and_then(Path::parent).map(|a| a.join("presets.json"));
        if let Some(path) = assets {
            std::fs::write(&path, &table_json).with_context(|| format!("cannot write {}", path.display()))?;
            eprintln!("presets written to {}", path.display());
        }
    }
    write_csv(&out.join("accuracy.csv"), &runs)?;
    let mut md = report(case, quick, end_time_s, &ladders, &runs, &estimates);
    if let Some(at) = md.find("## Pareto front") {
        md.insert_str(at, &presets::report(&table));
    }
    std::fs::write(out.join("accuracy.md"), md)?;
    std::fs::write(out.join("accuracy.svg"), figure(case, &ladders, &runs)?)?;
    eprintln!("written to {}: accuracy.md, accuracy.csv, accuracy.svg, presets.json", out.display());
    // A study reports the runs that fail (that is what it is for); its own files are what it must write.
    Ok(ExitCode::SUCCESS)
}

fn estimate(runs: &[Run]) -> Estimate {
    let n = runs.len();
    let ok = runs.iter().all(|r| r.status == "completed");
    let last3 = &runs[n.saturating_sub(3)..];
    let peak = (ok && last3.len() == 3)
        .then(|| richardson(last3[0].peak_dp_pa, last3[1].peak_dp_pa, last3[2].peak_dp_pa))
        .flatten();
    let centroid = (ok && last3.len() == 3)
        .then(|| richardson(last3[0].centroid_x_mm, last3[1].centroid_x_mm, last3[2].centroid_x_mm))
        .flatten();
    let finest = &runs[n - 1];
    Estimate {
        peak_dp_pa: peak.map_or(finest.peak_dp_pa, |p| p.0),
        order: peak.map(|p| p.1),
        centroid_x_mm: centroid.map_or(finest.centroid_x_mm, |c| c.0),
    }
}

/// Reads a run folder's summary and log.
fn read_run(out: &Path, ladder: &'static str, level: &str, case: &str) -> anyhow::Result<Run> {
    let dir = out.join(case);
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json"))
            .with_context(|| format!("no summary in {}", dir.display()))?,
    )?;
    let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let mut reader = csv_rows(&dir.join("log.csv"))?;
    let (header, rows) = (reader.remove(0), reader);
    let column = |name: &str| header.iter().position(|h| h == name);
    let (t, dp, x) = (column("time_s"), column("pressure_drop_pa"), column("capsule1_centroid_x_mm"));
    let value = |row: &Vec<String>, c: Option<usize>| c.and_then(|c| row.get(c)).and_then(|v| v.parse::<f64>().ok());
    let series: Vec<(f64, f64)> = rows.iter().filter_map(|r| Some((value(r, t)?, value(r, dp)?))).collect();
    let dp_probe_pa = series
        .windows(2)
        .find(|w| w[0].0 <= DP_PROBE_TIME_S && w[1].0 >= DP_PROBE_TIME_S)
        .map_or(f64::NAN, |w| w[0].1 + (w[1].1 - w[0].1) * (DP_PROBE_TIME_S - w[0].0) / (w[1].0 - w[0].0));
    let centroid_x_mm = rows.iter().rev().find_map(|r| value(r, x)).unwrap_or(f64::NAN);
    Ok(Run {
        ladder,
        level: level.to_string(),
        case: case.to_string(),
        status: summary["status"].as_str().unwrap_or("unknown").to_string(),
        peak_dp_pa: num(&summary["peak_pressure_drop_pa"]),
        peak_time_s: num(&summary["peak_time_s"]),
        centroid_x_mm,
        dp_probe_pa,
        wall_time_s: num(&summary["wall_time_s"]),
        steps: summary["steps"].as_u64().unwrap_or(0),
        factorisations: summary["counters"]["numeric_factorisations"].as_u64().unwrap_or(0),
        peak_heap_mib: super::sweep::results::read_case(&dir, case)
            .peak_heap_bytes
            .map_or(f64::NAN, |b| b as f64 / (1024.0 * 1024.0)),
        error_pct: f64::NAN,
    })
}

/// The rows of a CSV file without quoted fields (the run log's), the header first.
fn csv_rows(path: &Path) -> anyhow::Result<Vec<Vec<String>>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(text.lines().map(|l| l.split(',').map(str::to_string).collect()).collect())
}

/// The command line that runs this study again.
fn command(case: &str, quick: bool, end_time_s: Option<f64>) -> String {
    let how = match (quick, end_time_s) {
        (true, _) => " --quick".to_string(),
        (false, Some(t)) => format!(" --end-time-s {t}"),
        (false, None) => String::new(),
    };
    format!("capflow study accuracy --case {case}{how}")
}

/// A column's value of a run: at full precision (`false`) or as the report's table shows it (`true`).
type Cell = fn(&Run, bool) -> String;

/// The per-run columns of `accuracy.csv` (after `ladder`) and of the report's ladder tables: the CSV name
/// (units in the name), the Markdown heading, and the value at full precision (`false`) or as the table shows
/// it (`true`).
const COLUMNS: [(&str, &str, Cell); 12] = [
    ("level", "level", |r, _| r.level.clone()),
    ("case", "", |r, _| r.case.clone()),
    ("status", "status", |r, _| r.status.clone()),
    ("peak_dp_pa", "peak dp (Pa)", |r, t| fixed(r.peak_dp_pa, t, 4)),
    ("peak_time_s", "at t (s)", |r, t| fixed(r.peak_time_s, t, 4)),
    ("final_centroid_x_mm", "final centroid x (mm)", |r, t| fixed(r.centroid_x_mm, t, 4)),
    ("dp_at_0.3_s_pa", "dp at 0.3 s (Pa)", |r, t| fixed(r.dp_probe_pa, t, 4)),
    ("peak_error_pct", "peak error (%)", |r, t| fixed(r.error_pct, t, 2)),
    ("wall_time_s", "wall (s)", |r, t| fixed(r.wall_time_s, t, 1)),
    ("steps", "steps", |r, _| r.steps.to_string()),
    ("numeric_factorisations", "factorisations", |r, _| r.factorisations.to_string()),
    ("peak_heap_mib", "peak heap (MiB)", |r, t| fixed(r.peak_heap_mib, t, 1)),
];

/// `v` at full precision, or with `digits` decimals for a table.
fn fixed(v: f64, table: bool, digits: usize) -> String {
    if table {
        format!("{v:.digits$}")
    } else {
        v.to_string()
    }
}

fn write_csv(path: &Path, runs: &[Run]) -> anyhow::Result<()> {
    let mut s = String::from("ladder");
    for (csv, _, _) in COLUMNS {
        let _ = write!(s, ",{csv}");
    }
    s.push('\n');
    for r in runs {
        s.push_str(r.ladder);
        for (_, _, value) in COLUMNS {
            let _ = write!(s, ",{}", value(r, false));
        }
        s.push('\n');
    }
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}

/// The runs no other run beats in both wall time and error, fastest first.
fn pareto_front(runs: &[Run]) -> Vec<&Run> {
    let mut ok: Vec<&Run> = runs.iter().filter(|r| r.error_pct.is_finite() && r.wall_time_s > 0.0).collect();
    ok.sort_by(|a, b| a.wall_time_s.total_cmp(&b.wall_time_s));
    let mut front: Vec<&Run> = Vec::new();
    for r in ok {
        if front.last().is_none_or(|f| r.error_pct < f.error_pct) {
            front.push(r);
        }
    }
    front
}

fn report(
    case: &str,
    quick: bool,
    end_time_s: Option<f64>,
    ladders: &[Ladder],
    runs: &[Run],
    estimates: &[Estimate],
) -> String {
    let mut s = format!("# Accuracy study of {case}\n\n");
    let _ = writeln!(
        s,
        "Each ladder halves one setting from its coarsest level, the others at the scene's{}. The error of each \
         run's peak dp is against its ladder's Richardson estimate from the finest three levels (or, where the \
         differences do not shrink by half or more, against the finest level). Wall times are of one core each, with the runs \
         sharing the machine. Command: `{}`.\n",
        end_time_s.map_or(String::new(), |t| format!("; every run to {t} s")),
        command(case, quick, end_time_s)
    );
    for (l, e) in ladders.iter().zip(estimates) {
        let _ = writeln!(s, "## {} ({})\n", l.name, l.varies);
        // The table's columns: every per-run column but the case, which the ladder's level names.
        let shown: Vec<_> = COLUMNS.iter().filter(|(_, md, _)| !md.is_empty()).collect();
        let headings: Vec<&str> = shown.iter().map(|(_, md, _)| *md).collect();
        let _ = writeln!(s, "| {} |\n|{}", headings.join(" | "), "---|".repeat(headings.len()));
        for r in runs.iter().filter(|r| r.ladder == l.name) {
            let cells: Vec<String> = shown.iter().map(|(_, _, value)| value(r, true)).collect();
            let _ = writeln!(s, "| {} |", cells.join(" | "));
        }
        let referenced = l.reference.and_then(|name| ladders.iter().position(|o| o.name == name));
        if let Some(k) = referenced {
            let against =
                if estimates[k].order.is_some() { "estimate of the peak" } else { "finest level (it has no estimate)" };
            let _ = writeln!(
                s,
                "\nErrors against the {} ladder's {against}, {:.4} Pa: the graded meshes' own three levels are not all \
                 in the asymptotic range.\n",
                ladders[k].name, estimates[k].peak_dp_pa
            );
            continue;
        }
        match e.order {
            Some(p) => {
                let _ = writeln!(
                    s,
                    "\nRichardson's estimate of the peak: {:.4} Pa (observed order {p:.2}); of the final centroid x: \
                     {:.4} mm.\n",
                    e.peak_dp_pa, e.centroid_x_mm
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "\nThe differences of the finest three levels do not shrink by half or more (an observed order \
                     below 1: not yet the asymptotic range), or a run failed: no estimate; errors are against the \
                     finest level, {:.4} Pa.\n",
                    e.peak_dp_pa
                );
            }
        }
    }
    // With errors that add up, the scene's own settings are off by the sum of each ladder's error at them.
    let at_base: Vec<(&str, &Run)> = ladders
        .iter()
        .filter_map(|l| {
            let run = runs.iter().filter(|r| r.ladder == l.name).nth(l.base?)?;
            Some((l.name, run))
        })
        .collect();
    let _ = writeln!(s, "## The scene's own settings\n");
    if at_base.is_empty() {
        let _ = writeln!(s, "No ladder has the scene's own setting as a level.\n");
    } else {
        let parts: Vec<String> =
            at_base.iter().map(|(l, r)| format!("{l} {:.2}% ({})", r.error_pct, r.level)).collect();
        let missing: Vec<&str> = ladders.iter().filter(|l| l.base.is_none()).map(|l| l.name).collect();
        let _ = writeln!(
            s,
            "Errors of the peak at the scene's own settings, ladder by ladder: {}; together about {:.2}%{}.\n",
            parts.join(", "),
            at_base.iter().map(|(_, r)| r.error_pct).sum::<f64>(),
            if missing.is_empty() {
                String::new()
            } else {
                format!(", without the {} ladder's (its levels do not include the scene's setting)", missing.join(", "))
            }
        );
    }
    let _ = writeln!(
        s,
        "## Pareto front (no other run is both faster and closer)\n\nEach run's error is that of the setting its \
         ladder varies, the others at the scene's.\n"
    );
    let _ = writeln!(s, "| ladder | level | wall (s) | peak error (%) |\n|---|---|---|---|");
    for r in pareto_front(runs) {
        let _ = writeln!(s, "| {} | {} | {:.1} | {:.2} |", r.ladder, r.level, r.wall_time_s, r.error_pct);
    }
    s.push_str("\nFigure: [accuracy.svg](accuracy.svg).\n");
    s
}

/// Error against wall time, log-log: one line per ladder, the Pareto front dashed.
fn figure(case: &str, ladders: &[Ladder], runs: &[Run]) -> anyhow::Result<String> {
    const SIZE: (u32, u32) = (1000, 620);
    const COLOURS: [RGBColor; 4] =
        [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];
    const PRESETS: RGBColor = RGBColor(255, 127, 14);
    // A run at the estimate itself has no error to draw on a log axis.
    let drawn = |r: &&Run| r.error_pct.is_finite() && r.error_pct > 0.0 && r.wall_time_s > 0.0;
    let points: Vec<&Run> = runs.iter().filter(drawn).collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = super::sweep::plot::error_against_wall_time(
            &root,
            &format!("{case}: peak dp error against wall time"),
            points.iter().map(|r| (r.wall_time_s, r.error_pct)),
            "error of the peak dp against the ladder's estimate (%)",
        )?;
        for (k, l) in ladders.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let series: Vec<(f64, f64)> =
                points.iter().filter(|r| r.ladder == l.name).map(|r| (r.wall_time_s, r.error_pct)).collect();
            chart
                .draw_series(LineSeries::new(series.clone(), colour.stroke_width(3)))?
                .label(l.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3)));
            chart.draw_series(series.iter().map(|&p| Circle::new(p, 5, colour.filled())))?;
        }
        // The presets' errors are against the converged value, mesh and step together.
        let presets: Vec<(f64, f64)> =
            points.iter().filter(|r| r.ladder == "presets").map(|r| (r.wall_time_s, r.error_pct)).collect();
        chart
            .draw_series(presets.iter().map(|&p| TriangleMarker::new(p, 8, PRESETS.filled())))?
            .label("presets (against the converged value)")
            .legend(|(x, y)| TriangleMarker::new((x + 12, y), 6, PRESETS.filled()));
        let front: Vec<(f64, f64)> =
            pareto_front(runs).iter().filter(|r| drawn(r)).map(|r| (r.wall_time_s, r.error_pct)).collect();
        chart
            .draw_series(DashedLineSeries::new(front.clone(), 6, 4, BLACK.stroke_width(1)))?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(1)));
        chart.draw_series(front.iter().map(|&p| Circle::new(p, 9, BLACK.stroke_width(1))))?;
        chart.configure_series_labels().background_style(WHITE).border_style(BLACK).draw()?;
        root.present()?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::richardson;

    #[test]
    fn richardson_recovers_a_second_order_sequence() {
        // f(h) = 3 + 5 h^2 at h = 1, 1/2, 1/4.
        let f = |h: f64| 3.0 + 5.0 * h * h;
        let (limit, order) = richardson(f(1.0), f(0.5), f(0.25)).unwrap();
        assert!((limit - 3.0).abs() < 1e-12 && (order - 2.0).abs() < 1e-12, "{limit} {order}");
        // Differences that grow give no estimate, nor do differences that shrink more slowly than at first order.
        assert!(richardson(1.0, 1.1, 1.3).is_none());
        assert!(richardson(21.01, 19.28, 18.03).is_none());
        assert!(richardson(1.0, 0.5, 0.25).is_some());
    }
}
