//! The coupled step: the fluid, the membrane points and the capsules' pressures solved together, by one
//! driver for both of its linear systems.
//!
//! Both equations of the step hold at `t_{n+1}`:
//!
//! ```text
//! momentum:    L u + N(u) - B F(X) - G p_c                    = b      (rows of the fluid dofs)
//! kinematics:  (a0 X + a1 X_n + a2 X_{n-1}) / dt - B^T u      = 0      (two rows per membrane point)
//! constraint:  -G . u                                         = 0      (one row per capsule: dA/dt = 0)
//! ```
//!
//! the kinematics being the same BDF formula as the fluid's. `B` (spreading) and `B^T` (interpolation) are
//! evaluated at `X_n`, which keeps the system's sparsity fixed during the step and is stable at any step; it
//! makes the position of the coupling first order in `dt` (at the extrapolated `X*` it would be second order,
//! but that was unstable above 2 ms steps, see `crate::run`).
//!
//! *Where the membrane force is taken* ([`CouplingKind`]). With the implicit coupling `F = F(X_{n+1})`, the
//! positions at the end of the step are unknowns beside the fluid's, and Newton's method on the whole system
//! has the Jacobian
//!
//! ```text
//! [ J_f      -B K(X)   -G ]      J_f = c M + S + N'(u)   (the fluid's, as in crate::fluid::solve)
//! [ -B^T     a0/dt I    0 ]      K   = dF/dX             (Membrane::force_jacobian, symmetric, negative semi-definite)
//! [ -G^T      0         0 ]
//! ```
//!
//! stable at any step. With the paper's explicit coupling `F = F(X_n)` is fixed over the step (`K = 0`, and the
//! kinematics are forward Euler, `X_{n+1} = X_n + dt U(X_n)`); a stiff membrane then overshoots unless `dt` is
//! below a stability limit of order `mu h / E` (`h` the element size), far below what accuracy needs for
//! `E = 0.1 N/m`. It is kept for comparison with the paper.
//!
//! *The capsule's pressure.* Each capsule adds one more unknown, `p_c`, a pressure that is constant inside the
//! membrane and zero outside, with its equation: the membrane points, moving with the interpolated velocity,
//! do not change the enclosed area. `G_(a,c) = sum_k phi_a(X_k) dA/dX_k,c` ([`flux_weights`]) pairs it with the
//! velocity as the element pressures are paired by `-(p, div v)`, for the pressure `p_c chi` (chi the indicator
//! of the inside), `(chi, div v)` being the flux of `v` out of the membrane, here the discrete one. Without it
//! the discontinuous element pressure cannot represent the Laplace jump `E / R` across a membrane that cuts the
//! elements; the unbalanced part of the membrane force drives spurious currents of about 1% of `E / mu` (100
//! mm/s for `E = 0.01 N/m` on the paper mesh, thirty times the flow) and the divergence of those currents
//! inside the cut elements drains the capsule (measured: 9% of its area in the first millisecond). With `p_c`
//! the jump is carried exactly and the flux through the membrane vanishes; see `docs/capsule.md` for the
//! numbers. With a target area the constraint is met exactly at the end of the step instead
//! ([`crate::coupling::area`]).
//!
//! *The iterations* ([`CoupledStep::solve`]). With Stokes flow and a membrane whose force is linear in `X`
//! (the paper's law without bending), or forces fixed by the explicit coupling, or a linearised scheme, one
//! solve finishes the step; otherwise Newton iterates to the tolerance. A linearised step is exact for the
//! paper's (linear) law but not for the wall repulsion, whose force grows like `1/d`: with points in contact
//! the step is iterated to convergence, an update below [`CHORD_TOLERANCE`] of the velocity scale. Iterations
//! reuse the factorisation (chord iterations: one back-substitution each) while each update is less than half
//! the one before, for at most [`MAX_CHORD`] in a row; otherwise the repulsion is linearised again at the
//! iterate and refactorised (a Newton iteration, quadratic with the contact frames of
//! [`crate::coupling::contact`]). A step that has not converged after `numerics.nonlinear.max_iterations` is
//! refused ([`SolveError::NotConverged`]), and the run tries it again at half the size. Measured at 5 ms
//! (`capflow run assets/scenes/c4.json` and C1, C2, C5), every contact step converges within 17 iterations,
//! none is refused.
//!
//! *The linear systems.* Each iteration's system is one of two leaves, which depend on this module only:
//! [`crate::coupling::bordered`], the fluid system bordered by the positions and the capsule pressures (an LU,
//! for any fluid part), and [`crate::coupling::condensed`], the positions eliminated exactly (a symmetric
//! `L D L^T`, when the fluid's part is symmetric). [`CoupledStep`] picks the condensed one whenever it applies.

use super::area::area_multipliers;
use super::bordered::BorderedSystem;
use super::condensed::CondensedSystem;
use super::contact::ContactFrame;
use super::{Stencil, WallContact};
use crate::fem::element::Q2_NODES;
use crate::fluid::{FluidProblem, FluidSolver, NonlinearSettings, SolveError, SolveReport, StepSystem};
use crate::membrane::{JacobianBlock, Membrane};
use crate::plan::add_elapsed;
use crate::scene::{CouplingKind, NonlinearScheme};
use std::collections::BTreeMap;
use std::time::Instant;

