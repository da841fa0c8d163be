//! The implicit coupling with the membrane positions eliminated: one symmetric system per step.
//!
//! When the fluid's part of the step matrix is symmetric (Stokes, or Navier-Stokes with the convection
//! explicit, [`NonlinearScheme::SemiImplicit`]), the bordered system of [`crate::coupling::implicit`] need not
//! be factorised as it stands. Its kinematic rows give the new positions in terms of the velocity,
//!
//! ```text
//! c dX - B^T du = -f_x      =>      dX = (B^T du - f_x) / c          (c = a0/dt, f_x the kinematic residual)
//! ```
//!
//! and putting that into the momentum rows leaves a system in the fluid's unknowns and the capsules' pressures
//! only:
//!
//! ```text
//! [ J_f - B K B^T / c   -G ] [ du   ]   [ -f_u - B K f_x / c ]
//! [ -G^T                 0 ] [ dp_c ] = [ -f_c               ]
//! ```
//!
//! `K = dF/dX` is symmetric negative semi-definite (minus the Hessian of the elastic energy; the wall repulsion
//! adds `n n^T` blocks), so `-B K B^T / c` adds a symmetric positive semi-definite stiffness to the fluid's
//! `c M + S`: the matrix stays a symmetric saddle-point matrix, factorised `L D L^T` at a third of an LU's cost
//! ([`crate::linalg::SparseLdlt`]), with two fewer unknowns per membrane point. This is the same linear system
//! as the bordered one, solved exactly by block elimination, not an approximation of it.
//!
//! Its pattern is the fluid's, plus couplings between the velocity dofs of the elements holding neighbouring
//! points (the band of `K`), plus one row per capsule over the dofs of the elements its points lie in. It
//! depends on which elements hold the points, not on how many points there are, so refining the membrane or
//! moving its points inside their elements keeps the analysis; and the elimination order is the fluid's, fixed
//! once (the extra couplings are between neighbouring elements, which that order already keeps together),
//! with the capsules' pressures last, so a change of pattern costs a symbolic factorisation but no new
//! ordering.

use super::implicit::{
    another_chord_iteration, flux_weights, meet_target_areas, membrane_forces, one_solve, MembraneStep,
};
use crate::fem::element::Q2_NODES;
use crate::fem::{SparsityPattern, SymmetricElimination};
use crate::fluid::{FluidSolver, NonlinearSettings, SolveError, SolveReport, StepSystem};
use crate::linalg::{saddle_point_order, SparseLdlt};
use crate::membrane::{JacobianBlock, Membrane};
use crate::scene::NonlinearScheme;
use std::collections::BTreeMap;

/// For each capsule with a target area, how its unit pressure change moves every capsule's points (m), and the
/// whole solution (the back-substitution with a unit right-hand side in its constraint row).
type AreaDirections = (Vec<Vec<Vec<[f64; 2]>>>, Vec<Vec<f64>>);

/// Most chord iterations of a linearised step with points in wall contact.
pub(crate) const MAX_CHORD: u32 = 8;
/// Their stopping test: the largest update, relative to the velocity scale.
pub(crate) const CHORD_TOLERANCE: f64 = 1e-6;

/// The nodes of the element holding a point: what a stencil's dofs depend on.
type Element = [usize; Q2_NODES];

/// `B_i K_ij B_j^T` for the points of one element pair, by local dof `(2 a + r, 2 b + c)`.
type PairBlock = [[f64; 2 * Q2_NODES]; 2 * Q2_NODES];

/// What the pattern depends on: the element pairs coupled by the membranes' stiffness, and each capsule's
/// elements.
#[derive(Clone, Debug, PartialEq)]
struct Signature {
    pairs: Vec<(Element, Element)>,
    capsules: Vec<Vec<Element>>,
}

/// The solver of the condensed system, with the fluid's elimination and order (made once) and the pattern
/// and factorisation of the last step.
#[derive(Default)]
pub struct CondensedCoupling {
    fluid: Option<(SymmetricElimination, Vec<usize>)>,
    signature: Option<Signature>,
    upper: Option<SparsityPattern>,
    /// For each entry of the fluid's upper pattern, its position in `upper`.
    fluid_positions: Vec<usize>,
    /// `c M + S` for the last `c`, over the fluid's pattern and over its eliminated upper pattern.
    linear: Option<(f64, Vec<f64>, Vec<f64>)>,
    ldlt: SparseLdlt,
}

