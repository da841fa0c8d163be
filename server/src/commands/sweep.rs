//! `capflow sweep SWEEP.json`: run a list of cases on several threads, then tabulate and plot them.
//!
//! In order: load the sweep file and every case's scene with its overrides ([`file::load`]), run the cases on
//! `--jobs` threads, each into its run folder `DIR/<case>/` (one progress line per case), then read the
//! folders back ([`results::read_case`]) and write `results.md`, `results.csv`, the figures
//! ([`plot::figure`]) and `sweep-run.json` (the sweep as run and its wall time). `--report-only` skips the
//! runs and rebuilds the report from the folders already there.
//!
//! Exit codes: 0 every case completed, 1 an I/O error, 2 an invalid sweep file or scene, 3 a case that did not
//! complete (the report is still written).

mod file;
pub(super) mod plot;
pub(crate) mod results;
mod slurm;

use crate::cli::{Scheduler, SweepArgs};
use anyhow::Context;
use capflow_server::runs::history::FrameKeeper;
use capflow_solver::output::RunFolder;
use capflow_solver::run::{Observer, RunStatus, Simulation, StepRecord};
use file::{Case, Sweep};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

pub fn sweep(args: SweepArgs) -> anyhow::Result<ExitCode> {
    let sweep = match file::load(&args.sweep, args.end_time_s) {
        Ok(s) => s,
        Err(errors) => {
            eprintln!(
                "error: {} is not a valid sweep ({} problem{}):",
                args.sweep.display(),
                errors.len(),
                if errors.len() == 1 { "" } else { "s" }
            );
            for e in &errors {
                eprintln!("  {e}");
            }
            return Ok(ExitCode::from(2));
        }
    };
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("sweep-{}", sweep.name)));
    let cluster = &args.cluster;
    if cluster.status {
        return Ok(slurm::print_status(&sweep, &out));
    }
    if cluster.scheduler == Scheduler::Slurm && !args.report_only {
        let indices: Vec<usize> =
            if cluster.resume { slurm::to_resume(&sweep, &out) } else { (0..sweep.cases.len()).collect() };
        if indices.is_empty() {
            outln!("nothing to resubmit: every case has completed or is pending or running (--status lists them)");
            return Ok(ExitCode::SUCCESS);
        }
        return slurm::hand_over(&sweep, &out, &indices, cluster, cluster.submit || cluster.resume);
    }
    if cluster.resume || cluster.submit {
        eprintln!("error: --resume and --submit hand cases to Slurm: add --scheduler slurm");
        return Ok(ExitCode::from(2));
    }
    let timing = if args.report_only {
        anyhow::ensure!(out.is_dir(), "--report-only: there is no sweep folder {} to report on", out.display());
        read_timing(&out)
    } else {
        std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
        let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
        let started = Instant::now();
        run_all(&sweep, &out, jobs);
        let timing =
            results::SweepTiming { wall_time_s: started.elapsed().as_secs_f64(), jobs, end_time_s: args.end_time_s };
        write_timing(&out, &args.sweep, &sweep, &timing)?;
        Some(timing)
    };
    report(&sweep, &out, timing.as_ref())
}

/// Shows a case's simulated time and pressure drop as it runs.
struct Progress(ProgressBar);

impl Observer for Progress {
    fn step(&mut self, sim: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        self.0.set_position((r.time_s / sim.end_time() * 1000.0).round() as u64);
        self.0.set_message(format!("t = {:.3} s  dp = {:.5} Pa  step {}", r.time_s, r.pressure_drop_pa, r.step));
        Ok(())
    }
}

