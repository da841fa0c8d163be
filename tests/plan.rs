//! The plan simulates only what a scene calls for, and the work counters prove it: a steady scene solves
//! once, a Stokes scene with a fixed step factorises once, a Navier-Stokes scene iterates on the symmetric factor
//! of its linear part (Newton's unsymmetric LU only where that does not converge), and operators the plan does
//! not name are never assembled.

mod common;

use capflow_solver::plan::TimeTreatment;
use capflow_solver::run::{RunStatus, Simulation};
use serde_json::json;

fn run(edit: impl Fn(&mut serde_json::Value)) -> (Simulation, capflow_solver::run::RunOutcome) {
    let mut s = common::scene_json("no-capsule.json");
    edit(&mut s);
    let mut sim = Simulation::new(common::scene(&s));
    let outcome = sim.run(&mut [], None);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    (sim, outcome)
}

#[test]
fn a_steady_stokes_scene_is_one_solve() {
    let (sim, out) = run(|s| {
        common::set(s, "inflow.ramp.kind", json!("none"));
        common::set(s, "fluid.model", json!("stokes"));
    });
    assert_eq!(sim.plan.time, TimeTreatment::Steady);
    let c = out.counters;
    assert_eq!((c.symbolic_factorisations, c.numeric_factorisations, c.solves, c.steps_accepted), (1, 1, 1, 1));
    // Mass and Stokes operators at set-up; no convective term was ever assembled.
    assert_eq!(c.matrix_assemblies, 2);
    assert_eq!(c.newton_iterations, 0);
}

#[test]
fn a_steady_navier_stokes_scene_is_solved_on_the_stokes_factor() {
    // At the paper's Re of 2 the convection is small beside the viscous term: the defect correction
    // u <- u - S^-1 F(u) on the Stokes `L D L^T` contracts by about a tenth per iteration, so one factorisation and
    // a few back-substitutions replace Newton's four assemblies and unsymmetric LUs of the Jacobian.
    let (sim, out) = run(|s| common::set(s, "inflow.ramp.kind", json!("none")));
    assert!(sim.plan.is_steady() && sim.plan.inertia);
    let c = out.counters;
    println!("{c:?}");
    assert_eq!(c.steps_accepted, 1);
    assert_eq!((c.symbolic_factorisations, c.numeric_factorisations, c.newton_iterations), (1, 1, 0), "{c:?}");
    assert!(c.solves >= 3 && c.solves <= 15, "{c:?}");
    // No Jacobian of the convection was assembled: the mass and Stokes operators of the set-up only.
    assert_eq!(c.matrix_assemblies, 2);
    // The same solution as Newton's method with the LU (0.2365253499432767 Pa, measured before this path): both
    // stop at an update below 1e-8 of the velocity scale.
    let dp = out.final_pressure_drop_pa;
    assert!((dp / 0.2365253499432767 - 1.0).abs() < 1e-9, "{dp}");
}

#[test]
fn a_fast_steady_flow_falls_back_to_newtons_method() {
    // A hundred times the paper's flow rate (Re about 200): the lagged convection no longer contracts by half per
    // iteration, and Newton's method with the LU of the Jacobian takes over from the start.
    let (_, out) = run(|s| {
        common::set(s, "inflow.ramp.kind", json!("none"));
        common::set(s, "inflow.flow_rate_mm2_per_s", json!(208.45));
    });
    let c = out.counters;
    println!("{c:?}");
    assert!(c.newton_iterations >= 2 && c.newton_iterations <= 8, "{c:?}");
    // The Jacobian's LU once per Newton iteration, beside the one Stokes factorisation the defect correction tried.
    assert_eq!(c.numeric_factorisations, c.newton_iterations + 1, "{c:?}");
    assert!(out.final_pressure_drop_pa.is_finite() && out.final_pressure_drop_pa > 0.0);
}