/// True when the fluid's part of the step matrix is symmetric, so [`CondensedCoupling`] applies.
pub fn fluid_part_is_symmetric(fluid: &FluidSolver, settings: &NonlinearSettings) -> bool {
    !fluid.problem.params.inertia || settings.scheme == NonlinearScheme::SemiImplicit
}

impl CondensedCoupling {
    /// A solver with nothing analysed yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves one step, as [`crate::coupling::ImplicitCoupling::solve`] (same arguments, same results), for a
    /// fluid whose part is symmetric ([`fluid_part_is_symmetric`]).
    ///
    /// # Errors
    /// [`SolveError`] when the factorisation fails, Newton does not converge, or the result is not finite; the
    /// membranes are then left at some iterate and must be reset by the caller.
    pub fn solve(
        &mut self,
        fluid: &mut FluidSolver,
        system: StepSystem,
        settings: &NonlinearSettings,
        step: MembraneStep,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveReport), SolveError> {
        let StepSystem { c, rhs, t_s, guess, extrapolated, velocity_scale } = system;
        let n_f = fluid.problem.n_dofs();
        let n_vel = fluid.problem.n_velocity_dofs();
        let problem = &mut fluid.problem;
        let (elimination, order) = match &mut self.fluid {
            Some(f) => f,
            none => {
                let elimination = SymmetricElimination::new(&problem.pattern, |i| problem.is_dirichlet(i));
                let signs: Vec<i8> = (0..n_f).map(|i| if i < n_vel { 1 } else { -1 }).collect();
                let order = saddle_point_order(&elimination.upper, &signs)?;
                none.insert((elimination, order))
            }
        };

        let flux: Vec<Vec<(usize, f64)>> =
            step.membranes.iter().zip(step.stencils).map(|(m, s)| flux_weights(s, m.points())).collect();
        let n_c = flux.len();
        let n = n_f + n_c;
        let signature = signature(&step);
        if self.signature.as_ref() != Some(&signature) {
            let (upper, positions) =
                condensed_pattern(&elimination.upper, &signature, n_f, |i| problem.is_dirichlet(i));
            self.upper = Some(upper);
            self.fluid_positions = positions;
            self.signature = Some(signature);
            self.ldlt.forget_analysis();
        }
        let upper = self.upper.as_ref().expect("just built");

        let mut b = rhs.to_vec();
        problem.set_dirichlet_values(t_s, &mut b);
        if problem.params.inertia {
            problem.subtract_convection(extrapolated, &mut b);
        }
        problem.counters.vector_assemblies += 1;
        let mut u = guess.to_vec();
        for (i, bi) in b.iter().enumerate() {
            if problem.is_dirichlet(i) {
                u[i] = *bi;
            }
        }
        if self.linear.as_ref().is_none_or(|l| l.0 != c) {
            let lin = problem.linear_operator(c);
            let upper = elimination.values(&lin);
            self.linear = Some((c, lin, upper));
        }
        let (_, lin, fluid_upper) = self.linear.as_ref().expect("just set");
        let dirichlet: Vec<bool> = (0..n_f).map(|i| problem.is_dirichlet(i)).collect();
        let d = |i: usize| dirichlet[i];
        let mut pc = vec![0.0; n_c];
        let contact = step.contact;
        let forces_of =
            |m: &Membrane, jacobian: Option<&mut Vec<JacobianBlock>>| membrane_forces(m, contact.as_ref(), jacobian);
        let fixed_forces: Vec<Vec<[f64; 2]>> =
            if step.explicit { step.membranes.iter().map(|m| forces_of(m, None).0).collect() } else { Vec::new() };
        // The chord iterations of a linearised step (see below): the Jacobian blocks of the first iterate, which
        // the factorisation holds, and the last update.
        let mut chord: Option<Vec<Vec<JacobianBlock>>> = None;
        let mut previous_update = f64::INFINITY;
        let mut in_contact = 0;
        // The area-correction directions of the current factorisation (crate::coupling::area).
        let mut area_directions: Option<AreaDirections> = None;
        let linear_law = step.membranes.iter().all(|m| m.law().is_linear() && m.bending_modulus_n_m() == 0.0);
        let one_solve = one_solve(settings, problem.params.inertia, linear_law, step.explicit);
        let mut report = SolveReport { area_made_up_m2: vec![0.0; n_c], ..Default::default() };
        let mut values = upper.zeros();
        let mut f = vec![0.0; n];
        loop {
            // Residuals: momentum f_u (free rows), kinematics f_x (per point), constraints f_c.
            problem.pattern.mul_vec(lin, &u, &mut f[..n_f]);
            problem.counters.vector_assemblies += 1;
            f[..n_f].iter_mut().zip(&b).for_each(|(f, b)| *f -= b);
            let mut membranes: Vec<(Vec<JacobianBlock>, Vec<[f64; 2]>)> = Vec::with_capacity(step.membranes.len());
            for (mi, ((membrane, stencils), history)) in
                step.membranes.iter().zip(step.stencils).zip(step.history).enumerate()
            {
                let mut blocks = Vec::new();
                let forces = if step.explicit {
                    fixed_forces[mi].clone()
                } else if let Some(first) = &chord {
                    blocks = first[mi].clone();
                    forces_of(membrane, None).0
                } else {
                    blocks = membrane.force_jacobian();
                    let (forces, active) = forces_of(membrane, Some(&mut blocks));
                    in_contact += active;
                    forces
                };
                for (s, force) in stencils.iter().zip(&forces) {
                    s.spread([-force[0], -force[1]], &mut f, d);
                }
                let fx: Vec<[f64; 2]> = stencils
                    .iter()
                    .zip(membrane.points())
                    .zip(history)
                    .map(|((s, x), h)| {
                        let v = s.interpolate(&u);
                        [step.c * x[0] - v[0] - h[0], step.c * x[1] - v[1] - h[1]]
                    })
                    .collect();
                membranes.push((blocks, fx));
            }
            let assemble = chord.is_none();
            if assemble {
                values.iter_mut().for_each(|v| *v = 0.0);
                for (k, &p) in self.fluid_positions.iter().enumerate() {
                    values[p] = fluid_upper[k];
                }
            }
            for (ci, g) in flux.iter().enumerate() {
                let col = n_f + ci;
                let mut outflow = 0.0;
                for &(dof, w) in g {
                    outflow += w * u[dof];
                    if !d(dof) {
                        f[dof] -= w * pc[ci];
                        if assemble {
                            values[upper.position(dof, col)] -= w;
                        }
                    }
                }
                f[col] = -outflow;
            }
            let norm = problem.free_residual_norm(&f);
            report.residuals.push(norm);
            if !norm.is_finite() {
                return Err(SolveError::NotFinite);
            }
            let scale = velocity_scale.max(problem.max_speed(&u));
            if report.iterations > 0 && report.last_update <= settings.tolerance * scale {
                return Ok((u, pc, report));
            }
            if report.iterations >= settings.max_iterations {
                return Err(SolveError::NotConverged { iterations: report.iterations, update: report.last_update });
            }
            // The eliminated positions: f_u += B K f_x / c (f is negated below), matrix -B K B^T / c.
            let mut pairs: BTreeMap<(Element, Element), Box<PairBlock>> = BTreeMap::new();
            for (stencils, (blocks, fx)) in step.stencils.iter().zip(&membranes) {
                let mut kf = vec![[0.0; 2]; stencils.len()];
                for &(i, j, kij) in blocks {
                    for r in 0..2 {
                        kf[i][r] += kij[r][0] * fx[j][0] + kij[r][1] * fx[j][1];
                    }
                    if !assemble {
                        continue;
                    }
                    let (si, sj) = (&stencils[i], &stencils[j]);
                    let block = pairs.entry((si.nodes, sj.nodes)).or_insert_with(|| Box::new([[0.0; 18]; 18]));
                    for a in 0..Q2_NODES {
                        for bb in 0..Q2_NODES {
                            let w = si.phi[a] * sj.phi[bb];
                            for r in 0..2 {
                                for cc in 0..2 {
                                    block[2 * a + r][2 * bb + cc] += w * kij[r][cc];
                                }
                            }
                        }
                    }
                }
                for (s, kfi) in stencils.iter().zip(&kf) {
                    s.spread([kfi[0] / step.c, kfi[1] / step.c], &mut f, d);
                }
            }
            for ((ei, ej), block) in &pairs {
                for a in 0..Q2_NODES {
                    for r in 0..2 {
                        let row = 2 * ei[a] + r;
                        if d(row) {
                            continue;
                        }
                        for bb in 0..Q2_NODES {
                            for cc in 0..2 {
                                let col = 2 * ej[bb] + cc;
                                if row <= col && !d(col) {
                                    values[upper.position(row, col)] -= block[2 * a + r][2 * bb + cc] / step.c;
                                }
                            }
                        }
                    }
                }
            }
            if assemble {
                problem.counters.matrix_assemblies += 1;
                if self.ldlt.needs_analysis() {
                    let mut full = order.clone();
                    full.extend(n_f..n);
                    self.ldlt.analyze(upper, &full, &mut problem.counters)?;
                }
                self.ldlt.factorize(upper, &values, &mut problem.counters)?;
            }
            f.iter_mut().enumerate().for_each(|(i, v)| *v = if i < n_f && d(i) { 0.0 } else { -*v });
            self.ldlt.solve_in_place(&mut f, &mut problem.counters)?;
            if f.iter().any(|v| !v.is_finite()) {
                return Err(SolveError::NotFinite);
            }
            // The end-of-step areas: one more solve per capsule with a target, and the multipliers that meet
            // the targets (crate::coupling::area).
            if step.target_areas.iter().any(Option::is_some) {
                let positions = |x: &[f64], fx: Option<&Vec<Vec<[f64; 2]>>>| -> Vec<Vec<[f64; 2]>> {
                    let mut out = Vec::with_capacity(step.membranes.len());
                    for (mi, (membrane, stencils)) in step.membranes.iter().zip(step.stencils).enumerate() {
                        let points = membrane.points();
                        out.push(
                            stencils
                                .iter()
                                .enumerate()
                                .map(|(k, st)| {
                                    let v = st.interpolate(&x[..n_f]);
                                    match fx {
                                        Some(fx) => [
                                            points[k][0] + (v[0] - fx[mi][k][0]) / step.c,
                                            points[k][1] + (v[1] - fx[mi][k][1]) / step.c,
                                        ],
                                        None => [v[0] / step.c, v[1] / step.c],
                                    }
                                })
                                .collect(),
                        );
                    }
                    out
                };
                let fx: Vec<Vec<[f64; 2]>> = membranes.iter().map(|(_, fx)| fx.clone()).collect();
                let base = positions(&f, Some(&fx));
                // The directions depend on the factorisation only: made once per factorisation.
                if assemble || area_directions.is_none() {
                    let mut directions = Vec::with_capacity(n_c);
                    let mut solutions = Vec::with_capacity(n_c);
                    for (ci, target) in step.target_areas.iter().enumerate() {
                        let mut z = vec![0.0; n];
                        if target.is_some() {
                            z[n_f + ci] = 1.0;
                            self.ldlt.solve_in_place(&mut z, &mut problem.counters)?;
                        }
                        directions.push(positions(&z, None));
                        solutions.push(z);
                    }
                    area_directions = Some((directions, solutions));
                }
                let (directions, solutions) = area_directions.as_ref().expect("just made");
                meet_target_areas(step.target_areas, &base, directions, solutions, &mut f, &mut report);
            }
            u.iter_mut().zip(&f[..n_f]).for_each(|(u, d)| *u += d);
            pc.iter_mut().zip(&f[n_f..]).for_each(|(p, d)| *p += d);
            let du = f[..n_vel].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let mut dx = 0.0f64;
            for ((membrane, stencils), (_, fx)) in step.membranes.iter_mut().zip(step.stencils).zip(&membranes) {
                for ((p, s), fxk) in membrane.points_mut().iter_mut().zip(stencils).zip(fx) {
                    let v = s.interpolate(&f[..n_f]);
                    for r in 0..2 {
                        let delta = (v[r] - fxk[r]) / step.c;
                        p[r] += delta;
                        dx = dx.max(delta.abs());
                    }
                }
            }
            // A position update counts as the velocity update it implies, a0/dt dX.
            report.last_update = du.max(dx * step.c);
            report.iterations += 1;
            problem.counters.newton_iterations += 1;
            if one_solve {
                // A linearised step is exact for the paper's (linear) law, but not for the wall repulsion,
                // whose force grows like 1/d: with points in contact the step is iterated with the same
                // factorisation (chord iterations: one back-substitution each) until the update is 1e-6 of the
                // velocity scale, for at most MAX_CHORD iterations, or until an update is no smaller than the
                // one before. Linearised
                // once, C4's peak at 5 ms was 23.33 Pa, iterated in full 21.75 Pa, against about 21.0 Pa at
                // vanishing steps (docs/capsule.md).
                let scale = velocity_scale.max(problem.max_speed(&u));
                if !another_chord_iteration(&step, in_contact, &report, previous_update, scale) {
                    return Ok((u, pc, report));
                }
                previous_update = report.last_update;
                if chord.is_none() {
                    chord = Some(membranes.into_iter().map(|(blocks, _)| blocks).collect());
                }
            }
        }
    }
}

