//! `capflow run`: one scene to its end, with a progress bar, into a run folder.

use crate::cli::RunArgs;
use capflow_solver::output::RunFolder;
use capflow_solver::run::{Observer, RunStatus, Simulation, StepRecord};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

/// Shows the simulated time and the pressure drop as the run goes.
struct Progress(ProgressBar);

impl Observer for Progress {
    fn step(&mut self, sim: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        self.0.set_position((r.time_s / sim.end_time() * 1000.0).round() as u64);
        self.0.set_message(format!("t = {:.4} s  dp = {:.5} Pa  dt = {:.2e} s", r.time_s, r.pressure_drop_pa, r.dt_s));
        Ok(())
    }
}

pub fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let mut scene = match super::load_scene(args.scene.as_deref())? {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if let Some(t) = args.end_time_s {
        scene.numerics.end_time_s = t;
        if let Err(errors) = scene.validate() {
            eprintln!("error: --end-time-s {t} makes the scene invalid:\n{errors}");
            return Ok(ExitCode::from(2));
        }
    }
    let name = if scene.name.is_empty() { "run".to_string() } else { scene.name.clone() };
    let out = args.out.unwrap_or_else(|| PathBuf::from("runs").join(&name));
    let vtk = args.vtk || scene.output.vtk;
    let frame = scene.output.frame_interval_s;
    let mut sim = Simulation::new(scene);
    let p = sim.problem();
    eprintln!(
        "capflow run: {name}: {} x {} elements, {} unknowns, {} -> {}",
        p.mesh.nx,
        p.mesh.ny,
        p.n_dofs(),
        if sim.plan.inertia { "Navier-Stokes" } else { "Stokes" },
        sim.plan.time.name()
    );
    let mut folder = RunFolder::new(&out, vtk, frame);
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(1000) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut progress = Progress(bar);
    let outcome = sim.run(&mut [&mut folder, &mut progress], None);
    progress.0.finish_and_clear();
    println!(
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
    Ok(if outcome.status == RunStatus::Completed { ExitCode::SUCCESS } else { ExitCode::from(3) })
}