/// Most chord iterations in a row of a linearised step with points in wall contact, before the repulsion is
/// linearised again.
pub const MAX_CHORD: u32 = 8;
/// The chord iterations' stopping test: the largest update, relative to the velocity scale.
///
/// Why 1e-4: the iterations contract by about fifteen each (the two decades from 1e-6 cost C4's 45 contact steps
/// 1.7 iterations each), so the error left is about a fifteenth of the last update, below 1e-5 of the velocity
/// scale, far below the step's own error (0.3-5% on C4's peak against a 1.25 ms step). Measured against 1e-6 (`capflow sweep assets/sweeps/table1.json` and `capflow study stability`): every
/// peak the same to the digits the tables show (C4 18.753286 against 18.753329 Pa, 2e-6), the same steps and
/// refusals in every case; C4's contact steps take 458 iterations instead of 534, its second 6.1 s against 7.0 s.
/// At 1e-3 C4's peak moved by 2e-5 for 2% more.
pub const CHORD_TOLERANCE: f64 = 1e-4;

/// The membrane side of one step.
pub struct MembraneStep<'a> {
    /// Each capsule's membrane at `X_n` (m), where `B` is evaluated; on return they hold `X_{n+1}`.
    pub membranes: &'a mut [Membrane],
    /// Each point's stencil at those positions.
    pub stencils: &'a [Vec<Stencil>],
    /// Each point's history term (m/s): `-(a1 X_n + a2 X_{n-1}) / dt`, or `X_n / dt` for the explicit coupling.
    pub history: &'a [Vec<[f64; 2]>],
    /// `a0 / dt` (1/s), or `1 / dt` for the explicit coupling.
    pub c: f64,
    /// Where the membrane force is taken: at the unknown end-of-step positions (implicit), or at the given
    /// ones and kept over the step (the paper's explicit coupling).
    pub coupling: CouplingKind,
    /// The membrane-wall repulsion, if on.
    pub contact: Option<WallContact>,
    /// Each capsule's area at the end of the step (m^2), or `None` for the plain constraint `G . u = 0`
    /// (see [`crate::coupling::area`]).
    pub target_areas: &'a [Option<f64>],
    /// The grad-div coefficient `gamma` (Pa s) in the elements holding points, 0 for none (`grad_div_terms` below).
    pub grad_div_pa_s: f64,
    /// Each capsule's pressure `p_c` (Pa) at the last accepted step, for the pressure's force on the step's
    /// midpoint polygon ([`pressure_on_the_midpoint_polygon`]); empty for none.
    pub lagged_pressures: &'a [f64],
    /// Whether this step's fluid matrix recurs over the run (a fixed step at its size or one of its halvings, after
    /// a step of the same size): then the
    /// condensed system eliminates the fluid's part once and factorises only the membranes' window
    /// ([`crate::linalg::slabs`]); the other steps factorise the whole matrix. The same solution either way,
    /// to round-off.
    pub recurring: bool,
}

impl MembraneStep<'_> {
    /// True for the paper's explicit coupling: forces at `X_n`, no membrane stiffness in the system.
    pub fn is_explicit(&self) -> bool {
        self.coupling == CouplingKind::Explicit
    }
}

/// The two linear systems a coupled step can be solved by; they give the same step to round-off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSystem {
    /// The fluid system bordered by the positions and the capsule pressures, factorised by LU.
    Bordered,
    /// The positions eliminated: a symmetric system the size of the fluid's, `L D L^T`.
    Condensed,
}

impl LinearSystem {
    /// The condensed system when the fluid's part of the step matrix is symmetric (Stokes, or Navier-Stokes
    /// with the convection explicit), the bordered one otherwise.
    pub fn for_fluid(inertia: bool, scheme: NonlinearScheme) -> Self {
        if !inertia || scheme == NonlinearScheme::SemiImplicit {
            LinearSystem::Condensed
        } else {
            LinearSystem::Bordered
        }
    }
}

/// The solver of coupled steps: both linear systems, each keeping its analysis and factorisation between steps.
#[derive(Default)]
pub struct CoupledStep {
    bordered: BorderedSystem,
    condensed: CondensedSystem,
}

/// A capsule's flux weights `G` (m) by velocity dof, sorted by dof.
pub(crate) type Flux = Vec<(usize, f64)>;

/// One iterate of the step and what both systems need to form its residual and matrix.
pub(crate) struct Iterate<'a> {
    /// Nonlinear settings of the step.
    pub settings: &'a NonlinearSettings,
    /// The fluid dofs (velocity then pressure, SI).
    pub u: &'a [f64],
    /// The capsules' pressures (Pa).
    pub pc: &'a [f64],
    /// The right-hand side with the Dirichlet values of the step's time.
    pub b: &'a [f64],
    /// The convecting velocity of the linearly implicit scheme.
    pub extrapolated: &'a [f64],
    /// The membrane side of the step, at the iterate's positions.
    pub step: &'a MembraneStep<'a>,
    /// Each point's force `F(X)` (N/m), wall repulsion included.
    pub forces: &'a [Vec<[f64; 2]>],
    /// The blocks of `K = dF/dX` of the linearisation the factorisation holds (none for the explicit coupling).
    pub blocks: &'a [Vec<JacobianBlock>],
    /// Each point's kinematic residual `c X - B^T u - history` (m/s).
    pub kinematic: &'a [Vec<[f64; 2]>],
    /// Each capsule's flux weights.
    pub flux: &'a [Flux],
    /// Whether the matrix is assembled too (not in chord iterations, which reuse the factorisation).
    pub assemble: bool,
}

