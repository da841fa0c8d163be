//! The command line: one subcommand per front end of the solver; no subcommand means `serve`.

use clap::{Parser, Subcommand};
use std::net::IpAddr;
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
    /// Serve the page and the API (the default): watch case C4 run at once, start others with E and d.
    Serve(ServeArgs),
    /// Run one scene to its end time and write its run folder (log.csv, summary.json, scene.json,
    /// checkpoint.json, vtk/); or, with --resume, continue a run folder from its checkpoint.
    Run(RunArgs),
    /// Run the cases of a sweep file on several threads, then write a results table (Markdown, CSV) and plots.
    Sweep(SweepArgs),
    /// Draw pictures of a run from the frames it keeps (DIR/frames.bin) with wgpu, no browser needed: a
    /// filmstrip of chosen times in one PNG, or a numbered PNG sequence (and an MP4 where ffmpeg is installed).
    Render(RenderArgs),
    /// Check a scene file and print the plan it leads to, without running it.
    Check {
        /// The scene file (JSON).
        scene: PathBuf,
    },
    /// Run a study: `study stability`, the hard cases (assets/sweeps/stability.json); `study accuracy`, the
    /// refinement ladders of a Table 1 case.
    Study {
        /// Which study.
        #[command(subcommand)]
        what: StudyCommand,
    },
    /// Measure what things cost (`bench fluid`: the solver per mesh; `bench serve`: the server's stream).
    Bench {
        /// What to measure.
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// The hard cases around C4 (stiff membranes, large capsules, fast flows, a large step, the explicit
    /// coupling, two capsules, a wall, a moving wall, an ellipse in still water): each case's status, reason,
    /// steps, refused steps, area change, peak dp and wall time, in results.md and results.csv, and dp.svg.
    Stability {
        /// Each case to 0.5 s instead of 1 s: past C4's peak at the throat (0.365 s), for a quick look or a test.
        #[arg(long)]
        quick: bool,
        /// The folder of the run folders and the report; default `runs/study-stability`.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Cases run at once, each on one core. Default: the number of cores.
        #[arg(long, short)]
        jobs: Option<usize>,
        /// Where the cases run, and Slurm's options (as for `capflow sweep`).
        #[command(flatten)]
        cluster: ClusterArgs,
    },
    /// What the peak dp's accuracy costs: ladders of the time step, the membrane's point spacing, the uniform
    /// mesh and the mesh graded towards the walls
    /// for one Table 1 case, each level's peak, peak time, final centroid and dp at 0.3 s, its error against the
    /// ladder's Richardson estimate with the observed order, wall time, steps and factorisations; accuracy.md,
    /// accuracy.csv and accuracy.svg (error against wall time, log-log, the Pareto front marked).
    Accuracy {
        /// The case: a scene of assets/scenes (c1, c2, c4, c5).
        #[arg(long, default_value = "c4")]
        case: String,
        /// Coarser ladders, each run to 0.45 s (past C4's peak): under two minutes on two cores. Without it the
        /// mesh ladder's finest level, the paper mesh x4, takes most of an hour for 1 s of flow on this machine.
        #[arg(long)]
        quick: bool,
        /// Every run to this time (s) instead of the scene's end time (or --quick's 0.45 s).
        #[arg(long)]
        end_time_s: Option<f64>,
        /// The folder of the run folders and the report; default `runs/study-accuracy-<case>`.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Runs at once, each on one core. Default: the number of cores.
        #[arg(long, short)]
        jobs: Option<usize>,
        /// Run nothing: rebuild the report, the CSV, the figure and presets.json from the run folders in --out.
        #[arg(long)]
        report_only: bool,
        /// Where the runs go, and Slurm's options (as for `capflow sweep`); with Slurm, the report is built by a
        /// later `--report-only` once the tasks are done.
        #[command(flatten)]
        cluster: ClusterArgs,
    },
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// The flow solver on the paper mesh and its refinements: assembly, factorisation, solve, memory, wall time.
    Fluid {
        /// Largest refinement of the paper mesh to include (1, 2, 4 or 8).
        #[arg(long, default_value_t = 8)]
        max_refinement: usize,
        /// Largest refinement for which one second of the ramped flow is also simulated (it takes longest).
        #[arg(long, default_value_t = 4)]
        max_run_refinement: usize,
    },
    /// C4 on the paper mesh, twice as fine, and the resolution presets: wall time, steps per second, simulated
    /// seconds per wall second, and the share of each phase of a step.
    Capsule {
        /// The meshes and steps, comma-separated: draft, paper, paper-x2, standard, fine, reference; a case with
        /// "+whole" factorises the whole coupled matrix at every step instead of the membranes' window.
        #[arg(long, value_delimiter = ',', default_value = "paper,paper-x2,standard,fine")]
        cases: Vec<String>,
        /// Simulated time of each run (s).
        #[arg(long, default_value_t = 1.0)]
        end_time_s: f64,
    },
    /// Pictures (wgpu): one C4 frame at 1920 x 540 (triangles, drawing and read-back, PNG), and a 100-frame
    /// sequence of C4's second, as `capflow render --every` draws it.
    Render {
        /// Width of the pictures (pixels).
        #[arg(long, default_value_t = 1920)]
        width: u32,
        /// Height of the pictures (pixels).
        #[arg(long, default_value_t = 540)]
        height: u32,
        /// Draws of the single frame; the table shows the fastest and the median.
        #[arg(long, default_value_t = 10)]
        repeats: usize,
    },
    /// The server: frames per second delivered to a client, solver steps per second with 0, 1 and 5 clients
    /// and with a client that never reads (one process, so the ratios are meaningful).
    Serve {
        /// Runs of each configuration; the table shows the fastest (the least disturbed by other load).
        #[arg(long, default_value_t = 2)]
        repeats: usize,
    },
}

