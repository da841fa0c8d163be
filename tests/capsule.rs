//! The capsule coupled to the flow: Laplace's law, relaxation, symmetry, the paper's findings, area loss and
//! stiff membranes.

mod common;

use capflow_solver::run::{Simulation, StepRecord};
use common::{scene, scene_json, set};
use serde_json::{json, Value};

/// A capsule at rest in the middle of the straight channel, in still fluid, Stokes flow, fixed step `dt`.
fn still(shape: Value, e: f64, refinement: usize, dt: f64, end: f64) -> Value {
    let mut v = scene_json("straight.json");
    set(&mut v, "inflow.flow_rate_mm2_per_s", json!(0.0));
    set(&mut v, "numerics.mesh", json!({ "resolution": "paper", "refinement": refinement }));
    set(&mut v, "numerics.time_step", json!({ "kind": "fixed", "dt_s": dt }));
    set(&mut v, "numerics.end_time_s", json!(end));
    v["capsules"] = json!([{
        "shape": shape,
        "centre_mm": [2.25, 0.0],
        "membrane": { "law": "paper", "modulus_n_per_m": e },
        "points": { "conserve_area": false }
    }]);
    v
}

/// Runs a scene to its end, returning every step.
fn run(v: &Value) -> (Simulation, Vec<StepRecord>) {
    let mut sim = Simulation::new(scene(v));
    let mut records = Vec::new();
    while !sim.is_finished() {
        records.push(sim.step().unwrap_or_else(|e| panic!("step failed: {e}")));
    }
    (sim, records)
}

#[test]
fn laplace_law_holds_and_the_fluid_stays_at_rest() {
    let (e, r) = (0.01, 0.3e-3);
    let exact = e / r;
    let mut speeds = Vec::new();
    for fraction in [0.25, 0.125] {
        let mut v = still(json!({ "kind": "circle", "diameter_mm": 0.6 }), e, 1, 1e-3, 0.005);
        v["capsules"][0]["points"]["max_segment_fraction"] = json!(fraction);
        v["capsules"][0]["points"]["min_segment_fraction"] = json!(fraction / 5.0);
        let (sim, records) = run(&v);
        let d = &records.last().unwrap().capsules[0];
        let jump = d.pressure_inside_pa - d.pressure_outside_pa;
        let speed = sim.problem().max_speed(sim.solution());
        println!(
            "segments <= {fraction} h: jump {jump:.4} Pa (E/R = {exact:.4}), error {:.3}%, p_c {:.4} Pa, largest spurious speed {:.3e} mm/s ({:.2e} E/mu), area change {:.2e}%, {} points",
            100.0 * (jump / exact - 1.0),
            sim.capsule_pressures()[0],
            speed * 1e3,
            speed * 1e-3 / e,
            d.area_change_pct,
            d.membrane.points
        );
        assert!((jump / exact - 1.0).abs() < 0.02, "Laplace jump {jump} Pa, E/R = {exact} Pa");
        // The fluid inside holds the jump with (almost) no flow: no area lost without the area correction.
        assert!(d.area_change_pct.abs() < 0.02, "area changed by {}%", d.area_change_pct);
        speeds.push(speed);
    }
    // The capsule's own pressure balances the point forces of the membrane through the same points, so the
    // spurious currents are tiny (measured 0.013 and 0.019 mm/s, 2e-6 E/mu; 100 mm/s without it).
    assert!(speeds.iter().all(|&s| s < 5e-5), "spurious speeds {speeds:?} m/s");
}

/// The fluid's kinetic energy `rho |u|^2 / 2` integrated over the channel (J/m), from the mass matrix.
fn kinetic_energy(sim: &Simulation) -> f64 {
    let u = sim.solution();
    let mut mu = vec![0.0; u.len()];
    sim.problem().add_mass_times(u, 1.0, &mut mu);
    0.5 * u.iter().zip(&mu).map(|(a, b)| a * b).sum::<f64>()
}

