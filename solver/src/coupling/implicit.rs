//! The coupling implicit in the membrane position: the fluid and the membrane points solved together.
//!
//! With the paper's explicit coupling the membrane force is taken at the start of the step, `F(X_n)`; a stiff
//! membrane then overshoots unless `dt` is below a stability limit of order `mu h / E` (`h` the element size), far
//! below what accuracy needs for `E = 0.1 N/m`. Here the positions at the end of the step are unknowns beside
//! the fluid's, and both equations of the step hold at `t_{n+1}`:
//!
//! ```text
//! momentum:    L u + N(u) - B F(X)                       = b          (rows of the fluid dofs)
//! kinematics:  (a0 X + a1 X_n + a2 X_{n-1}) / dt - B^T u = 0          (two rows per membrane point)
//! ```
//!
//! the kinematics being the same BDF formula as the fluid's. `B` (spreading) and `B^T` (interpolation) are
//! evaluated at `X_n`, which keeps the system's sparsity fixed during the step and is stable at any step; it
//! makes the position of the coupling first order in `dt` (at the extrapolated `X*` it would be second order,
//! but that was unstable above 2 ms steps, see `crate::run`).
//! Newton's method on the whole system has the Jacobian
//!
//! ```text
//! [ J_f      -B K(X) ]      J_f = c M + S + N'(u)   (the fluid's, as in crate::fluid::solve)
//! [ -B^T     a0/dt I ]      K   = dF/dX             (Membrane::force_jacobian, symmetric, negative semi-definite)
//! ```
//!
//! a sparse matrix: the fluid pattern bordered by two rows and columns per point. Its pattern changes whenever
//! a point enters another element or the membrane is refined, so the symbolic analysis is redone then (and
//! counted); the fluid-only explicit coupling never needs it.
//!
//! *The capsule's pressure.* Each capsule adds one more unknown, `p_c`, a pressure that is constant inside the
//! membrane and zero outside, with its equation: the membrane points, moving with the interpolated velocity,
//! do not change the enclosed area,
//!
//! ```text
//! momentum:    ... - p_c G = ...          G_(a,c) = sum_k phi_a(X_k) dA/dX_k,c   (see flux_weights)
//! constraint:  -G . u = 0                 (dA/dt = 0)
//! ```
//!
//! the same pairing as the element pressures, `-(p, div v)`, for the pressure `p_c chi` (chi the indicator of
//! the inside), `(chi, div v)` being the flux of `v` out of the membrane, here the discrete one. Without it the discontinuous element
//! pressure cannot represent the Laplace jump `E / R` across a membrane that cuts the elements; the unbalanced
//! part of the membrane force drives spurious currents of about 1% of `E / mu` (100 mm/s for `E = 0.01 N/m`
//! on the paper mesh, thirty times the flow) and the divergence of those currents inside the cut elements
//! drains the capsule (measured: 9% of its area in the first millisecond). With `p_c` the jump is carried
//! exactly and the flux through the membrane vanishes; see `docs/capsule.md` for the numbers.
//!
//! With Stokes flow and a membrane whose force is linear in `X` (the paper's law without bending) the system is
//! linear and one solve is exact; with the linearly implicit scheme, one solve of the system linearised about
//! the extrapolated velocity and `X_n`; otherwise Newton iterates to the tolerance.

use super::area::area_multipliers;
use super::condensed::{fluid_part_is_symmetric, CondensedCoupling, CHORD_TOLERANCE, MAX_CHORD};
use super::{Stencil, WallContact};
use crate::fem::element::Q2_NODES;
use crate::fem::SparsityPattern;
use crate::fluid::{Convection, FluidSolver, NonlinearSettings, SolveError, SolveReport, StepSystem};
use crate::linalg::SparseLu;
use crate::membrane::{JacobianBlock, Membrane};
use crate::scene::NonlinearScheme;
use std::collections::BTreeMap;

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
    /// Forces taken at the given positions and kept (the paper's explicit coupling), instead of at the unknown
    /// end-of-step positions.
    pub explicit: bool,
    /// The membrane-wall repulsion, if on.
    pub contact: Option<WallContact>,
    /// Each capsule's area at the end of the step (m^2), or `None` for the plain constraint `G . u = 0`
    /// (see [`crate::coupling::area`]).
    pub target_areas: &'a [Option<f64>],
}