/// One of the linear systems of the coupled step, as the driver ([`CoupledStep::solve`]) uses it.
pub(crate) trait CoupledSystem {
    /// Readies the system for the step's stencils and `c` (its analysis forgotten when the pattern changes);
    /// returns the number of unknowns.
    fn prepare(
        &mut self,
        fluid: &mut FluidSolver,
        c: f64,
        step: &MembraneStep,
        flux: &[Flux],
    ) -> Result<usize, SolveError>;
    /// Writes the residual of the iterate into `f` (and, with `it.assemble`, the matrix of its linearisation)
    /// and returns the residual's norm over the free rows (N/m per unit width).
    fn residual(&mut self, fluid: &mut FluidSolver, it: &Iterate, f: &mut [f64]) -> f64;
    /// Factorises the matrix the last `residual` assembled.
    fn factorize(&mut self, fluid: &mut FluidSolver) -> Result<(), SolveError>;
    /// Replaces the residual `f` by the update `-J^-1 f`.
    fn solve_update(&mut self, fluid: &mut FluidSolver, f: &mut [f64]) -> Result<(), SolveError>;
    /// Replaces `x` by `J^-1 x` with the current factorisation.
    fn solve_in_place(&mut self, fluid: &mut FluidSolver, x: &mut [f64]) -> Result<(), SolveError>;
    /// [`CoupledSystem::solve_update`] of `f`, and [`CoupledSystem::solve_in_place`] of each of `more`, which a
    /// system may do together.
    fn solve_update_with(
        &mut self,
        fluid: &mut FluidSolver,
        f: &mut [f64],
        more: &mut [Vec<f64>],
    ) -> Result<(), SolveError> {
        self.solve_update(fluid, f)?;
        more.iter_mut().try_for_each(|x| self.solve_in_place(fluid, x))
    }
    /// Each point's displacement (m) given by the solution `x`: an update (`kinematic` given, the iterate's
    /// kinematic residual) or a direction of the area correction (`None`).
    fn displacements(&self, step: &MembraneStep, x: &[f64], kinematic: Option<&[Vec<[f64; 2]>]>) -> Vec<Vec<[f64; 2]>>;
    /// Where the capsules' pressures are among the unknowns (after `prepare`).
    fn pressure_offset(&self) -> usize;
}

/// For each capsule with a target area, how its unit pressure change moves every capsule's points (m), and the
/// whole solution (the back-substitution with a unit right-hand side in its constraint row).
type AreaDirections = (Vec<Vec<Vec<[f64; 2]>>>, Vec<Vec<f64>>);

impl CoupledStep {
    /// A solver with nothing analysed yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves one step: the fluid system of `system` (as [`FluidSolver::solve`]) together with the membrane
    /// positions at its end and the capsules' pressures, by the linear system that suits the fluid
    /// ([`LinearSystem::for_fluid`]). Returns the fluid solution, each capsule's pressure `p_c` (Pa), and the
    /// report; the membranes of `step` hold the new positions.
    ///
    /// # Errors
    /// [`SolveError`] when a factorisation fails, Newton does not converge, or the result is not finite; the
    /// membranes are then left at some iterate and must be reset by the caller.
    pub fn solve(
        &mut self,
        fluid: &mut FluidSolver,
        system: StepSystem,
        settings: &NonlinearSettings,
        step: MembraneStep,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveReport), SolveError> {
        let kind = LinearSystem::for_fluid(fluid.problem.params.inertia, settings.scheme);
        self.solve_by(kind, fluid, system, settings, step)
    }

    /// [`CoupledStep::solve`] by the given linear system (the bordered one works for any fluid; the condensed
    /// one needs a symmetric fluid part). Public so the two can be compared.
    ///
    /// One exception: a Stokes fluid with the grad-div term is always solved by the condensed system. The
    /// bordered system keeps the fluid's own pattern, which without inertia has no entries between the two
    /// velocity components, and the grad-div term couples them.
    ///
    /// # Errors
    /// As [`CoupledStep::solve`].
    pub fn solve_by(
        &mut self,
        kind: LinearSystem,
        fluid: &mut FluidSolver,
        system: StepSystem,
        settings: &NonlinearSettings,
        step: MembraneStep,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveReport), SolveError> {
        let kind =
            if !fluid.problem.params.inertia && step.grad_div_pa_s > 0.0 { LinearSystem::Condensed } else { kind };
        match kind {
            LinearSystem::Bordered => drive(&mut self.bordered, fluid, system, settings, step),
            LinearSystem::Condensed => drive(&mut self.condensed, fluid, system, settings, step),
        }
    }
}