#[test]
fn an_ellipse_relaxes_to_the_circle_of_its_area() {
    // In water the paper's membrane is a capillary oscillator (Ohnesorge number mu / sqrt(rho E R) = 0.02): an
    // ellipse overshoots the circle and rings, trading elastic for kinetic energy. In a fluid a hundred times
    // more viscous (Oh = 1.8) the relaxation is overdamped and the elastic energy itself must fall.
    let shape = json!({ "kind": "ellipse", "major_axis_mm": 0.8, "minor_axis_mm": 0.45, "angle_deg": 20.0 });
    for (viscosity, end, dt) in [(0.1, 0.06, 5e-4), (0.001, 0.006, 5e-5)] {
        let mut v = still(shape.clone(), 0.01, 1, dt, end);
        set(&mut v, "fluid.viscosity_pa_s", json!(viscosity));
        let mut sim = Simulation::new(scene(&v));
        let a0 = sim.capsules()[0].membrane.enclosed_area();
        let mut elastic = sim.capsules()[0].membrane.elastic_energy();
        let mut total = elastic;
        let d0 = sim.capsule_diagnostics()[0].membrane.taylor_deformation;
        let mut worst_area: f64 = 0.0;
        while !sim.is_finished() {
            let rec = sim.step().unwrap();
            let e = sim.capsules()[0].membrane.elastic_energy();
            let t = e + kinetic_energy(&sim);
            // The total energy falls by viscous dissipation; round-off and the time error of the positions
            // near the minimum allow 1e-6 relative.
            assert!(
                t <= total * (1.0 + 1e-6),
                "mu {viscosity}: total energy rose from {total:e} to {t:e} at t = {}",
                rec.time_s
            );
            if viscosity > 0.01 {
                assert!(
                    e <= elastic * (1.0 + 1e-6),
                    "elastic energy rose from {elastic:e} to {e:e} at t = {}",
                    rec.time_s
                );
            }
            (elastic, total) = (e, t);
            worst_area = worst_area.max(rec.capsules[0].area_change_pct.abs());
        }
        let d = &sim.capsule_diagnostics()[0];
        println!(
            "mu {viscosity} Pa s: Taylor deformation {d0:.4} -> {:.2e} at t = {end} s, largest |area change| {worst_area:.2e}% (no area correction), elastic energy {elastic:.4e} J/m",
            d.membrane.taylor_deformation
        );
        assert!(d0 > 0.25);
        // Without the area correction; the bound asked of the method is 0.5%.
        assert!(worst_area < 0.5, "area changed by {worst_area}%");
        if viscosity > 0.01 {
            assert!(d.membrane.taylor_deformation < 1e-2, "still deformed: {}", d.membrane.taylor_deformation);
            // The circle of the same area.
            let r = (a0 / std::f64::consts::PI).sqrt();
            let p = sim.capsules()[0].membrane.perimeter();
            assert!(
                (p / (2.0 * std::f64::consts::PI * r) - 1.0).abs() < 1e-3,
                "perimeter {p} vs {}",
                2.0 * std::f64::consts::PI * r
            );
        }
    }
}

#[test]
fn a_centred_capsule_stays_on_the_axis() {
    let mut v = scene_json("straight.json");
    set(&mut v, "fluid.model", json!("navier-stokes"));
    set(&mut v, "numerics.time_step", json!({ "kind": "fixed", "dt_s": 0.01 }));
    set(&mut v, "numerics.end_time_s", json!(0.2));
    v["capsules"] = json!([{
        "shape": { "kind": "circle", "diameter_mm": 0.6 },
        "centre_mm": [0.8, 0.0],
        "membrane": { "law": "paper", "modulus_n_per_m": 0.01 }
    }]);
    let (sim, records) = run(&v);
    let d = &records.last().unwrap().capsules[0];
    let moved = d.membrane.centroid_m[0] - 0.8e-3;
    println!("centroid moved {:.4} mm along, {:.2e} mm across", moved * 1e3, d.membrane.centroid_m[1] * 1e3);
    assert!(moved > 0.3e-3, "the capsule should be carried downstream, moved {moved:e} m");
    let worst = records.iter().map(|r| r.capsules[0].membrane.centroid_m[1].abs()).fold(0.0, f64::max);
    assert!(worst < 1e-15, "centroid left the axis by {worst:e} m");
    // The outline itself is symmetric: its lowest and highest points mirror each other.
    let pts = sim.capsules()[0].membrane.points();
    let (lo, hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p[1]), h.max(p[1])));
    assert!((lo + hi).abs() < 1e-15, "outline asymmetric: {lo:e} vs {hi:e}");
}

