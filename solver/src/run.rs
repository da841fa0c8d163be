//! The simulation: a scene turned into a problem, advanced step by step, watched by observers.
//!
//! [`Simulation::new`] reads the plan and builds only what it names. [`Simulation::step`] is the algorithm of
//! one time step, in order:
//!
//! 1. choose the step `h` (fixed, or from the controller) and the BDF coefficients;
//! 2. assemble the right-hand side: the BDF history `-(1/h) M (a1 u_n + a2 u_{n-1})` and the loads;
//! 3. solve the flow at `t + h` (Stokes, Oseen or Newton, see [`crate::fluid::solve`]) from the predictor;
//! 4. estimate the local error from the predictor; reject and retry with a smaller step when too large, or
//!    when the nonlinear solve failed;
//! 5. accept: push the state into the history and report the step.
//!
//! A steady plan runs one solve instead. [`Simulation::run`] loops to the end time, hands every step to the
//! [`Observer`]s, and ends with a [`RunOutcome`] that says why it stopped, whatever happened.

use crate::coupling::implicit::MembraneStep;
use crate::coupling::{Capsule, CapsuleDiagnostics, ImplicitCoupling, Outside, Stencil};
use crate::fluid::time::{History, StepController};
use crate::fluid::{
    BoundaryData, ChannelFlow, FluidParameters, FluidProblem, FluidSolver, NonlinearSettings, StepSystem,
};
use crate::membrane::Membrane;
use crate::mesh::Mesh;
use crate::plan::{Plan, TimeTreatment, WorkCounters};
use crate::scene::CouplingKind;
use crate::scene::{Scene, TimeStepSpec};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Why a run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The time step fell below the smallest allowed one.
    #[error("the time step fell to {dt_s:.3e} s at t = {t_s:.6} s, below the minimum {min_dt_s:.3e} s: {cause}")]
    StepTooSmall {
        /// Time reached (s).
        t_s: f64,
        /// The step that would be needed (s).
        dt_s: f64,
        /// The smallest allowed step (s).
        min_dt_s: f64,
        /// The last failure.
        cause: String,
    },
    /// A fixed step failed; a fixed step is never shortened.
    #[error("the fixed step dt = {dt_s:.3e} s failed at t = {t_s:.6} s: {cause} (use a smaller numerics.time_step.dt_s, or an adaptive step)")]
    FixedStepFailed {
        /// Time reached (s).
        t_s: f64,
        /// The fixed step (s).
        dt_s: f64,
        /// What failed.
        cause: String,
    },
    /// The solution blew up.
    #[error("the run diverged at t = {t_s:.6} s: {cause}")]
    Diverged {
        /// Time reached (s).
        t_s: f64,
        /// What was seen.
        cause: String,
    },
    /// A capsule left the channel through the inlet or the outlet.
    #[error("capsule {capsule} left the channel at t = {t_s:.6} s: a membrane point is {cause} (a capsule leaving through the outlet is taken out of the flow in the last element column; a point anywhere else outside means the capsule reached the inlet, or the membrane blew up: the step is too large for the explicit coupling)")]
    CapsuleLeft {
        /// Time reached (s).
        t_s: f64,
        /// Which capsule (1-based).
        capsule: usize,
        /// Where the point went.
        cause: Outside,
    },
    /// A solve failed in a way a smaller step cannot fix.
    #[error(transparent)]
    Solve(#[from] crate::fluid::SolveError),
}