/// The Newton / chord iterations of one coupled step, on either linear system.
fn drive<S: CoupledSystem>(
    sys: &mut S,
    fluid: &mut FluidSolver,
    system: StepSystem,
    settings: &NonlinearSettings,
    step: MembraneStep,
) -> Result<(Vec<f64>, Vec<f64>, SolveReport), SolveError> {
    let StepSystem { c, rhs, t_s, guess, extrapolated, velocity_scale } = system;
    let inertia = fluid.problem.params.inertia;
    let n_f = fluid.problem.n_dofs();
    let n_vel = fluid.problem.n_velocity_dofs();
    let clock = Instant::now();
    let flux: Vec<Flux> = step.membranes.iter().zip(step.stencils).map(|(m, s)| flux_weights(s, m.points())).collect();
    let n_c = flux.len();
    let n = sys.prepare(fluid, c, &step, &flux)?;
    let p_offset = sys.pressure_offset();
    add_elapsed(&mut fluid.problem.times.assembly_s, clock);

    let clock = Instant::now();
    let mut b = rhs.to_vec();
    fluid.problem.set_dirichlet_values(t_s, &mut b);
    if inertia && settings.scheme == NonlinearScheme::SemiImplicit {
        fluid.problem.subtract_convection(extrapolated, &mut b);
    }
    fluid.problem.counters.vector_assemblies += 1;
    add_elapsed(&mut fluid.problem.times.convection_s, clock);
    let mut u = guess.to_vec();
    for (i, bi) in b.iter().enumerate() {
        if fluid.problem.is_dirichlet(i) {
            u[i] = *bi;
        }
    }
    let mut pc = vec![0.0; n_c];

    let contact = step.contact;
    // Each point's contact frame where the step starts (crate::coupling::contact).
    let frames: Vec<Vec<ContactFrame>> =
        step.membranes.iter().map(|m| contact.map_or_else(Vec::new, |c| c.frames(m))).collect();
    let explicit = step.is_explicit();
    let start: Vec<Vec<[f64; 2]>> = step.membranes.iter().map(|m| m.points().to_vec()).collect();
    let lagged = |mi: usize| if explicit { 0.0 } else { step.lagged_pressures.get(mi).copied().unwrap_or(0.0) };
    // The explicit coupling's forces: at the given positions, once.
    let fixed: Option<Vec<Vec<[f64; 2]>>> = explicit.then(|| {
        step.membranes
            .iter()
            .zip(&frames)
            .map(|(m, l)| membrane_forces(m, contact.as_ref().map(|c| (c, &l[..])), None).0)
            .collect()
    });
    let linear_law = step.membranes.iter().all(|m| m.law().is_linear() && m.bending_modulus_n_m() == 0.0);
    let one_solve = one_solve(settings, inertia, linear_law, explicit);
    // The blocks of K of the linearisation the factorisation holds: the chord iterations keep the first's.
    let mut blocks: Vec<Vec<JacobianBlock>> = vec![Vec::new(); step.membranes.len()];
    let (mut chord, mut previous_update, mut in_contact, mut chord_run) = (false, f64::INFINITY, 0, 0u32);
    // The area-correction directions of the current factorisation (crate::coupling::area).
    let mut area_directions: Option<AreaDirections> = None;
    let mut report = SolveReport { area_made_up_m2: vec![0.0; n_c], ..Default::default() };
    let mut f = vec![0.0; n];
    loop {
        let assemble = !chord;
        let clock = Instant::now();
        let mut forces = Vec::with_capacity(step.membranes.len());
        for (mi, membrane) in step.membranes.iter().enumerate() {
            forces.push(match &fixed {
                Some(fixed) => fixed[mi].clone(),
                None if chord => {
                    let (mut forces, active) =
                        membrane_forces(membrane, contact.as_ref().map(|c| (c, &frames[mi][..])), None);
                    pressure_on_the_midpoint_polygon(lagged(mi), &start[mi], membrane.points(), &mut forces, None);
                    in_contact += active;
                    forces
                }
                None => {
                    let mut jacobian = membrane.force_jacobian();
                    let (mut forces, active) =
                        membrane_forces(membrane, contact.as_ref().map(|c| (c, &frames[mi][..])), Some(&mut jacobian));
                    let (p, points) = (lagged(mi), membrane.points());
                    pressure_on_the_midpoint_polygon(p, &start[mi], points, &mut forces, Some(&mut jacobian));
                    in_contact += active;
                    blocks[mi] = jacobian;
                    forces
                }
            });
        }
        let kinematic = kinematic_residuals(&step, &u);
        add_elapsed(&mut fluid.problem.times.membrane_s, clock);
        let it = Iterate {
            settings,
            u: &u,
            pc: &pc,
            b: &b,
            extrapolated,
            step: &step,
            forces: &forces,
            blocks: &blocks,
            kinematic: &kinematic,
            flux: &flux,
            assemble,
        };
        let clock = Instant::now();
        let norm = sys.residual(fluid, &it, &mut f);
        add_elapsed(&mut fluid.problem.times.assembly_s, clock);
        fluid.problem.counters.vector_assemblies += 1;
        report.residuals.push(norm);
        if !norm.is_finite() {
            return Err(SolveError::NotFinite);
        }
        let scale = velocity_scale.max(fluid.problem.max_speed(&u));
        if report.iterations > 0 && report.last_update <= settings.tolerance * scale {
            return Ok((u, pc, report));
        }
        if report.iterations >= settings.max_iterations {
            return Err(SolveError::NotConverged { iterations: report.iterations, update: report.last_update });
        }
        fluid.check_cancelled()?;
        if assemble {
            fluid.problem.counters.matrix_assemblies += 1;
            sys.factorize(fluid)?;
            area_directions = None;
        }
        // The area-correction directions (crate::coupling::area): for each capsule with a target, the solution
        // with a unit right-hand side in its constraint row, once per factorisation, solved with the update.
        let targets = step.target_areas.iter().any(Option::is_some);
        let mut units: Vec<Vec<f64>> = Vec::new();
        if targets && area_directions.is_none() {
            for (ci, target) in step.target_areas.iter().enumerate() {
                if target.is_some() {
                    let mut z = vec![0.0; n];
                    z[p_offset + ci] = 1.0;
                    units.push(z);
                }
            }
        }
        let clock = Instant::now();
        sys.solve_update_with(fluid, &mut f, &mut units)?;
        add_elapsed(&mut fluid.problem.times.solves_s, clock);
        if f.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NotFinite);
        }
        if targets {
            // The exact end-of-step areas: the multipliers that meet the targets.
            let base: Vec<Vec<[f64; 2]>> = sys
                .displacements(&step, &f, Some(&kinematic))
                .into_iter()
                .zip(step.membranes.iter())
                .map(|(d, m)| m.points().iter().zip(d).map(|(p, d)| [p[0] + d[0], p[1] + d[1]]).collect())
                .collect();
            if area_directions.is_none() {
                let (mut directions, mut solutions) = (Vec::with_capacity(n_c), Vec::with_capacity(n_c));
                let mut solved = units.into_iter();
                for target in step.target_areas {
                    let z = match target {
                        Some(_) => solved.next().expect("one per target"),
                        None => vec![0.0; n],
                    };
                    directions.push(sys.displacements(&step, &z, None));
                    solutions.push(z);
                }
                area_directions = Some((directions, solutions));
            }
            let (directions, solutions) = area_directions.as_ref().expect("just made");
            meet_target_areas(step.target_areas, &base, directions, solutions, &mut f, &mut report);
        }
        u.iter_mut().zip(&f[..n_f]).for_each(|(u, d)| *u += d);
        pc.iter_mut().zip(&f[p_offset..p_offset + n_c]).for_each(|(p, d)| *p += d);
        let du = f[..n_vel].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut dx = 0.0f64;
        let displacements = sys.displacements(&step, &f, Some(&kinematic));
        for (membrane, d) in step.membranes.iter_mut().zip(displacements) {
            for (p, d) in membrane.points_mut().iter_mut().zip(d) {
                for r in 0..2 {
                    p[r] += d[r];
                    dx = dx.max(d[r].abs());
                }
            }
        }
        // A position update counts as the velocity update it implies, a0/dt dX.
        report.last_update = du.max(dx * step.c);
        report.iterations += 1;
        fluid.problem.counters.newton_iterations += 1;
        if one_solve {
            let scale = velocity_scale.max(fluid.problem.max_speed(&u));
            match contact_iteration(&step, in_contact, &report, previous_update, scale, chord_run) {
                ContactIteration::Done => return Ok((u, pc, report)),
                ContactIteration::Chord => {
                    chord = true;
                    chord_run += 1;
                }
                ContactIteration::Newton => {
                    chord = false;
                    chord_run = 0;
                }
            }
            if report.iterations >= settings.max_iterations {
                return Err(SolveError::NotConverged { iterations: report.iterations, update: report.last_update });
            }
            previous_update = report.last_update;
        }
    }
}

