//! `capflow bench fluid`: what the flow solver costs on the paper mesh and its refinements; `capflow bench
//! capsule`: what a capsule's passage costs, phase by phase.
//!
//! For each mesh: unknowns, matrix and factor sizes, the time of each phase of a steady Stokes solve (setup and
//! assembly, symbolic analysis, numeric L D L^T factorisation, triangular solves) and of a whole steady Stokes
//! scene, one Navier-Stokes Jacobian assembly,
//! the heap memory held, the steady Navier-Stokes pressure drop, and the wall time of one second of the ramped
//! no-capsule flow. Ratios between meshes are measured in one run, so the machine's load affects them alike.

use crate::alloc;
use capflow_solver::fem::SymmetricElimination;
use capflow_solver::fluid::problem::Convection;
use capflow_solver::linalg::{saddle_point_order, LuKind, SparseLdlt, SparseLu};
use capflow_solver::plan::{PhaseTimes, WorkCounters};
use capflow_solver::run::Simulation;
use capflow_solver::scene::{MeshSpec, Preset, Resolution, Scene};
use std::process::ExitCode;
use std::time::Instant;

fn scene(refinement: usize, ramped: bool, stokes: bool) -> anyhow::Result<Scene> {
    let mut s = Scene::from_json_str(capflow_server::assets::NO_CAPSULE_SCENE)?;
    // The paper's uniform mesh and its refinements, whatever mesh the embedded scene has.
    let resolution = match refinement {
        1 => Resolution::Paper,
        2 => Resolution::PaperX2,
        4 => Resolution::PaperX4,
        8 => Resolution::PaperX8,
        r => anyhow::bail!("refinement {r}: the benchmark measures 1, 2, 4 or 8"),
    };
    s.numerics.mesh = MeshSpec { resolution: Some(resolution), ..MeshSpec::default() };
    if !ramped {
        s.inflow.ramp.kind = capflow_solver::scene::RampKind::None;
    }
    if stokes {
        s.fluid.model = capflow_solver::scene::FlowModel::Stokes;
    }
    s.validate()?;
    Ok(s)
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn mib(bytes: usize) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

pub fn fluid(max_refinement: usize, max_run_refinement: usize) -> anyhow::Result<ExitCode> {
    faer::set_global_parallelism(faer::Par::Seq);
    let refinements: Vec<usize> = [1, 2, 4, 8].into_iter().filter(|&r| r <= max_refinement).collect();
    outln!(
        "capflow bench fluid: steady Stokes phases, one Navier-Stokes Jacobian, 1 s of the ramped flow (one core)\n"
    );
    outln!(
        "| mesh | unknowns | Stokes matrix nnz | L D L^T MiB | setup+assembly ms | symbolic ms | numeric ms | solve ms | \
         Stokes solve ms | steady Stokes scene ms | NS Jacobian ms | steady NS scene ms | peak MiB | steady NS dp (Pa) | \
         1 s ramped flow: wall s (steps) |"
    );
    outln!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut dps = Vec::new();
    for &r in &refinements {
        alloc::reset_peak();
        let base = alloc::live_bytes();
        // The phases of the Stokes solve as the solver does them (crate::fluid::solve): eliminate the Dirichlet
        // columns, order and analyse, factorise L D L^T, solve. Small meshes take milliseconds, so they are
        // repeated and the median of each phase is reported (the first repetition pays the page faults).
        let repeats = if r == 1 {
            7
        } else if r == 2 {
            3
        } else {
            1
        };
        let mut phases: Vec<[f64; 5]> = Vec::new();
        let mut rhs = Vec::new();
        let (mut n, mut nnz, mut l_bytes) = (0, 0, 0);
        for _ in 0..repeats {
            let t = Instant::now();
            let sim = Simulation::new(scene(r, false, true)?);
            let t_setup = ms(t);
            let p = &sim.fluid.problem;
            (n, nnz) = (p.n_dofs(), p.pattern.nnz());
            let mut counters = WorkCounters::default();
            let t = Instant::now();
            let values = p.linear_operator(0.0);
            let elimination = SymmetricElimination::new(&p.pattern, |i| p.is_dirichlet(i));
            let upper = elimination.values(&values);
            let signs: Vec<i8> = (0..n).map(|i| if i < p.n_velocity_dofs() { 1 } else { -1 }).collect();
            let order = saddle_point_order(&elimination.upper, &signs)?;
            let mut ldlt = SparseLdlt::new();
            ldlt.analyze(&elimination.upper, &order, &mut counters)?;
            let t_sym = ms(t);
            let t = Instant::now();
            ldlt.factorize(&elimination.upper, &upper, &mut counters)?;
            let t_num = ms(t);
            rhs = vec![0.0; n];
            p.set_dirichlet_values(1.0, &mut rhs);
            let t = Instant::now();
            elimination.lift(&values, &mut rhs);
            ldlt.solve_in_place(&mut rhs, &mut counters)?;
            let t_solve = ms(t);
            l_bytes = ldlt.factor_len() * std::mem::size_of::<f64>();
            drop((ldlt, values, upper, elimination, sim));
            // The same solve end to end, as `capflow run` does it for a steady Stokes scene.
            let t = Instant::now();
            let mut sim = Simulation::new(scene(r, false, true)?);
            sim.step()?;
            phases.push([t_setup, t_sym, t_num, t_solve, ms(t)]);
        }
        let median = |k: usize| {
            let mut v: Vec<f64> = phases.iter().map(|p| p[k]).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (t_setup, t_sym, t_num, t_solve, t_scene) = (median(0), median(1), median(2), median(3), median(4));
        let mut sim = Simulation::new(scene(r, false, false)?);
        let p = &mut sim.fluid.problem;
        let mut jac = p.linear_operator(0.0);
        let t = Instant::now();
        p.add_convection(Convection::Newton(&rhs), Some(&mut jac), None);
        let t_jac = ms(t);
        drop((jac, sim));
        // The steady Navier-Stokes scene end to end, as `capflow run` does it: the defect correction on the
        // Stokes factor (`crate::fluid::solve`).
        let t = Instant::now();
        let mut sim = Simulation::new(scene(r, false, false)?);
        let dp = sim.step()?.pressure_drop_pa;
        let t_ns_scene = ms(t);
        let peak = alloc::peak_bytes().saturating_sub(base);
        dps.push(dp);
        let run = if r <= max_run_refinement {
            let mut sim = Simulation::new(scene(r, true, false)?);
            let t = Instant::now();
            let outcome = sim.run(&mut [], None);
            format!("{:.2} ({})", t.elapsed().as_secs_f64(), outcome.steps)
        } else {
            "-".to_string()
        };
        outln!(
            "| paper x{r} ({}x{}) | {n} | {nnz} | {:.1} | {t_setup:.1} | {t_sym:.1} | {t_num:.1} | {t_solve:.2} | {:.1} | {t_scene:.1} | {t_jac:.1} | {t_ns_scene:.1} | {:.0} | {dp:.7} | {run} |",
            52 * r,
            13 * r,
            mib(l_bytes),
            t_sym + t_num + t_solve,
            mib(peak),
        );
    }
    outln!(
        "\nLU variants on the steady Stokes matrix (numeric factorisation ms / heap held by the factors MiB), \
         what the Stokes solve used before L D L^T; Navier-Stokes matrices are unsymmetric and still use the LU:\n"
    );
    outln!("| mesh | auto | simplicial | supernodal | auto, Dirichlet dofs eliminated |");
    outln!("|---|---|---|---|---|");
    for &r in refinements.iter().filter(|&&r| r <= 4) {
        let sim = Simulation::new(scene(r, false, true)?);
        let p = &sim.fluid.problem;
        let values = p.linear_operator(0.0);
        let mut cells = Vec::new();
        for kind in [LuKind::Auto, LuKind::Simplicial, LuKind::Supernodal] {
            let mut counters = WorkCounters::default();
            let mut lu = SparseLu::with_kind(kind);
            lu.analyze(&p.pattern, &mut counters)?;
            let before = alloc::live_bytes();
            let t = Instant::now();
            lu.factorize(&p.pattern, &values, &mut counters)?;
            cells.push(format!("{:.1} / {:.1}", ms(t), mib(alloc::live_bytes().saturating_sub(before))));
        }
        // The same matrix without the Dirichlet rows and columns (their values move to the right-hand side).
        let free: Vec<usize> = (0..p.n_dofs()).filter(|&i| !p.is_dirichlet(i)).collect();
        let mut index = vec![usize::MAX; p.n_dofs()];
        free.iter().enumerate().for_each(|(k, &i)| index[i] = k);
        let entries: Vec<(usize, usize, f64)> = (0..p.n_dofs())
            .filter(|&c| index[c] != usize::MAX)
            .flat_map(|c| {
                let (a, b) = (p.pattern.col_ptr()[c], p.pattern.col_ptr()[c + 1]);
                let index = &index;
                let values = &values;
                (a..b).filter_map(move |k| {
                    let r = p.pattern.row_idx()[k];
                    (index[r] != usize::MAX).then(|| (index[r], index[c], values[k]))
                })
            })
            .collect();
        let reduced = capflow_solver::fem::SparsityPattern::from_triplets(free.len(), &entries);
        let rvalues: Vec<f64> = entries.iter().map(|e| e.2).collect();
        let mut counters = WorkCounters::default();
        let mut lu = SparseLu::new();
        lu.analyze(&reduced.0, &mut counters)?;
        let before = alloc::live_bytes();
        let t = Instant::now();
        lu.factorize(&reduced.0, &reduced.1(&rvalues), &mut counters)?;
        cells.push(format!("{:.1} / {:.1}", ms(t), mib(alloc::live_bytes().saturating_sub(before))));
        outln!("| paper x{r} | {} |", cells.join(" | "));
    }
    if dps.len() >= 3 {
        let k = dps.len();
        let (a, b, c) = (dps[k - 3], dps[k - 2], dps[k - 1]);
        let order = ((a - b) / (b - c)).abs().log2();
        let converged = c + (c - b) / (2f64.powf(order) - 1.0);
        outln!("\nObserved order of dp {order:.2}; Richardson-extrapolated dp {converged:.7} Pa.");
        for (r, dp) in refinements.iter().zip(&dps) {
            outln!("  paper x{r}: dp error {:.3e} relative", (dp - converged).abs() / converged);
        }
    }
    outln!(
        "\nL D L^T MiB: the values of L (8 bytes per entry); symbolic ms includes the elimination of the Dirichlet \
         columns and the ordering. Steady Stokes scene ms: Simulation::new and its one solve, end to end."
    );
    Ok(ExitCode::SUCCESS)
}

/// The meshes and steps `capflow bench capsule` can run C4 on: the resolution presets, and the paper's uniform
/// mesh twice as fine each way at the paper's step.
pub const CAPSULE_CASES: [&str; 6] = ["draft", "paper", "paper-x2", "standard", "fine", "reference"];

/// C4 (`assets/scenes/c4.json`) on the mesh and step that `case` names.
fn capsule_scene(case: &str, end_time_s: f64) -> anyhow::Result<Scene> {
    let mut s = Scene::from_json_str(capflow_server::assets::C4_SCENE)?;
    let (case, whole) = match case.strip_suffix("+whole") {
        Some(base) => (base, true),
        None => (case, false),
    };
    s.numerics.whole_matrix = whole;
    match (case, Preset::from_name(case)) {
        (_, Some(preset)) => preset.apply(&mut s),
        ("paper-x2", None) => {
            Preset::Paper.apply(&mut s);
            s.numerics.mesh = MeshSpec { resolution: Some(Resolution::PaperX2), ..MeshSpec::default() };
        }
        _ => anyhow::bail!(
            "case {case:?}: the benchmark runs {}, each also with \"+whole\" (the whole matrix factorised at every step)",
            CAPSULE_CASES.join(", ")
        ),
    }
    s.numerics.end_time_s = end_time_s;
    s.validate()?;
    Ok(s)
}

/// `capflow bench capsule`: C4 run for `end_time_s` on each of `cases`; for each, the wall time, steps per
/// second, simulated seconds per wall second, the work done, and the share of each phase of a step.
pub fn capsule(cases: &[String], end_time_s: f64) -> anyhow::Result<ExitCode> {
    faer::set_global_parallelism(faer::Par::Seq);
    outln!("capflow bench capsule: C4 for {end_time_s} s of flow on each mesh and step (one core)\n");
    outln!(
        "| case | elements | dt ms | unknowns | steps | wall s | steps/s | simulated s per wall s | factorisations \
         (symbolic) | solves | ms per step | peak dp (Pa) |"
    );
    outln!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut shares = Vec::new();
    for case in cases {
        let scene = capsule_scene(case, end_time_s)?;
        let (nx, ny) = scene.numerics.mesh.elements();
        let dt_ms = match scene.numerics.time_step {
            capflow_solver::scene::TimeStepSpec::Fixed { dt_s } => format!("{}", dt_s * 1e3),
            _ => "adaptive".to_string(),
        };
        let t = Instant::now();
        let mut sim = Simulation::new(scene);
        let outcome = sim.run(&mut [], None);
        let wall = t.elapsed().as_secs_f64();
        if outcome.status != capflow_solver::run::RunStatus::Completed {
            anyhow::bail!("case {case}: the run did not complete: {}", outcome.reason);
        }
        let c = outcome.counters;
        let steps = outcome.steps as f64;
        outln!(
            "| {case} | {nx} x {ny} | {dt_ms} | {} | {} | {wall:.2} | {:.1} | {:.3} | {} ({}) | {} | {:.1} | {:.4} |",
            sim.fluid.problem.n_dofs(),
            outcome.steps,
            steps / wall,
            outcome.time_s / wall,
            c.numeric_factorisations,
            c.symbolic_factorisations,
            c.solves,
            1e3 * wall / steps,
            outcome.peak_pressure_drop_pa,
        );
        shares.push((case.clone(), wall, steps, sim.times()));
    }
    outln!("\nWhere a step's time goes (ms per step, and % of the run's wall time):\n");
    let names: Vec<&str> = PhaseTimes::default().phases().iter().map(|p| p.0).collect();
    outln!("| phase | {} |", shares.iter().map(|s| s.0.as_str()).collect::<Vec<_>>().join(" | "));
    outln!("|---|{}", "---|".repeat(shares.len()));
    for (k, name) in names.iter().enumerate() {
        let cells: Vec<String> = shares
            .iter()
            .map(|(_, wall, steps, times)| {
                let s = times.phases()[k].1;
                format!("{:.2} ({:.0}%)", 1e3 * s / steps, 100.0 * s / wall)
            })
            .collect();
        outln!("| {name} | {} |", cells.join(" | "));
    }
    let rest: Vec<String> = shares
        .iter()
        .map(|(_, wall, steps, times)| {
            let s = (wall - times.total_s()).max(0.0);
            format!("{:.2} ({:.0}%)", 1e3 * s / steps, 100.0 * s / wall)
        })
        .collect();
    outln!("| set-up of the run, time stepping, other | {} |", rest.join(" | "));
    outln!(
        "\nPhases as `capflow_solver::plan::PhaseTimes` names them: assembly is the coupled system's pattern, residual \
         and matrix; the factorisations and solves are the coupled system's (the flow-only steps, with no capsule in \
         the channel, count whole). One process, one core: the ratios between cases are measured under the same load."
    );
    Ok(ExitCode::SUCCESS)
}
