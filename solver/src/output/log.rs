//! The run folder: `log.csv`, `summary.json`, `scene.json`, `checkpoint.json`, and optionally `vtk/`.
//!
//! The log is written and flushed row by row, and the summary is rewritten at the start, at most every
//! [`SUMMARY_INTERVAL`] of wall time while the run goes (status `running` and the outcome so far) and at the end,
//! so a run that is killed still leaves everything it computed, and a summary whose status says `running` tells
//! that it was cut off and how far it had got. The checkpoint ([`crate::run::checkpoint`]) is written with the
//! summary after the first step, then with the running summary when its last write is long enough ago
//! ([`CHECKPOINT_COST_FACTOR`]), and at the end whatever the outcome. A simulation restored from a checkpoint continues the folder: the log is cut back to the rows
//! up to the checkpoint and goes on from there, and so does the VTK series. Users read millimetres and
//! seconds; every column names its unit.
//!
//! The log's columns are defined once, in [`STEP_COLUMNS`] and [`CAPSULE_COLUMNS`]: name, number format and
//! field of [`LogRow`]. The writer ([`LogRow::write`]) and the reader ([`LogTable::parse`]) both go through them.

use super::vtk::{write_polylines_vtp, write_vtu, Field, PvdSeries, QuadMesh};
use crate::fem::Q2_NODES;
use crate::plan::Plan;
use crate::run::{Observer, RunOutcome, RunStatus, Simulation, StepRecord, CHECKPOINT_FILE};
use crate::scene::Scene;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The longest wall time between two rewrites of `summary.json` while a run goes: how much progress a killed
/// run's summary can miss, against the cost of serialising the scene and the plan again.
pub const SUMMARY_INTERVAL: Duration = Duration::from_secs(2);

/// A running checkpoint is written with the running summary only once this many times the wall time of its
/// last write has passed since then, so that writing checkpoints costs at most about 1% of a run whatever the
/// size of its state: C4's (0.53 MB, 3 ms) goes with every summary, one of a few seconds on a fine mesh every
/// few minutes.
pub const CHECKPOINT_COST_FACTOR: u32 = 100;

/// How a column's numbers are written: each quantity with the digits it carries.
#[derive(Clone, Copy, Debug)]
enum Format {
    /// Fixed point with this many decimals.
    Fixed(usize),
    /// Exponent notation with this many decimals in the mantissa.
    Exp(usize),
    /// A count, written as an integer.
    Count,
}

/// One column of the log: its name (the unit in it), how it is written, and which field of the row `R` it holds.
/// `get` is `None` for an empty cell, `set` stores a cell read back.
pub struct Column<R> {
    /// The name; capsule columns have `{i}` where the capsule's number stands.
    pub name: &'static str,
    format: Format,
    /// An empty cell is allowed (an estimate that was not made).
    optional: bool,
    get: fn(&R) -> Option<f64>,
    set: fn(&mut R, Option<f64>),
}

/// One row of `log.csv`: one accepted step, in the log's units (s, mm, Pa).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogRow {
    /// Time at the end of the step (s).
    pub time_s: f64,
    /// Step number, from 1.
    pub step: u64,
    /// Step size (s); 0 for a steady solve.
    pub dt_s: f64,
    /// Mean inflow velocity (mm/s).
    pub inflow_velocity_mm_per_s: f64,
    /// Mean inlet pressure minus mean outlet pressure (Pa).
    pub pressure_drop_pa: f64,
    /// Newton iterations of the step (1 for a linear solve).
    pub newton_iterations: u64,
    /// Last Newton residual (N/m per unit width).
    pub residual_n_per_m: f64,
    /// Estimated relative local error of the step; `None` when not estimated (an empty cell).
    pub error_estimate: Option<f64>,
    /// Steps rejected before this one was accepted.
    pub rejected_steps: u64,
    /// Wall time since the run started (s).
    pub wall_time_s: f64,
    /// Each capsule of the scene, in its order; `None` once it has left through the outlet (empty cells).
    pub capsules: Vec<Option<CapsuleRow>>,
}

