//! The subcommands.

mod bench;
mod bench_serve;
mod run;
mod serve;
mod sweep;

use crate::cli::{BenchCommand, Cli, Command};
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
        Some(Command::Check { scene }) => check(&scene),
        Some(Command::Bench { what: BenchCommand::Fluid { max_refinement, max_run_refinement } }) => {
            bench::fluid(max_refinement, max_run_refinement)
        }
        Some(Command::Bench { what: BenchCommand::Serve { repeats } }) => bench_serve::serve(repeats),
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
    Ok(ExitCode::SUCCESS)
}
