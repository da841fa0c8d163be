//! Verification of the flow solver against exact solutions: Poiseuille flow, a manufactured solution on the
//! mapped constricted mesh (spatial orders), element-wise mass conservation, a time-dependent exact solution
//! (temporal order), Newton's quadratic convergence, and the Stokes limit of Navier-Stokes.

mod common;

use capflow_solver::fem::SymmetricElimination;
use capflow_solver::fluid::norms::{error_norms, ExactSolution};
use capflow_solver::fluid::problem::{BodyForce, FluidParameters, FluidProblem};
use capflow_solver::fluid::{BoundaryData, FluidSolver, NonlinearSettings, StepSystem};
use capflow_solver::geometry::{ChannelGeometry, ThroatShape};
use capflow_solver::linalg::SparseLu;
use capflow_solver::mesh::{Grading, Mesh};
use capflow_solver::plan::WorkCounters;
use capflow_solver::run::Simulation;
use capflow_solver::scene::NonlinearScheme;
use serde_json::json;
use std::f64::consts::PI;

const H: f64 = 1e-3;
const L: f64 = 4.5e-3;
const RHO: f64 = 1000.0;
const MU: f64 = 1e-3;

fn paper_geometry() -> ChannelGeometry {
    ChannelGeometry {
        height_m: H,
        length_m: L,
        constriction_ratio: 0.43,
        throat_centre_m: 1.5e-3,
        throat_length_m: 1e-3,
        throat_shape: ThroatShape::Cosine,
    }
}

fn newton(tolerance: f64) -> NonlinearSettings {
    NonlinearSettings { scheme: NonlinearScheme::Newton, tolerance, max_iterations: 30 }
}

fn system<'a>(c: f64, rhs: &'a [f64], t_s: f64, guess: &'a [f64], velocity_scale: f64) -> StepSystem<'a> {
    StepSystem { c, rhs, t_s, guess, extrapolated: guess, velocity_scale }
}

/// Solves the steady problem of `problem` with Newton (or one linear solve for Stokes).
fn steady(problem: FluidProblem, tolerance: f64) -> (FluidSolver, Vec<f64>, Vec<f64>) {
    let mut solver = FluidSolver::new(problem);
    let n = solver.problem.n_dofs();
    let mut rhs = vec![0.0; n];
    solver.problem.add_external_loads(0.0, &mut rhs);
    let zero = vec![0.0; n];
    let (x, report) = solver.solve(system(0.0, &rhs, 0.0, &zero, 1e-3), &newton(tolerance)).expect("steady solve");
    (solver, x, report.residuals)
}

#[test]
fn poiseuille_pressure_drop_and_profile_are_exact() {
    poiseuille(json!({ "wall_ratio": 1.0, "throat_ratio": 1.0 }));
}

#[test]
fn poiseuille_is_exact_on_columns_graded_along_the_channel() {
    // Graded along x only, each element's map is affine in y and the columns are vertical lines: the parabola
    // in y and the pressure linear in x are still in the discrete spaces.
    poiseuille(json!({ "wall_ratio": 1.0, "throat_ratio": 3.0 }));
}

#[test]
fn poiseuille_converges_at_fourth_order_on_rows_graded_towards_the_walls() {
    // Graded across, each element's map is quadratic in its row coordinate (the rows are the image of a cubic
    // map of the uniform grid), so the parabola in y is no longer in the discrete space: not exact, but the
    // pressure drop, a functional of the solution, converges at twice the velocity's H1 order, 2 k = 4.
    let dp_error = |refinement: usize| {
        let mut s = common::scene_json("straight.json");
        common::set(&mut s, "numerics.mesh.grading", json!({ "wall_ratio": 3.0 }));
        common::set(&mut s, "numerics.mesh.refinement", json!(refinement));
        let scene = common::scene(&s);
        let q = scene.inflow.flow_rate_mm2_per_s.unwrap() * 1e-6;
        let rec = Simulation::new(scene).step().expect("steady solve");
        let exact = 12.0 * MU * q * L / (H * H * H);
        (rec.pressure_drop_pa - exact).abs() / exact
    };
    let (e1, e2, e4) = (dp_error(1), dp_error(2), dp_error(4));
    eprintln!("graded Poiseuille dp errors {e1:e} {e2:e} {e4:e}, orders {} {}", (e1 / e2).log2(), (e2 / e4).log2());
    assert!(e1 < 1e-4, "relative dp error {e1:e} on the coarsest graded mesh");
    assert!((e2 / e4).log2() > 3.5, "dp order {} on graded rows", (e2 / e4).log2());
}

