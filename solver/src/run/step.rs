//! One time step, stage by stage. [`Simulation::step`] reads as the algorithm:
//!
//! 1. **size**: the step `h`, fixed or from the controller, shortened so no membrane point moves more than the
//!    plan's fraction of a column ([`crate::plan::scales::MEMBRANE_COURANT`]), stretched so no sliver is left
//!    before the end;
//! 2. **system**: the BDF coefficients, the right-hand side `-(1/h) M (a1 u_n + a2 u_{n-1})` plus the loads,
//!    the predictor and the extrapolated velocity;
//! 3. **solve**: the flow at `t + h` (Stokes, Oseen, semi-implicit or Newton, [`crate::fluid::solve`]), with
//!    the capsules' membranes and pressures when there are any ([`crate::coupling::step`]);
//! 4. **verdict**: a failed solve shortens an adaptive step (a fixed step fails the run); the local error from
//!    the predictor (Milne's device) is judged by the controller; a solution that blew up ends the run;
//! 5. **capsules**: each capsule takes its new positions, or leaves through the outlet;
//! 6. **record**: the state goes into the history, the statistics and the capsules' diagnostics are updated,
//!    and the step's record is returned for the observers.

use super::{RunError, Simulation, StepRecord};
use crate::coupling::location::element_of;
use crate::coupling::{Capsule, CapsuleDiagnostics, MembraneStep, Stencil, WallContact};
use crate::fluid::time::History;
use crate::fluid::{BoundaryData, SolveError, SolveReport, StepSystem};
use crate::plan::add_elapsed;
use crate::scene::{CouplingKind, TimeStepSpec};
use std::time::Instant;

/// How many times a fixed step may be halved to get past a step that failed, before the run fails: a 5 ms step
/// down to 78 us.
pub const FIXED_STEP_HALVINGS: u32 = 6;

/// How many steps in a row a shortened fixed step must be accepted without a refusal before it doubles back
/// towards the scene's step. Doubling back at once, a difficulty that lasts (a capsule in wall contact at a
/// step four times C4's) is met again at every other step, each time a refused solve.
pub const FIXED_STEP_RECOVERY: u32 = 4;

/// How many times the scene's own speed scale (the simulation's `speed_scale`) the largest speed of an
/// accepted step may be. A flow driven by the inflow, the walls or a membrane stays within a few times it; an
/// unstable step multiplies the speed (measured: by about 1000 per step when the explicit convection of C4 at ten
/// times its flow rate blows up at 5 ms). The bound is the scene's, not the last step's: measured against the
/// last step's speed, a blow-up growing by less than a hundredfold per step was accepted step after step
/// (C4 at ten times its flow rate with the semi-implicit scheme forced logged a peak of 3e5 Pa before it failed).
pub const SPEED_GROWTH_LIMIT: f64 = 100.0;

/// The most a capsule's area may change in one step, as a fraction of its initial area. With the exact
/// end-of-step area (the default) it changes by round-off; the plain constraint `dA/dt = 0` loses 3-5% over
/// the second of a Table 1 case at 5 ms steps, about 0.02% per step (`docs/capsule.md`), fifty times below this.
pub const MAX_AREA_CHANGE_PER_STEP: f64 = 0.01;

/// A step being tried: its size, BDF coefficients and system data.
struct Trial {
    /// Time at the start (s).
    t: f64,
    /// Step size (s).
    h: f64,
    /// BDF coefficients `[a0, a1, a2]` of this step size and the history's.
    coefficients: [f64; 3],
    /// The right-hand side: BDF history and loads at `t + h`.
    rhs: Vec<f64>,
    /// The predictor (Newton's starting iterate and the error estimate's reference).
    predicted: Vec<f64>,
    /// The linearly extrapolated velocity (the convecting field of the linearised schemes).
    extrapolated: Vec<f64>,
}

