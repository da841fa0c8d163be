//! The capsule coupled to the flow: Laplace's law, relaxation, symmetry, the paper's findings, area loss and
//! stiff membranes (issue 3's tests 1-6).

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
    let mut errors = Vec::new();
    let mut speeds = Vec::new();
    for refinement in [1, 2] {
        let (sim, records) = run(&still(json!({ "kind": "circle", "diameter_mm": 0.6 }), e, refinement, 1e-3, 0.005));
        let d = &records.last().unwrap().capsules[0];
        let jump = d.pressure_inside_pa - d.pressure_outside_pa;
        let speed = sim.problem().max_speed(sim.solution());
        println!(
            "refinement {refinement}: jump {jump:.4} Pa (E/R = {exact:.4}), error {:.3}%, p_c {:.4} Pa, largest spurious speed {:.3e} mm/s ({:.2e} E/mu), area change {:.2e}%",
            100.0 * (jump / exact - 1.0),
            sim.capsule_pressures()[0],
            speed * 1e3,
            speed * 1e-3 / e,
            d.area_change_pct
        );
        errors.push((jump / exact - 1.0).abs());
        speeds.push(speed);
    }
    assert!(errors[0] < 0.02, "Laplace jump off by {:.2}% on the paper mesh", 100.0 * errors[0]);
    // The spurious currents are the discrete imbalance of point loads against the pressure; they halve with
    // the element size (the points follow the elements).
    assert!(speeds[0] < 2e-4, "spurious speed {:.3e} m/s on the paper mesh", speeds[0]);
    assert!(speeds[1] < 0.75 * speeds[0], "spurious speed does not fall under refinement: {speeds:?}");
    assert!(errors[1] < 0.01, "Laplace jump off by {:.2}% on the refined mesh", 100.0 * errors[1]);
}

#[test]
fn an_ellipse_relaxes_to_the_circle_of_its_area() {
    let shape = json!({ "kind": "ellipse", "major_axis_mm": 0.8, "minor_axis_mm": 0.45, "angle_deg": 20.0 });
    let v = still(shape, 0.01, 1, 2e-4, 0.004);
    let mut sim = Simulation::new(scene(&v));
    let a0 = sim.capsules()[0].membrane.enclosed_area();
    let mut energy = sim.capsules()[0].membrane.elastic_energy();
    let d0 = sim.capsule_diagnostics()[0].membrane.taylor_deformation;
    let mut worst_area: f64 = 0.0;
    while !sim.is_finished() {
        let rec = sim.step().unwrap();
        let e = sim.capsules()[0].membrane.elastic_energy();
        println!(
            "t {:.5} energy {e:.6e} points {} area {:.3e}%",
            rec.time_s, rec.capsules[0].membrane.points, rec.capsules[0].area_change_pct
        );
        assert!(e <= energy * (1.0 + 1e-12), "elastic energy rose from {energy:e} to {e:e} at t = {}", rec.time_s);
        energy = e;
        worst_area = worst_area.max(rec.capsules[0].area_change_pct.abs());
    }
    let d = &sim.capsule_diagnostics()[0];
    println!(
        "Taylor deformation {d0:.4} -> {:.2e}, largest |area change| {worst_area:.2e}% (no correction), energy {energy:.4e} J/m",
        d.membrane.taylor_deformation
    );
    assert!(d0 > 0.25);
    assert!(d.membrane.taylor_deformation < 1e-2, "still deformed: {}", d.membrane.taylor_deformation);
    // Measured 2e-4 %; the bound leaves a factor of 50.
    assert!(worst_area < 1e-2, "area changed by {worst_area}%");
    // The circle of the same area: the equivalent radius from the area, the perimeter of that circle.
    let r = (a0 / std::f64::consts::PI).sqrt();
    let p = sim.capsules()[0].membrane.perimeter();
    assert!(
        (p / (2.0 * std::f64::consts::PI * r) - 1.0).abs() < 1e-3,
        "perimeter {p} vs circle {}",
        2.0 * std::f64::consts::PI * r
    );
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