/// Runs every case, `jobs` at once, each on its own thread with a one-core solver; a case that fails does not
/// stop the others.
fn run_all(sweep: &Sweep, out: &Path, jobs: usize) {
    // Each case is one sequential solver: the cores are shared out between cases, not within one.
    faer::set_global_parallelism(faer::Par::Seq);
    let jobs = jobs.min(sweep.cases.len());
    eprintln!("capflow sweep {}: {} cases, {jobs} at once, into {}", sweep.name, sweep.cases.len(), out.display());
    let bars = MultiProgress::new();
    let width = sweep.cases.iter().map(|c| c.name.len()).max().unwrap_or(0);
    let style = ProgressStyle::with_template(&format!(
        "{{prefix:>{width}}} {{elapsed:>4}} [{{bar:25}}] {{percent:>3}}% {{msg}}"
    ))
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    let lines: Vec<ProgressBar> = sweep
        .cases
        .iter()
        .map(|c| {
            let bar = bars.add(ProgressBar::new(1000).with_style(style.clone()).with_prefix(c.name.clone()));
            bar.set_message("waiting");
            bar
        })
        .collect();
    // Without a terminal the bars are hidden: say when each case starts and ends instead.
    let say = |line: String| {
        if bars.is_hidden() {
            eprintln!("{line}");
        }
    };
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = sweep.cases.get(i) else { break };
                lines[i].reset_elapsed();
                lines[i].set_message("setting up");
                say(format!("  {}: started", case.name));
                let line = run_case(case, &out.join(&case.name), &lines[i]);
                say(format!("  {}: {line}", case.name));
                lines[i].finish_with_message(line);
            });
        }
    });
}

/// Runs one case into its folder; returns the line that says how it ended.
fn run_case(case: &Case, dir: &Path, bar: &ProgressBar) -> String {
    let scene = case.scene.clone();
    let mut sim = Simulation::new(scene);
    let mut folder = RunFolder::new(dir, sim.plan.vtk, sim.plan.frame_interval_s);
    let mut progress = Progress(bar.clone());
    let base = crate::alloc::thread_reset_peak();
    // Each case keeps its frames, for the report's filmstrip and for `capflow render`.
    let o = match FrameKeeper::open(dir, &sim, false) {
        Ok(mut keeper) => sim.run(&mut [&mut folder, &mut progress, &mut keeper], None),
        Err(e) => {
            bar.println(format!("{}: cannot keep frames in {}: {e}", case.name, dir.display()));
            sim.run(&mut [&mut folder, &mut progress], None)
        }
    };
    // The case's own heap peak, beside its summary, for the sweep's table and the studies.
    let memory = serde_json::json!({ "peak_heap_bytes": crate::alloc::thread_peak_bytes(base) });
    if let Err(e) = std::fs::write(dir.join(results::MEMORY_FILE), memory.to_string()) {
        bar.println(format!("{}: cannot write {}: {e}", case.name, results::MEMORY_FILE));
    }
    let status = match o.status {
        RunStatus::Completed => "completed".to_string(),
        _ => format!("{:?}: {}", o.status, o.reason).to_lowercase(),
    };
    format!(
        "{status} in {:.1} s, {} steps, peak dp {:.5} Pa at t = {:.3} s",
        o.wall_time_s, o.steps, o.peak_pressure_drop_pa, o.peak_time_s
    )
}

/// Records the sweep as run, so that `--report-only` can say how long it took.
fn write_timing(out: &Path, path: &Path, sweep: &Sweep, t: &results::SweepTiming) -> anyhow::Result<()> {
    let record = json!({
        "sweep_file": path.display().to_string(),
        "sweep": sweep.file,
        "scenes": sweep.cases.iter().map(|c| c.scene_path.display().to_string()).collect::<Vec<_>>(),
        "jobs": t.jobs,
        "end_time_s_override": t.end_time_s,
        "wall_time_s": t.wall_time_s,
    });
    let p = out.join("sweep-run.json");
    std::fs::write(&p, serde_json::to_string_pretty(&record)?).with_context(|| format!("cannot write {}", p.display()))
}

fn read_timing(out: &Path) -> Option<results::SweepTiming> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("sweep-run.json")).ok()?).ok()?;
    Some(results::SweepTiming {
        wall_time_s: v["wall_time_s"].as_f64()?,
        jobs: v["jobs"].as_u64()? as usize,
        end_time_s: v["end_time_s_override"].as_f64(),
    })
}