impl Trial {
    /// The step's system for the fluid solvers.
    fn system(&self, velocity_scale: f64) -> StepSystem<'_> {
        StepSystem {
            c: self.coefficients[0] / self.h,
            rhs: &self.rhs,
            t_s: self.t + self.h,
            guess: &self.predicted,
            extrapolated: &self.extrapolated,
            velocity_scale,
        }
    }
}

/// What a solve of the trial gave.
struct Solution {
    /// The fluid dofs at `t + h`.
    u: Vec<f64>,
    /// What the nonlinear solve did.
    report: SolveReport,
    /// Each capsule in the channel's new positions (m), not yet accepted.
    positions: Vec<Vec<[f64; 2]>>,
    /// Each capsule in the channel's pressure `p_c` (Pa), not yet accepted.
    pressures: Vec<f64>,
}

impl Simulation {
    /// Advances by one accepted step (or does the steady solve).
    ///
    /// # Errors
    /// [`RunError`] when no acceptable step can be found or the solution diverges; the state is then the last
    /// accepted one, the size of the next step included (only the work counters count the failed tries), so a
    /// checkpoint written then is the last good state.
    pub fn step(&mut self) -> Result<StepRecord, RunError> {
        let dt_s = self.dt_s;
        let result = self.try_step();
        if result.is_err() {
            self.dt_s = dt_s;
        }
        result
    }

    fn try_step(&mut self) -> Result<StepRecord, RunError> {
        if self.plan.is_steady() {
            return self.steady_solve();
        }
        let start = Instant::now();
        self.reference_solve()?;
        add_elapsed(&mut self.fluid.problem.times.reference_s, start);
        let mut rejected = 0u32;
        loop {
            let start = Instant::now();
            let trial = self.trial(self.step_size());
            add_elapsed(&mut self.fluid.problem.times.setup_s, start);
            let solution = match self.solve(&trial) {
                Ok(solution) => solution,
                Err(SolveError::Cancelled) => return Err(RunError::Stopped { t_s: trial.t }),
                Err(e) => {
                    rejected += 1;
                    self.retry_smaller(&trial, e.to_string())?;
                    continue;
                }
            };
            let start = Instant::now();
            let error = self.error_estimate(&trial, &solution.u, &solution.positions);
            add_elapsed(&mut self.fluid.problem.times.checks_s, start);
            if !self.controller_accepts(&trial, error)? {
                rejected += 1;
                continue;
            }
            let start = Instant::now();
            if let Err(cause) = self.check_physical(&trial, &solution) {
                add_elapsed(&mut self.fluid.problem.times.checks_s, start);
                rejected += 1;
                self.retry_smaller(&trial, cause)?;
                continue;
            }
            self.move_capsules(&trial, &solution)?;
            add_elapsed(&mut self.fluid.problem.times.checks_s, start);
            let start = Instant::now();
            let dp = self.fluid.problem.pressure_drop(&solution.u);
            self.history.push(trial.h, solution.u);
            self.calm_steps = if rejected == 0 { self.calm_steps.saturating_add(1) } else { 0 };
            self.restore_fixed_step();
            let record = self.record(trial.h, dp, &solution.report, error, rejected);
            add_elapsed(&mut self.fluid.problem.times.record_s, start);
            return Ok(record);
        }
    }

