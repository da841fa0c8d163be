//! The bordered linear system of the coupled step: the fluid's unknowns, two per membrane point and one per
//! capsule, factorised by LU.
//!
//! The matrix of each iteration (see [`crate::coupling::step`] for the equations) is
//!
//! ```text
//! [ J_f      -B K(X)   -G ]
//! [ -B^T     a0/dt I    0 ]
//! [ -G^T      0         0 ]
//! ```
//!
//! a sparse matrix: the fluid pattern bordered by two rows and columns per point and one per capsule. It works
//! for any fluid part (Newton's or Oseen's unsymmetric `J_f` included). Its pattern changes whenever a point
//! enters another element or the membrane is refined, so the symbolic analysis is redone then (and counted).

use super::step::{
    band, capsule_pressure_terms, grad_div_terms, spread_forces, CoupledSystem, Flux, Iterate, MembraneStep,
};
use crate::fem::element::Q2_NODES;
use crate::fem::SparsityPattern;
use crate::fluid::{Convection, FluidSolver, SolveError};
use crate::linalg::SparseLu;
use crate::plan::add_elapsed;
use crate::scene::NonlinearScheme;
use std::time::Instant;

/// The bordered system, with the LU and the pattern it was analysed for.
#[derive(Default)]
pub struct BorderedSystem {
    lu: SparseLu,
    pattern: Option<SparsityPattern>,
    /// `c M + S` of the step.
    linear: Vec<f64>,
    /// The matrix the last residual assembled, over `pattern`.
    values: Vec<f64>,
    /// Unknowns: fluid, positions, capsule pressures.
    sizes: (usize, usize, usize),
}