/// Runs an asset scene (optionally edited) to its end, returning the simulation and every step.
fn run_asset(name: &str, edit: impl FnOnce(&mut Value)) -> (Simulation, Vec<StepRecord>) {
    let mut v = scene_json(name);
    edit(&mut v);
    run(&v)
}

/// The largest dp of a run and its time.
fn peak(records: &[StepRecord]) -> (f64, f64) {
    records
        .iter()
        .map(|r| (r.pressure_drop_pa, r.time_s))
        .fold((f64::NEG_INFINITY, 0.0), |a, b| if b.0 > a.0 { b } else { a })
}

#[test]
fn the_papers_findings_hold() {
    // 1.8 s rather than the paper's 1 s, so that every capsule has also left through the outlet.
    let end = |v: &mut Value| set(v, "numerics.end_time_s", json!(1.8));
    let cases: Vec<(&str, Simulation, Vec<StepRecord>)> = ["c1.json", "c2.json", "c4.json", "c5.json"]
        .iter()
        .map(|c| {
            let (sim, records) = run_asset(c, end);
            (*c, sim, records)
        })
        .collect();
    let (_, tanh) = run_asset("c4.json", |v| set(v, "inflow.ramp.kind", json!("tanh")));
    let mut v = scene_json("c4.json");
    v["capsules"] = json!([]);
    end(&mut v);
    set(
        &mut v,
        "numerics.time_step",
        json!({ "kind": "adaptive", "tolerance": 1e-4, "initial_dt_s": 1e-4, "min_dt_s": 1e-7, "max_dt_s": 0.01 }),
    );
    let (_, plain) = run(&v);
    let no_capsule_peak = peak(&plain).0;
    let mut peaks = std::collections::BTreeMap::new();
    for (name, _, records) in &cases {
        // Pressure inside above outside, at every step in the channel: the membrane is under tension.
        for r in records.iter().filter(|r| !r.capsules.is_empty()) {
            let d = &r.capsules[0];
            assert!(
                d.pressure_inside_pa > d.pressure_outside_pa,
                "{name}: p_in {} <= p_out {} at t = {}",
                d.pressure_inside_pa,
                d.pressure_outside_pa,
                r.time_s
            );
        }
        // The area change stays below 0.5% in every case. The capsule pressure holds the
        // end-of-step area exactly (crate::coupling::area); what is left is refinement between steps (points
        // inserted on the smooth outline), made up at the next step: measured below 1.3e-3% (C1; 3e-4% with the
        // wall range in element heights), so 5e-3% is four times the worst.
        let worst =
            records.iter().flat_map(|r| r.capsules.first()).map(|d| d.area_change_pct.abs()).fold(0.0, f64::max);
        let made_up = records.iter().flat_map(|r| r.capsules.first()).map(|d| d.restored_area_pct).fold(0.0, f64::max);
        println!("{name}: largest |area change| {worst:.1e}%, area the exact constraint made up over the passage {made_up:.2}%");
        assert!(worst < 5e-3, "{name}: area changed by {worst}% (the bound asked of the method is 0.5%)");
        let (p, t) = peak(records);
        // The extra peak comes while the capsule is in the throat (which spans 1.0-2.0 mm), after the ramp.
        let at_peak = records.iter().find(|r| r.time_s == t).unwrap();
        let x = at_peak.capsules[0].membrane.centroid_m[0];
        let front = at_peak.capsules[0].membrane.centroid_m[0] + 0.5 * at_peak.capsules[0].membrane.major_axis_m;
        println!("{name}: peak dp {p:.3} Pa at t = {t:.3} s (no capsule: {no_capsule_peak:.4} Pa), centroid {:.3} mm, final dp {:.4} Pa", x * 1e3, records.last().unwrap().pressure_drop_pa);
        assert!(p > 10.0 * no_capsule_peak, "{name}: no extra peak ({p} Pa)");
        assert!(front > 1.0e-3 && t > 0.2, "{name}: the peak is not at the throat (front {front:e} m, t {t} s)");
        peaks.insert(*name, p);
    }
    // The peak grows with E and with d.
    assert!(peaks["c2.json"] > peaks["c1.json"]);
    assert!(peaks["c5.json"] > peaks["c4.json"]);
    assert!(peaks["c4.json"] > peaks["c1.json"]);
    assert!(peaks["c5.json"] > peaks["c2.json"]);
    // The two ramps give peaks within 10% of each other.
    let (pt, _) = peak(&tanh);
    let p4 = peaks["c4.json"];
    println!("C4 under the tanh ramp: peak {pt:.3} Pa vs {p4:.3} Pa parabolic");
    assert!((pt / p4 - 1.0).abs() < 0.1, "tanh peak {pt} vs parabolic {p4}");
    // Every capsule passes the throat and, carried on, leaves through the outlet; after the passage dp is the
    // no-capsule value again. The requirement is 2%; once the capsule is out the flow is the no-capsule flow, so
    // what is left is the decay of the disturbance (0.1% a few steps later), checked to 1e-4 at the end.
    // While a capsule travels the straight part after the throat dp is mostly above the no-capsule value: its
    // own resistance as a body 60-70% of the channel's height, a plateau that does not decay (printed; not
    // asserted, as the membrane's recoil just after the throat can dip it below).
    let plain_final = plain.last().unwrap().pressure_drop_pa;
    for (name, sim, records) in &cases {
        let left = sim.capsules()[0].left_at_s().unwrap_or_else(|| panic!("{name}: the capsule never left"));
        let in_straight = records.iter().filter(|r| {
            r.capsules.first().is_some_and(|d| d.membrane.centroid_m[0] - 0.5 * d.membrane.major_axis_m > 2.0e-3)
        });
        let plateau: Vec<f64> = in_straight.map(|r| 100.0 * (r.pressure_drop_pa / plain_final - 1.0)).collect();
        let last = records.last().unwrap();
        let rel = last.pressure_drop_pa / plain_final - 1.0;
        println!(
            "{name}: left through the outlet at {left:.3} s; dp {:+.2}% to {:+.2}% while past the throat in the channel, {:+.1e} at {:.1} s",
            plateau.iter().copied().fold(f64::INFINITY, f64::min),
            plateau.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            rel,
            last.time_s
        );
        assert!(last.capsules.is_empty() && left < last.time_s - 0.1, "{name}: left at {left} s");
        assert!(rel.abs() < 0.02, "{name}: dp after the passage {} vs {plain_final} Pa", last.pressure_drop_pa);
        assert!(rel.abs() < 1e-4, "{name}: dp after the passage {} vs {plain_final} Pa", last.pressure_drop_pa);
    }
}