    /// Stage 1: the size of the next step (s): the fixed or the controller's, at most the membrane Courant cap's
    /// ([`Simulation::courant_step`]). Stretched slightly rather than leave a sliver before the end time; a
    /// remainder equal to the step up to round-off keeps the step, so a fixed-step run never refactorises for its
    /// last step.
    ///
    /// *Capped fixed steps.* A step of a new size factorises the whole matrix; a repeated one, where the coupled
    /// step keeps the fluid's part eliminated for it (the condensed system's window, [`crate::linalg::slabs`]),
    /// only its membranes' window. So a fixed step the cap shortens after a step of full size is cut to the cap,
    /// as a lone short step costs one whole factorisation either way; if the next one must be shortened too, the
    /// fixed step is halved until it is within the cap (down to [`FIXED_STEP_HALVINGS`] halvings, then the cap
    /// itself), and the halved size repeats until the cap allows the longer one by [`DOUBLING_MARGIN`]. Cut to
    /// the cap, each of a run of capped steps was a size of its own: on the paper mesh twice as fine, C4's 66
    /// capped steps of 212 took 70% of its second. Where no window is kept (the bordered system, the whole
    /// matrix asked for or slabs too large for their memory) and for an adaptive step, the step is cut to the
    /// cap: halving would only take more steps.
    fn step_size(&self) -> f64 {
        let cap = self.courant_step();
        let h = match (self.controller, &self.plan.time_step) {
            (None, TimeStepSpec::Fixed { dt_s: fixed }) if self.windowed => {
                let last = self.history.last_step();
                if self.dt_s > cap && last.is_none_or(|l| l >= self.dt_s) {
                    cap
                } else {
                    let smallest = halved(*fixed, FIXED_STEP_HALVINGS);
                    let grows = |h: f64| last.is_some_and(|l| h > l && is_halved(*fixed, l));
                    let mut h = self.dt_s;
                    while 0.5 * h >= smallest && (h > cap || (grows(h) && DOUBLING_MARGIN * h > cap)) {
                        h *= 0.5;
                    }
                    h.min(cap)
                }
            }
            _ => self.dt_s.min(cap),
        };
        let remaining = self.end_time() - self.time();
        let keep = remaining > 1.05 * h || (remaining - h).abs() <= 1e-6 * h;
        if keep {
            h
        } else {
            remaining
        }
    }

    /// The longest step (s) in which no membrane point moves more than the plan's `membrane_courant` of the
    /// width of its column, at the interpolated velocity it has where the step starts; infinite without the cap
    /// or without motion. Predicted rather than found out: the physical checks refuse a step that moves a point
    /// more than a whole column, and each refusal costs a solve.
    fn courant_step(&self) -> f64 {
        let Some(fraction) = self.plan.membrane_courant else {
            return f64::INFINITY;
        };
        let mesh = &self.fluid.problem.mesh;
        let u = self.history.current();
        let mut fastest = 0.0f64; // the largest speed over column width (1/s)
        for capsule in self.capsules.iter().filter(|c| c.in_channel()) {
            let Ok(stencils) = capsule.stencils(mesh) else { continue };
            for (s, x) in stencils.iter().zip(capsule.membrane.points()) {
                let v = s.interpolate(u);
                fastest = fastest.max(v[0].hypot(v[1]) / mesh.column_width_at(x[0]));
            }
        }
        if fastest > 0.0 {
            fraction / fastest
        } else {
            f64::INFINITY
        }
    }

    /// Stage 2: the BDF system of a step of size `h` from the current state.
    fn trial(&self, h: f64) -> Trial {
        let t = self.time();
        let [a0, a1, a2] = self.history.coefficients(h);
        let problem = &self.fluid.problem;
        let mut rhs = vec![0.0; problem.n_dofs()];
        problem.add_mass_times(self.history.current(), -a1 / h, &mut rhs);
        if let Some(prev) = self.history.previous() {
            problem.add_mass_times(prev, -a2 / h, &mut rhs);
        }
        problem.add_external_loads(t + h, &mut rhs);
        Trial {
            t,
            h,
            coefficients: [a0, a1, a2],
            rhs,
            predicted: self.history.predict(h),
            extrapolated: self.history.extrapolate_linear(h),
        }
    }

    /// Stage 3: the flow alone, or coupled with the capsules in the channel.
    fn solve(&mut self, trial: &Trial) -> Result<Solution, SolveError> {
        let system = trial.system(self.velocity_scale);
        if !self.capsules.iter().any(Capsule::in_channel) {
            let start = Instant::now();
            let (u, report) = self.fluid.solve(system, &self.plan.nonlinear)?;
            add_elapsed(&mut self.fluid.problem.times.flow_only_s, start);
            return Ok(Solution { u, report, positions: Vec::new(), pressures: Vec::new() });
        }
        self.coupled_solve(trial)
    }

