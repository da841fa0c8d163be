//! One solve of the discrete flow equations: the steady problem or one implicit time step.
//!
//! Every case has the form `L u + N(u) = b`, with `L = c M + S` (`c = a0/dt` from the BDF formula, or 0 when
//! steady) and `N` the convective term. What is solved depends on the plan:
//!
//! * Stokes (`N = 0`): one linear solve. `L` only changes with `c`, so with a fixed step the factorisation is
//!   reused for the whole run. `L` is symmetric once the Dirichlet columns are eliminated too, so it is
//!   factorised as `L D L^T` (`crate::linalg::SparseLdlt`): on the paper mesh a third of the LU's time and a
//!   sixth of its memory (`capflow bench fluid`).
//! * Navier-Stokes, linearly implicit: `N(u) ~ (rho w . grad u, v)` with `w` extrapolated from the last two
//!   steps (second order), one Oseen solve per step.
//! * Navier-Stokes, semi-implicit: `N(w)` with the extrapolated `w` moved to the right-hand side, then the
//!   Stokes solve above (symmetric, reused while the step is fixed).
//! * Navier-Stokes, Newton (the paper's choice): iterate `J du = -F(u)`, `J = L + N'(u)`, from the predictor;
//!   one assembly, factorisation and solve per iteration, quadratic convergence near the solution.

use super::problem::{Convection, FluidProblem};
use crate::fem::SymmetricElimination;
use crate::linalg::{saddle_point_order, LinalgError, SparseLdlt, SparseLu};
use crate::scene::NonlinearScheme;

/// Settings of the nonlinear solve.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NonlinearSettings {
    /// Newton or one linearly implicit solve.
    pub scheme: NonlinearScheme,
    /// Newton stops when the largest velocity update is below `tolerance` times the velocity scale.
    pub tolerance: f64,
    /// Newton fails after this many iterations.
    pub max_iterations: u32,
}

/// What one solve did.
#[derive(Clone, Debug, Default)]
pub struct SolveReport {
    /// Linear solves performed (Newton iterations, or 1).
    pub iterations: u32,
    /// Euclidean norm of the residual of the free rows at each Newton iterate (N/m per unit width); empty for
    /// linear solves.
    pub residuals: Vec<f64>,
    /// Largest velocity update of the last Newton iteration (m/s).
    pub last_update: f64,
    /// For each capsule with a target area, the area (m^2) its exact end-of-step constraint made up against
    /// the plain one in the step's first solve: what the time stepping would otherwise have lost
    /// (`crate::coupling::area`). Empty without capsules.
    pub area_made_up_m2: Vec<f64>,
}

/// Why a solve failed.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// The sparse LU failed.
    #[error(transparent)]
    Linalg(#[from] LinalgError),
    /// Newton's method did not converge.
    #[error("Newton's method did not converge in {iterations} iterations (last update {update:.3e} m/s)")]
    NotConverged {
        /// Iterations done.
        iterations: u32,
        /// The last velocity update (m/s).
        update: f64,
    },
    /// The solution contains NaN or infinity.
    #[error("the solution is not finite (the run diverged)")]
    NotFinite,
    /// The solve was asked to stop ([`FluidSolver::cancel`]) between two iterations.
    #[error("stopped on request")]
    Cancelled,
}

/// One system to solve: `L u + N(u) = b` at time `t_s`.
#[derive(Clone, Copy, Debug)]
pub struct StepSystem<'a> {
    /// The BDF coefficient `a0/dt` (1/s), or 0 for the steady problem.
    pub c: f64,
    /// The right-hand side without Dirichlet values (those of `t_s` are set here).
    pub rhs: &'a [f64],
    /// The time the system belongs to (s).
    pub t_s: f64,
    /// Newton's starting iterate (the predictor).
    pub guess: &'a [f64],
    /// The convecting field of the linearly implicit scheme.
    pub extrapolated: &'a [f64],
    /// Velocity scale of Newton's stopping test (m/s).
    pub velocity_scale: f64,
}