#[test]
fn a_membrane_ten_times_stiffer_than_c5_runs_at_c1s_step() {
    let c1 = scene_json("c1.json");
    let (_, records) = run_asset("c5.json", |v| {
        v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(1.0);
        v["numerics"]["time_step"] = c1["numerics"]["time_step"].clone();
        set(v, "numerics.end_time_s", json!(0.3));
    });
    let last = records.last().unwrap();
    let d = &last.capsules[0];
    println!(
        "E = 1 N/m, dt {} s: t {:.3} s, dp {:.4} Pa, p_in - p_out {:.2} Pa (E/R = {:.1}), Taylor {:.2e}, area change {:.2e}%, restored {:.2e}%",
        last.dt_s, last.time_s, last.pressure_drop_pa, d.pressure_inside_pa - d.pressure_outside_pa, 1.0 / 0.35e-3, d.membrane.taylor_deformation, d.area_change_pct, d.restored_area_pct
    );
    assert!((last.time_s - 0.3).abs() < 1e-9);
    // dp at 0.3 s (the capsule entering the throat), measured 1.4763 Pa with this test's command
    // (`cargo test --release -p capflow-tests --test capsule stiffer`) on the scene's rows graded 4:1; asserted
    // to 1%: the run is deterministic, and 1% is a tenth of the gap to C5 below, so a change to the coupling that
    // moved it by more is a change of result, to look at, not round-off. (1.8474 Pa on the paper's uniform
    // mesh, 1.3586 Pa with the rows graded 3:1: at 0.3 s the stiff capsule is entering the throat, where the wall
    // rows decide how close it comes.)
    assert!((last.pressure_drop_pa / 1.4763 - 1.0).abs() < 0.01, "dp {} Pa, measured 1.4763 Pa", last.pressure_drop_pa);
    // And above C5's (E = 0.1 N/m) at the same time and step, measured 1.2647 Pa: a stiffer membrane deforms less
    // as it enters the throat, so it blocks more of it, the paper's ordering of C4 and C5.
    let (_, c5) = run_asset("c5.json", |v| {
        v["numerics"]["time_step"] = c1["numerics"]["time_step"].clone();
        set(v, "numerics.end_time_s", json!(0.3));
    });
    let c5_dp = c5.last().unwrap().pressure_drop_pa;
    assert!(last.pressure_drop_pa > 1.05 * c5_dp, "E = 1 N/m: dp {} Pa, C5: {c5_dp} Pa", last.pressure_drop_pa);
    let jump = d.pressure_inside_pa - d.pressure_outside_pa;
    assert!((jump / (1.0 / 0.35e-3) - 1.0).abs() < 0.05, "Laplace jump {jump} Pa");
    assert!(d.membrane.taylor_deformation < 0.01);
    assert!(d.restored_area_pct < 0.5, "the area correction had to restore {}%", d.restored_area_pct);
}