/// One accepted step, as written to the run log. SI units.
#[derive(Clone, Debug, Serialize)]
pub struct StepRecord {
    /// Step number (1 for the first step; the steady solve is step 1 at t = 0).
    pub step: u64,
    /// Time at the end of the step (s).
    pub time_s: f64,
    /// Step size (s); 0 for a steady solve.
    pub dt_s: f64,
    /// Mean inflow velocity `V(t)` (m/s).
    pub inflow_velocity_m_per_s: f64,
    /// Pressure drop `dp` (Pa).
    pub pressure_drop_pa: f64,
    /// Newton iterations (1 for a linear solve).
    pub newton_iterations: u32,
    /// Last Newton residual (N/m per unit width), 0 for a linear solve.
    pub residual: f64,
    /// Estimated relative local error of the step, if estimated.
    pub error_estimate: Option<f64>,
    /// Steps rejected before this one was accepted.
    pub rejected: u32,
    /// Wall-clock time since the run started (s).
    pub wall_time_s: f64,
    /// Each capsule's diagnostics at the end of the step.
    pub capsules: Vec<CapsuleDiagnostics>,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunStatus {
    /// Not finished yet.
    Running,
    /// Reached the end time (or the steady solution).
    Completed,
    /// Stopped on request.
    Stopped,
    /// Failed; the reason says why.
    Failed,
}

/// The end of a run: status, reason, and the headline numbers.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunOutcome {
    /// How it ended.
    pub status: RunStatus,
    /// Why, in words.
    pub reason: String,
    /// Time reached (s).
    pub time_s: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Largest pressure drop seen (Pa) and when (s).
    pub peak_pressure_drop_pa: f64,
    /// Time of the peak (s).
    pub peak_time_s: f64,
    /// Pressure drop at the last step (Pa).
    pub final_pressure_drop_pa: f64,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Work done.
    pub counters: WorkCounters,
    /// The steady pressure drop of the same channel and flow without capsules (Pa), when there are capsules.
    #[serde(default)]
    pub reference_pressure_drop_pa: Option<f64>,
    /// The extra pressure the capsules cost (Pa): the largest `dp - reference` after the inflow ramp has ended.
    #[serde(default)]
    pub extra_pressure_pa: Option<f64>,
    /// Time of that largest extra pressure (s).
    #[serde(default)]
    pub extra_pressure_time_s: Option<f64>,
    /// Each capsule's headline numbers.
    #[serde(default)]
    pub capsules: Vec<CapsuleSummary>,
}

/// The headline numbers of one capsule in a run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CapsuleSummary {
    /// Area change since `t = 0` at the last step (percent).
    pub final_area_change_pct: f64,
    /// Largest `|area change|` over the run (percent).
    pub max_abs_area_change_pct: f64,
    /// Points at the last step.
    pub final_points: usize,
    /// Points moved back from a wall over the run.
    pub wall_contacts: u64,
    /// Largest Taylor deformation over the run.
    pub max_taylor_deformation: f64,
    /// When the capsule left through the outlet (s); `None` while it is in the channel. The "final" figures
    /// above are then those of its last step in the channel.
    #[serde(default)]
    pub left_through_outlet_s: Option<f64>,
}

/// Something that watches a run: the run log, the VTK series, the server's frame publisher.
pub trait Observer {
    /// Called once before the first step.
    fn started(&mut self, _sim: &Simulation) -> std::io::Result<()> {
        Ok(())
    }
    /// Called after every accepted step.
    fn step(&mut self, sim: &Simulation, record: &StepRecord) -> std::io::Result<()>;
    /// Called once at the end, whatever the outcome.
    fn finished(&mut self, _sim: &Simulation, _outcome: &RunOutcome) -> std::io::Result<()> {
        Ok(())
    }
}

/// A running simulation of one scene.
pub struct Simulation {
    /// The scene, as given.
    pub scene: Scene,
    /// What the scene calls for.
    pub plan: Plan,
    /// The flow solver (problem, operators, LU).
    pub fluid: FluidSolver,
    /// The solution history (velocity and pressure dofs).
    pub history: History,
    controller: Option<StepController>,
    dt_s: f64,
    nonlinear: NonlinearSettings,
    velocity_scale: f64,
    step: u64,
    started: Instant,
    peak: (f64, f64),
    last_dp: f64,
    capsules: Vec<Capsule>,
    coupling: CouplingKind,
    implicit: ImplicitCoupling,
    reference_dp: Option<f64>,
    extra: Option<(f64, f64)>,
    capsule_extremes: Vec<(f64, f64)>,
    capsule_pressures: Vec<f64>,
    /// The capsules' diagnostics at the last accepted step, computed once there (the pressure means loop over
    /// the mesh) for the log, the frames and the summary alike.
    capsule_diagnostics: Vec<CapsuleDiagnostics>,
}

