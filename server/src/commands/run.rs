//! `capflow run`: one scene to its end, with its progress on stderr, into a run folder; `capflow run --resume
//! DIR`: a run folder continued from its checkpoint.

use crate::cli::RunArgs;
use anyhow::Context;
use capflow_server::runs::history::FrameKeeper;
use capflow_solver::output::RunFolder;
use capflow_solver::run::{Checkpoint, CheckpointError, Observer, RunStatus, Simulation, StepRecord, CHECKPOINT_FILE};
use capflow_solver::scene::Scene;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Wall time between two progress lines when stderr is not a terminal (s): often enough that a batch job's log
/// shows the run is alive, seldom enough that a long run's log stays short.
const LINE_INTERVAL_S: f64 = 3.0;

/// How the run's progress is shown on stderr.
enum Progress {
    /// `--quiet`: nothing.
    Quiet,
    /// A terminal: a bar with the simulated time, dp and dt, redrawn in place.
    Bar(ProgressBar),
    /// Not a terminal (a pipe, a file, a batch job's log), where a bar is not drawn: one plain line at the first
    /// step and then every [`LINE_INTERVAL_S`] of wall time; the wall time of the last one printed.
    Lines(Option<f64>),
}

impl Progress {
    fn new(quiet: bool) -> Self {
        if quiet {
            return Progress::Quiet;
        }
        if !std::io::stderr().is_terminal() {
            return Progress::Lines(None);
        }
        let bar = ProgressBar::new(1000);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Progress::Bar(bar)
    }

    fn finish(&self) {
        if let Progress::Bar(bar) = self {
            bar.finish_and_clear();
        }
    }
}

impl Observer for Progress {
    fn step(&mut self, sim: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        match self {
            Progress::Quiet => {}
            Progress::Bar(bar) => {
                bar.set_position((r.time_s / sim.end_time() * 1000.0).round() as u64);
                bar.set_message(format!(
                    "t = {:.4} s  dp = {:.5} Pa  dt = {:.2e} s",
                    r.time_s, r.pressure_drop_pa, r.dt_s
                ));
            }
            Progress::Lines(last) => {
                if last.is_none_or(|t| r.wall_time_s - t >= LINE_INTERVAL_S) {
                    *last = Some(r.wall_time_s);
                    // A closed stderr must not stop the run: its results are in its folder.
                    let _ = writeln!(
                        std::io::stderr(),
                        "progress: t = {:.4} s of {:.4} s ({:.0}%), step {}, dt = {:.2e} s, dp = {:.5} Pa, wall {:.1} s",
                        r.time_s,
                        sim.end_time(),
                        100.0 * r.time_s / sim.end_time(),
                        r.step,
                        r.dt_s,
                        r.pressure_drop_pa,
                        r.wall_time_s
                    );
                }
            }
        }
        Ok(())
    }
}

pub fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    if let Some(dir) = args.resume.clone() {
        return resume(&dir, args);
    }
    let mut scene = match super::load_scene(args.scene.as_deref())? {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if let Some(preset) = args.preset {
        preset.apply(&mut scene);
        if let Err(errors) = scene.validate() {
            eprintln!("error: --preset {} makes the scene invalid:\n{errors}", preset.name());
            return Ok(ExitCode::from(2));
        }
        eprintln!("capflow run: preset {}: {}", preset.name(), preset.describe());
    }
    if let Err(code) = set_end_time(&mut scene, args.end_time_s) {
        return Ok(code);
    }
    let name = if scene.name.is_empty() { "run".to_string() } else { scene.name.clone() };
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&name));
    let plan = capflow_solver::plan::Plan::from_scene(&scene);
    for w in capflow_solver::plan::Scales::of(&scene, &plan).warnings(&plan) {
        eprintln!("capflow run: warning: {w}");
    }
    execute(Simulation::new(scene), &name, &out, &args, false)
}

/// Sets the scene's end time to `--end-time-s`, when given; exit code 2 when that makes it invalid.
fn set_end_time(scene: &mut Scene, end_time_s: Option<f64>) -> Result<(), ExitCode> {
    if let Some(t) = end_time_s {
        scene.numerics.end_time_s = t;
        if let Err(errors) = scene.validate() {
            eprintln!("error: --end-time-s {t} makes the scene invalid:\n{errors}");
            return Err(ExitCode::from(2));
        }
    }
    Ok(())
}