    /// Solves one step with the capsules, the membrane force taken as the plan says (implicit, or the paper's
    /// explicit: forces at `X_n`, then `X_{n+1} = X_n + dt U(X_n)`), both with the capsules' pressures (see
    /// [`crate::coupling::step`]). The capsules keep their positions; the new ones are returned.
    fn coupled_solve(&mut self, trial: &Trial) -> Result<Solution, SolveError> {
        let start = Instant::now();
        let Trial { h, coefficients: [a0, a1, a2], .. } = *trial;
        let mesh = &self.fluid.problem.mesh;
        let explicit = self.plan.coupling == CouplingKind::Explicit;
        let in_channel: Vec<&Capsule> = self.capsules.iter().filter(|c| c.in_channel()).collect();
        let mut membranes = Vec::with_capacity(in_channel.len());
        let mut stencils = Vec::with_capacity(in_channel.len());
        let mut history = Vec::with_capacity(in_channel.len());
        let mut target_areas = Vec::with_capacity(in_channel.len());
        let lagged: Vec<f64> = self
            .capsules
            .iter()
            .zip(&self.capsule_pressures)
            .filter(|(c, _)| c.in_channel())
            .map(|(_, p)| *p)
            .collect();
        for c in in_channel {
            // B and B^T are evaluated at X_n (always in the mesh: accepted positions are confined). Evaluating
            // them at the extrapolated X* would make the coupling second order, but it is unstable for steps
            // above about 2 ms: measured on a circle in Stokes flow with dt = 10 ms, the Taylor deformation
            // doubled every step from 1e-5 to 0.2; at X_n it stays at 1e-5.
            let s: Vec<Stencil> = c.stencils(mesh).map_err(|_| SolveError::NotFinite)?;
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
            grad_div_pa_s: self.plan.grad_div_pa_s,
            c: if explicit { 1.0 / h } else { a0 / h },
            coupling: self.plan.coupling,
            contact: self.wall_contact(),
            lagged_pressures: &lagged,
            // A fixed step at its size or one of its halvings, taken after one of the same size (BDF2's a0 = 3/2).
            recurring: matches!(self.plan.time_step, TimeStepSpec::Fixed { dt_s } if is_halved(dt_s, h))
                && (a0 - 1.5).abs() < 1e-12
                && !self.scene.numerics.whole_matrix,
        };
        let kind = self.plan.linear_system.expect("a plan with capsules names its linear system");
        let system = trial.system(self.velocity_scale);
        add_elapsed(&mut self.fluid.problem.times.setup_s, start);
        let (u, pressures, report) =
            self.coupled.solve_by(kind, &mut self.fluid, system, &self.plan.nonlinear, step)?;
        Ok(Solution { u, report, positions: membranes.into_iter().map(|m| m.points().to_vec()).collect(), pressures })
    }

    /// Stage 4a: a step that failed (its solve, or its physical checks) is tried again at half the size, down
    /// to the controller's smallest step (adaptive) or [`FIXED_STEP_HALVINGS`] halvings of the fixed step;
    /// below that the run fails, naming the cause and what to change.
    fn retry_smaller(&mut self, trial: &Trial, cause: String) -> Result<(), RunError> {
        self.fluid.problem.counters.steps_rejected += 1;
        let cause = format!("{cause}{}{}", self.compression_hint(), self.limit_hints());
        self.stats.refused(trial.t, trial.h, &cause);
        let next = 0.5 * trial.h;
        match (self.controller, self.plan.time_step.clone()) {
            (Some(ctrl), _) if next < ctrl.min_step_s => {
                Err(RunError::StepTooSmall { t_s: trial.t, dt_s: next, min_dt_s: ctrl.min_step_s, cause })
            }
            (None, TimeStepSpec::Fixed { dt_s }) if next < halved(dt_s, FIXED_STEP_HALVINGS) => {
                Err(RunError::FixedStepFailed { t_s: trial.t, dt_s, smallest_s: trial.h, cause })
            }
            _ => {
                self.dt_s = next;
                Ok(())
            }
        }
    }