#[test]
fn the_explicit_coupling_of_the_paper_fails_where_the_implicit_one_runs() {
    // C5 (E = 0.1 N/m) at its 5 ms step, some 6000 times the explicit limit ~ mu h / E = 1e-3 * 7.7e-5 / 0.1 s
    // (0.8 us; h = H/13 on the paper mesh). Measured with this test's command: the first 5 ms step is accepted
    // (the flow has barely started), and the next fails at every halving down to 78 us, its largest speed
    // growing beyond a hundred times the scene's speed scale; the run fails naming the explicit coupling's limit
    // and the setting to change. (Without the plan's grad-div term the first step was refused and one 2.5 ms
    // half accepted.)
    let mut v = scene_json("c5.json");
    set(&mut v, "numerics.coupling", json!("explicit"));
    set(&mut v, "numerics.end_time_s", json!(0.1));
    let mut sim = Simulation::new(scene(&v));
    let outcome = sim.run(&mut [], None);
    println!("explicit C5 at 5 ms: {:?} after {} steps: {}", outcome.status, outcome.steps, outcome.reason);
    assert_eq!(outcome.status, capflow_solver::run::RunStatus::Failed, "{outcome:?}");
    assert!(outcome.steps <= 1 && outcome.time_s <= 0.005, "it fails by the second 5 ms step: {outcome:?}");
    for words in
        ["the fixed step dt = 5.000e-3 s failed", "explicit coupling's step limit", "mu h / E", "numerics.coupling"]
    {
        assert!(outcome.reason.contains(words), "the reason should say {words:?}: {}", outcome.reason);
    }
    assert!(outcome.capsules[0].left_through_outlet_s.is_none(), "a blow-up is no outlet exit");
    // The implicit coupling (the default) runs the same scene at the same step.
    set(&mut v, "numerics.coupling", json!("implicit"));
    let outcome = Simulation::new(scene(&v)).run(&mut [], None);
    assert_eq!(outcome.status, capflow_solver::run::RunStatus::Completed, "{}", outcome.reason);
    assert_eq!(outcome.steps, 20);
}

