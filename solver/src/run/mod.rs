//! The simulation: a scene turned into a problem, advanced step by step, watched by observers.
//!
//! [`Simulation::new`] reads the [`Plan`] and builds only what it names: the mesh and the fluid problem, the
//! capsules and their coupled step when there are any, the steady no-capsule reference they are measured
//! against. [`Simulation::step`] is the algorithm of one time step ([`step`]); a steady plan runs one solve
//! instead. [`Simulation::run`] loops to the end time, hands every step to the [`Observer`]s, and ends with a
//! [`RunOutcome`] that says why it stopped, whatever happened.
//!
//! * [`step`]: the stages of one step: its size, its system, the solve, the error estimate and the verdict,
//!   the capsules moved, the step recorded.
//! * [`outcome`]: what a run reports: the step records, the outcome, the errors, the observers.
//! * [`statistics`]: the running figures (steps, peak, extra pressure, the capsules' extremes).
//! * [`checkpoint`]: the state a run keeps in its folder, and [`Simulation::from_checkpoint`], which continues
//!   it.

pub mod checkpoint;
mod outcome;
mod statistics;
pub mod step;

pub use checkpoint::{Checkpoint, CheckpointError, CheckpointHead, CHECKPOINT_FILE};
pub use outcome::{through_flow_warnings, CapsuleSummary, Observer, RunError, RunOutcome, RunStatus, StepRecord};
pub use statistics::{Refusal, RunStatistics, REFUSALS_KEPT, TRAIL_WINDOW_S};

use crate::coupling::{Capsule, CapsuleDiagnostics, CoupledStep, LinearSystem};
use crate::fluid::time::{History, StepController};
use crate::fluid::{
    BoundaryData, ChannelFlow, FluidParameters, FluidProblem, FluidSolver, NonlinearSettings, SolveError, StepSystem,
};
use crate::membrane::Membrane;
use crate::plan::{PhaseTimes, Plan, TimeTreatment, WorkCounters};
use crate::scene::{NonlinearScheme, Scene, TimeStepSpec};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The fraction of the mean inflow velocity below which a capsule's centroid speed counts as at rest at the end
/// of a run shorter than [`statistics::TRAIL_WINDOW_S`] ([`RunOutcome::warnings`]).
pub const STALLED_FRACTION: f64 = 0.01;

/// The fraction of the mean inflow velocity below which a capsule's mean speed along the channel over the last
/// [`statistics::TRAIL_WINDOW_S`] counts as at rest. A capsule carried by the flow moves at about the mean
/// inflow velocity or faster (C4 and the stability study's moving cases end at 1.06-1.38 times it); E = 10 N/m
/// held at the throat's exit of a mesh graded 3:1 towards the walls drifted at 0.8% of it.
pub const STALLED_TRAIL_FRACTION: f64 = 0.05;

/// A running simulation of one scene.
pub struct Simulation {
    /// The scene, as given (written into the run folder; the solver reads the plan).
    pub scene: Scene,
    /// What the scene calls for.
    pub plan: Plan,
    /// The flow solver (problem, operators, factorisations).
    pub fluid: FluidSolver,
    /// The solution history (velocity and pressure dofs).
    pub history: History,
    /// The step-size controller of an adaptive plan.
    controller: Option<StepController>,
    /// The step size the next step tries (s).
    dt_s: f64,
    /// The velocity scale of the stopping tests (m/s): the largest inflow or wall speed.
    velocity_scale: f64,
    /// The scene's own speed scale (m/s), what an accepted step's largest speed is measured against
    /// ([`crate::run::step::SPEED_GROWTH_LIMIT`]): the largest of the throat's centreline speed at full inflow
    /// or a wall's, each capsule's relaxation speed from its initial shape, and a thousandth of the capillary
    /// speed `E / mu` of its stiffest membrane (the currents a membrane stirs where the elements cannot carry its
    /// jump: C4's stay below 1e-4 of it).
    speed_scale: f64,
    /// The scene's capsules, those that have left through the outlet included.
    capsules: Vec<Capsule>,
    /// The solver of the coupled fluid-membrane step, its factorisations kept between steps.
    coupled: CoupledStep,
    /// Each capsule's own pressure `p_c` at the last accepted step (Pa).
    capsule_pressures: Vec<f64>,
    /// Whether the coupled steps of a repeated size factorise only their membranes' window (the condensed system,
    /// the slabs within their memory, the whole matrix not asked for): then a run of fixed steps the membrane
    /// Courant cap shortens is halved rather than cut to it (`Simulation::step_size`).
    windowed: bool,
    /// Steps accepted in a row without a refusal (for a shortened fixed step's recovery,
    /// [`step::FIXED_STEP_RECOVERY`]).
    calm_steps: u32,
    /// The capsules' diagnostics at the last accepted step, computed once there (the pressure means loop over
    /// the mesh) for the log, the frames and the summary alike.
    capsule_diagnostics: Vec<CapsuleDiagnostics>,
    /// The steady no-capsule pressure drop of the same channel (Pa), when the plan asks for it.
    reference_dp: Option<f64>,
    /// The reference has been solved for (at the first step, so a stop can interrupt it), or is not needed.
    reference_done: bool,
    /// Steps, peak, extra pressure, the capsules' extremes.
    stats: RunStatistics,
}