    /// After [`FIXED_STEP_RECOVERY`] accepted steps in a row without a refusal, a fixed step that had to be
    /// shortened doubles back towards the fixed size (from its own size: a step the membrane Courant cap made
    /// shorter does not lower it).
    fn restore_fixed_step(&mut self) {
        if let (None, TimeStepSpec::Fixed { dt_s: fixed }) = (self.controller, &self.plan.time_step) {
            if self.dt_s < *fixed && self.calm_steps >= FIXED_STEP_RECOVERY {
                self.calm_steps = 0;
                self.dt_s = (2.0 * self.dt_s).min(*fixed);
            }
        }
    }

    /// Stage 4b: the estimated relative local error of the velocity (Milne's device: the difference between
    /// the solution and the predictor, scaled by the history's error factor), when the history allows one: its
    /// root mean square over the velocity dofs away from the membranes, over the larger of the velocity scale
    /// and the largest speed.
    ///
    /// *Away from the membranes*: the dofs of the elements that hold a membrane point at `t_n` or `t_n + h`, and
    /// of their neighbours, are left out. A point's force enters through the basis functions of its element, whose
    /// gradients jump at the element's edges; as points cross edges the velocity there is continuous in time but
    /// kinked, and the predictor's quadratic extrapolation misses each kink by the step's whole change, whatever
    /// the step. One element further the discrete response to a point force is smooth in its position, and the
    /// flow there carries the capsule's motion. Measured on C4 to 0.6 s with an adaptive step up to 10 ms, without
    /// the grad-div term (`capflow run` of `c4.json` with `numerics.time_step` replaced and
    /// `numerics.grad_div = 0`; about 20.25 Pa at vanishing steps then):
    /// - all dofs, tolerance 1e-3: 2583 steps (112 s), steps of 20-400 us in the throat, peak 20.252 Pa;
    /// - without the membranes' elements only: 652 steps (28 s), 200-950 us;
    /// - without them and their neighbours, tolerance 1e-3: 195 steps (10 s), 0.7-3 ms, peak 20.67 Pa;
    ///   tolerance 1e-4: 883 steps (34 s), peak 20.264 Pa. At a fixed 5 ms (120 steps) the peak is 21.61 Pa.
    ///
    /// With the plan's default grad-div term, tolerance 1e-3 is about as accurate as a fixed 2.5 ms step for the
    /// Table 1 cases, at 0.7-1.2 times its cost (`assets/sweeps/timestep.json`, docs/capsule.md).
    ///
    /// The mean, not the largest: with the largest difference over all dofs the step fell to the 1e-7 s floor
    /// at 0.318 s.
    fn error_estimate(&self, trial: &Trial, u: &[f64], positions: &[Vec<[f64; 2]>]) -> Option<f64> {
        let problem = &self.fluid.problem;
        let n_vel = problem.n_velocity_dofs();
        let scale = self.velocity_scale.max(problem.max_speed(u));
        let factor = self.history.error_factor(trial.h)?;
        let near = self.near_membranes(positions);
        let (mut squares, mut count) = (0.0, 0usize);
        for ((a, b), skip) in u[..n_vel].iter().zip(&trial.predicted[..n_vel]).zip(&near) {
            if !skip {
                squares += (a - b) * (a - b);
                count += 1;
            }
        }
        if count == 0 {
            // A mesh the membranes cover entirely: judge every dof rather than none.
            squares = u[..n_vel].iter().zip(&trial.predicted[..n_vel]).map(|(a, b)| (a - b) * (a - b)).sum();
            count = n_vel;
        }
        Some((factor * (squares / count as f64).sqrt()).abs() / scale)
    }