fn poiseuille(grading: serde_json::Value) {
    for model in ["stokes", "navier-stokes"] {
        let mut s = common::scene_json("straight.json");
        common::set(&mut s, "fluid.model", json!(model));
        common::set(&mut s, "numerics.mesh.grading", grading.clone());
        // Poiseuille flow is in the discrete space, so the discrete solution is exact up to the nonlinear solve's
        // stopping test; at the default 1e-8 of the velocity scale the defect correction on the Stokes factor
        // stops at errors of about 1e-9 of it (Newton, quadratic, had overshot to round-off). Asked for 1e-12,
        // the check below is one of the discretisation, not of the tolerance.
        common::set(&mut s, "numerics.nonlinear.tolerance", json!(1e-12));
        let scene = common::scene(&s);
        let q = scene.inflow.flow_rate_mm2_per_s.unwrap() * 1e-6;
        let mut sim = Simulation::new(scene);
        assert!(sim.plan.is_steady());
        let rec = sim.step().expect("steady solve");
        let exact = 12.0 * MU * q * L / (H * H * H);
        let rel = (rec.pressure_drop_pa - exact).abs() / exact;
        assert!(rel < 1e-8, "{model}: dp = {} Pa, exact {exact} Pa, relative error {rel:e}", rec.pressure_drop_pa);
        // The velocity is the parabola 3V/2 (1 - (2y/H)^2) at every node.
        let v = q / H;
        let p = sim.problem();
        let x = sim.solution();
        let worst = p
            .mesh
            .nodes
            .iter()
            .enumerate()
            .map(|(n, xy)| {
                let s = 2.0 * xy[1] / H;
                (x[2 * n] - 1.5 * v * (1.0 - s * s)).abs().max(x[2 * n + 1].abs())
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-10 * v, "{model}: largest nodal velocity error {worst:e} m/s");
    }
}

/// A smooth divergence-free flow with a pressure, in metres and seconds: `psi = U H sin(pi x/2H) sin(pi y/H)`.
struct Manufactured {
    u0: f64,
    p0: f64,
}

impl Manufactured {
    fn angles(x: [f64; 2]) -> (f64, f64) {
        (PI * x[0] / (2.0 * H), PI * x[1] / H)
    }
    fn laplacian_factor() -> f64 {
        -(PI * PI / (H * H)) * 1.25
    }
    fn pressure_gradient(&self, x: [f64; 2]) -> [f64; 2] {
        let (c, b) = (PI * x[0] / (3.0 * H), PI * x[1] / H);
        [-self.p0 * c.sin() * b.sin() * PI / (3.0 * H), self.p0 * c.cos() * b.cos() * PI / H]
    }
}

impl ExactSolution for Manufactured {
    fn velocity(&self, x: [f64; 2]) -> [f64; 2] {
        let (a, b) = Self::angles(x);
        [self.u0 * PI * a.sin() * b.cos(), -self.u0 * 0.5 * PI * a.cos() * b.sin()]
    }
    fn velocity_gradient(&self, x: [f64; 2]) -> [[f64; 2]; 2] {
        let (a, b) = Self::angles(x);
        let u = self.u0;
        [
            [u * PI * a.cos() * b.cos() * PI / (2.0 * H), -u * PI * a.sin() * b.sin() * PI / H],
            [u * 0.5 * PI * a.sin() * b.sin() * PI / (2.0 * H), -u * 0.5 * PI * a.cos() * b.cos() * PI / H],
        ]
    }
    fn pressure(&self, x: [f64; 2]) -> f64 {
        let (c, b) = (PI * x[0] / (3.0 * H), PI * x[1] / H);
        self.p0 * c.cos() * b.sin()
    }
}

fn manufactured_problem(n: usize, inertia: bool) -> FluidProblem {
    manufactured_problem_on(n, inertia, Grading::UNIFORM)
}

fn manufactured_problem_on(n: usize, inertia: bool, grading: Grading) -> FluidProblem {
    let exact = Manufactured { u0: 1e-3, p0: 20.0 * MU * 1e-3 / H };
    let mesh = Mesh::graded(&paper_geometry(), 13 * n, 4 * n, grading);
    let params = FluidParameters { density: RHO, viscosity: MU, inertia };
    let e2 = Manufactured { ..exact };
    let mut problem = FluidProblem::new(mesh, params, BoundaryData::Exact(Box::new(move |x, _| e2.velocity(x))));
    let e3 = Manufactured { ..exact };
    let force: BodyForce = Box::new(move |x, _| {
        let u = e3.velocity(x);
        let g = e3.velocity_gradient(x);
        let gp = e3.pressure_gradient(x);
        let lap = Manufactured::laplacian_factor();
        let conv =
            if inertia { [u[0] * g[0][0] + u[1] * g[0][1], u[0] * g[1][0] + u[1] * g[1][1]] } else { [0.0, 0.0] };
        [RHO * conv[0] - MU * lap * u[0] + gp[0], RHO * conv[1] - MU * lap * u[1] + gp[1]]
    });
    problem.body_force = Some(force);
    let e4 = Manufactured { ..exact };
    // The outlet's normal is +x: traction mu du/dx - p n.
    problem.outlet_traction = Some(Box::new(move |x, _| {
        let g = e4.velocity_gradient(x);
        [MU * g[0][0] - e4.pressure(x), MU * g[1][0]]
    }));
    problem
}

#[test]
fn manufactured_solution_converges_at_the_optimal_orders_on_the_mapped_mesh() {
    optimal_orders(Grading::UNIFORM);
}

#[test]
fn manufactured_solution_converges_at_the_optimal_orders_on_a_graded_mesh() {
    // Rows three times thinner at the walls, columns twice as narrow in the throat: a smooth map of the uniform
    // grid, so the orders are those of the uniform mesh.
    optimal_orders(Grading { wall_ratio: 3.0, throat_ratio: 2.0 });
}

fn optimal_orders(grading: Grading) {
    for inertia in [false, true] {
        let exact = Manufactured { u0: 1e-3, p0: 20.0 * MU * 1e-3 / H };
        let norms: Vec<_> = [1, 2, 4, 8]
            .iter()
            .map(|&n| {
                let (solver, x, _) = steady(manufactured_problem_on(n, inertia, grading), 1e-12);
                error_norms(&solver.problem, &x, &exact)
            })
            .collect();
        let order = |f: &dyn Fn(usize) -> f64, k: usize| (f(k) / f(k + 1)).log2();
        for k in 0..3 {
            let (ou, og, op) = (
                order(&|i| norms[i].velocity_l2, k),
                order(&|i| norms[i].velocity_h1, k),
                order(&|i| norms[i].pressure_l2, k),
            );
            eprintln!(
                "{grading:?}, inertia {inertia}, refinement {k}->{}: orders u L2 {ou:.3}, u H1 {og:.3}, p L2 {op:.3}",
                k + 1
            );
            // The last two refinements are in the asymptotic range; the first is allowed to be pre-asymptotic.
            if k >= 1 {
                assert!(ou > 2.8, "velocity L2 order {ou}");
                assert!(og > 1.9, "velocity H1 order {og}");
                assert!(op > 1.9, "pressure L2 order {op}");
            }
        }
    }
}

#[test]
fn discrete_velocity_is_divergence_free_element_by_element() {
    let (solver, x, _) = steady(manufactured_problem(2, true), 1e-13);
    let p = &solver.problem;
    // Scale: |u| h per element, so the check is relative to what a divergence of order one would give.
    let scale = p.max_speed(&x) * p.mesh.element_size(0);
    let worst = p.divergence_moments(&x).iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(worst < 1e-11 * scale, "largest element divergence moment {worst:e}, scale {scale:e}");
    // The constant mode is the element's net outflux: mass is conserved in every element.
}

#[test]
fn the_symmetric_stokes_factorisation_agrees_with_the_lu() {
    // The Stokes solve factorises L D L^T of the matrix with its Dirichlet rows and columns eliminated; that
    // is only right if the free block is symmetric and the lifting of the Dirichlet columns is complete. The
    // LU of the full (unsymmetric, identity-row) matrix is the reference.
    let problem = manufactured_problem(2, false);
    let values = problem.linear_operator(0.0);
    let elimination = SymmetricElimination::new(&problem.pattern, |i| problem.is_dirichlet(i));
    let largest = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let asymmetry = elimination.asymmetry(&problem.pattern, &values);
    assert!(asymmetry <= 1e-15 * largest, "free block asymmetry {asymmetry:e} of {largest:e}");
    let mut b = vec![0.0; problem.n_dofs()];
    problem.add_external_loads(0.0, &mut b);
    problem.set_dirichlet_values(0.0, &mut b);
    let mut reference = b.clone();
    let mut lu = SparseLu::new();
    let mut counters = WorkCounters::default();
    lu.factorize(&problem.pattern, &values, &mut counters).unwrap();
    lu.solve_in_place(&mut reference, &mut counters).unwrap();
    let (_, x, _) = steady(problem, 1e-12);
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = reference.iter().zip(&x).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    // Both are direct solves of a matrix with condition ~1e8: they agree to a few hundred ulps of the largest
    // unknown.
    assert!(diff < 1e-12 * scale, "LDL^T and LU differ by {diff:e} (largest unknown {scale:e})");
}

#[test]
fn newton_converges_quadratically() {
    // A faster flow (Re about 20) so the nonlinearity matters: several iterations with a clear quadratic tail.
    let mut s = common::scene_json("no-capsule.json");
    common::set(&mut s, "inflow.flow_rate_mm2_per_s", json!(20.0));
    let scene = common::scene(&s);
    let mut sim = Simulation::new(scene);
    let geometry = sim.scene.channel.geometry();
    let problem = FluidProblem::new(
        Mesh::channel(&geometry, 52, 13),
        FluidParameters { density: RHO, viscosity: MU, inertia: true },
        std::mem::replace(&mut sim.fluid.problem.boundary, BoundaryData::Exact(Box::new(|_, _| [0.0, 0.0]))),
    );
    let mut solver = FluidSolver::new(problem);
    let n = solver.problem.n_dofs();
    let zero = vec![0.0; n];
    // Steady state at t = 1 s, after the ramp.
    let (_, report) = solver.solve(system(0.0, &zero, 1.0, &zero, 2e-2), &newton(1e-14)).expect("newton");
    let r = &report.residuals;
    eprintln!("Newton residuals: {r:?}");
    assert!(r.len() >= 4, "expected several iterations, got {r:?}");
    // In the quadratic range r_{k+1} / r0 ~ (r_k / r0)^2: check the log ratio on the iterates above round-off.
    let floor = 1e-11 * r[0];
    let mut checked = 0;
    for k in 1..r.len() - 1 {
        if r[k + 1] > floor && r[k] < 1e-2 * r[0] {
            let rate = (r[k + 1] / r[0]).ln() / (r[k] / r[0]).ln();
            assert!(rate > 1.7, "convergence rate {rate} at iteration {k}: {r:?}");
            checked += 1;
        }
    }
    assert!(checked >= 1, "no iterate in the quadratic range: {r:?}");
    assert!(*r.last().unwrap() < 1e-9 * r[0]);
}

#[test]
fn navier_stokes_tends_to_stokes_as_reynolds_number_vanishes() {
    let dp = |q: f64, model: &str| {
        let mut s = common::scene_json("no-capsule.json");
        common::set(&mut s, "inflow.flow_rate_mm2_per_s", json!(q));
        common::set(&mut s, "inflow.ramp.kind", json!("none"));
        common::set(&mut s, "fluid.model", json!(model));
        let mut sim = Simulation::new(common::scene(&s));
        sim.step().expect("steady").pressure_drop_pa / q
    };
    // dp/q of Navier-Stokes differs from Stokes at second order in Re, not first: the first-order velocity
    // correction has zero boundary data and does no work against the Stokes stress (do-nothing outlet), and the
    // kinetic-energy fluxes of the equal inlet and outlet parabolas cancel. Ten times smaller q, a hundred
    // times smaller difference.
    let d1 = (dp(2.0, "navier-stokes") - dp(2.0, "stokes")).abs() / dp(2.0, "stokes");
    let d2 = (dp(0.2, "navier-stokes") - dp(0.2, "stokes")).abs() / dp(0.2, "stokes");
    eprintln!("relative dp difference NS vs Stokes: {d1:.3e} at q = 2, {d2:.3e} at q = 0.2 mm^2/s");
    assert!((d1 / d2 - 100.0).abs() < 15.0, "ratio {} should be about 100", d1 / d2);
    assert!(d1 < 2e-3, "at the paper's Re of about 2 inertia changes dp by {d1:e} only");
}

/// Unsteady Poiseuille flow `u = a(t) (1 - 4 y^2/H^2)`, `p = 8 mu a (L - x)/H^2`, driven by the body force
/// `rho a'(t) phi(y)`: the exact solution lies in the discrete space at every time, so all error is temporal.
fn time_error(steps: usize, model_inertia: bool) -> (f64, f64) {
    let omega = 2.0 * PI / 0.2;
    let a = move |t: f64| 2e-3 * (omega * t).sin();
    let da = move |t: f64| 2e-3 * omega * (omega * t).cos();
    let mesh = Mesh::channel(&ChannelGeometry::straight(H, L), 8, 4);
    let params = FluidParameters { density: RHO, viscosity: MU, inertia: model_inertia };
    let bc = BoundaryData::Exact(Box::new(move |x, t| [a(t) * (1.0 - 4.0 * x[1] * x[1] / (H * H)), 0.0]));
    let mut problem = FluidProblem::new(mesh, params, bc);
    problem.body_force = Some(Box::new(move |x, t| [RHO * da(t) * (1.0 - 4.0 * x[1] * x[1] / (H * H)), 0.0]));
    let mut solver = FluidSolver::new(problem);
    let n = solver.problem.n_dofs();
    let t_end = 0.15;
    let h = t_end / steps as f64;
    let mut hist = capflow_solver::fluid::time::History::new(0.0, vec![0.0; n]);
    for _ in 0..steps {
        let t = hist.time();
        let [a0, a1, a2] = hist.coefficients(h);
        let mut rhs = vec![0.0; n];
        solver.problem.add_mass_times(hist.current(), -a1 / h, &mut rhs);
        if let Some(prev) = hist.previous() {
            solver.problem.add_mass_times(prev, -a2 / h, &mut rhs);
        }
        solver.problem.add_external_loads(t + h, &mut rhs);
        let guess = hist.predict(h);
        let (u, _) = solver.solve(system(a0 / h, &rhs, t + h, &guess, 2e-3), &newton(1e-12)).expect("step");
        hist.push(h, u);
    }
    let t = hist.time();
    let x = hist.current();
    let p = &solver.problem;
    let err_u = p
        .mesh
        .nodes
        .iter()
        .enumerate()
        .map(|(k, xy)| (x[2 * k] - a(t) * (1.0 - 4.0 * xy[1] * xy[1] / (H * H))).abs())
        .fold(0.0, f64::max);
    let dp_exact = 8.0 * MU * a(t) * L / (H * H);
    (err_u, (p.pressure_drop(x) - dp_exact).abs())
}

#[test]
fn bdf2_is_second_order_in_time() {
    for inertia in [false, true] {
        let errors: Vec<(f64, f64)> = [60, 120, 240, 480].iter().map(|&s| time_error(s, inertia)).collect();
        eprintln!("inertia {inertia}: errors (velocity m/s, dp Pa) {errors:?}");
        for k in 1..errors.len() {
            let ou = (errors[k - 1].0 / errors[k].0).log2();
            let op = (errors[k - 1].1 / errors[k].1).log2();
            eprintln!("inertia {inertia}: steps x2 -> velocity order {ou:.3}, dp order {op:.3}");
            assert!((ou - 2.0).abs() < 0.25, "velocity order {ou}");
            // The pressure, an algebraic variable, approaches order 2 from above (the backward-Euler start
            // perturbs it less than the velocity): the finest pair must be near 2, none below.
            assert!(op > 1.8, "pressure drop order {op}");
            if k == errors.len() - 1 {
                assert!(op < 2.4, "pressure drop order {op} on the finest pair");
            }
        }
    }
}