impl Simulation {
    /// Builds the problem of a validated scene.
    pub fn new(scene: Scene) -> Self {
        let plan = Plan::from_scene(&scene);
        let geometry = scene.channel.geometry();
        let mesh = scene.numerics.mesh.build(&geometry);
        let params = FluidParameters {
            density: scene.fluid.density_kg_per_m3,
            viscosity: scene.fluid.viscosity_pa_s,
            inertia: plan.inertia,
        };
        let flow = ChannelFlow {
            mean_velocity_m_per_s: scene.inflow.mean_velocity_m_per_s(geometry.height_m),
            ramp: scene.inflow.ramp.clone(),
            top_wall_m_per_s: scene.walls.top_velocity_m_per_s(),
            bottom_wall_m_per_s: scene.walls.bottom_velocity_m_per_s(),
        };
        let velocity_scale = (1.5 * flow.mean_velocity_m_per_s.abs())
            .max(flow.top_wall_m_per_s.abs())
            .max(flow.bottom_wall_m_per_s.abs())
            .max(1e-12);
        let problem = FluidProblem::new(mesh.clone(), params, BoundaryData::Channel(flow));
        let n = problem.n_dofs();
        let windowed = plan.linear_system == Some(LinearSystem::Condensed)
            && !scene.numerics.whole_matrix
            && crate::coupling::condensed::slabs_fit(&problem);
        let capsules: Vec<Capsule> = scene.capsules.iter().map(|c| Capsule::from_spec(c, &mesh)).collect();
        let (controller, dt_s) = match plan.time_step {
            TimeStepSpec::Fixed { dt_s } => (None, dt_s),
            TimeStepSpec::Adaptive { tolerance, initial_dt_s, min_dt_s, max_dt_s } => {
                (Some(StepController { tolerance, min_step_s: min_dt_s, max_step_s: max_dt_s }), initial_dt_s)
            }
        };
        let capsule_diagnostics =
            capsules.iter().enumerate().map(|(i, c)| c.diagnostics(i + 1, &problem, &vec![0.0; n], 0.0)).collect();
        Simulation {
            fluid: FluidSolver::new(problem),
            history: History::new(0.0, vec![0.0; n]),
            controller,
            dt_s,
            velocity_scale,
            speed_scale: speed_scale(&scene, &plan),
            coupled: CoupledStep::new(),
            capsule_pressures: vec![0.0; capsules.len()],
            windowed,
            calm_steps: 0,
            stats: RunStatistics::new(capsules.len()),
            capsules,
            capsule_diagnostics,
            reference_dp: None,
            reference_done: !plan.reference_solve,
            plan,
            scene,
        }
    }

    /// Stops the solves between two iterations once `flag` is set (by another thread), so a stop request
    /// does not wait for a long step or the set-up to end: the step then fails with [`RunError::Stopped`]
    /// and [`Simulation::run`] ends `stopped`.
    pub fn cancel_with(&mut self, flag: std::sync::Arc<AtomicBool>) {
        self.fluid.cancel = Some(flag);
    }