/// The band half-width of a membrane's force Jacobian: neighbours for stretching, next neighbours for bending.
pub(crate) fn band(m: &Membrane) -> usize {
    if m.bending_modulus_n_m() > 0.0 {
        2
    } else {
        1
    }
}

/// `G_(a,c) = sum_k phi_a(X_k) dA/dX_k,c` (m), by velocity dof: `G . u` is the rate of change of the polygon's
/// area `A` when each point moves with the interpolated velocity `U(X_k)`. Constraining it to zero keeps the
/// discrete area, the very quantity the diagnostics measure, and `p_c G` is the pressure `p_c` acting on the
/// polygon through the same points as the membrane force: for a regular polygon under uniform tension the two
/// balance point by point (`dP/dX_k` is parallel to `dA/dX_k`), so the Laplace state has no spurious flow.
/// (Integrating `phi n` along the segments instead, the continuous flux, leaves the trapezoidal difference
/// between the two: measured 0.1% of the area per millisecond for a relaxing ellipse.)
pub fn flux_weights(stencils: &[Stencil], points: &[[f64; 2]]) -> Vec<(usize, f64)> {
    let mut g: BTreeMap<usize, f64> = BTreeMap::new();
    let n = points.len();
    for (k, s) in stencils.iter().enumerate() {
        let (prev, next) = (points[(k + n - 1) % n], points[(k + 1) % n]);
        let grad = [0.5 * (next[1] - prev[1]), 0.5 * (prev[0] - next[0])];
        for q in 0..Q2_NODES {
            for c in 0..2 {
                *g.entry(s.dof(q, c)).or_insert(0.0) += s.phi[q] * grad[c];
            }
        }
    }
    g.into_iter().collect()
}

/// Each point's kinematic residual `c X - B^T u - history` (m/s) at the velocity `u`.
fn kinematic_residuals(step: &MembraneStep, u: &[f64]) -> Vec<Vec<[f64; 2]>> {
    step.membranes
        .iter()
        .zip(step.stencils)
        .zip(step.history)
        .map(|((membrane, stencils), history)| {
            stencils
                .iter()
                .zip(membrane.points())
                .zip(history)
                .map(|((s, x), h)| {
                    let v = s.interpolate(u);
                    [step.c * x[0] - v[0] - h[0], step.c * x[1] - v[1] - h[1]]
                })
                .collect()
        })
        .collect()
}