/// The columns of one capsule in a [`LogRow`] (mm, s, Pa, N/m).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CapsuleRow {
    /// Enclosed area (mm²).
    pub area_mm2: f64,
    /// Area change since t = 0 (%).
    pub area_change_pct: f64,
    /// Perimeter (mm).
    pub perimeter_mm: f64,
    /// Centroid x (mm).
    pub centroid_x_mm: f64,
    /// Centroid y (mm).
    pub centroid_y_mm: f64,
    /// Centroid velocity x over the step (mm/s).
    pub velocity_x_mm_per_s: f64,
    /// Centroid velocity y over the step (mm/s).
    pub velocity_y_mm_per_s: f64,
    /// Taylor deformation of the equivalent ellipse (dimensionless).
    pub taylor_deformation: f64,
    /// Largest segment tension (N/m).
    pub tension_max_n_per_m: f64,
    /// Smallest segment tension (N/m).
    pub tension_min_n_per_m: f64,
    /// Mean pressure inside, at least one element away from the membrane (Pa).
    pub pressure_inside_pa: f64,
    /// Mean pressure outside, within the bounding box grown by half (Pa).
    pub pressure_outside_pa: f64,
    /// Lagrangian points.
    pub points: u64,
    /// Points moved back from a wall so far.
    pub wall_contacts: u64,
    /// Area the exact end-of-step constraint made up so far against the plain one (% of the initial area).
    pub restored_area_pct: f64,
    /// The flow through the membrane (mm^2/s per unit depth; see `crate::coupling::capsule::through_flow`).
    pub through_flow_mm2_per_s: f64,
}

/// A column holding a plain number field of the row, named as the field (after `$prefix`).
macro_rules! column {
    ($field:ident, $format:expr) => {
        column!("", $field, $format)
    };
    ($prefix:literal, $field:ident, $format:expr) => {
        Column {
            name: concat!($prefix, stringify!($field)),
            format: $format,
            optional: false,
            get: |r| Some(r.$field as f64),
            // Counts are written as integers and read back exactly, well below 2^53.
            set: |r, v| r.$field = v.unwrap_or_default() as _,
        }
    };
}

/// The columns of every row, in the order written; units in the names (the fields' names).
pub const STEP_COLUMNS: [Column<LogRow>; 10] = [
    column!(time_s, Format::Fixed(9)),
    column!(step, Format::Count),
    column!(dt_s, Format::Exp(6)),
    column!(inflow_velocity_mm_per_s, Format::Fixed(9)),
    column!(pressure_drop_pa, Format::Exp(9)),
    column!(newton_iterations, Format::Count),
    column!(residual_n_per_m, Format::Exp(3)),
    Column {
        name: "error_estimate",
        format: Format::Exp(3),
        optional: true,
        get: |r| r.error_estimate,
        set: |r, v| r.error_estimate = v,
    },
    column!(rejected_steps, Format::Count),
    column!(wall_time_s, Format::Fixed(4)),
];

/// The columns of each capsule `i` (1-based), appended to [`STEP_COLUMNS`] capsule by capsule.
pub const CAPSULE_COLUMNS: [Column<CapsuleRow>; 16] = [
    column!("capsule{i}_", area_mm2, Format::Exp(9)),
    column!("capsule{i}_", area_change_pct, Format::Exp(6)),
    column!("capsule{i}_", perimeter_mm, Format::Exp(9)),
    column!("capsule{i}_", centroid_x_mm, Format::Fixed(9)),
    column!("capsule{i}_", centroid_y_mm, Format::Fixed(9)),
    column!("capsule{i}_", velocity_x_mm_per_s, Format::Exp(6)),
    column!("capsule{i}_", velocity_y_mm_per_s, Format::Exp(6)),
    column!("capsule{i}_", taylor_deformation, Format::Exp(6)),
    column!("capsule{i}_", tension_max_n_per_m, Format::Exp(6)),
    column!("capsule{i}_", tension_min_n_per_m, Format::Exp(6)),
    column!("capsule{i}_", pressure_inside_pa, Format::Exp(6)),
    column!("capsule{i}_", pressure_outside_pa, Format::Exp(6)),
    column!("capsule{i}_", points, Format::Count),
    column!("capsule{i}_", wall_contacts, Format::Count),
    column!("capsule{i}_", restored_area_pct, Format::Exp(6)),
    column!("capsule{i}_", through_flow_mm2_per_s, Format::Exp(6)),
];

/// The name of a capsule column for capsule `i` (1-based), e.g. `capsule1_area_change_pct`.
pub fn capsule_column_name(column: &Column<CapsuleRow>, i: usize) -> String {
    column.name.replace("{i}", &i.to_string())
}