/// Reads the run folders and writes the tables and figures; the exit code says whether every case completed.
fn report(sweep: &Sweep, out: &Path, timing: Option<&results::SweepTiming>) -> anyhow::Result<ExitCode> {
    let data: Vec<results::CaseData> =
        sweep.cases.iter().map(|c| results::read_case(&out.join(&c.name), &c.name)).collect();
    for d in data.iter().filter(|d| d.status == "missing") {
        eprintln!("warning: case {}: {}", d.name, d.reason);
    }
    let rows = results::rows(sweep, &data);
    let mut written = Vec::new();
    for f in &sweep.figures {
        let svg = plot::figure(f, &sweep.cases, &data).with_context(|| format!("cannot draw {}", f.file))?;
        let p = out.join(&f.file);
        std::fs::write(&p, svg).with_context(|| format!("cannot write {}", p.display()))?;
        written.push(f.file.clone());
    }
    let mut md = results::markdown(sweep, &rows, timing, &written);
    md.push_str(&filmstrips(&data, out));
    for (name, text) in [("results.md", md.clone()), ("results.csv", results::csv(&rows))] {
        let p = out.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
    }
    outln!("{md}");
    outln!("written to {}: results.md, results.csv, {}", out.display(), written.join(", "));
    let all_done = rows.iter().all(|r| r.status == "completed");
    Ok(if all_done { ExitCode::SUCCESS } else { ExitCode::from(3) })
}

/// Width of a filmstrip's panels in the reports (pixels).
const FILMSTRIP_WIDTH_PX: u32 = 960;

/// Draws each case's filmstrip (`filmstrips/<case>.png`: its kept frames at the start, halfway, at the peak dp and
/// at the end, on one colour scale) and returns the report's section that shows them; without a graphics adapter
/// the section says why there are none.
fn filmstrips(data: &[results::CaseData], out: &Path) -> String {
    use capflow_server::picture::{filmstrip, KeptFrames};
    let mut md = String::from("\n## Filmstrips\n\n");
    let renderer = match capflow_render::Renderer::new() {
        Ok(r) => r,
        Err(e) => {
            md.push_str(&format!("Not drawn: {e}.\n"));
            return md;
        }
    };
    let dir = out.join("filmstrips");
    if let Err(e) = std::fs::create_dir_all(&dir) {
        md.push_str(&format!("Not drawn: cannot create {}: {e}.\n", dir.display()));
        return md;
    }
    md.push_str("Each case's kept frames at the start, halfway, at the peak dp and at the end (pressure, one colour range per case: the widest 2-98 % of its panels).\n\n");
    for d in data {
        let Ok(kept) = KeptFrames::open(&out.join(&d.name)) else {
            md.push_str(&format!("- {}: no kept frames\n", d.name));
            continue;
        };
        let end = kept.entries().last().map_or(0.0, |e| e.time_s);
        let peak = d
            .summary
            .as_ref()
            .and_then(|s| s["extra_pressure_time_s"].as_f64().or(s["peak_time_s"].as_f64()))
            .unwrap_or(0.5 * end);
        let mut times = vec![0.0, 0.5 * end, peak, end];
        times.sort_by(f64::total_cmp);
        times.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        let style = capflow_render::Style { width_px: FILMSTRIP_WIDTH_PX, ..Default::default() };
        let file = dir.join(format!("{}.png", d.name));
        let drawn = filmstrip(&renderer, &kept, &times, &style, true)
            .and_then(|(image, shown)| Ok((image.png().map_err(|e| e.to_string())?, shown)))
            .and_then(|(png, shown)| std::fs::write(&file, png).map(|_| shown).map_err(|e| e.to_string()));
        match drawn {
            Ok(shown) => {
                let t: Vec<String> = shown.iter().map(|t| format!("{t:.3}")).collect();
                md.push_str(&format!(
                    "### {}\n\nt = {} s\n\n![{}](filmstrips/{}.png)\n\n",
                    d.name,
                    t.join(", "),
                    d.name,
                    d.name
                ));
            }
            Err(e) => md.push_str(&format!("- {}: not drawn: {e}\n", d.name)),
        }
    }
    md
}