#[test]
fn a_stokes_scene_with_a_fixed_step_factorises_once() {
    let (sim, out) = run(|s| {
        common::set(s, "fluid.model", json!("stokes"));
        common::set(s, "numerics.time_step", json!({"kind": "fixed", "dt_s": 0.01}));
        common::set(s, "numerics.end_time_s", json!(0.3));
    });
    assert_eq!(sim.plan.time, TimeTreatment::FixedStep);
    let c = out.counters;
    // One matrix per distinct BDF coefficient a0/dt, whatever the number of steps: the backward-Euler start
    // (1/dt) and BDF2 (1.5/dt). Starting with BDF2 would save one factorisation but overestimates the first
    // acceleration of the ramp by half (see `History::steady_before`).
    assert_eq!(c.steps_accepted, 30);
    assert_eq!(c.solves, 30);
    assert_eq!(c.symbolic_factorisations, 1);
    assert_eq!(c.numeric_factorisations, 2, "{c:?}");
    assert_eq!(c.matrix_assemblies, 2);
}

#[test]
fn transient_navier_stokes_iterates_on_the_factor_of_its_step() {
    // The no-capsule scene's adaptive steps with Newton's scheme: each step's system is solved by the defect
    // correction on the `L D L^T` of `c M + S`, refactorised only when the step size (and so `c`) changes.
    let (_, out) = run(|s| {
        common::set(s, "numerics.end_time_s", json!(0.05));
    });
    let c = out.counters;
    println!("{c:?}");
    assert_eq!(c.newton_iterations, 0, "{c:?}");
    assert!(c.numeric_factorisations <= c.steps_accepted + c.steps_rejected, "{c:?}");
    assert!(c.solves >= 2 * c.steps_accepted, "{c:?}");
    assert_eq!(c.symbolic_factorisations, 1);
    assert_eq!(c.matrix_assemblies, 2);
}

#[test]
fn the_linearly_implicit_scheme_factorises_once_per_step() {
    let (_, out) = run(|s| {
        common::set(s, "numerics.end_time_s", json!(0.05));
        common::set(s, "numerics.nonlinear.scheme", json!("linearly-implicit"));
    });
    let c = out.counters;
    let attempts = c.steps_accepted + c.steps_rejected;
    assert_eq!(c.numeric_factorisations, attempts, "{c:?}");
    assert_eq!(c.solves, attempts);
}

#[test]
fn the_semi_implicit_scheme_at_a_fixed_step_factorises_once_per_step_size() {
    // Convection explicit: the matrix is the Stokes one for Navier-Stokes too, so a fixed-step run factorises
    // it twice (BDF1 for the first step, BDF2 after) and never again, and does no Newton iteration.
    let (_, out) = run(|s| {
        common::set(s, "numerics.end_time_s", json!(0.05));
        common::set(s, "numerics.time_step", json!({"kind": "fixed", "dt_s": 0.005}));
        common::set(s, "numerics.nonlinear.scheme", json!("semi-implicit"));
    });
    let c = out.counters;
    assert_eq!(c.steps_accepted, 10, "{c:?}");
    assert_eq!((c.symbolic_factorisations, c.numeric_factorisations, c.newton_iterations), (1, 2, 0), "{c:?}");
    assert_eq!(c.solves, c.steps_accepted);
}

