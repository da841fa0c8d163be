//! The run folder: `log.csv`, `summary.json`, `scene.json`, and optionally `vtk/`.
//!
//! The log is written and flushed row by row, and the summary is rewritten at the start and the end, so a run
//! that is killed still leaves everything it computed, and a summary whose status says `running` tells that it
//! was cut off. Users read millimetres and seconds; every column names its unit.

use super::vtk::{write_polylines_vtp, write_vtu, Field, PvdSeries, QuadMesh};
use crate::fem::Q2_NODES;
use crate::plan::Plan;
use crate::run::{Observer, RunOutcome, RunStatus, Simulation, StepRecord};
use crate::scene::Scene;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The header of `log.csv`; units in every column name.
pub const LOG_HEADER: &str = "time_s,step,dt_s,inflow_velocity_mm_per_s,pressure_drop_pa,newton_iterations,\
residual_n_per_m,error_estimate,rejected_steps,wall_time_s";

/// The columns of each capsule `i` (1-based) appended to [`LOG_HEADER`], `{i}` standing for the number.
pub const CAPSULE_COLUMNS: [&str; 15] = [
    "capsule{i}_area_mm2",
    "capsule{i}_area_change_pct",
    "capsule{i}_perimeter_mm",
    "capsule{i}_centroid_x_mm",
    "capsule{i}_centroid_y_mm",
    "capsule{i}_velocity_x_mm_per_s",
    "capsule{i}_velocity_y_mm_per_s",
    "capsule{i}_taylor_deformation",
    "capsule{i}_tension_max_n_per_m",
    "capsule{i}_tension_min_n_per_m",
    "capsule{i}_pressure_inside_pa",
    "capsule{i}_pressure_outside_pa",
    "capsule{i}_points",
    "capsule{i}_wall_contacts",
    "capsule{i}_restored_area_pct",
];

/// The header of the log of a run with `capsules` capsules.
pub fn log_header(capsules: usize) -> String {
    let mut h = LOG_HEADER.to_string();
    for i in 1..=capsules {
        for c in CAPSULE_COLUMNS {
            h.push(',');
            h.push_str(&c.replace("{i}", &i.to_string()));
        }
    }
    h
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
}

impl RunFolder {
    /// A run folder at `dir` (created if needed); `vtk` adds a VTK series written every frame interval.
    pub fn new(dir: impl Into<PathBuf>, vtk: bool, frame_interval_s: f64) -> Self {
        let dir = dir.into();
        let vtk = vtk.then(|| (PvdSeries::new(dir.join("vtk").join("series.pvd")), f64::NEG_INFINITY));
        RunFolder { dir, log: None, vtk, frame_interval_s }
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn write_summary(&self, sim: &Simulation, outcome: &RunOutcome) -> std::io::Result<()> {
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
    fn started(&mut self, sim: &Simulation) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        std::fs::write(self.dir.join("scene.json"), sim.scene.to_json_pretty())?;
        let mut log = BufWriter::new(File::create(self.dir.join("log.csv"))?);
        writeln!(log, "{}", log_header(sim.capsules().len()))?;
        log.flush()?;
        self.log = Some(log);
        self.write_summary(sim, &sim.outcome(RunStatus::Running, "running"))
    }

    fn step(&mut self, sim: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        if let Some(log) = self.log.as_mut() {
            write!(
                log,
                "{:.9},{},{:.6e},{:.9},{:.9e},{},{:.3e},{},{},{:.4}",
                r.time_s,
                r.step,
                r.dt_s,
                r.inflow_velocity_m_per_s * 1e3,
                r.pressure_drop_pa,
                r.newton_iterations,
                r.residual,
                r.error_estimate.map(|e| format!("{e:.3e}")).unwrap_or_default(),
                r.rejected,
                r.wall_time_s
            )?;
            // A capsule that has left through the outlet has no diagnostics: its cells stay empty.
            for number in 1..=sim.capsules().len() {
                let Some(d) = r.capsules.iter().find(|d| d.capsule == number) else {
                    write!(log, "{}", ",".repeat(CAPSULE_COLUMNS.len()))?;
                    continue;
                };
                let m = &d.membrane;
                write!(
                    log,
                    ",{:.9e},{:.6e},{:.9e},{:.9},{:.9},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{},{},{:.6e}",
                    m.area_m2 * 1e6,
                    d.area_change_pct,
                    m.perimeter_m * 1e3,
                    m.centroid_m[0] * 1e3,
                    m.centroid_m[1] * 1e3,
                    d.centroid_velocity_m_per_s[0] * 1e3,
                    d.centroid_velocity_m_per_s[1] * 1e3,
                    m.taylor_deformation,
                    m.max_tension_n_per_m,
                    m.min_tension_n_per_m,
                    d.pressure_inside_pa,
                    d.pressure_outside_pa,
                    m.points,
                    d.wall_contacts,
                    d.restored_area_pct
                )?;
            }
            writeln!(log)?;
            log.flush()?;
        }
        self.write_vtk_frame(sim, r.time_s)
    }

    fn finished(&mut self, sim: &Simulation, outcome: &RunOutcome) -> std::io::Result<()> {
        if let Some(log) = self.log.as_mut() {
            log.flush()?;
        }
        self.write_summary(sim, outcome)
    }
}