/// One coupled step from the state of `sim`, solved by the bordered system, by the condensed one (the membrane
/// positions eliminated) factorised whole, and by the condensed one on the fluid's slabs with only the membrane's
/// window factorised. Returns, for the two condensed solves, the largest velocity difference from the bordered
/// one relative to the largest speed and the largest position difference relative to the step's largest
/// displacement, and the three capsule pressures.
fn bordered_against_condensed(sim: &Simulation) -> ([(f64, f64); 2], [f64; 3]) {
    use capflow_solver::coupling::{CoupledStep, LinearSystem, MembraneStep, WallContact};
    use capflow_solver::fluid::{FluidSolver, NonlinearSettings, StepSystem};
    use capflow_solver::scene::CouplingKind;
    let scene = &sim.scene;
    // The plan's settings: the scheme as it resolved the scene's choice.
    let settings: NonlinearSettings = sim.plan.nonlinear;
    let capsule = &sim.capsules()[0];
    let h = 0.005;
    let [a0, a1, a2] = sim.history.coefficients(h);
    let solve = |condensed: bool, recurring: bool| {
        // A fresh solver of the same scene, so neither path reuses the other's factorisation.
        let mut fluid: FluidSolver = Simulation::new(scene.clone()).fluid;
        let problem = &fluid.problem;
        let mut rhs = vec![0.0; problem.n_dofs()];
        problem.add_mass_times(sim.history.current(), -a1 / h, &mut rhs);
        if let Some(prev) = sim.history.previous() {
            problem.add_mass_times(prev, -a2 / h, &mut rhs);
        }
        let t = sim.time() + h;
        let predicted = sim.history.predict(h);
        let extrapolated = sim.history.extrapolate_linear(h);
        let system = StepSystem {
            c: a0 / h,
            rhs: &rhs,
            t_s: t,
            guess: &predicted,
            extrapolated: &extrapolated,
            velocity_scale: 1e-3,
        };
        let mesh = &problem.mesh;
        let mut membranes = vec![capsule.membrane.clone()];
        let stencils = vec![capsule.stencils(mesh).unwrap()];
        let history = vec![capsule.history_term(a1, a2, h)];
        let contact = Some(WallContact {
            geometry: mesh.geometry,
            range: capflow_solver::scene::ContactRange::ElementHeights(0.5),
            wall_rows: mesh.wall_rows(),
        });
        let step = MembraneStep {
            membranes: &mut membranes,
            stencils: &stencils,
            history: &history,
            c: a0 / h,
            coupling: CouplingKind::Implicit,
            contact,
            target_areas: &[capsule.target_area()],
            grad_div_pa_s: 0.0,
            lagged_pressures: &[],
            recurring,
        };
        let kind = if condensed { LinearSystem::Condensed } else { LinearSystem::Bordered };
        let (u, pc, _) = CoupledStep::new().solve_by(kind, &mut fluid, system, &settings, step).expect("coupled step");
        (u, pc[0], membranes[0].points().to_vec())
    };
    let (ub, pb, xb) = solve(false, false);
    let n_vel = sim.problem().n_velocity_dofs();
    let speed = ub[..n_vel].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let moved =
        xb.iter().zip(capsule.membrane.points()).fold(0.0f64, |m, (a, b)| m.max((a[0] - b[0]).hypot(a[1] - b[1])));
    let against = |(uc, _, xc): &(Vec<f64>, f64, Vec<[f64; 2]>)| {
        let du = ub[..n_vel].iter().zip(uc).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let dx = xb.iter().zip(xc).fold(0.0f64, |m, (a, b)| m.max((a[0] - b[0]).hypot(a[1] - b[1])));
        (du / speed, dx / moved)
    };
    let (whole, window) = (solve(true, false), solve(true, true));
    ([against(&whole), against(&window)], [pb, whole.1, window.1])
}