#[test]
fn the_plan_names_the_coupling_its_linear_system_and_what_is_written() {
    use capflow_solver::coupling::LinearSystem;
    use capflow_solver::plan::Plan;
    use capflow_solver::scene::{ContactRange, CouplingKind};
    // C4 (semi-implicit Navier-Stokes): the fluid's part is symmetric, so the condensed system.
    let mut c4 = common::scene_json("c4.json");
    let plan = Plan::from_scene(&common::scene(&c4));
    assert_eq!(plan.linear_system, Some(LinearSystem::Condensed));
    assert_eq!((plan.capsules, plan.coupling, plan.reference_solve), (1, CouplingKind::Implicit, true));
    // The wall repulsion's default range is 1/26 of the throat's gap: 0.43 mm / 26 = 16.54 um.
    match plan.wall_contact {
        Some(ContactRange::Metres(m)) => assert!((m - 0.43e-3 / 26.0).abs() < 1e-18, "range {m} m"),
        other => panic!("a range in metres by default, not {other:?}"),
    }
    assert_eq!(plan.grad_div_pa_s, capflow_solver::plan::scales::GRAD_DIV_FLOOR * 1e-3);
    assert_eq!(plan.end_time_s, c4["numerics"]["end_time_s"].as_f64().unwrap());
    // Newton on Navier-Stokes: an unsymmetric Jacobian, so the bordered LU.
    common::set(&mut c4, "numerics.nonlinear.scheme", json!("newton"));
    common::set(&mut c4, "numerics.wall_contact_range", json!(0.0));
    common::set(&mut c4, "output.vtk", json!(true));
    let plan = Plan::from_scene(&common::scene(&c4));
    assert_eq!(plan.linear_system, Some(LinearSystem::Bordered));
    assert_eq!(plan.wall_contact, None);
    assert!(plan.vtk);
    // Without a capsule: no coupled system, no reference solve.
    let plan = Plan::from_scene(&common::scene(&common::scene_json("no-capsule.json")));
    assert_eq!((plan.linear_system, plan.reference_solve, plan.capsules), (None, false, 0));
}

#[test]
fn the_auto_scheme_is_semi_implicit_within_its_limit_and_linearly_implicit_beyond() {
    use capflow_solver::plan::{scales, Plan};
    use capflow_solver::scene::NonlinearScheme;
    let scheme = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = common::scene_json("c4.json");
        assert_eq!(v["numerics"]["nonlinear"]["scheme"], "auto");
        edit(&mut v);
        let scene = common::scene(&v);
        (Plan::from_scene(&scene).nonlinear.scheme, scales::convection_number(&scene).unwrap())
    };
    // C4: dt U^2 / nu = 0.005 * (1.5 * 2.0845e-6 / 0.43e-3)^2 / 1e-6 = 0.264, within the limit of 2.
    let (s, c) = scheme(&|_| {});
    assert_eq!(s, NonlinearScheme::SemiImplicit);
    assert!((c - 0.2644).abs() < 1e-3, "{c}");
    // Three times the flow rate: nine times the number, 2.38, beyond it.
    let (s, c) = scheme(&|v| common::set(v, "inflow.flow_rate_mm2_per_s", json!(3.0 * 2.0845)));
    assert_eq!(s, NonlinearScheme::LinearlyImplicit);
    assert!(c > scales::SEMI_IMPLICIT_LIMIT, "{c}");
    // The same at a step small enough (2 ms): semi-implicit again.
    let (s, _) = scheme(&|v| {
        common::set(v, "inflow.flow_rate_mm2_per_s", json!(3.0 * 2.0845));
        common::set(v, "numerics.time_step", json!({"kind": "fixed", "dt_s": 0.002}));
    });
    assert_eq!(s, NonlinearScheme::SemiImplicit);
    // Stokes flow has no convection to treat: Newton, as a scheme that is not given.
    let (s, _) = scheme(&|v| common::set(v, "fluid.model", json!("stokes")));
    assert_eq!(s, NonlinearScheme::Newton);
}

