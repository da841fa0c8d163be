//! The subcommands.

mod accuracy;
mod bench;
mod bench_serve;
mod render;
mod run;
mod serve;
pub(crate) mod sweep;

use crate::cli::{BenchCommand, Cli, Command, StudyCommand, SweepArgs};
use anyhow::Context;
use capflow_solver::scene::Scene;
use std::path::Path;
use std::process::ExitCode;

/// Runs the command; `Ok` carries the exit code (a failed run is exit code 3, a bad scene 2).
pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Some(Command::Serve(args)) => serve::serve(args),
        Some(Command::Run(args)) => run::run(args),
        Some(Command::Sweep(args)) => sweep::sweep(args),
        Some(Command::Render(args)) => render::render(args),
        Some(Command::Check { scene }) => check(&scene),
        Some(Command::Study { what: StudyCommand::Stability { quick, out, jobs, cluster } }) => {
            let sweep = find_asset(Path::new("assets/sweeps/stability.json"))?;
            let out = out.or_else(|| Some(Path::new("runs").join("study-stability")));
            // The quick study stops every case at 0.5 s, past C4's peak at the throat (0.365 s).
            let end_time_s = quick.then_some(0.5);
            // A study reports the cases that fail (that is what it is for): exit code 3, a case that did not
            // complete, is success here; a bad sweep file or an I/O error is not.
            let code = sweep::sweep(SweepArgs { sweep, out, jobs, end_time_s, report_only: false, cluster })?;
            Ok(if code == ExitCode::from(3) { ExitCode::SUCCESS } else { code })
        }
        Some(Command::Study {
            what: StudyCommand::Accuracy { case, quick, end_time_s, out, jobs, report_only, cluster },
        }) => accuracy::accuracy(&case, quick, end_time_s, out, jobs, report_only, cluster),
        Some(Command::Bench { what: BenchCommand::Fluid { max_refinement, max_run_refinement } }) => {
            bench::fluid(max_refinement, max_run_refinement)
        }
        Some(Command::Bench { what: BenchCommand::Capsule { cases, end_time_s } }) => {
            bench::capsule(&cases, end_time_s)
        }
        Some(Command::Bench { what: BenchCommand::Serve { repeats } }) => bench_serve::serve(repeats),
        Some(Command::Bench { what: BenchCommand::Render { width, height, repeats } }) => {
            render::bench(width, height, repeats)
        }
        // No subcommand: `serve`, with its defaults and environment variables.
        None => dispatch(<Cli as clap::Parser>::parse_from(["capflow", "serve"])),
    }
}

/// Reads and validates a scene, printing every problem found.
pub fn load_scene(path: Option<&Path>) -> anyhow::Result<Result<Scene, ExitCode>> {
    let (text, name) = match path {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("cannot read the scene {}", p.display()))?,
            p.display().to_string(),
        ),
        // The scene run when none is given: the paper's channel without a capsule.
        None => (capflow_server::assets::NO_CAPSULE_SCENE.to_string(), "the embedded no-capsule scene".to_string()),
    };
    match Scene::from_json_str(&text) {
        Ok(s) => Ok(Ok(s)),
        Err(errors) => {
            eprintln!(
                "error: {name} is not a valid scene ({} problem{}):",
                errors.0.len(),
                if errors.0.len() == 1 { "" } else { "s" }
            );
            for e in errors.errors() {
                eprintln!("  {e}");
            }
            Ok(Err(ExitCode::from(2)))
        }
    }
}

fn check(path: &Path) -> anyhow::Result<ExitCode> {
    let scene = match load_scene(Some(path))? {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    let plan = capflow_solver::plan::Plan::from_scene(&scene);
    outln!("{} is valid. Plan:\n{}", path.display(), serde_json::to_string_pretty(&plan)?);
    let scales = capflow_solver::plan::Scales::of(&scene, &plan);
    outln!("{}", describe_scales(&scales));
    for w in scales.warnings(&plan) {
        outln!("warning: {w}");
    }
    Ok(ExitCode::SUCCESS)
}

/// The scene's numbers, in the units users see (mm, s).
pub fn describe_scales(s: &capflow_solver::plan::Scales) -> String {
    let mut lines = vec![
        "Numbers (at full inflow, in the throat):".to_string(),
        format!(
            "  largest speed U = {:.4} mm/s, smallest element h = {:.4} mm",
            s.velocity_m_per_s * 1e3,
            s.element_m * 1e3
        ),
        format!("  Reynolds rho q / mu = {:.3}", s.reynolds),
    ];
    for (i, (ca, t)) in s.capillary.iter().zip(&s.relaxation_s).enumerate() {
        let mut line = format!("  capsule {}: capillary mu U / E = {ca:.3e}, relaxation mu R / E = {t:.3e} s", i + 1);
        if let Some(k) = s.stiffness.get(i) {
            line.push_str(&format!(", stiffness E h / (mu U R) = {k:.3e}"));
        }
        if let (Some(oh), Some(u)) = (s.ohnesorge.get(i), s.relaxation_speed_m_per_s.get(i)) {
            if *u > 0.0 {
                line.push_str(&format!(", Ohnesorge {oh:.3e}, relaxation speed {:.4} mm/s", u * 1e3));
            }
        }
        lines.push(line);
    }
    if let Some(dt) = s.dt_s {
        let mut line = format!("  step dt = {dt:.3e} s: Courant U dt / h = {:.3}", s.courant.unwrap_or_default());
        if let Some(c) = s.convection {
            line.push_str(&format!(", dt U^2 / nu = {c:.3}"));
        }
        if let Some(c) = s.relaxation_convection.filter(|c| *c > 0.0) {
            line.push_str(&format!(", dt U_r^2 / nu = {c:.3} (relaxation)"));
        }
        if let Some(l) = s.explicit_coupling_limit_s {
            line.push_str(&format!(", explicit coupling limit mu h / E = {l:.1e} s"));
        }
        lines.push(line);
        if let Some(cap) = s.membrane_courant_step_s {
            lines.push(format!(
                "  membrane Courant cap: a step moves a membrane point at most {} of its column; at U across the \
                 smallest column ({:.4} mm) that is {cap:.3e} s{}",
                capflow_solver::plan::scales::MEMBRANE_COURANT,
                s.column_m * 1e3,
                if cap < dt { ": steps shorter than dt where a capsule moves that fast" } else { ", above dt" }
            ));
        }
    }
    lines.join("\n")
}

/// A file of the repository (`assets/...`), looked for from the working directory up: a study reads its sweep
/// and scenes from the checkout it is run in.
fn find_asset(relative: &Path) -> anyhow::Result<std::path::PathBuf> {
    let here = std::env::current_dir()?;
    here.ancestors().map(|d| d.join(relative)).find(|p| p.is_file()).with_context(|| {
        format!("no {} in {} or a folder above it: run from the repository", relative.display(), here.display())
    })
}