/// The flow problem with its linear solver.
pub struct FluidSolver {
    /// The discrete problem.
    pub problem: FluidProblem,
    lu: SparseLu,
    symmetric: Option<(SymmetricElimination, SparseLdlt)>,
    /// The `c` of the `c M + S` the `L D L^T` holds, so an unchanged matrix is never factorised twice.
    symmetric_holds: Option<f64>,
    linear: Option<(f64, Vec<f64>)>,
    /// Set by another thread to stop a solve between two Newton iterations (or before a factorisation), so
    /// a stop request does not wait for a long step to end.
    pub cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl FluidSolver {
    /// Wraps a problem; nothing is factorised yet.
    pub fn new(problem: FluidProblem) -> Self {
        FluidSolver { problem, lu: SparseLu::new(), symmetric: None, symmetric_holds: None, linear: None, cancel: None }
    }

    /// [`SolveError::Cancelled`] when a stop was asked for ([`FluidSolver::cancel`]).
    ///
    /// # Errors
    /// As said.
    pub fn check_cancelled(&self) -> Result<(), SolveError> {
        match &self.cancel {
            Some(flag) if flag.load(std::sync::atomic::Ordering::Relaxed) => Err(SolveError::Cancelled),
            _ => Ok(()),
        }
    }

    /// The values of `c M + S`, cached for the last `c`.
    fn linear_operator(&mut self, c: f64) -> &[f64] {
        if self.linear.as_ref().is_none_or(|(cc, _)| *cc != c) {
            self.linear = Some((c, self.problem.linear_operator(c)));
        }
        &self.linear.as_ref().expect("just set").1
    }

    /// Solves `L u + N(u) = b`, where `b` is the system's right-hand side with the Dirichlet values of its time.
    ///
    /// # Errors
    /// [`SolveError`] when the LU fails, Newton does not converge, or the result is not finite.
    pub fn solve(
        &mut self,
        system: StepSystem,
        settings: &NonlinearSettings,
    ) -> Result<(Vec<f64>, SolveReport), SolveError> {
        let StepSystem { c, rhs, t_s, guess, extrapolated, velocity_scale } = system;
        let mut b = rhs.to_vec();
        self.problem.set_dirichlet_values(t_s, &mut b);
        self.problem.counters.vector_assemblies += 1;
        // A steady problem has no previous step to linearise about or extrapolate from: Newton, whatever the
        // scheme of the time steps.
        let scheme = if c == 0.0 { NonlinearScheme::Newton } else { settings.scheme };
        let result = if !self.problem.params.inertia {
            self.linear_solve(c, b)
        } else {
            match scheme {
                NonlinearScheme::LinearlyImplicit => self.oseen_solve(c, b, extrapolated),
                NonlinearScheme::SemiImplicit => {
                    self.problem.subtract_convection(extrapolated, &mut b);
                    self.linear_solve(c, b)
                }
                NonlinearScheme::Newton => self.newton_solve(c, b, guess, settings, velocity_scale),
            }
        }?;
        if result.0.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NotFinite);
        }
        Ok(result)
    }

    fn linear_solve(&mut self, c: f64, mut b: Vec<f64>) -> Result<(Vec<f64>, SolveReport), SolveError> {
        self.factor_linear(c)?;
        let values = &self.linear.as_ref().expect("cached").1;
        let (elimination, ldlt) = self.symmetric.as_mut().expect("factorised");
        elimination.lift(values, &mut b);
        ldlt.solve_in_place(&mut b, &mut self.problem.counters)?;
        Ok((b, SolveReport { iterations: 1, ..Default::default() }))
    }

    /// Factorises `c M + S` as `L D L^T` unless it already is (its analysis once per run).
    fn factor_linear(&mut self, c: f64) -> Result<(), SolveError> {
        self.linear_operator(c);
        let values = &self.linear.as_ref().expect("cached").1;
        let problem = &mut self.problem;
        let (elimination, ldlt) = self.symmetric.get_or_insert_with(|| {
            (SymmetricElimination::new(&problem.pattern, |i| problem.is_dirichlet(i)), SparseLdlt::new())
        });
        if ldlt.needs_analysis() {
            let n_vel = problem.n_velocity_dofs();
            let signs: Vec<i8> = (0..problem.n_dofs()).map(|i| if i < n_vel { 1 } else { -1 }).collect();
            let order = saddle_point_order(&elimination.upper, &signs)?;
            ldlt.analyze(&elimination.upper, &order, &mut problem.counters)?;
        }
        if self.symmetric_holds != Some(c) {
            ldlt.factorize(&elimination.upper, &elimination.values(values), &mut problem.counters)?;
            self.symmetric_holds = Some(c);
        }
        Ok(())
    }

    fn oseen_solve(&mut self, c: f64, mut b: Vec<f64>, w: &[f64]) -> Result<(Vec<f64>, SolveReport), SolveError> {
        let mut a = self.linear_operator(c).to_vec();
        self.problem.add_convection(Convection::Oseen(w), Some(&mut a), None);
        self.lu.factorize(&self.problem.pattern, &a, &mut self.problem.counters)?;
        self.lu.solve_in_place(&mut b, &mut self.problem.counters)?;
        self.problem.counters.newton_iterations += 1;
        Ok((b, SolveReport { iterations: 1, ..Default::default() }))
    }

    fn newton_solve(
        &mut self,
        c: f64,
        b: Vec<f64>,
        guess: &[f64],
        settings: &NonlinearSettings,
        velocity_scale: f64,
    ) -> Result<(Vec<f64>, SolveReport), SolveError> {
        let n_vel = self.problem.n_velocity_dofs();
        let mut u = guess.to_vec();
        // The iterate satisfies the boundary data from the start, so every update is zero on Dirichlet rows.
        for (i, bi) in b.iter().enumerate() {
            if self.problem.is_dirichlet(i) {
                u[i] = *bi;
            }
        }
        if let Some(done) = self.defect_correction(c, &b, &u, settings, velocity_scale)? {
            return Ok(done);
        }
        let mut report = SolveReport::default();
        let mut f = vec![0.0; u.len()];
        loop {
            let norm = self.residual(c, &b, &u, &mut f);
            report.residuals.push(norm);
            if !norm.is_finite() {
                return Err(SolveError::NotFinite);
            }
            let scale = velocity_scale.max(self.problem.max_speed(&u));
            if report.iterations > 0 && (report.last_update <= settings.tolerance * scale || norm == 0.0) {
                return Ok((u, report));
            }
            if report.iterations >= settings.max_iterations {
                return Err(SolveError::NotConverged { iterations: report.iterations, update: report.last_update });
            }
            self.check_cancelled()?;
            let mut jac = self.linear_operator(c).to_vec();
            self.problem.add_convection(Convection::Newton(&u), Some(&mut jac), None);
            self.lu.factorize(&self.problem.pattern, &jac, &mut self.problem.counters)?;
            f.iter_mut().for_each(|v| *v = -*v);
            self.lu.solve_in_place(&mut f, &mut self.problem.counters)?;
            report.last_update = f[..n_vel].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            u.iter_mut().zip(&f).for_each(|(u, d)| *u += d);
            report.iterations += 1;
            self.problem.counters.newton_iterations += 1;
        }
    }

    /// `F(u) = L u + N(u) - b` into `f`, and the norm of its free rows.
    fn residual(&mut self, c: f64, b: &[f64], u: &[f64], f: &mut [f64]) -> f64 {
        self.linear_operator(c);
        let lin = &self.linear.as_ref().expect("cached").1;
        self.problem.pattern.mul_vec(lin, u, f);
        self.problem.add_convection(Convection::Newton(u), None, Some(f));
        self.problem.counters.vector_assemblies += 1;
        f.iter_mut().zip(b).for_each(|(f, b)| *f -= b);
        self.problem.free_residual_norm(f)
    }

    /// The nonlinear system solved on the factor of its linear part: `u <- u - (c M + S)^-1 F(u)` (defect
    /// correction, a fixed point of the Stokes or time-step operator with the convection lagged), each iteration
    /// one residual and one back-substitution with the symmetric `L D L^T` the linear solves keep, instead of
    /// Newton's assembly and unsymmetric LU of the Jacobian. It converges where the convection is small beside the
    /// viscous and time-step terms (by a factor of about the Reynolds number of an element per iteration), which is
    /// where capflow's flows are; it stops at the same test as Newton's method (the last update below the
    /// tolerance times the velocity scale). `None` when an update does not shrink by half, or after
    /// [`DEFECT_CORRECTION_ITERATIONS`]: Newton's method then starts again from `u0`.
    fn defect_correction(
        &mut self,
        c: f64,
        b: &[f64],
        u0: &[f64],
        settings: &NonlinearSettings,
        velocity_scale: f64,
    ) -> Result<Option<(Vec<f64>, SolveReport)>, SolveError> {
        self.factor_linear(c)?;
        let n_vel = self.problem.n_velocity_dofs();
        let mut u = u0.to_vec();
        let mut f = vec![0.0; u.len()];
        let mut report = SolveReport::default();
        loop {
            let norm = self.residual(c, b, &u, &mut f);
            report.residuals.push(norm);
            if !norm.is_finite() {
                return Ok(None);
            }
            let scale = velocity_scale.max(self.problem.max_speed(&u));
            if report.iterations > 0 && (report.last_update <= settings.tolerance * scale || norm == 0.0) {
                return Ok(Some((u, report)));
            }
            if report.iterations >= DEFECT_CORRECTION_ITERATIONS {
                return Ok(None);
            }
            self.check_cancelled()?;
            // The iterate holds the boundary values, so F is zero on the Dirichlet rows and so is the update:
            // nothing to lift.
            f.iter_mut().for_each(|v| *v = -*v);
            let (_, ldlt) = self.symmetric.as_mut().expect("factorised");
            ldlt.solve_in_place(&mut f, &mut self.problem.counters)?;
            let update = f[..n_vel].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if report.iterations > 0 && update > 0.5 * report.last_update {
                return Ok(None);
            }
            report.last_update = update;
            u.iter_mut().zip(&f).for_each(|(u, d)| *u += d);
            report.iterations += 1;
        }
    }
}

/// The most defect-correction iterations before Newton's method takes over: at the contraction by half that they
/// must show, enough to reduce the first update by 1e-12.
pub const DEFECT_CORRECTION_ITERATIONS: u32 = 40;