/// The header of the log of a run with `capsules` capsules.
pub fn log_header(capsules: usize) -> String {
    let mut names: Vec<String> = STEP_COLUMNS.iter().map(|c| c.name.to_string()).collect();
    for i in 1..=capsules {
        names.extend(CAPSULE_COLUMNS.iter().map(|c| capsule_column_name(c, i)));
    }
    names.join(",")
}

fn write_cell<W: Write>(out: &mut W, format: Format, value: Option<f64>) -> std::io::Result<()> {
    match (value, format) {
        (None, _) => Ok(()),
        (Some(v), Format::Fixed(d)) => write!(out, "{v:.d$}"),
        (Some(v), Format::Exp(d)) => write!(out, "{v:.d$e}"),
        (Some(v), Format::Count) => write!(out, "{}", v as u64),
    }
}

impl LogRow {
    /// The row of an accepted step of a run with `capsules` capsules (SI converted to the log's mm).
    pub fn of(r: &StepRecord, capsules: usize) -> Self {
        LogRow {
            time_s: r.time_s,
            step: r.step,
            dt_s: r.dt_s,
            inflow_velocity_mm_per_s: r.inflow_velocity_m_per_s * 1e3,
            pressure_drop_pa: r.pressure_drop_pa,
            newton_iterations: u64::from(r.newton_iterations),
            residual_n_per_m: r.residual,
            error_estimate: r.error_estimate,
            rejected_steps: u64::from(r.rejected),
            wall_time_s: r.wall_time_s,
            capsules: (1..=capsules)
                .map(|number| {
                    let d = r.capsules.iter().find(|d| d.capsule == number)?;
                    let m = &d.membrane;
                    Some(CapsuleRow {
                        area_mm2: m.area_m2 * 1e6,
                        area_change_pct: d.area_change_pct,
                        perimeter_mm: m.perimeter_m * 1e3,
                        centroid_x_mm: m.centroid_m[0] * 1e3,
                        centroid_y_mm: m.centroid_m[1] * 1e3,
                        velocity_x_mm_per_s: d.centroid_velocity_m_per_s[0] * 1e3,
                        velocity_y_mm_per_s: d.centroid_velocity_m_per_s[1] * 1e3,
                        taylor_deformation: m.taylor_deformation,
                        tension_max_n_per_m: m.max_tension_n_per_m,
                        tension_min_n_per_m: m.min_tension_n_per_m,
                        pressure_inside_pa: d.pressure_inside_pa,
                        pressure_outside_pa: d.pressure_outside_pa,
                        points: m.points as u64,
                        wall_contacts: d.wall_contacts,
                        restored_area_pct: d.restored_area_pct,
                        through_flow_mm2_per_s: d.through_flow_m2_per_s * 1e6,
                    })
                })
                .collect(),
        }
    }

    /// Writes the row as one CSV line (with its newline), in the columns of [`log_header`].
    ///
    /// # Errors
    /// When `out` cannot be written.
    pub fn write<W: Write>(&self, out: &mut W) -> std::io::Result<()> {
        for (k, c) in STEP_COLUMNS.iter().enumerate() {
            if k > 0 {
                out.write_all(b",")?;
            }
            write_cell(out, c.format, (c.get)(self))?;
        }
        for capsule in &self.capsules {
            for c in &CAPSULE_COLUMNS {
                out.write_all(b",")?;
                // A capsule that has left through the outlet has no diagnostics: its cells stay empty.
                write_cell(out, c.format, capsule.as_ref().and_then(c.get))?;
            }
        }
        out.write_all(b"\n")
    }
}

/// A log that could not be read: where and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("log line {line}: {message}")]
pub struct LogError {
    /// Line of the file (1-based; 1 is the header).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// `log.csv` read back: every complete row, columns found by name in the header (their order and any other
/// columns do not matter), the number of capsules from the capsule columns present.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogTable {
    /// Capsules in the log (capsule columns `capsule1_...` to `capsule{n}_...`).
    pub capsules: usize,
    /// The rows, in the file's order.
    pub rows: Vec<LogRow>,
}

impl LogTable {
    /// Reads and parses the log at `path`.
    ///
    /// # Errors
    /// When the file cannot be read, or [`LogTable::parse`] fails (as `InvalidData`).
    pub fn read(path: &Path) -> std::io::Result<LogTable> {
        let text = std::fs::read_to_string(path)?;
        LogTable::parse(&text).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
    }