#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Address to bind; a non-loopback address also needs --allow-remote.
    #[arg(long, env = "CAPFLOW_ADDR", default_value = "127.0.0.1")]
    pub addr: IpAddr,
    /// Port; 0 picks a free one (the URL printed says which).
    #[arg(long, env = "CAPFLOW_PORT", default_value_t = 8080)]
    pub port: u16,
    /// Folder of the run folders (one per run, kept across restarts).
    #[arg(long, env = "CAPFLOW_DATA_DIR", default_value = "runs")]
    pub data_dir: PathBuf,
    /// Simulations run at once; more are queued. Default: the number of cores.
    #[arg(long)]
    pub max_runs: Option<usize>,
    /// Allow binding an address other than loopback: anyone who reaches it can start runs. The server then
    /// answers to any Host name unless --allowed-host lists them.
    #[arg(long)]
    pub allow_remote: bool,
    /// With --allow-remote: a host name (or IP) the server answers to besides the loopback names and the bound
    /// address, any port; repeatable. Requests for other names get 421 (a guard against DNS rebinding).
    #[arg(long = "allowed-host", value_name = "NAME")]
    pub allowed_hosts: Vec<String>,
    /// The most the data directory may hold (GB, 10^9 bytes): new runs are refused (507) while it holds more,
    /// counting the VTK output a new run would write.
    #[arg(long, env = "CAPFLOW_MAX_DATA_GB", default_value_t = capflow_server::runs::disk::DEFAULT_MAX_DATA_GB)]
    pub max_data_gb: f64,
    /// Do not start case C4 at start-up (it is started only when the data directory has no runs).
    #[arg(long)]
    pub no_default_run: bool,
}

/// A preset by name, for `--preset`.
fn parse_preset(name: &str) -> Result<capflow_solver::scene::Preset, String> {
    capflow_solver::scene::Preset::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = capflow_solver::scene::Preset::ALL.iter().map(|p| p.name()).collect();
        format!("unknown preset {name:?}: one of {}", names.join(", "))
    })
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
    /// Override the scene's end time (s); with --resume, take the run on to this time.
    #[arg(long)]
    pub end_time_s: Option<f64>,
    /// No progress: neither the bar (stderr a terminal) nor the plain line every 3 s (stderr a pipe or file).
    #[arg(long, short)]
    pub quiet: bool,
    /// Replace the scene's mesh and time step by a resolution preset's: draft, paper, standard, fine or reference (their
    /// measured cost and error are in assets/presets.json and the README).
    #[arg(long, value_name = "NAME", value_parser = parse_preset, conflicts_with = "resume")]
    pub preset: Option<capflow_solver::scene::Preset>,
    /// Continue the run in this folder from its checkpoint (DIR/checkpoint.json) with its scene
    /// (DIR/scene.json), to the scene's end time or --end-time-s: the log is cut back to the checkpoint's step
    /// and goes on, the summary rewritten.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "out"])]
    pub resume: Option<PathBuf>,
    /// Keep no frames on disk (DIR/frames.bin, one per frame interval: 4.6 MB for C4's second on its mesh),
    /// which `capflow render` and the reports' filmstrips draw from.
    #[arg(long)]
    pub no_frames: bool,
}