impl Simulation {
    /// Builds the problem of a validated scene.
    pub fn new(scene: Scene) -> Self {
        let plan = Plan::from_scene(&scene);
        let geometry = scene.channel.geometry();
        let (nx, ny) = scene.numerics.mesh.elements();
        let mesh = Mesh::channel(&geometry, nx, ny);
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
        let problem = FluidProblem::new(mesh.clone(), params, BoundaryData::Channel(flow.clone()));
        let n = problem.n_dofs();
        let capsules: Vec<Capsule> = scene.capsules.iter().map(|c| Capsule::from_spec(c, &mesh)).collect();
        let (controller, dt_s) = match scene.numerics.time_step {
            TimeStepSpec::Fixed { dt_s } => (None, dt_s),
            TimeStepSpec::Adaptive { tolerance, initial_dt_s, min_dt_s, max_dt_s } => {
                (Some(StepController { tolerance, min_step_s: min_dt_s, max_step_s: max_dt_s }), initial_dt_s)
            }
        };
        let nl = &scene.numerics.nonlinear;
        let nonlinear =
            NonlinearSettings { scheme: nl.scheme, tolerance: nl.tolerance, max_iterations: nl.max_iterations };
        let reference_dp = (!capsules.is_empty())
            .then(|| {
                let reference = FluidProblem::new(mesh, params, BoundaryData::Channel(flow));
                // Newton whatever the scene's scheme: a linearly implicit steady solve from rest would be Stokes.
                let newton = NonlinearSettings { scheme: crate::scene::NonlinearScheme::Newton, ..nonlinear };
                Self::reference_pressure_drop(reference, &newton, velocity_scale)
            })
            .flatten();
        let capsule_diagnostics =
            capsules.iter().enumerate().map(|(i, c)| c.diagnostics(i + 1, &problem, &vec![0.0; n], 0.0)).collect();
        Simulation {
            plan,
            fluid: FluidSolver::new(problem),
            history: History::new(0.0, vec![0.0; n]),
            controller,
            dt_s,
            nonlinear,
            velocity_scale,
            step: 0,
            started: Instant::now(),
            peak: (f64::NEG_INFINITY, 0.0),
            last_dp: 0.0,
            capsules,
            coupling: scene.numerics.coupling,
            implicit: ImplicitCoupling::new(),
            reference_dp,
            extra: None,
            capsule_extremes: vec![(0.0, 0.0); scene.capsules.len()],
            capsule_pressures: vec![0.0; scene.capsules.len()],
            capsule_diagnostics,
            scene,
        }
    }

    /// The steady pressure drop of the flow at full inflow without capsules (Pa): one steady solve on a
    /// separate copy of the problem, so the run's own counters and factorisations are not touched.
    fn reference_pressure_drop(problem: FluidProblem, nonlinear: &NonlinearSettings, scale: f64) -> Option<f64> {
        let mut solver = FluidSolver::new(problem);
        // Long after any ramp: the boundary data are at their full value.
        let t = 1e6;
        let mut rhs = vec![0.0; solver.problem.n_dofs()];
        solver.problem.add_external_loads(t, &mut rhs);
        let guess = vec![0.0; rhs.len()];
        let system =
            StepSystem { c: 0.0, rhs: &rhs, t_s: t, guess: &guess, extrapolated: &guess, velocity_scale: scale };
        let (u, _) = solver.solve(system, nonlinear).ok()?;
        Some(solver.problem.pressure_drop(&u))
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
    /// of the element pressures (see [`crate::coupling::implicit`]).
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
        (self.step > 0).then_some(self.peak)
    }

    /// The end time (s).
    pub fn end_time(&self) -> f64 {
        self.scene.numerics.end_time_s
    }

    /// The work counters so far.
    pub fn counters(&self) -> WorkCounters {
        self.fluid.problem.counters
    }