    /// The steady pressure drop of the flow at full inflow without capsules (Pa), once: one steady solve on a
    /// separate copy of the problem, so the run's own counters and factorisations are not touched. Newton
    /// whatever the scene's scheme: a linearly implicit steady solve from rest would be Stokes.
    fn reference_solve(&mut self) -> Result<(), RunError> {
        if self.reference_done {
            return Ok(());
        }
        let problem = &self.fluid.problem;
        let BoundaryData::Channel(flow) = &problem.boundary else {
            self.reference_done = true;
            return Ok(());
        };
        let reference = FluidProblem::new(problem.mesh.clone(), problem.params, BoundaryData::Channel(flow.clone()));
        let mut solver = FluidSolver::new(reference);
        solver.cancel = self.fluid.cancel.clone();
        // Long after any ramp: the boundary data are at their full value.
        let t = 1e6;
        let mut rhs = vec![0.0; solver.problem.n_dofs()];
        solver.problem.add_external_loads(t, &mut rhs);
        let guess = vec![0.0; rhs.len()];
        let system = StepSystem {
            c: 0.0,
            rhs: &rhs,
            t_s: t,
            guess: &guess,
            extrapolated: &guess,
            velocity_scale: self.velocity_scale,
        };
        let newton = NonlinearSettings { scheme: NonlinearScheme::Newton, ..self.plan.nonlinear };
        match solver.solve(system, &newton) {
            Ok((u, _)) => self.reference_dp = Some(solver.problem.pressure_drop(&u)),
            Err(SolveError::Cancelled) => return Err(RunError::Stopped { t_s: self.time() }),
            // Without it the run goes on; the summary then has no extra pressure.
            Err(_) => {}
        }
        self.reference_done = true;
        Ok(())
    }

    /// The discrete problem.
    pub fn problem(&self) -> &FluidProblem {
        &self.fluid.problem
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.history.time()
    }

    /// Current solution: velocity dofs then pressure dofs (SI).
    pub fn solution(&self) -> &[f64] {
        self.history.current()
    }

    /// The membranes of the capsules in the channel, in the scene's order (positions in m); the same capsules,
    /// in the same order, as [`Simulation::capsule_diagnostics`].
    pub fn membranes(&self) -> Vec<&Membrane> {
        self.capsules.iter().filter(|c| c.in_channel()).map(|c| &c.membrane).collect()
    }

    /// All the scene's capsules, in its order, those that have left through the outlet included.
    pub fn capsules(&self) -> &[Capsule] {
        &self.capsules
    }

    /// The diagnostics of each capsule in the channel at the last accepted step, or at the start (SI units);
    /// each names its capsule's number in the scene.
    pub fn capsule_diagnostics(&self) -> &[CapsuleDiagnostics] {
        &self.capsule_diagnostics
    }

    /// Each capsule's own pressure `p_c` (Pa): the constant the pressure jumps by across its membrane on top
    /// of the element pressures (see [`crate::coupling::step`]).
    pub fn capsule_pressures(&self) -> &[f64] {
        &self.capsule_pressures
    }

    /// The pressure (Pa) at each mesh node: the mean of the discontinuous element pressures around the node,
    /// plus the pressure `p_c` of a capsule that contains it.
    pub fn nodal_pressure(&self) -> Vec<f64> {
        let p = &self.fluid.problem;
        let x = self.history.current();
        let n = p.mesh.nodes.len();
        let mut pressure = vec![0.0; n];
        let mut count = vec![0.0; n];
        for (e, nodes) in p.mesh.elements.iter().enumerate() {
            for &node in nodes {
                pressure[node] += p.pressure_at(x, e, p.mesh.nodes[node]);
                count[node] += 1.0;
            }
        }
        for (i, v) in pressure.iter_mut().enumerate() {
            *v /= count[i];
            for (c, pc) in self.capsules.iter().zip(&self.capsule_pressures) {
                if c.in_channel() && c.membrane.contains(p.mesh.nodes[i]) {
                    *v += pc;
                }
            }
        }
        pressure
    }

    /// The largest pressure drop of the accepted steps so far (Pa) and its time (s); `None` before the first
    /// step. The one record of the peak: the log, the summary, the server's run list and the frames read it here.
    pub fn peak_pressure_drop(&self) -> Option<(f64, f64)> {
        self.stats.peak
    }