    /// Parses a log's text. A last line without its newline was cut short by a killed run and is left out.
    ///
    /// # Errors
    /// [`LogError`] for a missing column, a row with the wrong number of cells, a cell that is not a number,
    /// an empty cell where one is required, or a capsule with some cells empty and some not.
    pub fn parse(text: &str) -> Result<LogTable, LogError> {
        let mut lines: Vec<&str> = text.split('\n').collect();
        // After the last newline: "" for a complete file, else the row being written when the run was killed.
        lines.pop();
        let err = |line: usize, message: String| LogError { line, message };
        let Some(header) = lines.first() else { return Err(err(1, "the log is empty (no header)".into())) };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |name: &str| names.iter().position(|n| *n == name);
        let step_cells = STEP_COLUMNS
            .iter()
            .map(|c| find(c.name).ok_or_else(|| err(1, format!("no column {}", c.name))))
            .collect::<Result<Vec<usize>, _>>()?;
        let mut capsule_cells: Vec<Vec<usize>> = Vec::new();
        while let Some(first) = find(&capsule_column_name(&CAPSULE_COLUMNS[0], capsule_cells.len() + 1)) {
            let i = capsule_cells.len() + 1;
            let mut cells = vec![first];
            for c in &CAPSULE_COLUMNS[1..] {
                let name = capsule_column_name(c, i);
                cells.push(find(&name).ok_or_else(|| err(1, format!("no column {name}")))?);
            }
            capsule_cells.push(cells);
        }
        let mut table = LogTable { capsules: capsule_cells.len(), rows: Vec::with_capacity(lines.len()) };
        for (k, line) in lines.iter().enumerate().skip(1) {
            let n = k + 1;
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                return Err(err(n, format!("{} cells, the header has {}", cells.len(), names.len())));
            }
            let value = |at: usize, name: &str, optional: bool| -> Result<Option<f64>, LogError> {
                match cells[at] {
                    "" if optional => Ok(None),
                    "" => Err(err(n, format!("{name} is empty"))),
                    s => s.parse().map(Some).map_err(|e| err(n, format!("{name} = {s:?} is not a number: {e}"))),
                }
            };
            let mut row = LogRow::default();
            for (c, &at) in STEP_COLUMNS.iter().zip(&step_cells) {
                (c.set)(&mut row, value(at, c.name, c.optional)?);
            }
            for (i, at) in capsule_cells.iter().enumerate() {
                let empty = at.iter().filter(|&&a| cells[a].is_empty()).count();
                if empty == at.len() {
                    row.capsules.push(None);
                    continue;
                }
                let mut capsule = CapsuleRow::default();
                for (c, &a) in CAPSULE_COLUMNS.iter().zip(at) {
                    (c.set)(&mut capsule, value(a, &capsule_column_name(c, i + 1), c.optional)?);
                }
                row.capsules.push(Some(capsule));
            }
            table.rows.push(row);
        }
        Ok(table)
    }
}

/// Sizes of the discrete problem, for the summary.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProblemSize {
    /// Elements along and across.
    pub elements: [usize; 2],
    /// Velocity unknowns.
    pub velocity_dofs: usize,
    /// Pressure unknowns.
    pub pressure_dofs: usize,
    /// Stored entries of the system matrix.
    pub matrix_nonzeros: usize,
}

/// The content of `summary.json`: the outcome (status, reason, headline numbers, counters) at the top level,
/// with the scene, the plan and the problem size beside it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// How the run ended (or `running`), why, and its headline numbers.
    #[serde(flatten)]
    pub outcome: RunOutcome,
    /// The scene as run.
    pub scene: Scene,
    /// The plan derived from it.
    pub plan: Plan,
    /// Problem size.
    pub problem: ProblemSize,
}

/// The observer that writes a run folder.
pub struct RunFolder {
    dir: PathBuf,
    log: Option<BufWriter<File>>,
    vtk: Option<(PvdSeries, f64)>,
    frame_interval_s: f64,
    summary_interval: Duration,
    last_summary: Option<Instant>,
    /// No running checkpoint before this ([`CHECKPOINT_COST_FACTOR`]).
    next_checkpoint: Option<Instant>,
}