    /// True when there is nothing left to compute.
    pub fn is_finished(&self) -> bool {
        if self.plan.is_steady() {
            self.step > 0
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

    /// Advances by one accepted step (or does the steady solve).
    ///
    /// # Errors
    /// [`RunError`] when no acceptable step can be found or the solution diverges; the state is then the last
    /// accepted one.
    pub fn step(&mut self) -> Result<StepRecord, RunError> {
        if self.plan.is_steady() {
            return self.steady_solve();
        }
        let mut rejected = 0u32;
        loop {
            let t = self.time();
            let remaining = self.end_time() - t;
            // Stretch the step slightly rather than leave a sliver before the end time; a remainder equal to the
            // step up to round-off keeps the step, so a fixed-step run never refactorises for its last step.
            let keep = remaining > 1.05 * self.dt_s || (remaining - self.dt_s).abs() <= 1e-6 * self.dt_s;
            let h = if keep { self.dt_s } else { remaining };
            let [a0, a1, a2] = self.history.coefficients(h);
            let problem = &self.fluid.problem;
            let mut rhs = vec![0.0; problem.n_dofs()];
            problem.add_mass_times(self.history.current(), -a1 / h, &mut rhs);
            if let Some(prev) = self.history.previous() {
                problem.add_mass_times(prev, -a2 / h, &mut rhs);
            }
            problem.add_external_loads(t + h, &mut rhs);
            let predicted = self.history.predict(h);
            let extrapolated = self.history.extrapolate_linear(h);
            let system = StepSystem {
                c: a0 / h,
                rhs: &rhs,
                t_s: t + h,
                guess: &predicted,
                extrapolated: &extrapolated,
                velocity_scale: self.velocity_scale,
            };
            let result = if !self.capsules.iter().any(Capsule::in_channel) {
                self.fluid.solve(system, &self.nonlinear).map(|(u, r)| (u, r, Vec::new()))
            } else {
                self.coupled_solve(system, h, [a0, a1, a2])
            };
            let (u, report, positions) = match result {
                Ok(r) => r,
                Err(e) => {
                    rejected += 1;
                    self.fluid.problem.counters.steps_rejected += 1;
                    let Some(ctrl) = self.controller else {
                        let cause = format!("{e}{}", self.compression_hint());
                        return Err(RunError::FixedStepFailed { t_s: t, dt_s: h, cause });
                    };
                    self.dt_s = 0.5 * h;
                    if self.dt_s < ctrl.min_step_s {
                        return Err(RunError::StepTooSmall {
                            t_s: t,
                            dt_s: self.dt_s,
                            min_dt_s: ctrl.min_step_s,
                            cause: format!("{e}{}", self.compression_hint()),
                        });
                    }
                    continue;
                }
            };
            let n_vel = self.fluid.problem.n_velocity_dofs();
            let scale = self.velocity_scale.max(self.fluid.problem.max_speed(&u));
            let error = self.history.error_factor(h).map(|f| {
                let diff = u[..n_vel].iter().zip(&predicted[..n_vel]).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                (f * diff).abs() / scale
            });
            if let (Some(ctrl), Some(err)) = (self.controller, error) {
                let next = ctrl.next_step(h, err);
                if !ctrl.accepts(err) {
                    rejected += 1;
                    self.fluid.problem.counters.steps_rejected += 1;
                    if h <= ctrl.min_step_s * (1.0 + 1e-9) {
                        return Err(RunError::StepTooSmall {
                            t_s: t,
                            dt_s: next,
                            min_dt_s: ctrl.min_step_s,
                            cause: format!("local error {err:.3e} above tolerance {:.3e}", ctrl.tolerance),
                        });
                    }
                    self.dt_s = next;
                    continue;
                }
                if h == self.dt_s || h >= remaining {
                    self.dt_s = next;
                }
            }
            if scale > 1e6 * self.velocity_scale.max(1e-3) {
                let cause = format!("largest speed {scale:.3e} m/s{}", self.compression_hint());
                return Err(RunError::Diverged { t_s: t + h, cause });
            }
            if positions.iter().flatten().any(|p: &[f64; 2]| !p.iter().all(|v| v.is_finite())) {
                return Err(RunError::Diverged { t_s: t + h, cause: "a membrane position is not finite".into() });
            }
            let mesh = &self.fluid.problem.mesh;
            let in_channel = self.capsules.iter_mut().enumerate().filter(|(_, c)| c.in_channel());
            for (((i, capsule), new), made_up) in
                in_channel.zip(positions).zip(report.area_made_up_m2.iter().copied().chain(std::iter::repeat(0.0)))
            {
                if Capsule::reaches_outlet(mesh, &new) {
                    capsule.leave(t + h);
                    self.capsule_pressures[i] = 0.0;
                    continue;
                }
                capsule.accept(mesh, new, h, made_up).map_err(|cause| RunError::CapsuleLeft {
                    t_s: t + h,
                    capsule: i + 1,
                    cause,
                })?;
            }
            let dp = self.fluid.problem.pressure_drop(&u);
            self.history.push(h, u);
            return Ok(self.accept(
                h,
                dp,
                report.iterations,
                report.residuals.last().copied().unwrap_or(0.0),
                error,
                rejected,
            ));
        }
    }

    fn steady_solve(&mut self) -> Result<StepRecord, RunError> {
        let problem = &self.fluid.problem;
        let mut rhs = vec![0.0; problem.n_dofs()];
        problem.add_external_loads(0.0, &mut rhs);
        let guess = self.history.current().to_vec();
        let system = StepSystem {
            c: 0.0,
            rhs: &rhs,
            t_s: 0.0,
            guess: &guess,
            extrapolated: &guess,
            velocity_scale: self.velocity_scale,
        };
        let (u, report) = self.fluid.solve(system, &self.nonlinear)?;
        let dp = self.fluid.problem.pressure_drop(&u);
        self.history = History::new(0.0, u);
        Ok(self.accept(0.0, dp, report.iterations, report.residuals.last().copied().unwrap_or(0.0), None, 0))
    }

    fn accept(
        &mut self,
        h: f64,
        dp: f64,
        iterations: u32,
        residual: f64,
        error: Option<f64>,
        rejected: u32,
    ) -> StepRecord {
        self.step += 1;
        self.fluid.problem.counters.steps_accepted += 1;
        let t = self.time();
        if dp > self.peak.0 {
            self.peak = (dp, t);
        }
        self.last_dp = dp;
        if let Some(reference) = self.reference_dp {
            if t >= self.scene.inflow.ramp.end_time_s() && self.extra.is_none_or(|(e, _)| dp - reference > e) {
                self.extra = Some((dp - reference, t));
            }
        }
        self.capsule_diagnostics = self
            .capsules
            .iter()
            .zip(&self.capsule_pressures)
            .enumerate()
            .filter(|(_, (c, _))| c.in_channel())
            .map(|(i, (c, &pc))| c.diagnostics(i + 1, &self.fluid.problem, self.history.current(), pc))
            .collect();
        let capsules = self.capsule_diagnostics.clone();
        for d in &capsules {
            let ext = &mut self.capsule_extremes[d.capsule - 1];
            ext.0 = ext.0.max(d.area_change_pct.abs());
            ext.1 = ext.1.max(d.membrane.taylor_deformation);
        }
        StepRecord {
            step: self.step,
            time_s: t,
            dt_s: h,
            inflow_velocity_m_per_s: self.inflow_velocity(t),
            pressure_drop_pa: dp,
            newton_iterations: iterations,
            residual,
            error_estimate: error,
            rejected,
            wall_time_s: self.started.elapsed().as_secs_f64(),
            capsules,
        }
    }

    /// Solves one step with the capsules: explicitly (the paper's: forces at `X_n`, then
    /// `X_{n+1} = X_n + dt U(X_n)`) or implicitly in the positions, both with the capsules' pressures (see
    /// [`crate::coupling::implicit`]). Returns the fluid solution, the report, and each capsule's new positions
    /// (not yet accepted).
    #[allow(clippy::type_complexity)]
    fn coupled_solve(
        &mut self,
        system: StepSystem,
        h: f64,
        [a0, a1, a2]: [f64; 3],
    ) -> Result<(Vec<f64>, crate::fluid::SolveReport, Vec<Vec<[f64; 2]>>), crate::fluid::SolveError> {
        let mesh = &self.fluid.problem.mesh;
        let explicit = self.coupling == CouplingKind::Explicit;
        let mut membranes = Vec::with_capacity(self.capsules.len());
        let mut stencils = Vec::with_capacity(self.capsules.len());
        let mut history = Vec::with_capacity(self.capsules.len());
        let mut target_areas = Vec::with_capacity(self.capsules.len());
        for c in self.capsules.iter().filter(|c| c.in_channel()) {
            // B and B^T are evaluated at X_n (always in the mesh: accepted positions are confined). Evaluating
            // them at the extrapolated X* would make the coupling second order, but it is unstable for steps
            // above about 2 ms: measured on a circle in Stokes flow with dt = 10 ms, the Taylor deformation
            // doubled every step from 1e-5 to 0.2; at X_n it stays at 1e-5.
            let s: Vec<Stencil> = c.stencils(mesh).map_err(|_| crate::fluid::SolveError::NotFinite)?;
            membranes.push(c.membrane.clone());
            stencils.push(s);
            target_areas.push(c.target_area());
            history.push(if explicit {
                c.membrane.points().iter().map(|x| [x[0] / h, x[1] / h]).collect()
            } else {
                c.history_term(a1, a2, h)
            });
        }
        let step = MembraneStep {
            membranes: &mut membranes,
            stencils: &stencils,
            history: &history,
            target_areas: &target_areas,
            c: if explicit { 1.0 / h } else { a0 / h },
            explicit,
            contact: (self.scene.numerics.wall_contact_range > 0.0).then_some(crate::coupling::WallContact {
                geometry: mesh.geometry,
                range_elements: self.scene.numerics.wall_contact_range,
                ny: mesh.ny,
            }),
        };
        let (u, pc, report) = self.implicit.solve(&mut self.fluid, system, &self.nonlinear, step)?;
        let in_channel = self.capsule_pressures.iter_mut().zip(&self.capsules).filter(|(_, c)| c.in_channel());
        for ((slot, _), p) in in_channel.zip(pc) {
            *slot = p;
        }
        Ok((u, report, membranes.into_iter().map(|m| m.points().to_vec()).collect()))
    }

    /// A note for a failed step when a membrane was under compression at the last accepted step: a law
    /// without prestress (Hookean, neo-Hookean) goes slack where the capsule is squeezed, and a membrane with
    /// negative tension and no bending rigidity crumples at the point spacing (measured: C2's capsule with
    /// either law diverges at the throat at 5 ms steps; with a bending modulus of 1e-11 N m it passes).
    fn compression_hint(&self) -> String {
        let Some(d) = self.capsule_diagnostics.iter().find(|d| d.membrane.min_tension_n_per_m < 0.0) else {
            return String::new();
        };
        let bending = self.capsules[d.capsule - 1].membrane.bending_modulus_n_m() > 0.0;
        format!(
            "; capsule {}'s membrane was under compression (smallest tension {:.3e} N/m){}",
            d.capsule,
            d.membrane.min_tension_n_per_m,
            if bending {
                ": a stiffer capsules[].membrane.bending_modulus_n_m, or a smaller step, may hold it"
            } else {
                ": without bending rigidity it crumples at the point spacing; give capsules[].membrane.bending_modulus_n_m (e.g. 1e-11 N m with spontaneous_curvature_per_mm = 1/R), or use the paper's prestressed law"
            }
        )
    }

    /// The outcome so far, with the given status and reason.
    pub fn outcome(&self, status: RunStatus, reason: impl Into<String>) -> RunOutcome {
        RunOutcome {
            status,
            reason: reason.into(),
            time_s: self.time(),
            steps: self.step,
            peak_pressure_drop_pa: if self.step > 0 { self.peak.0 } else { 0.0 },
            peak_time_s: self.peak.1,
            final_pressure_drop_pa: self.last_dp,
            wall_time_s: self.started.elapsed().as_secs_f64(),
            counters: self.counters(),
            reference_pressure_drop_pa: self.reference_dp,
            extra_pressure_pa: self.extra.map(|e| e.0),
            extra_pressure_time_s: self.extra.map(|e| e.1),
            capsules: self
                .capsules
                .iter()
                .zip(&self.capsule_extremes)
                .map(|(c, ext)| {
                    let d = c.membrane.diagnostics();
                    CapsuleSummary {
                        final_area_change_pct: 100.0 * (d.area_m2 / c.initial_area_m2() - 1.0),
                        max_abs_area_change_pct: ext.0,
                        final_points: d.points,
                        wall_contacts: c.wall_contacts(),
                        max_taylor_deformation: ext.1,
                        left_through_outlet_s: c.left_at_s(),
                    }
                })
                .collect(),
        }
    }

    /// Runs to the end, reporting every step to `observers`; `stop` (when set by another thread) ends the run
    /// after the current step. Observer errors (a full disk) end the run too, with the reason.
    pub fn run(&mut self, observers: &mut [&mut dyn Observer], stop: Option<&AtomicBool>) -> RunOutcome {
        self.started = Instant::now();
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