    /// What the run has done so far: steps, peak, extra pressure, the capsules' extremes.
    pub fn statistics(&self) -> &RunStatistics {
        &self.stats
    }

    /// The end time (s).
    pub fn end_time(&self) -> f64 {
        self.plan.end_time_s
    }

    /// The work counters so far.
    pub fn counters(&self) -> WorkCounters {
        self.fluid.problem.counters
    }

    /// Wall time by phase of the steps so far (s), in this process (a resumed run starts again from zero).
    pub fn times(&self) -> PhaseTimes {
        self.fluid.problem.times
    }

    /// True when there is nothing left to compute.
    pub fn is_finished(&self) -> bool {
        if self.plan.is_steady() {
            self.stats.steps > 0
        } else {
            self.end_time() - self.time() <= 1e-6 * self.dt_s
        }
    }

    /// The mean inflow velocity at `t_s` (m/s).
    pub fn inflow_velocity(&self, t_s: f64) -> f64 {
        match &self.fluid.problem.boundary {
            BoundaryData::Channel(flow) => flow.mean_velocity_at(t_s),
            BoundaryData::Exact(_) => f64::NAN,
        }
    }

    /// The outcome so far, with the given status and reason.
    pub fn outcome(&self, status: RunStatus, reason: impl Into<String>) -> RunOutcome {
        let mut outcome = RunOutcome {
            status,
            reason: reason.into(),
            time_s: self.time(),
            steps: self.stats.steps,
            peak_pressure_drop_pa: self.stats.peak.map_or(0.0, |p| p.0),
            peak_time_s: self.stats.peak.map_or(0.0, |p| p.1),
            final_pressure_drop_pa: self.stats.last_pressure_drop_pa,
            wall_time_s: self.stats.wall_time_s(),
            counters: self.counters(),
            reference_pressure_drop_pa: self.reference_dp,
            extra_pressure_pa: self.stats.extra.map(|e| e.0),
            extra_pressure_time_s: self.stats.extra.map(|e| e.1),
            capsules: self
                .capsules
                .iter()
                .zip(&self.stats.capsule_extremes)
                .enumerate()
                .map(|(i, (c, ext))| {
                    let d = c.membrane.diagnostics();
                    CapsuleSummary {
                        final_area_change_pct: 100.0 * (d.area_m2 / c.initial_area_m2() - 1.0),
                        max_abs_area_change_pct: ext.0,
                        final_points: d.points,
                        wall_contacts: c.wall_contacts(),
                        max_taylor_deformation: ext.1,
                        max_through_flow_mm2_per_s: self.stats.through_flow_m2_per_s.get(i).copied().unwrap_or(0.0)
                            * 1e6,
                        left_through_outlet_s: c.left_at_s(),
                    }
                })
                .collect(),
            warnings: Vec::new(),
            refused_steps: self.stats.refusals.clone(),
        };
        let height = self.fluid.problem.mesh.geometry.height_m;
        let flow_rate = self.scene.inflow.mean_velocity_m_per_s(height) * height;
        outcome.warnings = outcome::through_flow_warnings(&outcome.capsules, flow_rate);
        outcome.warnings.extend(self.stalled_capsules());
        outcome
    }