#[test]
fn eliminating_the_membrane_positions_solves_the_same_system() {
    // The condensed system is the bordered one with the kinematic rows eliminated exactly, and its window on the
    // fluid's slabs is the same system eliminated in another order, so all three give the same step to round-off (the condition number of the bordered matrix, ~1e10, costs digits). Checked mid
    // passage (capsule in the throat, wall repulsion active) for the semi-implicit Navier-Stokes step of
    // Table 1, for Stokes with the paper's (linear) law, and for Stokes with the neo-Hookean law (Newton; at
    // 0.15 s, before the throat: with this law C2's capsule later makes Newton fail at 5 ms steps, by either
    // path alike).
    let cases = [
        ("navier-stokes", "semi-implicit", "paper", 0.35),
        ("stokes", "newton", "paper", 0.35),
        ("stokes", "newton", "neo-hookean", 0.15),
    ];
    for (model, scheme, law, end) in cases {
        let mut v = scene_json("c2.json");
        set(&mut v, "fluid.model", json!(model));
        set(&mut v, "numerics.nonlinear.scheme", json!(scheme));
        set(&mut v, "numerics.end_time_s", json!(end));
        v["capsules"][0]["membrane"]["law"] = json!(law);
        let (sim, _) = run(&v);
        let (differences, [pb, pressures @ ..]) = bordered_against_condensed(&sim);
        for (((du, dx), pc), how) in differences.into_iter().zip(pressures).zip(["whole", "window"]) {
            println!(
                "{model}, {scheme}, {law}, {how}: velocity {du:.2e}, positions {dx:.2e}, p_c {pb:.6} vs {pc:.6} Pa"
            );
            assert!(du < 1e-8 && dx < 1e-8, "{model} {scheme} {law} {how}: velocity {du:e}, positions {dx:e}");
            assert!((pb - pc).abs() < 1e-8 * pb.abs(), "{model} {scheme} {law} {how}: p_c {pb} vs {pc}");
        }
    }
}

#[test]
fn a_slack_membrane_that_crumples_says_so_and_bending_rigidity_holds_it() {
    // The Hookean law has no prestress: where C2's capsule is squeezed into the throat its tension goes
    // negative, and a membrane under compression without bending rigidity crumples at the point spacing. The run
    // must fail with an error that says so and names the field that helps; with a small bending modulus (the
    // circle as the stress-free shape) the same capsule passes the throat.
    // That is the paper's method as it is: with the stretch projected element by element away from the walls
    // (the default `points.tangential_relaxation`, crate::membrane::relax) the compression does not gather at
    // the point spacing, and the same capsule passes the throat at 5 ms (measured with `capflow run`: tension
    // down to -0.029 N/m, the centroid at 2.12 mm at 0.59 s). So does the plan's small grad-div term in the
    // elements the membrane crosses (30 mu): with it and without the projection the capsule reaches 0.4 s. The
    // failure path is tested without either, on the paper's uniform mesh, where the membrane folds at 0.378 s
    // (smallest tension -0.061 N/m; measured with `capflow run`). Where such a membrane folds is decided by
    // round-off: solving the step's update and its area direction together instead of one after the other (only
    // the order of the sums differs; C4's peak the same to the digits printed) let it pass the throat with 10
    // refused steps and complete 1 s at the same compression. On the scene's rows graded towards the walls
    // the same slack membrane passes the throat and runs to 0.8 s (24 refused steps on the way). So does it when
    // only the membranes' window is factorised at each step (the default since; 19 refused steps to 0.6 s),
    // while the same capsule at twice the flow rate folds at 0.317 s that way and passes factorising the whole
    // matrix (`capflow run`, `numerics.whole_matrix`). The fold is tested on the whole matrix's round-off.
    let mut v = scene_json("c2.json");
    set(&mut v, "numerics.whole_matrix", json!(true));
    set(&mut v, "numerics.mesh", json!({"resolution": "paper"}));
    v["capsules"][0]["membrane"]["law"] = json!("hookean");
    v["capsules"][0]["points"]["tangential_relaxation"] = json!(false);
    set(&mut v, "numerics.grad_div", json!(0.0));
    set(&mut v, "numerics.end_time_s", json!(0.6));
    let mut sim = Simulation::new(scene(&v));
    let error = loop {
        match sim.step() {
            Ok(_) if sim.is_finished() => panic!("the slack Hookean membrane ran through"),
            Ok(_) => {}
            Err(e) => break e.to_string(),
        }
    };
    println!("Hookean C2: {error}");
    assert!(error.contains("under compression") && error.contains("bending_modulus_n_m"), "{error}");
    v["capsules"][0]["membrane"]["bending_modulus_n_m"] = json!(1e-11);
    v["capsules"][0]["membrane"]["spontaneous_curvature_per_mm"] = json!(1.0 / 0.3);
    set(&mut v, "numerics.end_time_s", json!(0.7));
    let (_, records) = run(&v);
    let last = records.last().unwrap();
    let x = last.capsules[0].membrane.centroid_m[0];
    println!("with bending 1e-11 N m: centroid at {:.3} mm at {} s, peak {:?}", x * 1e3, last.time_s, peak(&records));
    assert!(x > 2.0e-3, "the capsule with bending rigidity did not pass the throat (centroid {x} m)");
}