/// The field `capflow render` colours the channel by.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum FieldArg {
    /// Pressure (Pa), per element, with each capsule's jump inside its membrane.
    Pressure,
    /// Speed |u| (mm/s).
    Speed,
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// The run folder (its scene.json and frames.bin).
    pub dir: PathBuf,
    /// Simulated times (s), comma-separated: one panel each, the kept frame nearest to it, stacked top to bottom
    /// into one PNG (`--times 0,0.2,0.365,0.999`: the paper's Fig. 4 for C4). Default: the last frame.
    #[arg(long, value_delimiter = ',', conflicts_with = "every")]
    pub times: Vec<f64>,
    /// A picture every DT seconds of simulated time (the kept frame nearest to each), numbered PNGs in the folder
    /// --out, and run.mp4 there where ffmpeg is installed.
    #[arg(long, value_name = "DT")]
    pub every: Option<f64>,
    /// The PNG file (--times; default DIR/filmstrip.png) or the folder (--every; default DIR/pictures).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Width of each picture (pixels).
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    /// Height of each picture (pixels); default: the channel's aspect ratio.
    #[arg(long)]
    pub height: Option<u32>,
    /// The field under the colour map.
    #[arg(long, value_enum, default_value = "pressure")]
    pub field: FieldArg,
    /// The colour range, MIN,MAX in the field's unit; default: the widest 2-98 % range of the frames drawn.
    #[arg(long, value_name = "MIN,MAX", value_delimiter = ',', num_args = 2, allow_negative_numbers = true)]
    pub range: Vec<f64>,
    /// Colour the membranes by their segments' tension (N/m), with a second colour bar.
    #[arg(long)]
    pub tension: bool,
    /// Each picture on its own frame's 2-98 % range and arrow scale, instead of one scale for all of them.
    #[arg(long, conflicts_with = "range")]
    pub per_frame_scale: bool,
    /// No velocity arrows.
    #[arg(long)]
    pub no_arrows: bool,
    /// Frames per second of the MP4 (with --every).
    #[arg(long, default_value_t = 25)]
    pub fps: u32,
}

#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// The sweep file (JSON): its cases (scene, overrides) and figures, e.g. assets/sweeps/table1.json.
    pub sweep: PathBuf,
    /// The folder of the run folders and the report; default `runs/sweep-<sweep name>`.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Cases run at once, each on one core. Default: the number of cores.
    #[arg(long, short)]
    pub jobs: Option<usize>,
    /// Override every scene's end time (s), for a short trial of the whole sweep.
    #[arg(long)]
    pub end_time_s: Option<f64>,
    /// Do not run: rebuild results.md, results.csv and the figures from the run folders already in the folder.
    #[arg(long)]
    pub report_only: bool,
    /// Where the cases run, and Slurm's options.
    #[command(flatten)]
    pub cluster: ClusterArgs,
}

/// Where a sweep's cases run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scheduler {
    /// This machine's cores (`--jobs` at once).
    #[default]
    Local,
    /// A Slurm cluster: one job array, one task per case, each a `capflow run` into the sweep folder.
    Slurm,
}

/// A sweep on a cluster: the scheduler, the job's requests, and following the cases.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ClusterArgs {
    /// Where the cases run: `local` (here) or `slurm` (writes DIR/slurm/sweep.sbatch, a job array).
    #[arg(long, value_enum, default_value = "local")]
    pub scheduler: Scheduler,
    /// With --scheduler slurm: submit the script with sbatch and print the job id (without it the script is
    /// only written).
    #[arg(long)]
    pub submit: bool,
    /// With --scheduler slurm: the partition to run in (default: the cluster's default).
    #[arg(long)]
    pub partition: Option<String>,
    /// With --scheduler slurm: each task's time limit, in Slurm's format (minutes, HH:MM:SS, D-HH:MM:SS).
    /// Default: three times the longest case's expected time (its steps at the cost `capflow bench capsule`
    /// measured, scaled to its mesh) and ten minutes more.
    #[arg(long, value_name = "T")]
    pub time_limit: Option<String>,
    /// With --scheduler slurm: each task's memory, in Slurm's format (e.g. 4G). Default: twice the largest case's
    /// expected peak, at least 1000M.
    #[arg(long, value_name = "M")]
    pub memory: Option<String>,
    /// Run nothing: list each case as pending, running, completed, failed or missing, from its run folder and
    /// from squeue/sacct where they are installed.
    #[arg(long, conflicts_with_all = ["submit", "resume"])]
    pub status: bool,
    /// With --scheduler slurm: resubmit only the failed and missing cases (one new job array).
    #[arg(long)]
    pub resume: bool,
}