    /// A warning for each capsule that ends the run at rest while the inflow goes on: its mean speed along the
    /// channel over the last [`statistics::TRAIL_WINDOW_S`] below [`STALLED_TRAIL_FRACTION`] of the mean inflow
    /// velocity (or, in a run shorter than that, its centroid's speed below [`STALLED_FRACTION`] of it). Nothing
    /// in a channel flow holds a capsule still but the walls (the contact repulsion at the throat) or the fluid
    /// leaking through it, so such an end is not a passage: C5 at 1.25 ms steps without the tangential
    /// relaxation came to rest at the throat's exit at 0.75 s, dp 15 times the no-capsule value, and the run said
    /// `completed`. The mean over a window and not the speed of the last step, as a held membrane can wobble: E =
    /// 10 N/m at the throat's exit on rows graded 3:1 ended at 0.14 mm/s, 7% of the mean inflow, mostly across
    /// the channel, having moved 1.6 um along it in its last 0.1 s.
    fn stalled_capsules(&self) -> Vec<String> {
        let mean = self.inflow_velocity(self.time()).abs();
        if mean.is_nan() || mean <= 0.0 || self.stats.steps < 2 {
            return Vec::new();
        }
        self.capsule_diagnostics
            .iter()
            .filter_map(|d| {
                let how = match self.stats.trail_speed_m_per_s(d.capsule - 1) {
                    Some(v) if v.abs() < STALLED_TRAIL_FRACTION * mean => format!(
                        "its centroid moved at {:.3e} mm/s along the channel over the last {} s",
                        v * 1e3,
                        statistics::TRAIL_WINDOW_S
                    ),
                    Some(_) => return None,
                    None => {
                        let v = d.centroid_velocity_m_per_s;
                        let speed = v[0].hypot(v[1]);
                        if speed >= STALLED_FRACTION * mean {
                            return None;
                        }
                        format!("its centroid moves at {:.3e} mm/s", speed * 1e3)
                    }
                };
                Some(format!(
                    "capsule {} is at rest at x = {:.4} mm at t = {:.4} s ({how}, the mean inflow at {:.3} mm/s): the \
                     walls or a leak through its membrane hold it, so what the log shows from where it stopped is not \
                     a passage",
                    d.capsule,
                    d.membrane.centroid_m[0] * 1e3,
                    self.time(),
                    mean * 1e3
                ))
            })
            .collect()
    }

    /// Runs to the end, reporting every step to `observers`; `stop` (when set by another thread) ends the run
    /// after the current step. Observer errors (a full disk) end the run too, with the reason.
    pub fn run(&mut self, observers: &mut [&mut dyn Observer], stop: Option<&AtomicBool>) -> RunOutcome {
        self.stats.started = Instant::now();
        for o in observers.iter_mut() {
            if let Err(e) = o.started(self) {
                return self.finish(observers, RunStatus::Failed, format!("could not start the output: {e}"));
            }
        }
        while !self.is_finished() {
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                let reason = format!("stopped on request at t = {:.6} s", self.time());
                return self.finish(observers, RunStatus::Stopped, reason);
            }
            match self.step() {
                Ok(record) => {
                    for o in observers.iter_mut() {
                        if let Err(e) = o.step(self, &record) {
                            return self.finish(
                                observers,
                                RunStatus::Failed,
                                format!("could not write the output: {e}"),
                            );
                        }
                    }
                }
                Err(e @ RunError::Stopped { .. }) => return self.finish(observers, RunStatus::Stopped, e.to_string()),
                Err(e) => return self.finish(observers, RunStatus::Failed, e.to_string()),
            }
        }
        let reason = if self.plan.is_steady() {
            "steady solution computed".to_string()
        } else {
            format!("reached the end time {} s", self.end_time())
        };
        self.finish(observers, RunStatus::Completed, reason)
    }

    fn finish(&mut self, observers: &mut [&mut dyn Observer], status: RunStatus, reason: String) -> RunOutcome {
        let outcome = self.outcome(status, reason);
        for o in observers.iter_mut() {
            // The run is over either way; a failure to write the summary is reported by the observer itself.
            let _ = o.finished(self, &outcome);
        }
        outcome
    }
}

/// The scene's own speed scale (m/s): the `speed_scale` of a [`Simulation`].
fn speed_scale(scene: &Scene, plan: &Plan) -> f64 {
    let scales = crate::plan::Scales::of(scene, plan);
    let relaxing = scales.relaxation_speed_m_per_s.iter().copied().fold(0.0, f64::max);
    let capillary = scene
        .capsules
        .iter()
        .map(|c| 1e-3 * c.membrane.modulus_n_per_m / scene.fluid.viscosity_pa_s)
        .fold(0.0, f64::max);
    scales.velocity_m_per_s.max(relaxing).max(capillary).max(1e-12)
}

impl TimeTreatment {
    /// A short name for logs.
    pub fn name(&self) -> &'static str {
        match self {
            TimeTreatment::Steady => "steady",
            TimeTreatment::FixedStep => "fixed-step",
            TimeTreatment::AdaptiveStep => "adaptive-step",
        }
    }
}