    /// Which velocity dofs lie in an element holding a membrane point, now or at `positions`, or in one of its
    /// eight neighbours (see [`Simulation::error_estimate`]).
    fn near_membranes(&self, positions: &[Vec<[f64; 2]>]) -> Vec<bool> {
        let problem = &self.fluid.problem;
        let mesh = &problem.mesh;
        let n_vel = problem.n_velocity_dofs();
        let mut near = vec![false; n_vel];
        let mut marked = vec![false; mesh.elements.len()];
        let now = self.capsules.iter().filter(|c| c.in_channel()).flat_map(|c| c.membrane.points().iter().copied());
        for x in now.chain(positions.iter().flatten().copied()) {
            let (ex, ey) = mesh.element_position(element_of(mesh, x));
            for jx in ex.saturating_sub(1)..=(ex + 1).min(mesh.nx - 1) {
                for jy in ey.saturating_sub(1)..=(ey + 1).min(mesh.ny - 1) {
                    let e = mesh.element_index(jx, jy);
                    if !std::mem::replace(&mut marked[e], true) {
                        problem.element_dofs(e).into_iter().filter(|&d| d < n_vel).for_each(|d| near[d] = true);
                    }
                }
            }
        }
        near
    }

    /// Stage 4c: the controller's verdict on the error (always yes for a fixed step, or without an estimate).
    /// A rejected step sets the size of the next try; an accepted one the size of the next step.
    fn controller_accepts(&mut self, trial: &Trial, error: Option<f64>) -> Result<bool, RunError> {
        let (Some(ctrl), Some(err)) = (self.controller, error) else {
            return Ok(true);
        };
        let next = ctrl.next_step(trial.h, err);
        if !ctrl.accepts(err) {
            self.fluid.problem.counters.steps_rejected += 1;
            self.stats.refused(
                trial.t,
                trial.h,
                &format!("the local error {err:.3e} is above the tolerance {:.3e}", ctrl.tolerance),
            );
            if trial.h <= ctrl.min_step_s * (1.0 + 1e-9) {
                return Err(RunError::StepTooSmall {
                    t_s: trial.t,
                    dt_s: next,
                    min_dt_s: ctrl.min_step_s,
                    cause: format!("local error {err:.3e} above tolerance {:.3e}", ctrl.tolerance),
                });
            }
            self.dt_s = next;
            return Ok(false);
        }
        // A step cut short by the end time does not set the next size.
        if trial.h == self.dt_s || trial.h >= self.end_time() - trial.t {
            self.dt_s = next;
        }
        Ok(true)
    }