#[test]
fn a_stiff_membrane_gets_the_grad_div_term_and_the_implicit_convection() {
    use capflow_solver::plan::{scales, Plan};
    use capflow_solver::scene::NonlinearScheme;
    let plan_for = |e: f64| {
        let mut v = common::scene_json("c4.json");
        v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(e);
        let scene = common::scene(&v);
        (Plan::from_scene(&scene), scales::stiffness_numbers(&scene)[0])
    };
    // The stiffness number E h / (mu U R) with C4's U = 7.2715 mm/s (the throat's centreline speed),
    // h = 0.0159 mm (the smallest element side: the throat's row at the wall, its 13 rows graded 4:1 across
    // the 0.43 mm gap), R = 0.35 mm: 62 for E = 0.01 N/m, proportional to E.
    let (c4, s) = plan_for(0.01);
    assert!((s - 0.01 * 0.0159e-3 / (1e-3 * 7.2715e-3 * 0.35e-3)).abs() < 0.01 * s, "{s}");
    // Below the stiffness threshold the plan's small fixed penalty, 30 mu.
    assert_eq!((c4.grad_div_pa_s, c4.nonlinear.scheme), (scales::GRAD_DIV_FLOOR * 1e-3, NonlinearScheme::SemiImplicit));
    let (e1, s1) = plan_for(1.0);
    assert!((s1 / s - 100.0).abs() < 1e-9);
    assert!((e1.grad_div_pa_s - scales::GRAD_DIV_COEFFICIENT * s1 * 1e-3).abs() < 1e-12 * e1.grad_div_pa_s);
    assert_eq!(e1.nonlinear.scheme, NonlinearScheme::SemiImplicit);
    let (e10, _) = plan_for(10.0);
    assert_eq!(e10.nonlinear.scheme, NonlinearScheme::LinearlyImplicit);
    // Set by hand, `gamma / mu`, or off; and the wall range in micrometres.
    let mut v = common::scene_json("c4.json");
    common::set(&mut v, "numerics.grad_div", json!(250.0));
    common::set(&mut v, "numerics.wall_contact_range_um", json!(16.5));
    let plan = Plan::from_scene(&common::scene(&v));
    assert!((plan.grad_div_pa_s - 0.25).abs() < 1e-15);
    match plan.wall_contact {
        Some(capflow_solver::scene::ContactRange::Metres(m)) => assert!((m - 16.5e-6).abs() < 1e-18, "{m} m"),
        other => panic!("16.5 um asked, got {other:?}"),
    }
    common::set(&mut v, "numerics.wall_contact_range", json!(0.5));
    common::set(&mut v, "numerics.wall_contact_range_um", json!(null));
    assert_eq!(
        Plan::from_scene(&common::scene(&v)).wall_contact,
        Some(capflow_solver::scene::ContactRange::ElementHeights(0.5))
    );
    v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(10.0);
    common::set(&mut v, "numerics.grad_div", json!(0.0));
    assert_eq!(Plan::from_scene(&common::scene(&v)).grad_div_pa_s, 0.0);
}

#[test]
fn the_phase_times_cover_a_capsule_run_and_time_only_the_work_that_was_done() {
    // What `capflow bench capsule` tabulates. Each phase's clock runs exactly around its work: the coupled
    // factorisations, analyses and solves are timed when the counters say they happened, and the flow-only steps
    // not at all while the capsule is in the channel. The phases cover the steps; what they leave out is the run
    // loop's own bookkeeping, well under a tenth of C4's step (the bound is loose because the machine is shared
    // and a stall can land outside the phases).
    let mut s = common::scene_json("c4.json");
    common::set(&mut s, "numerics.end_time_s", json!(0.05));
    let mut sim = Simulation::new(common::scene(&s));
    let out = sim.run(&mut [], None);
    assert_eq!(out.status, RunStatus::Completed, "{}", out.reason);
    let (t, c) = (sim.times(), out.counters);
    assert!(
        c.numeric_factorisations >= out.steps && c.symbolic_factorisations >= 1 && c.solves > c.numeric_factorisations
    );
    assert!(t.factorisation_s > 0.0 && t.analysis_s > 0.0 && t.solves_s > 0.0 && t.assembly_s > 0.0, "{t:?}");
    assert!(t.membrane_s > 0.0 && t.record_s > 0.0 && t.setup_s > 0.0 && t.reference_s > 0.0, "{t:?}");
    assert_eq!(t.flow_only_s, 0.0);
    assert!(t.total_s() <= out.wall_time_s && t.total_s() >= 0.8 * out.wall_time_s, "{t:?} in {} s", out.wall_time_s);

    // Without a capsule every step is a flow-only step and no coupled phase is timed.
    let (sim, out) = run(|s| common::set(s, "numerics.end_time_s", json!(0.05)));
    let t = sim.times();
    assert!(t.flow_only_s > 0.0 && t.flow_only_s <= out.wall_time_s, "{t:?}");
    assert_eq!((t.factorisation_s, t.analysis_s, t.solves_s, t.assembly_s, t.membrane_s), (0.0, 0.0, 0.0, 0.0, 0.0));
}
