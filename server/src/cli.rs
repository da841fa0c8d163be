//! The command line: one subcommand per front end of the solver.

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// capflow: soft capsules squeezing through a constricted micro-channel (FEM + immersed boundary).
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run one scene to its end time and write its run folder (log.csv, summary.json, scene.json, vtk/).
    Run(RunArgs),
    /// Check a scene file and print the plan it leads to, without running it.
    Check {
        /// The scene file (JSON).
        scene: PathBuf,
    },
    /// Measure the solver's cost: assembly, factorisation, solve, memory and wall time per mesh.
    Bench {
        /// What to measure.
        #[arg(value_enum)]
        what: BenchTarget,
        /// Largest refinement of the paper mesh to include (1, 2, 4 or 8).
        #[arg(long, default_value_t = 8)]
        max_refinement: usize,
        /// Largest refinement for which one second of the ramped flow is also simulated (it takes longest).
        #[arg(long, default_value_t = 4)]
        max_run_refinement: usize,
    },
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The scene file (JSON). Without it, the paper's channel without a capsule (assets/scenes/no-capsule.json,
    /// embedded in the binary).
    pub scene: Option<PathBuf>,
    /// The run folder to write; default `runs/<scene name>`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Write a VTK series (vtk/series.pvd, one .vtu per frame) for ParaView, whatever the scene says.
    #[arg(long)]
    pub vtk: bool,
    /// Override the scene's end time (s).
    #[arg(long)]
    pub end_time_s: Option<f64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum BenchTarget {
    /// The flow solver on the paper mesh and its refinements.
    Fluid,
}