/// The solver of the bordered fluid-membrane system, with the LU and the pattern it was analysed for.
#[derive(Default)]
pub struct ImplicitCoupling {
    lu: SparseLu,
    pattern: Option<SparsityPattern>,
    condensed: CondensedCoupling,
}

/// The band half-width of a membrane's force Jacobian: neighbours for stretching, next neighbours for bending.
fn band(m: &Membrane) -> usize {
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

/// True when one linear solve finishes the step: a linearised scheme, or a linear problem (Stokes flow and a
/// linear membrane law, or forces fixed by the explicit coupling); otherwise Newton iterates.
pub(crate) fn one_solve(settings: &NonlinearSettings, inertia: bool, linear_law: bool, explicit: bool) -> bool {
    settings.scheme != NonlinearScheme::Newton || (!inertia && (linear_law || explicit))
}

/// The membrane's forces (N/m), with the wall repulsion if on (its Jacobian blocks added to `jacobian` if
/// given), and how many points feel the wall.
pub(crate) fn membrane_forces(
    membrane: &Membrane,
    contact: Option<&WallContact>,
    jacobian: Option<&mut Vec<JacobianBlock>>,
) -> (Vec<[f64; 2]>, usize) {
    let mut f = membrane.forces();
    let active = contact.map_or(0, |c| c.add(membrane, &mut f, jacobian));
    (f, active)
}

/// Whether a linearised step goes on with another chord iteration: points feel the wall repulsion (whose force
/// the step linearised), the last update is still above `CHORD_TOLERANCE` of the velocity `scale` and smaller
/// than the one before, and fewer than `MAX_CHORD` have been made (see crate::coupling::condensed).
pub(crate) fn another_chord_iteration(
    step: &MembraneStep,
    in_contact: usize,
    report: &SolveReport,
    previous_update: f64,
    scale: f64,
) -> bool {
    !step.explicit
        && in_contact > 0
        && report.iterations <= MAX_CHORD
        && report.last_update > CHORD_TOLERANCE * scale
        && report.last_update < previous_update
}

/// Meets the capsules' target areas ([`crate::coupling::area`]): given the update `x` of the step's unknowns,
/// the end-of-step points it gives (`base`), and for each capsule the solution `solutions[j]` of the step's
/// system for a unit right-hand side in its constraint row with the displacements `directions[j]` it gives,
/// adds the multiples of `solutions` that make the areas exact, and records in `report` what the first solve
/// of the step made up.
pub(crate) fn meet_target_areas(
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

impl ImplicitCoupling {
    /// A solver with nothing analysed yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The bordered pattern for these stencils, membranes and flux weights.
    fn pattern_for(fluid: &FluidSolver, step: &MembraneStep, flux: &[Vec<(usize, f64)>]) -> SparsityPattern {
        let problem = &fluid.problem;
        let n_f = problem.n_dofs();
        let n_m: usize = 2 * step.stencils.iter().map(Vec::len).sum::<usize>();
        let n_c = flux.len();
        let mut extra: Vec<Vec<usize>> = vec![Vec::new(); n_f + n_m + n_c];
        let mut offset = 0;
        for (membrane, stencils) in step.membranes.iter().zip(step.stencils) {
            let m = stencils.len();
            let w = if step.explicit { 0 } else { band(membrane).min(m / 2) };
            for (i, s) in stencils.iter().enumerate() {
                for c in 0..2 {
                    let r = n_f + 2 * (offset + i) + c;
                    extra[r].push(r);
                    for a in 0..Q2_NODES {
                        extra[s.dof(a, c)].push(r);
                    }
                }
                if step.explicit {
                    continue;
                }
                // Rows of point i's stencil, columns of the points its force depends on.
                for d in 0..=2 * w {
                    let j = (i + m + d - w) % m;
                    for cc in 0..2 {
                        let col = n_f + 2 * (offset + j) + cc;
                        for a in 0..Q2_NODES {
                            for c in 0..2 {
                                let row = s.dof(a, c);
                                if !problem.is_dirichlet(row) {
                                    extra[col].push(row);
                                }
                            }
                        }
                    }
                }
            }
            offset += m;
        }
        for (ci, g) in flux.iter().enumerate() {
            let r = n_f + n_m + ci;
            extra[r].push(r);
            for &(dof, _) in g {
                extra[dof].push(r);
                if !problem.is_dirichlet(dof) {
                    extra[r].push(dof);
                }
            }
        }
        problem.pattern.bordered(n_m + n_c, extra)
    }

    /// Solves one step: the fluid system of `system` (as [`FluidSolver::solve`]) together with the membrane
    /// positions at its end and the capsules' pressures. Returns the fluid solution, each capsule's pressure
    /// `p_c` (Pa), and the report; the membranes of `step` hold the new positions.
    ///
    /// # Errors
    /// [`SolveError`] when the LU fails, Newton does not converge, or the result is not finite; the membranes
    /// are then left at some iterate and must be reset by the caller.
    pub fn solve(
        &mut self,
        fluid: &mut FluidSolver,
        system: StepSystem,
        settings: &NonlinearSettings,
        step: MembraneStep,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveReport), SolveError> {
        if fluid_part_is_symmetric(fluid, settings) {
            return self.condensed.solve(fluid, system, settings, step);
        }
        self.solve_bordered(fluid, system, settings, step)
    }

    /// [`ImplicitCoupling::solve`] by the bordered system whatever the fluid, without eliminating the positions
    /// (what `solve` does for unsymmetric fluid parts; public so the two can be compared).
    ///
    /// # Errors
    /// As [`ImplicitCoupling::solve`].
    pub fn solve_bordered(
        &mut self,
        fluid: &mut FluidSolver,
        system: StepSystem,
        settings: &NonlinearSettings,
        step: MembraneStep,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveReport), SolveError> {
        let StepSystem { c, rhs, t_s, guess, extrapolated, velocity_scale } = system;
        let inertia = fluid.problem.params.inertia;
        let n_f = fluid.problem.n_dofs();
        let n_vel = fluid.problem.n_velocity_dofs();
        let flux: Vec<Vec<(usize, f64)>> =
            step.membranes.iter().zip(step.stencils).map(|(m, s)| flux_weights(s, m.points())).collect();
        let n_m: usize = 2 * step.stencils.iter().map(Vec::len).sum::<usize>();
        let pattern = Self::pattern_for(fluid, &step, &flux);
        if self.pattern.as_ref().is_none_or(|p| !p.same_as(&pattern)) {
            self.lu.forget_analysis();
            self.pattern = Some(pattern);
        }
        let pattern = self.pattern.as_ref().expect("just set");
        let mut b = rhs.to_vec();
        fluid.problem.set_dirichlet_values(t_s, &mut b);
        if inertia && settings.scheme == NonlinearScheme::SemiImplicit {
            fluid.problem.subtract_convection(extrapolated, &mut b);
        }
        fluid.problem.counters.vector_assemblies += 1;

        let mut u = guess.to_vec();
        for (i, bi) in b.iter().enumerate() {
            if fluid.problem.is_dirichlet(i) {
                u[i] = *bi;
            }
        }
        let mut pc = vec![0.0; flux.len()];
        // Forces of the explicit coupling: at the given positions, once.
        let contact = step.contact;
        let forces_of =
            |m: &Membrane, jacobian: Option<&mut Vec<JacobianBlock>>| membrane_forces(m, contact.as_ref(), jacobian);
        let fixed_forces: Vec<Vec<[f64; 2]>> =
            if step.explicit { step.membranes.iter().map(|m| forces_of(m, None).0).collect() } else { Vec::new() };
        // Chord iterations of a linearised step with points in wall contact, as in crate::coupling::condensed.
        let (mut chord, mut previous_update, mut in_contact) = (false, f64::INFINITY, 0);
        let linear_law = step.membranes.iter().all(|m| m.law().is_linear() && m.bending_modulus_n_m() == 0.0);
        let one_solve = one_solve(settings, inertia, linear_law, step.explicit);
        let lin = fluid.problem.linear_operator(c);
        let mut report = SolveReport { area_made_up_m2: vec![0.0; flux.len()], ..Default::default() };
        let n = pattern.dim();
        let mut values = pattern.zeros();
        let mut f = vec![0.0; n];
        let mut fluid_part = vec![0.0; n_f];
        loop {
            // The fluid Jacobian J_f and residual L u + N(u) - b (Newton), or J_f u - b (Oseen, Stokes).
            let mut jac = lin.clone();
            match (inertia, settings.scheme) {
                (true, NonlinearScheme::Newton) => {
                    fluid.problem.pattern.mul_vec(&lin, &u, &mut fluid_part);
                    fluid.problem.add_convection(Convection::Newton(&u), Some(&mut jac), Some(&mut fluid_part));
                }
                (true, NonlinearScheme::LinearlyImplicit) => {
                    fluid.problem.add_convection(Convection::Oseen(extrapolated), Some(&mut jac), None);
                    fluid.problem.pattern.mul_vec(&jac, &u, &mut fluid_part);
                }
                (false, _) | (true, NonlinearScheme::SemiImplicit) => {
                    fluid.problem.pattern.mul_vec(&lin, &u, &mut fluid_part)
                }
            }
            fluid.problem.counters.vector_assemblies += 1;
            f[..n_f].iter_mut().zip(&fluid_part).zip(&b).for_each(|((f, a), b)| *f = a - b);
            let assemble = !chord;
            if assemble {
                values.iter_mut().for_each(|v| *v = 0.0);
                fluid.problem.pattern.copy_into_bordered(&jac, pattern, &mut values);
            }
            let d = |i: usize| fluid.problem.is_dirichlet(i);

            // The membrane blocks: -B F(X) and -B K into the momentum rows; the kinematic rows.
            let mut offset = 0;
            for (mi, ((membrane, stencils), history)) in
                step.membranes.iter().zip(step.stencils).zip(step.history).enumerate()
            {
                let mut blocks = Vec::new();
                let forces = if step.explicit {
                    fixed_forces[mi].clone()
                } else if chord {
                    forces_of(membrane, None).0
                } else {
                    blocks = membrane.force_jacobian();
                    let (forces, active) = forces_of(membrane, Some(&mut blocks));
                    in_contact += active;
                    forces
                };
                for (k, s) in stencils.iter().enumerate() {
                    s.spread([-forces[k][0], -forces[k][1]], &mut f, d);
                    let x = membrane.points()[k];
                    let v = s.interpolate(&u);
                    for cc in 0..2 {
                        let r = n_f + 2 * (offset + k) + cc;
                        f[r] = step.c * x[cc] - v[cc] - history[k][cc];
                        if assemble {
                            values[pattern.position(r, r)] = step.c;
                            for a in 0..Q2_NODES {
                                values[pattern.position(r, s.dof(a, cc))] -= s.phi[a];
                            }
                        }
                    }
                }
                if !step.explicit {
                    for (i, j, kij) in blocks {
                        let s = &stencils[i];
                        for a in 0..Q2_NODES {
                            for r in 0..2 {
                                let row = s.dof(a, r);
                                if d(row) {
                                    continue;
                                }
                                for cc in 0..2 {
                                    let col = n_f + 2 * (offset + j) + cc;
                                    values[pattern.position(row, col)] -= s.phi[a] * kij[r][cc];
                                }
                            }
                        }
                    }
                }
                offset += stencils.len();
            }
            // The capsules' pressures and their no-flux constraints.
            for (ci, g) in flux.iter().enumerate() {
                let r = n_f + n_m + ci;
                let mut outflow = 0.0;
                for &(dof, w) in g {
                    outflow += w * u[dof];
                    if !d(dof) {
                        // Momentum row `dof`, column `p_c`; constraint row `p_c`, column `dof`.
                        f[dof] -= w * pc[ci];
                        if assemble {
                            values[pattern.position(dof, r)] -= w;
                            values[pattern.position(r, dof)] -= w;
                        }
                    }
                }
                // The residual counts the flux of every dof, the prescribed ones included (they are part of
                // the iterate); the Jacobian row only the free ones, whose updates are the unknowns.
                f[r] = -outflow;
            }
            fluid.problem.counters.matrix_assemblies += 1;
            let norm = fluid.problem.free_residual_norm(&f);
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
            if assemble {
                self.lu.factorize(pattern, &values, &mut fluid.problem.counters)?;
            }
            f.iter_mut().for_each(|v| *v = -*v);
            self.lu.solve_in_place(&mut f, &mut fluid.problem.counters)?;
            if f.iter().any(|v| !v.is_finite()) {
                return Err(SolveError::NotFinite);
            }
            if step.target_areas.iter().any(Option::is_some) {
                // The exact end-of-step areas, as in crate::coupling::condensed: here the positions are unknowns.
                let positions = |x: &[f64], add: bool| -> Vec<Vec<[f64; 2]>> {
                    let mut offset = 0;
                    let mut out = Vec::new();
                    for membrane in step.membranes.iter() {
                        let p = membrane.points();
                        out.push(
                            (0..p.len())
                                .map(|k| {
                                    let d = [x[n_f + 2 * (offset + k)], x[n_f + 2 * (offset + k) + 1]];
                                    if add {
                                        [p[k][0] + d[0], p[k][1] + d[1]]
                                    } else {
                                        d
                                    }
                                })
                                .collect(),
                        );
                        offset += p.len();
                    }
                    out
                };
                let base = positions(&f, true);
                let (mut directions, mut solutions) = (Vec::new(), Vec::new());
                for (ci, target) in step.target_areas.iter().enumerate() {
                    let mut z = vec![0.0; n];
                    if target.is_some() {
                        z[n_f + n_m + ci] = 1.0;
                        self.lu.solve_in_place(&mut z, &mut fluid.problem.counters)?;
                    }
                    directions.push(positions(&z, false));
                    solutions.push(z);
                }
                meet_target_areas(step.target_areas, &base, &directions, &solutions, &mut f, &mut report);
            }
            u.iter_mut().zip(&f[..n_f]).for_each(|(u, d)| *u += d);
            pc.iter_mut().zip(&f[n_f + n_m..]).for_each(|(p, d)| *p += d);
            // A position update counts as the velocity update it implies, a0/dt dX.
            let du = f[..n_vel].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let dx = f[n_f..n_f + n_m].iter().fold(0.0f64, |m, v| m.max(v.abs())) * step.c;
            report.last_update = du.max(dx);
            let mut offset = 0;
            for membrane in step.membranes.iter_mut() {
                for (k, p) in membrane.points_mut().iter_mut().enumerate() {
                    p[0] += f[n_f + 2 * (offset + k)];
                    p[1] += f[n_f + 2 * (offset + k) + 1];
                }
                offset += membrane.len();
            }
            report.iterations += 1;
            fluid.problem.counters.newton_iterations += 1;
            if one_solve {
                let scale = velocity_scale.max(fluid.problem.max_speed(&u));
                if !another_chord_iteration(&step, in_contact, &report, previous_update, scale) {
                    return Ok((u, pc, report));
                }
                previous_update = report.last_update;
                chord = true;
            }
        }
    }
}