/// The element pairs the membranes' stiffness couples and each capsule's elements.
fn signature(step: &MembraneStep) -> Signature {
    let mut pairs = Vec::new();
    let mut capsules = Vec::new();
    for (membrane, stencils) in step.membranes.iter().zip(step.stencils) {
        let m = stencils.len();
        if !step.explicit {
            let w = if membrane.bending_modulus_n_m() > 0.0 { 2 } else { 1 }.min(m / 2);
            for i in 0..m {
                for k in 0..=2 * w {
                    let j = (i + m + k - w) % m;
                    pairs.push((stencils[i].nodes, stencils[j].nodes));
                }
            }
        }
        let mut elements: Vec<Element> = stencils.iter().map(|s| s.nodes).collect();
        elements.sort_unstable();
        elements.dedup();
        capsules.push(elements);
    }
    pairs.sort_unstable();
    pairs.dedup();
    Signature { pairs, capsules }
}

/// The upper pattern of the condensed matrix and, for each entry of the fluid's upper pattern, its position in
/// it.
fn condensed_pattern(
    fluid: &SparsityPattern,
    signature: &Signature,
    n_f: usize,
    d: impl Fn(usize) -> bool,
) -> (SparsityPattern, Vec<usize>) {
    let n = n_f + signature.capsules.len();
    let mut extra: Vec<Vec<usize>> = vec![Vec::new(); n];
    let dofs = |e: &Element| e.iter().flat_map(|&node| [2 * node, 2 * node + 1]).collect::<Vec<_>>();
    for (ei, ej) in &signature.pairs {
        let (di, dj) = (dofs(ei), dofs(ej));
        for &r in &di {
            for &c in &dj {
                if !d(r) && !d(c) {
                    extra[r.max(c)].push(r.min(c));
                }
            }
        }
    }
    for (ci, elements) in signature.capsules.iter().enumerate() {
        let col = n_f + ci;
        for e in elements {
            extra[col].extend(dofs(e).into_iter().filter(|&r| !d(r)));
        }
        extra[col].push(col);
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(fluid.nnz() + extra.iter().map(Vec::len).sum::<usize>());
    let mut positions = Vec::with_capacity(fluid.nnz());
    col_ptr.push(0);
    for (c, mut more) in extra.into_iter().enumerate() {
        more.sort_unstable();
        more.dedup();
        let own: &[usize] = if c < n_f { &fluid.row_idx()[fluid.col_ptr()[c]..fluid.col_ptr()[c + 1]] } else { &[] };
        let (mut i, mut j) = (0, 0);
        while i < own.len() || j < more.len() {
            let take_own = j >= more.len() || (i < own.len() && own[i] <= more[j]);
            let r = if take_own { own[i] } else { more[j] };
            if take_own {
                positions.push(row_idx.len());
                i += 1;
                if j < more.len() && more[j] == r {
                    j += 1;
                }
            } else {
                j += 1;
            }
            row_idx.push(r);
        }
        col_ptr.push(row_idx.len());
    }
    (SparsityPattern::from_sorted_columns(n, col_ptr, row_idx), positions)
}