/// The capsules' pressures and their no-flux constraints, for both linear systems: `-G p_c` added to the
/// momentum rows of `f` (not the Dirichlet rows `d` names), the constraint residual `-G . u` written to row
/// `first_row + c` of capsule `c`, and, when the iterate assembles, `entry(dof, row, w)` called for each free
/// entry `w` of `G` so the system stores `-w` where its layout keeps it. The residual counts the flux of every
/// dof, the prescribed ones included (they are part of the iterate); the Jacobian only the free ones, whose
/// updates are the unknowns.
pub(crate) fn capsule_pressure_terms(
    it: &Iterate,
    f: &mut [f64],
    first_row: usize,
    d: impl Fn(usize) -> bool,
    mut entry: impl FnMut(usize, usize, f64),
) {
    for (ci, g) in it.flux.iter().enumerate() {
        let row = first_row + ci;
        let mut outflow = 0.0;
        for &(dof, w) in g {
            outflow += w * it.u[dof];
            if !d(dof) {
                f[dof] -= w * it.pc[ci];
                if it.assemble {
                    entry(dof, row, w);
                }
            }
        }
        f[row] = -outflow;
    }
}

/// The elements holding the step's points, each once.
pub(crate) fn crossed_elements(step: &MembraneStep) -> Vec<usize> {
    let mut e: Vec<usize> = step.stencils.iter().flatten().map(|s| s.element).collect();
    e.sort_unstable();
    e.dedup();
    e
}

/// The grad-div stabilisation `gamma (div u, div v)` over the elements holding the step's points, for both linear
/// systems: `gamma D_K u` added to the momentum rows of `f` (not the Dirichlet rows `d` names) and, when the
/// iterate assembles, `entry(row, col, w)` called for each entry `w` of `gamma D_K` between free dofs.
///
/// Why: the element pressure is linear, and where a membrane crosses an element it cannot hold the Laplace jump
/// across it. The discrete velocity is divergence-free only against that linear pressure, so the jump drives a
/// divergence inside the element, a sink on one side of the membrane and a source on the other: fluid crosses
/// the membrane without a velocity across the polygon. Measured on E = 1 N/m stopped at the throat's entrance
/// (`capflow run` of `c4.json` with the modulus replaced, segments of half an element, t = 0.5 s): across a
/// section through the capsule 2.21 of the 2.08 mm^2/s pass inside it, while the net flux of the interpolated
/// velocity out through the polygon is 0.30 mm^2/s; a 0.05 mm box around the membrane loses 0.34 mm^2/s and the
/// box beside it inside gains 0.31. The penalty on `div u` in those elements stops it (the capsule passes); a
/// consistent term, zero for the exact solution. Applied everywhere instead (a temporary change to the fluid's
/// assembly, not kept), it locks the mapped elements of the throat: the no-capsule flow's dp rises 14% with
/// `gamma = 1e4 mu`.
pub(crate) fn grad_div_terms(
    it: &Iterate,
    problem: &FluidProblem,
    f: &mut [f64],
    d: impl Fn(usize) -> bool,
    entry: impl FnMut(usize, usize, f64),
) {
    let gamma = it.step.grad_div_pa_s;
    if gamma > 0.0 {
        add_grad_div(problem, gamma, &crossed_elements(it.step), it.u, f, d, it.assemble.then_some(entry));
    }
}

/// `gamma D_K u` added to the rows of `f` that `d` does not name, for the elements `elements`, `D_K` the matrix of
/// `(div phi_i, div phi_j)` over element `K`; with `entry`, `entry(row, col, w)` for each entry `w` of `gamma D_K`
/// between free dofs. `gamma` in Pa s, `u` the fluid dofs (SI).
fn add_grad_div(
    problem: &FluidProblem,
    gamma: f64,
    elements: &[usize],
    u: &[f64],
    f: &mut [f64],
    d: impl Fn(usize) -> bool,
    mut entry: Option<impl FnMut(usize, usize, f64)>,
) {
    const N: usize = 2 * Q2_NODES;
    for &e in elements {
        let nodes = problem.mesh.elements[e];
        let dof = |i: usize| 2 * nodes[i / 2] + i % 2;
        let mut k = [[0.0f64; N]; N];
        for q in problem.element_qp(e) {
            for (i, row) in k.iter_mut().enumerate() {
                let gi = q.grad[i / 2][i % 2];
                for (j, kij) in row.iter_mut().enumerate() {
                    *kij += gamma * gi * q.grad[j / 2][j % 2] * q.jxw;
                }
            }
        }
        for (i, row) in k.iter().enumerate() {
            let r = dof(i);
            if d(r) {
                continue;
            }
            for (j, &kij) in row.iter().enumerate() {
                let c = dof(j);
                f[r] += kij * u[c];
                if let Some(entry) = entry.as_mut() {
                    if !d(c) {
                        entry(r, c, kij);
                    }
                }
            }
        }
    }
}

/// Adds `-B F` to the momentum rows of `f` (not the Dirichlet rows `d` names).
pub(crate) fn spread_forces(it: &Iterate, f: &mut [f64], d: impl Fn(usize) -> bool) {
    for (stencils, forces) in it.step.stencils.iter().zip(it.forces) {
        for (s, force) in stencils.iter().zip(forces) {
            s.spread([-force[0], -force[1]], f, &d);
        }
    }
}