impl RunFolder {
    /// A run folder at `dir` (created if needed); `vtk` adds a VTK series written every frame interval (s).
    pub fn new(dir: impl Into<PathBuf>, vtk: bool, frame_interval_s: f64) -> Self {
        let dir = dir.into();
        let vtk = vtk.then(|| (PvdSeries::new(dir.join("vtk").join("series.pvd")), f64::NEG_INFINITY));
        RunFolder {
            dir,
            log: None,
            vtk,
            frame_interval_s,
            summary_interval: SUMMARY_INTERVAL,
            last_summary: None,
            next_checkpoint: None,
        }
    }

    /// The same folder with `summary.json` rewritten at most every `interval` of wall time while the run goes
    /// (instead of [`SUMMARY_INTERVAL`]); `Duration::ZERO` rewrites it after every step.
    pub fn with_summary_interval(mut self, interval: Duration) -> Self {
        self.summary_interval = interval;
        self
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn write_summary(&mut self, sim: &Simulation, outcome: &RunOutcome) -> std::io::Result<()> {
        self.last_summary = Some(Instant::now());
        let p = sim.problem();
        let summary = Summary {
            outcome: outcome.clone(),
            scene: sim.scene.clone(),
            plan: sim.plan.clone(),
            problem: ProblemSize {
                elements: [p.mesh.nx, p.mesh.ny],
                velocity_dofs: p.n_velocity_dofs(),
                pressure_dofs: p.n_dofs() - p.n_velocity_dofs(),
                matrix_nonzeros: p.pattern.nnz(),
            },
        };
        let text = serde_json::to_string_pretty(&summary).map_err(std::io::Error::other)?;
        // Write then rename, so a reader never sees half a summary.
        let tmp = self.dir.join("summary.json.tmp");
        std::fs::write(&tmp, text)?;
        std::fs::rename(tmp, self.dir.join("summary.json"))
    }

    /// Writes the checkpoint of `sim`'s current state ([`CHECKPOINT_FILE`]) and sets when the next running
    /// one may be written.
    fn write_checkpoint(&mut self, sim: &Simulation) -> std::io::Result<()> {
        let start = Instant::now();
        sim.checkpoint().write(&self.dir.join(CHECKPOINT_FILE))?;
        let end = Instant::now();
        self.next_checkpoint = Some(end + (end - start) * CHECKPOINT_COST_FACTOR);
        Ok(())
    }

    /// Opens the log of a run resumed from a checkpoint at step `steps` for appending, cut back to its header
    /// and the rows of the steps up to the checkpoint (the later ones, and a row a kill cut short, are done
    /// again). Checks that those rows are there and that the last of them is the checkpoint's step.
    fn reopen_log(&self, sim: &Simulation) -> std::io::Result<BufWriter<File>> {
        let path = self.dir.join("log.csv");
        let bad = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: {m}", path.display()));
        let text = std::fs::read(&path)?;
        let steps = sim.statistics().steps;
        let rows = usize::try_from(steps).map_err(|e| bad(e.to_string()))?;
        let ends: Vec<usize> =
            text.iter().enumerate().filter(|(_, b)| **b == b'\n').map(|(i, _)| i + 1).take(rows + 1).collect();
        if ends.len() < rows + 1 {
            return Err(bad(format!(
                "it has {} complete rows, the checkpoint is at step {steps}",
                ends.len().saturating_sub(1)
            )));
        }
        let kept = std::str::from_utf8(&text[..ends[rows]]).map_err(|e| bad(e.to_string()))?;
        let header = log_header(sim.capsules().len());
        if kept.lines().next() != Some(header.as_str()) {
            return Err(bad(format!("its header is not that of a run with {} capsules", sim.capsules().len())));
        }
        let table = LogTable::parse(kept).map_err(|e| bad(e.to_string()))?;
        // The log's times have 9 decimals.
        let t = (sim.time() * 1e9).round() / 1e9;
        if let Some(last) = table.rows.last().filter(|r| r.step != steps || r.time_s != t) {
            return Err(bad(format!(
                "its row {steps} is step {} at t = {} s, the checkpoint step {steps} at t = {t} s",
                last.step, last.time_s
            )));
        }
        let file = std::fs::OpenOptions::new().append(true).open(&path)?;
        file.set_len(ends[rows] as u64)?;
        Ok(BufWriter::new(file))
    }

    fn write_vtk_frame(&mut self, sim: &Simulation, time_s: f64) -> std::io::Result<()> {
        let Some((series, last)) = self.vtk.as_mut() else { return Ok(()) };
        if time_s < *last + self.frame_interval_s * (1.0 - 1e-9) && !sim.is_finished() {
            return Ok(());
        }
        *last = time_s;
        let p = sim.problem();
        let x = sim.solution();
        let n = p.mesh.nodes.len();
        // VTK's biquadratic quad numbers corners, then edge midpoints, then the centre.
        const VTK_ORDER: [usize; Q2_NODES] = [0, 2, 8, 6, 1, 5, 7, 3, 4];
        let cells: Vec<[usize; 9]> = p.mesh.elements.iter().map(|e| VTK_ORDER.map(|k| e[k])).collect();
        let velocity: Vec<f64> = x[..2 * n].to_vec();
        // Pressure is discontinuous; at nodes we show the mean of the element values around each node.
        let pressure = sim.nodal_pressure();
        let dir = self.dir.join("vtk");
        std::fs::create_dir_all(&dir)?;
        let index = series.len();
        let name = format!("frame-{index:05}.vtu");
        write_vtu(
            &dir.join(&name),
            &QuadMesh { points_m: &p.mesh.nodes, cells: &cells },
            &[Field::vector2("velocity_m_per_s", &velocity), Field::scalar("pressure_pa", &pressure)],
            &[],
        )?;
        series.push(time_s, &name, 0)?;
        if !sim.membranes().is_empty() {
            // The membranes as closed polylines (the first point repeated), a second block of the same frame.
            let curves: Vec<Vec<[f64; 2]>> = sim
                .membranes()
                .iter()
                .map(|m| m.points().iter().chain(m.points().first()).copied().collect())
                .collect();
            let refs: Vec<&[[f64; 2]]> = curves.iter().map(Vec::as_slice).collect();
            let name = format!("membranes-{index:05}.vtp");
            write_polylines_vtp(&dir.join(&name), &refs, &[])?;
            series.push(time_s, &name, 1)?;
        }
        Ok(())
    }
}

impl Observer for RunFolder {
    /// Starts the folder; a simulation that has taken steps already (restored from a checkpoint) continues
    /// the log and the VTK series it finds there, from the checkpoint on.
    fn started(&mut self, sim: &Simulation) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        std::fs::write(self.dir.join("scene.json"), sim.scene.to_json_pretty())?;
        if sim.statistics().steps > 0 {
            self.log = Some(self.reopen_log(sim)?);
            if let Some((series, last)) = self.vtk.as_mut() {
                *series = PvdSeries::resumed(series.path().to_path_buf(), sim.time())?;
                *last = series.last_time_s().unwrap_or(f64::NEG_INFINITY);
            }
        } else {
            // A checkpoint of an earlier run in this folder is not this run's.
            match std::fs::remove_file(self.dir.join(CHECKPOINT_FILE)) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
                _ => {}
            }
            let mut log = BufWriter::new(File::create(self.dir.join("log.csv"))?);
            writeln!(log, "{}", log_header(sim.capsules().len()))?;
            log.flush()?;
            self.log = Some(log);
        }
        self.write_summary(sim, &sim.outcome(RunStatus::Running, "running"))
    }

    fn step(&mut self, sim: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        if let Some(log) = self.log.as_mut() {
            LogRow::of(r, sim.capsules().len()).write(log)?;
            log.flush()?;
        }
        self.write_vtk_frame(sim, r.time_s)?;
        // The last step's summary and checkpoint are written by `finished`, with the final status.
        if sim.is_finished() {
            return Ok(());
        }
        let summary_due = self.last_summary.is_none_or(|t| t.elapsed() >= self.summary_interval);
        // The first step's at once, so that a run cut off in its first seconds has a checkpoint too.
        let checkpoint_due = match self.next_checkpoint {
            None => true,
            Some(t) => summary_due && Instant::now() >= t,
        };
        // The summary first: a run killed between the two writes then has a summary at least as far as its
        // checkpoint, never behind it (written the other way, a kill just after the first checkpoint left the
        // summary at step 0: seen once in `tests/resume.rs` on a fresh clone).
        if summary_due || checkpoint_due {
            self.write_summary(sim, &sim.outcome(RunStatus::Running, "running"))?;
        }
        if checkpoint_due {
            self.write_checkpoint(sim)?;
        }
        Ok(())
    }

    /// Flushes the log and writes the last checkpoint (the last accepted step, whatever the outcome) and the
    /// final summary; the summary is written even when the checkpoint cannot be.
    fn finished(&mut self, sim: &Simulation, outcome: &RunOutcome) -> std::io::Result<()> {
        if let Some(log) = self.log.as_mut() {
            log.flush()?;
        }
        let checkpoint = self.write_checkpoint(sim);
        self.write_summary(sim, outcome)?;
        checkpoint
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row whose every value is the double nearest a decimal with fewer significant digits than its column
    /// writes, so it reads back exactly. `step` and the capsules' `k` are powers of two: scaling by them maps
    /// the nearest double of a decimal onto the nearest double of the scaled decimal.
    fn row(step: u64, capsules: Vec<Option<CapsuleRow>>) -> LogRow {
        LogRow {
            time_s: 0.005 * step as f64,
            step,
            dt_s: 0.005,
            inflow_velocity_mm_per_s: 2.0845,
            pressure_drop_pa: -0.2365148 * step as f64,
            newton_iterations: 3,
            residual_n_per_m: 1.25e-9,
            error_estimate: step.is_multiple_of(2).then_some(4.5e-5),
            rejected_steps: step - 1,
            wall_time_s: 0.125 * step as f64,
            capsules,
        }
    }

    fn capsule(k: f64) -> CapsuleRow {
        CapsuleRow {
            area_mm2: 0.38484510 * k,
            area_change_pct: -1.5e-4 * k,
            perimeter_mm: 2.19911486,
            centroid_x_mm: 0.45 * k,
            centroid_y_mm: -0.001,
            velocity_x_mm_per_s: 3.25,
            velocity_y_mm_per_s: -0.0625,
            taylor_deformation: 0.0125,
            tension_max_n_per_m: 0.015,
            tension_min_n_per_m: 0.0095,
            pressure_inside_pa: 33.34,
            pressure_outside_pa: -0.5,
            points: 48,
            wall_contacts: 7,
            restored_area_pct: 2.5e-3 * k,
            through_flow_mm2_per_s: 1.25e-3 * k,
        }
    }

    fn written(rows: &[LogRow], capsules: usize) -> String {
        let mut out = format!("{}\n", log_header(capsules)).into_bytes();
        for r in rows {
            r.write(&mut out).unwrap();
        }
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn rows_written_by_the_writer_read_back_exactly() {
        let rows = vec![
            row(1, vec![Some(capsule(1.0)), Some(capsule(2.0))]),
            row(2, vec![Some(capsule(4.0)), Some(capsule(8.0))]),
            // The first capsule has left through the outlet: its cells are empty.
            row(4, vec![None, Some(capsule(16.0))]),
        ];
        let text = written(&rows, 2);
        // The names are the format's, as the README documents them.
        let header = "time_s,step,dt_s,inflow_velocity_mm_per_s,pressure_drop_pa,newton_iterations,\
                      residual_n_per_m,error_estimate,rejected_steps,wall_time_s,capsule1_area_mm2,\
                      capsule1_area_change_pct,capsule1_perimeter_mm,capsule1_centroid_x_mm,capsule1_centroid_y_mm,\
                      capsule1_velocity_x_mm_per_s,capsule1_velocity_y_mm_per_s,capsule1_taylor_deformation,\
                      capsule1_tension_max_n_per_m,capsule1_tension_min_n_per_m,capsule1_pressure_inside_pa,\
                      capsule1_pressure_outside_pa,capsule1_points,capsule1_wall_contacts,capsule1_restored_area_pct,\
                      capsule1_through_flow_mm2_per_s";
        assert_eq!(log_header(1), header);
        assert!(text.lines().nth(3).unwrap().contains(&",".repeat(CAPSULE_COLUMNS.len() + 1)), "{text}");
        let table = LogTable::parse(&text).unwrap();
        assert_eq!(table, LogTable { capsules: 2, rows: rows.clone() });

        // Columns are found by name: reversed, with a column the reader does not know, the rows are the same.
        let reversed: String = text
            .lines()
            .enumerate()
            .map(|(k, l)| {
                let mut cells: Vec<&str> = l.split(',').rev().collect();
                cells.insert(4, if k == 0 { "note" } else { "x" });
                cells.join(",") + "\n"
            })
            .collect();
        assert_eq!(LogTable::parse(&reversed).unwrap(), table);

        // The row a kill cut short (no newline yet) is left out; a full row with a cell missing is an error.
        let cut = format!("{text}{}", &written(&rows[..1], 2).lines().nth(1).unwrap()[..40]);
        assert_eq!(LogTable::parse(&cut).unwrap(), table);
        let short = text.replacen(",1,", ",", 1);
        assert_eq!(LogTable::parse(&short).unwrap_err().line, 2);
        let e = LogTable::parse("time_s,step\n").unwrap_err();
        assert_eq!((e.line, e.message.as_str()), (1, "no column dt_s"));
    }

    #[test]
    fn a_killed_run_leaves_a_running_summary_with_how_far_it_got() {
        let scene = Scene::from_json_str(
            r#"{"version": 1,
                "channel": {"height_mm": 1.0, "length_mm": 4.5, "constriction_ratio": 0.43,
                            "throat": {"shape": "cosine", "centre_mm": 1.5, "length_mm": 1.0}},
                "fluid": {"density_kg_per_m3": 1000.0, "viscosity_pa_s": 0.001, "model": "stokes"},
                "inflow": {"flow_rate_mm2_per_s": 2.0845, "ramp": {"kind": "parabolic", "time_s": 0.02}},
                "numerics": {"mesh": {"resolution": "paper"}, "time_step": {"kind": "fixed", "dt_s": 0.005},
                             "end_time_s": 1.0},
                "capsules": [{"shape": {"kind": "circle", "diameter_mm": 0.5}, "centre_mm": [0.45, 0.0],
                              "membrane": {"law": "paper", "modulus_n_per_m": 0.05}}]}"#,
        )
        .unwrap();
        let base = std::env::temp_dir().join(format!("capflow-killed-run-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let mut every_step = RunFolder::new(base.join("every-step"), false, 0.01).with_summary_interval(Duration::ZERO);
        let mut hourly =
            RunFolder::new(base.join("hourly"), false, 0.01).with_summary_interval(Duration::from_secs(3600));
        let mut sim = Simulation::new(scene);
        every_step.started(&sim).unwrap();
        hourly.started(&sim).unwrap();
        // Eight steps, past the ramp (0.02 s), and no `finished`: the run is killed.
        let steps = 8;
        for _ in 0..steps {
            let r = sim.step().unwrap();
            every_step.step(&sim, &r).unwrap();
            hourly.step(&sim, &r).unwrap();
        }
        drop((every_step, hourly));

        let summary = |dir: &str| -> RunOutcome {
            serde_json::from_str(&std::fs::read_to_string(base.join(dir).join("summary.json")).unwrap()).unwrap()
        };
        let s = summary("every-step");
        let (peak_pa, peak_time_s) = sim.peak_pressure_drop().unwrap();
        // serde_json reads its own shortest round-trip decimals back to the same bits (the workspace turns on
        // its `float_roundtrip` feature, without which it can be one unit in the last place off).
        let close = |a: f64, b: f64| a.to_bits() == b.to_bits();
        assert_eq!((s.status, s.steps), (RunStatus::Running, steps));
        assert!(close(s.time_s, sim.time()), "{} vs {}", s.time_s, sim.time());
        assert!(close(s.peak_pressure_drop_pa, peak_pa) && close(s.peak_time_s, peak_time_s), "{s:?}");
        assert_eq!(s.capsules.len(), 1);
        // The log says the same: as many rows, the last at the summary's time, its largest dp the summary's peak
        // (to the 10 significant digits the log writes dp with).
        let log = LogTable::read(&base.join("every-step").join("log.csv")).unwrap();
        assert_eq!((log.capsules, log.rows.len() as u64), (1, steps));
        assert_eq!(log.rows.last().unwrap().time_s, (s.time_s * 1e9).round() / 1e9);
        let top = log.rows.iter().max_by(|a, b| a.pressure_drop_pa.total_cmp(&b.pressure_drop_pa)).unwrap();
        assert!(
            (top.pressure_drop_pa - peak_pa).abs() <= 1e-9 * peak_pa.abs(),
            "{} vs {peak_pa}",
            top.pressure_drop_pa
        );
        assert_eq!(top.time_s, (peak_time_s * 1e9).round() / 1e9);
        // The peak is not simply the last step's dp (here it is the first step's, the start from rest).
        assert!(top.step < steps, "peak at step {}", top.step);
        // Within the interval the summary is rewritten only with the first step's checkpoint.
        let h = summary("hourly");
        assert_eq!((h.status, h.steps, h.time_s), (RunStatus::Running, 1, 0.005));
        std::fs::remove_dir_all(&base).unwrap();
    }
}