    /// Stage 4d: the physical checks of a solution, beyond its solve's convergence: every value finite; the
    /// largest speed at most [`SPEED_GROWTH_LIMIT`] times the scene's speed scale
    /// (the simulation's `speed_scale`); every membrane point inside the walls; no membrane
    /// folded onto itself; no capsule's area changed by more than [`MAX_AREA_CHANGE_PER_STEP`]; no membrane
    /// point moved by more than one element length along the channel. Returns why the solution is refused.
    fn check_physical(&self, trial: &Trial, solution: &Solution) -> Result<(), String> {
        let problem = &self.fluid.problem;
        if solution.u.iter().any(|v| !v.is_finite()) {
            return Err("the solution is not finite".into());
        }
        if solution.positions.iter().flatten().any(|p: &[f64; 2]| !p.iter().all(|v| v.is_finite())) {
            return Err("a membrane position is not finite".into());
        }
        let speed = problem.max_speed(&solution.u);
        let allowed = SPEED_GROWTH_LIMIT * self.speed_scale;
        if speed > allowed {
            return Err(format!(
                "the largest speed {speed:.3e} m/s is above {allowed:.3e} m/s, {SPEED_GROWTH_LIMIT} times the scene's \
                 speed scale, after a step of {:.3e} s",
                trial.h
            ));
        }
        let geometry = &problem.mesh.geometry;
        let in_channel = self.capsules.iter().enumerate().filter(|(_, c)| c.in_channel());
        for ((i, capsule), new) in in_channel.zip(&solution.positions) {
            if let Some(p) =
                new.iter().find(|p| p[0] >= 0.0 && p[0] <= geometry.length_m && !geometry.contains(p[0], p[1]))
            {
                return Err(format!(
                    "a point of capsule {} went through the wall, to ({:.4}, {:.4}) mm",
                    i + 1,
                    p[0] * 1e3,
                    p[1] * 1e3
                ));
            }
            if let Some(p) = crate::membrane::curve::self_crossing(new) {
                return Err(format!(
                    "the membrane of capsule {} folded onto itself near ({:.4}, {:.4}) mm",
                    i + 1,
                    p[0] * 1e3,
                    p[1] * 1e3
                ));
            }
            let area = |p: &[[f64; 2]]| crate::membrane::curve::signed_area(p).abs();
            let (before, after) = (area(capsule.membrane.points()), area(new));
            if (after - before).abs() > MAX_AREA_CHANGE_PER_STEP * capsule.initial_area_m2() {
                return Err(format!(
                    "capsule {}'s area changed by {:.2}% of its initial area in one step of {:.3e} s (at most {}%)",
                    i + 1,
                    100.0 * (after - before) / capsule.initial_area_m2(),
                    trial.h,
                    100.0 * MAX_AREA_CHANGE_PER_STEP
                ));
            }
            // Against the width of the column each point starts in: on a graded mesh the columns differ.
            let mesh = &problem.mesh;
            let (moved, element_m) = capsule
                .membrane
                .points()
                .iter()
                .zip(new)
                .map(|(a, b)| ((b[0] - a[0]).hypot(b[1] - a[1]), mesh.column_width_at(a[0])))
                .fold((0.0f64, f64::INFINITY), |m, (d, w)| if d / w > m.0 / m.1 { (d, w) } else { m });
            if moved > element_m {
                return Err(format!(
                    "a point of capsule {} moved {:.3e} mm in one step of {:.3e} s, more than one element ({:.3e} \
                     mm): the coupling is evaluated where the step starts",
                    i + 1,
                    moved * 1e3,
                    trial.h,
                    element_m * 1e3
                ));
            }
        }
        Ok(())
    }

    /// The membrane-wall repulsion the plan asks for, if any.
    fn wall_contact(&self) -> Option<WallContact> {
        let mesh = &self.fluid.problem.mesh;
        self.plan.wall_contact.map(|range| WallContact { geometry: mesh.geometry, range, wall_rows: mesh.wall_rows() })
    }

    /// Stage 5: each capsule in the channel takes its new positions and pressure, or leaves the flow when it
    /// has reached the outlet. All or none: when one capsule cannot take its positions, none has moved.
    fn move_capsules(&mut self, trial: &Trial, solution: &Solution) -> Result<(), RunError> {
        let t = trial.t + trial.h;
        let contact = self.wall_contact();
        let mesh = &self.fluid.problem.mesh;
        let made_up = solution.report.area_made_up_m2.iter().copied().chain(std::iter::repeat(0.0));
        let mut capsules = self.capsules.clone();
        let mut pressures = self.capsule_pressures.clone();
        let in_channel = capsules.iter_mut().zip(&mut pressures).enumerate().filter(|(_, (c, _))| c.in_channel());
        for ((((i, (capsule, slot)), new), made_up), &p) in
            in_channel.zip(&solution.positions).zip(made_up).zip(&solution.pressures)
        {
            if Capsule::reaches_outlet(mesh, new) {
                capsule.leave(t);
                *slot = 0.0;
                continue;
            }
            capsule
                .accept(mesh, new.clone(), trial.h, made_up, contact.as_ref())
                .map_err(|cause| RunError::CapsuleLeft { t_s: t, capsule: i + 1, cause })?;
            *slot = p;
        }
        self.capsules = capsules;
        self.capsule_pressures = pressures;
        Ok(())
    }