#[test]
fn several_capsules_share_the_code_path_and_one_leaves_through_the_outlet() {
    // Two capsules in the straight channel (Stokes, 5 ms steps): A starts near the outlet and leaves through it,
    // B starts upstream and stays. Everything goes through the code path of one capsule (one pressure and one
    // exact area per capsule, one condensed system); the checks: each capsule keeps its own area, A leaves
    // and drops out of the diagnostics while B goes on, and B then moves and loads the flow as it does alone:
    // in a channel the Stokes disturbance of a body decays exponentially with distance (at least like
    // exp(-pi x / H), and A was 2.5 mm = 2.5 H from B, surface to surface: below 4e-4), and once A has left
    // nothing of it remains. Measured 2e-10 (B's travel) and 6e-12 (dp); asserted 1e-6.
    let capsule = |x_mm: f64| {
        json!({
            "shape": { "kind": "circle", "diameter_mm": 0.3 },
            "centre_mm": [x_mm, 0.0],
            "membrane": { "law": "paper", "modulus_n_per_m": 0.01 }
        })
    };
    let mut v = scene_json("straight.json");
    set(&mut v, "numerics.time_step", json!({ "kind": "fixed", "dt_s": 0.005 }));
    set(&mut v, "numerics.end_time_s", json!(0.4));
    v["capsules"] = json!([capsule(3.8), capsule(1.0)]);
    let (sim, records) = run(&v);
    v["capsules"] = json!([capsule(1.0)]);
    let (alone, alone_records) = run(&v);
    let left = sim.capsules()[0].left_at_s().expect("capsule A left through the outlet");
    assert!(sim.capsules()[1].in_channel() && alone.capsules()[0].in_channel());
    for r in &records {
        let numbers: Vec<usize> = r.capsules.iter().map(|d| d.capsule).collect();
        assert_eq!(numbers, if r.time_s < left - 1e-9 { vec![1, 2] } else { vec![2] }, "at t = {}", r.time_s);
        for d in &r.capsules {
            assert!(
                d.area_change_pct.abs() < 1e-3,
                "capsule {} at t = {}: area {}%",
                d.capsule,
                r.time_s,
                d.area_change_pct
            );
        }
    }
    let (last, last_alone) = (records.last().unwrap(), alone_records.last().unwrap());
    let (xb, xa) = (last.capsules[0].membrane.centroid_m[0], last_alone.capsules[0].membrane.centroid_m[0]);
    let (dp, dp_alone) = (last.pressure_drop_pa, last_alone.pressure_drop_pa);
    println!(
        "A left at {left:.3} s; at {:.2} s B at {:.6} mm (alone {:.6} mm, {:.1e} of its travel), dp {dp:.6} Pa (alone {dp_alone:.6} Pa, {:.1e})",
        last.time_s,
        xb * 1e3,
        xa * 1e3,
        (xb - xa).abs() / (xa - 1.0e-3),
        (dp / dp_alone - 1.0).abs()
    );
    assert!((xb - xa).abs() < 1e-6 * (xa - 1.0e-3), "B moved {xb} m with A, {xa} m alone");
    assert!((dp / dp_alone - 1.0).abs() < 1e-6, "dp {dp} Pa with A gone, {dp_alone} Pa for B alone");
}