impl BorderedSystem {
    /// The bordered pattern for these stencils, membranes and flux weights.
    fn pattern_for(fluid: &FluidSolver, step: &MembraneStep, flux: &[Flux]) -> SparsityPattern {
        let problem = &fluid.problem;
        let n_f = problem.n_dofs();
        let n_m: usize = 2 * step.stencils.iter().map(Vec::len).sum::<usize>();
        let n_c = flux.len();
        let mut extra: Vec<Vec<usize>> = vec![Vec::new(); n_f + n_m + n_c];
        let mut offset = 0;
        for (membrane, stencils) in step.membranes.iter().zip(step.stencils) {
            let m = stencils.len();
            let w = if step.is_explicit() { 0 } else { band(membrane).min(m / 2) };
            for (i, s) in stencils.iter().enumerate() {
                for c in 0..2 {
                    let r = n_f + 2 * (offset + i) + c;
                    extra[r].push(r);
                    for a in 0..Q2_NODES {
                        extra[s.dof(a, c)].push(r);
                    }
                }
                if step.is_explicit() {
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
        // The grad-div blocks of `grad_div_terms` couple both velocity components within an element, which the
        // fluid's pattern already does: this system is only used with inertia (LinearSystem::for_fluid).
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
}

impl CoupledSystem for BorderedSystem {
    fn prepare(
        &mut self,
        fluid: &mut FluidSolver,
        c: f64,
        step: &MembraneStep,
        flux: &[Flux],
    ) -> Result<usize, SolveError> {
        let pattern = Self::pattern_for(fluid, step, flux);
        if self.pattern.as_ref().is_none_or(|p| !p.same_as(&pattern)) {
            self.lu.forget_analysis();
            self.pattern = Some(pattern);
        }
        let pattern = self.pattern.as_ref().expect("just set");
        self.linear = fluid.problem.linear_operator(c);
        self.values = pattern.zeros();
        let n_m = 2 * step.stencils.iter().map(Vec::len).sum::<usize>();
        self.sizes = (fluid.problem.n_dofs(), n_m, flux.len());
        Ok(pattern.dim())
    }

    fn residual(&mut self, fluid: &mut FluidSolver, it: &Iterate, f: &mut [f64]) -> f64 {
        let pattern = self.pattern.as_ref().expect("prepared");
        let (n_f, n_m, _) = self.sizes;
        let problem = &mut fluid.problem;
        let inertia = problem.params.inertia;
        let step = it.step;
        // The fluid Jacobian J_f and residual L u + N(u) - b (Newton), or J_f u - b (Oseen, Stokes).
        let mut jac = self.linear.clone();
        let mut fluid_part = vec![0.0; n_f];
        match (inertia, it.settings.scheme) {
            (true, NonlinearScheme::Newton) => {
                problem.pattern.mul_vec(&self.linear, it.u, &mut fluid_part);
                problem.add_convection(Convection::Newton(it.u), Some(&mut jac), Some(&mut fluid_part));
            }
            (true, NonlinearScheme::LinearlyImplicit) => {
                problem.add_convection(Convection::Oseen(it.extrapolated), Some(&mut jac), None);
                problem.pattern.mul_vec(&jac, it.u, &mut fluid_part);
            }
            (false, _) | (true, NonlinearScheme::SemiImplicit) => {
                problem.pattern.mul_vec(&self.linear, it.u, &mut fluid_part)
            }
        }
        f[..n_f].iter_mut().zip(&fluid_part).zip(it.b).for_each(|((f, a), b)| *f = a - b);
        let values = &mut self.values;
        if it.assemble {
            values.iter_mut().for_each(|v| *v = 0.0);
            problem.pattern.copy_into_bordered(&jac, pattern, values);
        }
        let d = |i: usize| problem.is_dirichlet(i);
        spread_forces(it, f, d);

        // The kinematic rows, and -B K into the momentum rows.
        let mut offset = 0;
        for ((stencils, kinematic), blocks) in step.stencils.iter().zip(it.kinematic).zip(it.blocks) {
            for (k, s) in stencils.iter().enumerate() {
                for cc in 0..2 {
                    let r = n_f + 2 * (offset + k) + cc;
                    f[r] = kinematic[k][cc];
                    if it.assemble {
                        values[pattern.position(r, r)] = step.c;
                        for a in 0..Q2_NODES {
                            values[pattern.position(r, s.dof(a, cc))] -= s.phi[a];
                        }
                    }
                }
            }
            if it.assemble {
                for &(i, j, kij) in blocks {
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
        // Momentum row `dof`, column `p_c`; constraint row `p_c`, column `dof`.
        capsule_pressure_terms(it, f, n_f + n_m, d, |dof, r, w| {
            values[pattern.position(dof, r)] -= w;
            values[pattern.position(r, dof)] -= w;
        });
        grad_div_terms(it, problem, f, d, |row, col, w| values[pattern.position(row, col)] += w);
        problem.free_residual_norm(f)
    }

    fn factorize(&mut self, fluid: &mut FluidSolver) -> Result<(), SolveError> {
        let pattern = self.pattern.as_ref().expect("prepared");
        let (counters, times) = (&mut fluid.problem.counters, &mut fluid.problem.times);
        let start = Instant::now();
        self.lu.analyze(pattern, counters)?;
        add_elapsed(&mut times.analysis_s, start);
        let start = Instant::now();
        self.lu.factorize(pattern, &self.values, counters)?;
        add_elapsed(&mut times.factorisation_s, start);
        Ok(())
    }

    fn solve_update(&mut self, fluid: &mut FluidSolver, f: &mut [f64]) -> Result<(), SolveError> {
        f.iter_mut().for_each(|v| *v = -*v);
        self.lu.solve_in_place(f, &mut fluid.problem.counters)?;
        Ok(())
    }

    fn solve_in_place(&mut self, fluid: &mut FluidSolver, x: &mut [f64]) -> Result<(), SolveError> {
        self.lu.solve_in_place(x, &mut fluid.problem.counters)?;
        Ok(())
    }

    fn displacements(
        &self,
        step: &MembraneStep,
        x: &[f64],
        _kinematic: Option<&[Vec<[f64; 2]>]>,
    ) -> Vec<Vec<[f64; 2]>> {
        // The positions are unknowns: their rows of the solution are the displacements.
        let n_f = self.sizes.0;
        let mut offset = 0;
        step.stencils
            .iter()
            .map(|stencils| {
                let d =
                    (0..stencils.len()).map(|k| [x[n_f + 2 * (offset + k)], x[n_f + 2 * (offset + k) + 1]]).collect();
                offset += stencils.len();
                d
            })
            .collect()
    }

    fn pressure_offset(&self) -> usize {
        self.sizes.0 + self.sizes.1
    }
}