    /// The one solve of a steady plan.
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
        let (u, report) = match self.fluid.solve(system, &self.plan.nonlinear) {
            Err(SolveError::Cancelled) => return Err(RunError::Stopped { t_s: 0.0 }),
            result => result?,
        };
        let dp = self.fluid.problem.pressure_drop(&u);
        self.history = History::new(0.0, u);
        Ok(self.record(0.0, dp, &report, None, 0))
    }

    /// Stage 6: counts the accepted step (already in the history), updates the statistics and the capsules'
    /// diagnostics, and returns the step's record.
    fn record(&mut self, h: f64, dp: f64, report: &SolveReport, error: Option<f64>, rejected: u32) -> StepRecord {
        self.fluid.problem.counters.steps_accepted += 1;
        let t = self.time();
        self.capsule_diagnostics = self.current_capsule_diagnostics();
        let ramp_end_s = match &self.fluid.problem.boundary {
            BoundaryData::Channel(flow) => flow.ramp.end_time_s(),
            BoundaryData::Exact(_) => 0.0,
        };
        self.stats.record(t, dp, self.reference_dp, ramp_end_s, &self.capsule_diagnostics);
        StepRecord {
            step: self.stats.steps,
            time_s: t,
            dt_s: h,
            inflow_velocity_m_per_s: self.inflow_velocity(t),
            pressure_drop_pa: dp,
            newton_iterations: report.iterations,
            residual: report.residuals.last().copied().unwrap_or(0.0),
            error_estimate: error,
            rejected,
            wall_time_s: self.stats.wall_time_s(),
            capsules: self.capsule_diagnostics.clone(),
        }
    }

    /// The diagnostics of each capsule in the channel in the current state (SI units).
    pub(super) fn current_capsule_diagnostics(&self) -> Vec<CapsuleDiagnostics> {
        self.capsules
            .iter()
            .zip(&self.capsule_pressures)
            .enumerate()
            .filter(|(_, (c, _))| c.in_channel())
            .map(|(i, (c, &pc))| c.diagnostics(i + 1, &self.fluid.problem, self.history.current(), pc))
            .collect()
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

    /// Notes for a failed step from the scene's numbers: each stability limit the scheme or the coupling it
    /// forces is beyond (the explicit coupling's `mu h / E`, the explicit convection's `dt U^2 / nu`), with the
    /// setting to change ([`crate::plan::Scales`]).
    fn limit_hints(&self) -> String {
        crate::plan::Scales::of(&self.scene, &self.plan).warnings(&self.plan).iter().map(|w| format!("; {w}")).collect()
    }
}

/// How far within the membrane Courant cap a fixed step halved by it must be before it grows back. A cap that
/// hovers about the longer size would halve it again at the next step, and each change of size is a step whose
/// BDF coefficients are its own, a factorisation of the whole matrix: on the paper mesh twice as fine C4's
/// steps changed size 8 times without a margin and twice with this one, when every capped step was halved; three
/// times now that the first is cut to the cap (cut, halved, grown back; `capflow run` of `c4.json` with
/// `numerics.mesh.resolution` `paper-x2`).
pub const DOUBLING_MARGIN: f64 = 1.25;

/// Whether `h` is the fixed step `fixed` halved at most [`FIXED_STEP_HALVINGS`] times (exactly: halving is exact
/// in binary floating point).
fn is_halved(fixed: f64, h: f64) -> bool {
    (0..=FIXED_STEP_HALVINGS).any(|k| h == halved(fixed, k))
}

/// The fixed step `fixed` halved `k` times (s).
fn halved(fixed: f64, k: u32) -> f64 {
    fixed / f64::from(1u32 << k)
}