/// True when one linear solve finishes the step: a linearised scheme, or a linear problem (Stokes flow and a
/// linear membrane law, or forces fixed by the explicit coupling); otherwise Newton iterates.
fn one_solve(settings: &NonlinearSettings, inertia: bool, linear_law: bool, explicit: bool) -> bool {
    settings.scheme != NonlinearScheme::Newton || (!inertia && (linear_law || explicit))
}

/// The membrane's forces (N/m), with the wall repulsion if on (its Jacobian blocks added to `jacobian` if
/// given), and how many points feel the wall.
fn membrane_forces(
    membrane: &Membrane,
    contact: Option<(&WallContact, &[ContactFrame])>,
    jacobian: Option<&mut Vec<JacobianBlock>>,
) -> (Vec<[f64; 2]>, usize) {
    let mut f = membrane.forces();
    let active = contact.map_or(0, |(c, frames)| c.add(membrane, frames, &mut f, jacobian));
    (f, active)
}

/// Adds to the forces `f` (N/m) the change of the capsule's pressure force from the step's starting polygon
/// to its midpoint polygon, `p (dA/dX_k (X_m) - dA/dX_k (X_n))` with `X_m = (X_n + X) / 2`, `p` the capsule's
/// pressure at the last accepted step (Pa), `start` the points `X_n` and `points` the iterate `X` (m); its
/// Jacobian blocks to `jacobian` if given.
///
/// Why: the pressure's force `p_c G` is taken on the step's starting polygon (the flux weights are evaluated at
/// `X_n`, as `B` is, so the pairing of `p_c` with the velocity stays fixed over the step). In a stiff capsule
/// the membrane force on the new polygon and the pressure force on the old one are two large forces that
/// balance: their difference, the pressure times how much the outline changed over the step, drives a flow
/// that undoes the change at the next one, and dp alternated in sign from step to step once such a capsule
/// left the throat (E = 1 N/m at 5 ms: 60, -9.5, 8.9, -3.4, 6.6 Pa about the no-capsule 0.24 Pa, `capflow
/// run` of `c4.json` with the modulus replaced).
///
/// Why the midpoint: the area is quadratic in the points, so `A(X) - A(X_n) = dA/dX (X_m) . (X - X_n)`
/// exactly, and a pressure acting on the midpoint polygon does no work over a step that keeps the area (the
/// exact end-of-step area does), as the true pressure does none. On the new polygon (twice this term) its work,
/// `p (X - X_n) . d^2A/dX^2 (X - X_n) / 2`, has no sign: measured, E = 1 N/m then drifted off the axis past the
/// throat (0.11 mm by 0.6 s), came to rest near the upper wall at x = 2.03 mm and never left; on the midpoint
/// polygon it stays on the axis (1e-4 mm), leaves, and dp decays without alternating. The area's gradient is
/// linear in the points (`dA/dX_k = J (X_(k+1) - X_(k-1)) / 2`), so the term is linear in `X` and its Jacobian
/// `(p / 2) d^2A/dX^2` symmetric and constant: it costs no iteration and keeps a linear law's step one solve.
/// The pressure lagged by a step (rather than extrapolated) changed C4's peak by 0.1%.
fn pressure_on_the_midpoint_polygon(
    p: f64,
    start: &[[f64; 2]],
    points: &[[f64; 2]],
    f: &mut [[f64; 2]],
    jacobian: Option<&mut Vec<JacobianBlock>>,
) {
    if p == 0.0 {
        return;
    }
    let n = points.len();
    let delta = |k: usize| [points[k][0] - start[k][0], points[k][1] - start[k][1]];
    for (k, fk) in f.iter_mut().enumerate() {
        let (prev, next) = (delta((k + n - 1) % n), delta((k + 1) % n));
        fk[0] += 0.25 * p * (next[1] - prev[1]);
        fk[1] += 0.25 * p * (prev[0] - next[0]);
    }
    if let Some(j) = jacobian {
        // d(dA/dX_k)/dX_(k+1) = J/2 and d(dA/dX_k)/dX_(k-1) = -J/2, J = [[0, 1], [-1, 0]]; the midpoint halves it.
        let half = 0.25 * p;
        for k in 0..n {
            j.push((k, (k + 1) % n, [[0.0, half], [-half, 0.0]]));
            j.push((k, (k + n - 1) % n, [[0.0, -half], [half, 0.0]]));
        }
    }
}

/// What a linearised step does after an iteration.
enum ContactIteration {
    /// The step is finished: no point feels the wall repulsion (the step is linear), the coupling is
    /// explicit, or the last update is below [`CHORD_TOLERANCE`] of the velocity scale.
    Done,
    /// Another chord iteration (the same factorisation, the forces at the new iterate): the updates contract.
    Chord,
    /// A Newton iteration (the wall repulsion re-linearised at the new iterate, a new factorisation): the
    /// chord iterations stopped contracting by half, or [`MAX_CHORD`] of them were made in a row.
    Newton,
}