/// `--resume DIR`: the run in `dir` continued from its checkpoint with its scene, to the scene's end time or
/// `--end-time-s`. Exit code 2, naming the file and what is wrong, when there is no checkpoint, the scene or
/// the checkpoint cannot be read, or they do not match; success without touching the folder when the
/// checkpoint is at the end time already.
fn resume(dir: &Path, args: RunArgs) -> anyhow::Result<ExitCode> {
    let scene_path = dir.join("scene.json");
    let checkpoint_path = dir.join(CHECKPOINT_FILE);
    if !scene_path.exists() {
        eprintln!("error: cannot resume {}: it has no scene.json (is it a run folder?)", dir.display());
        return Ok(ExitCode::from(2));
    }
    let mut scene = match super::load_scene(Some(&scene_path))? {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    let checkpoint = match Checkpoint::read(&checkpoint_path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: cannot resume {}: {e}", dir.display());
            return Ok(ExitCode::from(2));
        }
    };
    if let Err(code) = set_end_time(&mut scene, args.end_time_s) {
        return Ok(code);
    }
    let (time_s, steps) = (checkpoint.time_s, checkpoint.steps);
    let sim = match Simulation::from_checkpoint(scene, checkpoint) {
        Ok(sim) => sim,
        Err(e @ (CheckpointError::SceneMismatch { .. } | CheckpointError::PlanMismatch { .. })) => {
            eprintln!(
                "error: cannot resume {}: {} does not match {}: {e}",
                dir.display(),
                scene_path.display(),
                checkpoint_path.display()
            );
            return Ok(ExitCode::from(2));
        }
        Err(e) => {
            eprintln!("error: cannot resume {} from {}: {e}", dir.display(), checkpoint_path.display());
            return Ok(ExitCode::from(2));
        }
    };
    if sim.is_finished() {
        outln!(
            "nothing to do: the checkpoint of {} is at t = {time_s:.6} s, the end time {} s (--end-time-s takes the \
             run further)",
            dir.display(),
            sim.end_time()
        );
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "capflow run: resuming {} from its checkpoint at t = {time_s:.6} s (step {steps}) to {} s",
        dir.display(),
        sim.end_time()
    );
    let name = if sim.scene.name.is_empty() { "run".to_string() } else { sim.scene.name.clone() };
    execute(sim, &name, dir, &args, true)
}

/// Runs `sim` to its end into the run folder `out`, its progress on stderr, and prints how it ended; exit code
/// 3 unless it completed.
fn execute(mut sim: Simulation, name: &str, out: &Path, args: &RunArgs, resumed: bool) -> anyhow::Result<ExitCode> {
    let vtk = args.vtk || sim.plan.vtk;
    let frame = sim.plan.frame_interval_s;
    let p = sim.problem();
    eprintln!(
        "capflow run: {name}: {} x {} elements, {} unknowns, {} -> {}",
        p.mesh.nx,
        p.mesh.ny,
        p.n_dofs(),
        if sim.plan.inertia { "Navier-Stokes" } else { "Stokes" },
        sim.plan.time.name()
    );
    let mut folder = RunFolder::new(out, vtk, frame);
    let mut progress = Progress::new(args.quiet);
    let mut keeper = if args.no_frames {
        None
    } else {
        Some(
            FrameKeeper::open(out, &sim, resumed)
                .with_context(|| format!("cannot keep frames in {}", out.display()))?,
        )
    };
    let outcome = match keeper.as_mut() {
        Some(k) => sim.run(&mut [&mut folder, &mut progress, k], None),
        None => sim.run(&mut [&mut folder, &mut progress], None),
    };
    progress.finish();
    outln!(
        "{:?}: {}\n  steps {}, wall time {:.2} s, peak dp {:.6} Pa at t = {:.4} s, final dp {:.6} Pa\n  \
         factorisations {} (symbolic {}), solves {}, Newton iterations {}, rejected steps {}\n  written to {}",
        outcome.status,
        outcome.reason,
        outcome.steps,
        outcome.wall_time_s,
        outcome.peak_pressure_drop_pa,
        outcome.peak_time_s,
        outcome.final_pressure_drop_pa,
        outcome.counters.numeric_factorisations,
        outcome.counters.symbolic_factorisations,
        outcome.counters.solves,
        outcome.counters.newton_iterations,
        outcome.counters.steps_rejected,
        out.display()
    );
    for w in &outcome.warnings {
        outln!("  warning: {w}");
    }
    Ok(if outcome.status == RunStatus::Completed { ExitCode::SUCCESS } else { ExitCode::from(3) })
}