/// Whether a linearised step with points in wall contact goes on, and how. The repulsion grows like `1/d`,
/// so the linearisation at the step's start can be far off at its end: chord iterations with the first
/// factorisation converge while a point stays near where it was linearised, and are re-linearised otherwise.
/// (Measured on C4 at 5 ms when the chord iterations stopped at 8 or at the first update that did not shrink,
/// and the step was accepted then: 40 of the 52 contact steps stopped at that cap, with updates up to 0.87 of
/// the velocity scale.)
fn contact_iteration(
    step: &MembraneStep,
    in_contact: usize,
    report: &SolveReport,
    previous_update: f64,
    scale: f64,
    chord_run: u32,
) -> ContactIteration {
    if step.is_explicit() || in_contact == 0 || report.last_update <= CHORD_TOLERANCE * scale {
        ContactIteration::Done
    } else if report.last_update < 0.5 * previous_update && chord_run < MAX_CHORD {
        ContactIteration::Chord
    } else {
        ContactIteration::Newton
    }
}

/// Meets the capsules' target areas ([`crate::coupling::area`]): given the update `x` of the step's unknowns,
/// the end-of-step points it gives (`base`), and for each capsule the solution `solutions[j]` of the step's
/// system for a unit right-hand side in its constraint row with the displacements `directions[j]` it gives,
/// adds the multiples of `solutions` that make the areas exact, and records in `report` what the first solve
/// of the step made up.
fn meet_target_areas(
    targets: &[Option<f64>],
    base: &[Vec<[f64; 2]>],
    directions: &[Vec<Vec<[f64; 2]>>],
    solutions: &[Vec<f64>],
    x: &mut [f64],
    report: &mut SolveReport,
) {
    let s = area_multipliers(targets, base, directions);
    // What the plain constraint would have lost over the step: the first solve's, from an iterate that has the
    // target area (later iterations start from the exact area already).
    if report.iterations == 0 {
        for (ci, (target, b)) in targets.iter().zip(base).enumerate() {
            if let Some(t) = target {
                report.area_made_up_m2[ci] = (t - crate::membrane::curve::signed_area(b)).abs();
            }
        }
    }
    for (sj, z) in s.iter().zip(solutions) {
        x.iter_mut().zip(z).for_each(|(x, z)| *x += sj * z);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fluid::{BoundaryData, FluidParameters};
    use crate::geometry::tests::paper;
    use crate::mesh::Mesh;

    fn problem() -> FluidProblem {
        let mesh = Mesh::channel(&paper(), 52, 13);
        let params = FluidParameters { density: 1000.0, viscosity: 1e-3, inertia: true };
        FluidProblem::new(mesh, params, BoundaryData::Exact(Box::new(|_, _| [0.0, 0.0])))
    }

    /// `u . (gamma D u)` is `gamma` times the integral of `(div u)^2` over the elements: `gamma` times their area
    /// for `u = (x, 0)`, whose divergence is 1, on the straight and on the mapped elements of the throat alike; a
    /// divergence-free field gets nothing; and the entries given are the matrix of the residual's change.
    #[test]
    fn grad_div_is_gamma_times_the_squared_divergence_over_the_elements() {
        let p = problem();
        let n = p.n_dofs();
        let (gamma, no_rows) = (2.5, |_: usize| false);
        // Element 0 is straight; 17 (x = 1.47 to 1.56 mm, by the wall) and 17 + 6 x 52 (on the axis) lie in the
        // throat, mapped.
        let elements = [0, 17, 17 + 52 * 6];
        let area: f64 = elements.iter().map(|&e| p.element_qp(e).iter().map(|q| q.jxw).sum::<f64>()).sum();
        let field = |g: &dyn Fn([f64; 2]) -> [f64; 2]| {
            let mut u = vec![0.0; n];
            for (k, x) in p.mesh.nodes.iter().enumerate() {
                let v = g(*x);
                u[2 * k] = v[0];
                u[2 * k + 1] = v[1];
            }
            u
        };
        let stretch = field(&|x| [x[0], 0.0]);
        let mut f = vec![0.0; n];
        let mut entries = Vec::new();
        add_grad_div(&p, gamma, &elements, &stretch, &mut f, no_rows, Some(|r, c, w| entries.push((r, c, w))));
        let power: f64 = stretch.iter().zip(&f).map(|(u, f)| u * f).sum();
        assert!((power - gamma * area).abs() < 1e-12 * gamma * area, "{power} against {}", gamma * area);
        // The matrix the entries make, times u, is the residual.
        let mut ku = vec![0.0; n];
        for &(r, c, w) in &entries {
            ku[r] += w * stretch[c];
        }
        let gap = ku.iter().zip(&f).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(gap < 1e-12 * f.iter().map(|v| v.abs()).fold(0.0, f64::max), "{gap}");
        // Symmetric: every entry has its transpose (to round-off of the largest entry).
        let big = entries.iter().map(|e| e.2.abs()).fold(0.0, f64::max);
        let lookup = |r: usize, c: usize| -> f64 { entries.iter().filter(|e| e.0 == r && e.1 == c).map(|e| e.2).sum() };
        for &(r, c, _) in entries.iter().step_by(97) {
            assert!((lookup(r, c) - lookup(c, r)).abs() < 1e-12 * big);
        }
        // A rotation (divergence-free, linear, exact in the Q2 space of every element) feels nothing.
        let rotation = field(&|x| [-x[1], x[0]]);
        let mut f = vec![0.0; n];
        add_grad_div(&p, gamma, &elements, &rotation, &mut f, no_rows, None::<fn(usize, usize, f64)>);
        let largest = f.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(largest < 1e-12 * gamma, "{largest}");
    }
}
