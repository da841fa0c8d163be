//! Hard cases: a run either holds, with every accepted step converged and physical, or stops and says why.
//!
//! A step whose solution fails the physical checks of `Simulation::step` (a speed that grows a hundredfold in
//! one step, a membrane point that crosses more than an element) is refused and tried again at half the size;
//! a capsule leaves through the outlet only from an accepted step, so a blow-up can never pass for an exit.

mod common;

use capflow_solver::run::{RunStatus, Simulation, StepRecord};
use common::{scene, scene_json, set};
use serde_json::json;

/// Runs the scene to its end, collecting the accepted steps, and returns the outcome with them.
fn run(v: &serde_json::Value) -> (capflow_solver::run::RunOutcome, Vec<StepRecord>) {
    struct Collect(Vec<StepRecord>);
    impl capflow_solver::run::Observer for Collect {
        fn step(&mut self, _: &Simulation, r: &StepRecord) -> std::io::Result<()> {
            self.0.push(r.clone());
            Ok(())
        }
    }
    let mut sim = Simulation::new(scene(v));
    let mut collect = Collect(Vec::new());
    let outcome = sim.run(&mut [&mut collect], None);
    (outcome, collect.0)
}

/// True when every number of every logged step is finite.
fn all_finite(records: &[StepRecord]) -> bool {
    records.iter().all(|r| {
        r.pressure_drop_pa.is_finite()
            && r.capsules.iter().all(|c| c.area_change_pct.is_finite() && c.membrane.centroid_m[0].is_finite())
    })
}

#[test]
fn the_membrane_courant_cap_halves_a_fixed_step_where_the_window_is_kept() {
    // C2 (d = 0.6 mm, E = 0.1 N/m) moves its points more than half a column in 5 ms twice where its front enters
    // the throat and for a run of steps as it springs back past it, 0.46-0.49 s. The condensed system keeps the
    // fluid eliminated for each repeated step size, so a run of capped steps is halved rather than cut to the
    // cap: every step is 5 ms halved, but for a first capped step after a 5 ms one (cut to the cap: a lone
    // short step costs a whole factorisation either way) and the last (the remainder to the end time); a capped
    // step after a capped one is halved, and the halved size repeats, which is what the window needs. Cut to the
    // cap, each capped step was a size of its own and a factorisation of the whole matrix.
    let halving =
        |dt: f64| (0..=capflow_solver::run::step::FIXED_STEP_HALVINGS).any(|k| dt == 5e-3 / f64::from(1u32 << k));
    let mut v = scene_json("c2.json");
    set(&mut v, "numerics.end_time_s", json!(0.5));
    let (outcome, records) = run(&v);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    let capped: Vec<&StepRecord> = records.iter().filter(|r| r.dt_s < 5e-3).collect();
    assert!(capped.len() >= 4, "{} capped steps", capped.len());
    let steps = &records[..records.len() - 1];
    assert!(halving(steps[0].dt_s), "first step {} s", steps[0].dt_s);
    let odd: Vec<(f64, f64)> = steps
        .windows(2)
        .filter(|w| !halving(w[1].dt_s) && w[0].dt_s != 5e-3)
        .map(|w| (w[1].time_s, w[1].dt_s))
        .collect();
    assert!(odd.is_empty(), "steps neither 5 ms halved nor the first cut to the cap: {odd:?}");
    // A capped step after a capped one is a halving, and a halved size repeats.
    let again: Vec<(f64, f64)> =
        steps.windows(2).filter(|w| w[0].dt_s < 5e-3 && w[1].dt_s < 5e-3).map(|w| (w[0].dt_s, w[1].dt_s)).collect();
    assert!(again.iter().all(|&(_, dt)| halving(dt)), "{again:?}");
    let repeated = again.iter().filter(|(a, b)| a == b).count();
    assert!(repeated >= 4, "{again:?}");
    // With the whole matrix factorised at every step a repeated size buys nothing, and the cap cuts the steps.
    set(&mut v, "numerics.whole_matrix", json!(true));
    let (outcome, records) = run(&v);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    let cut = records.windows(2).filter(|w| w[0].dt_s < 5e-3 && w[1].dt_s < 5e-3 && !halving(w[1].dt_s)).count();
    assert!(cut > 0, "no run of steps cut to the cap");
}

#[test]
fn ten_times_c4s_flow_is_stepped_within_the_membrane_courant_cap() {
    // At ten times C4's flow rate (Re about 20) the linearised step at 5 ms once went unstable and the run
    // still ended `completed`, its peak 906 Pa from a blow-up and its capsule "through the outlet" at 0.085 s
    // from x = 0.45 mm. Then the steps that moved points more than an element were refused and halved (56 of
    // them). Now the plan caps each step where the points would move more than half a column, from their speed
    // where the step starts, and none is refused.
    let mut v = scene_json("c4.json");
    set(&mut v, "inflow.flow_rate_mm2_per_s", json!(20.845));
    set(&mut v, "numerics.end_time_s", json!(0.25));
    // C4's scheme is "auto": at this flow rate dt U^2 / nu = 26 is beyond the semi-implicit scheme's limit, and
    // the plan takes the linearly implicit one.
    let plan = capflow_solver::plan::Plan::from_scene(&scene(&v));
    assert_eq!(plan.nonlinear.scheme, capflow_solver::scene::NonlinearScheme::LinearlyImplicit);
    assert_eq!(plan.membrane_courant, Some(capflow_solver::plan::scales::MEMBRANE_COURANT));
    let (outcome, records) = run(&v);
    println!(
        "{:?}: {}; peak {} Pa at {} s; {} steps, {} refused; the capsule left at {:?} s",
        outcome.status,
        outcome.reason,
        outcome.peak_pressure_drop_pa,
        outcome.peak_time_s,
        records.len(),
        outcome.counters.steps_rejected,
        outcome.capsules[0].left_through_outlet_s
    );
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    assert!(all_finite(&records));
    assert_eq!(outcome.counters.steps_rejected, 0, "{:?}", outcome.refused_steps);
    // The cap is what shortened the steps: shorter than 5 ms while the capsule moves fast, 5 ms again once it
    // has left.
    let with_capsule: Vec<&StepRecord> = records.iter().filter(|r| !r.capsules.is_empty()).collect();
    let shortest = with_capsule.iter().map(|r| r.dt_s).fold(f64::INFINITY, f64::min);
    assert!(shortest < 2.5e-3, "shortest step {shortest} s");
    // (The step the capsule leaves in was capped still, the last one is the remainder to 0.25 s.)
    let gone: Vec<&StepRecord> = records.iter().filter(|r| r.capsules.is_empty()).skip(1).collect();
    assert!(gone.len() > 2 && gone[..gone.len() - 1].iter().all(|r| (r.dt_s - 5e-3).abs() < 1e-12));
    // The capsule's extra pressure grows at most in proportion to the flow rate (the viscous stresses that
    // squeeze it do; a capsule that deforms more relative to its stiffness costs less), so the peak is below
    // ten times C4's (21.8 Pa at its flow rate, docs/capsule.md) and above the no-capsule drop.
    let peak = outcome.peak_pressure_drop_pa;
    assert!(peak > outcome.reference_pressure_drop_pa.unwrap() && peak < 10.0 * 21.8, "peak {peak} Pa");
    // It leaves through the outlet when it can have got there: 3.7 mm from its front to the outlet's column
    // at most twice the mean speed (21 mm/s at full flow) takes at least 0.09 s.
    let left = outcome.capsules[0].left_through_outlet_s.expect("the capsule leaves through the outlet");
    assert!(left > 0.09 && left < 0.25, "left at {left} s");
    // Every accepted step moved the centroid by at most about half a column (0.0865 mm): the cap's half, at the
    // speed where the step starts, and 20% for the acceleration over a step of the inflow's ramp.
    let mut x = with_capsule[0].capsules[0].membrane.centroid_m[0];
    for r in &with_capsule {
        let moved = r.capsules[0].membrane.centroid_m[0] - x;
        assert!(moved.abs() < 0.6 * 0.0865e-3, "the centroid moved {moved} m at t = {} s", r.time_s);
        x = r.capsules[0].membrane.centroid_m[0];
    }
}

#[test]
fn the_explicit_coupling_at_a_large_step_fails_and_names_its_step_limit() {
    // The paper's explicit coupling is stable below a step of order mu h / E (1.6e-6 s for C4, h its wall rows'
    // 15.9 um in the throat); at 5 ms, even halved six times, it is not. The run must fail, name the limit and the setting,
    // log no non-finite value, and not take the capsule out through the outlet.
    let mut v = scene_json("c4.json");
    set(&mut v, "numerics.coupling", json!("explicit"));
    set(&mut v, "numerics.end_time_s", json!(0.3));
    let (outcome, records) = run(&v);
    println!("{:?}: {}", outcome.status, outcome.reason);
    assert_eq!(outcome.status, RunStatus::Failed);
    assert!(outcome.reason.contains("mu h / E") && outcome.reason.contains("1.6e-6 s"), "{}", outcome.reason);
    assert!(outcome.reason.contains("numerics.coupling"), "{}", outcome.reason);
    assert!(outcome.capsules[0].left_through_outlet_s.is_none());
    assert!(all_finite(&records));
    // Only accepted steps are logged: each is a 5 ms step or one of its halves, none past the failure.
    assert!(records.iter().all(|r| r.time_s <= outcome.time_s + 1e-12));
    // Every refused try is in the summary, with where it started, its size (at most the 5 ms step: the membrane
    // Courant cap shortens the steps once the blow-up moves the points fast) and its cause, the last one the
    // failure's own, with half its size below the sixth halving of 5 ms.
    let refused = &outcome.refused_steps;
    assert_eq!(refused.len() as u64, outcome.counters.steps_rejected, "{refused:?}");
    for r in refused {
        assert!(r.dt_s <= 5e-3 * (1.0 + 1e-12), "{r:?}");
        assert!(r.time_s <= outcome.time_s + 1e-12 && r.cause.contains("mu h / E"), "{r:?}");
    }
    let last = refused.last().expect("refused tries");
    assert!(0.5 * last.dt_s < 5e-3 / 64.0 && outcome.reason.contains(&last.cause), "{last:?}");
}

#[test]
fn a_stop_interrupts_the_set_up_solve_without_waiting_for_it() {
    // C4 on the paper mesh x2: the steady no-capsule reference (Newton, four LU factorisations of 30k
    // unknowns) takes about a second before the first step; a stop asked 50 ms into it ends the run there.
    let mut v = scene_json("c4.json");
    set(&mut v, "numerics.mesh", json!({"resolution": "paper", "refinement": 2}));
    let mut sim = Simulation::new(scene(&v));
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    sim.cancel_with(flag.clone());
    let setter = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(50));
        flag.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    let outcome = sim.run(&mut [], None);
    setter.join().unwrap();
    println!("{:?}: {} ({} steps, {:?})", outcome.status, outcome.reason, outcome.steps, outcome.counters);
    assert_eq!(outcome.status, RunStatus::Stopped, "{}", outcome.reason);
    assert!(outcome.reason.contains("stopped on request"), "{}", outcome.reason);
    assert_eq!(outcome.steps, 0, "the stop waited for a step");
}

/// C4 with the membrane modulus `e` (N/m) to `end_s`, the numerics the plan chooses.
fn stiff_c4(e: f64, end_s: f64) -> (capflow_solver::run::RunOutcome, Vec<StepRecord>) {
    let mut v = scene_json("c4.json");
    v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(e);
    set(&mut v, "numerics.end_time_s", json!(end_s));
    run(&v)
}

/// The checks of a stiff capsule's passage: every step finite and converged, the area held, and the peak dp
/// that of a membrane squeezed through the throat: the flow rate is imposed, so dp rises to what the tension
/// needs, the capillary entry pressure `2 E (1/w - 1/H)` (w = 0.43 mm, H = 1 mm) of a membrane under the
/// tension `E` (the paper's law at rest). It is an estimate for a drop whose ends fill the gap and the channel,
/// and the capsule's tension grows as it stretches, so the bounds are a factor of two either way (measured on the
/// scene's rows graded 4:1: 0.68 and 0.67 of it for E = 1 and 10 N/m, 1792 Pa and 17.89 kPa; 0.78-0.81 on the
/// paper's uniform mesh).
fn assert_squeezed_through(e: f64, outcome: &capflow_solver::run::RunOutcome, records: &[StepRecord]) {
    println!(
        "E = {e}: {:?}: {}; peak {} Pa at {} s, {} steps, {} rejected",
        outcome.status,
        outcome.reason,
        outcome.peak_pressure_drop_pa,
        outcome.peak_time_s,
        records.len(),
        outcome.counters.steps_rejected
    );
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    assert!(all_finite(records));
    assert!(records.iter().all(|r| r.newton_iterations <= 20));
    let entry_pa = 2.0 * e * (1.0 / 0.43e-3 - 1.0 / 1e-3);
    let peak = outcome.peak_pressure_drop_pa;
    assert!(peak > 0.5 * entry_pa && peak < 2.0 * entry_pa, "peak {peak} Pa against {entry_pa} Pa");
    // Past the throat (its exit at x = 2 mm) the capsule moves with the flow again (the last step that has it).
    let last = records.iter().rev().find_map(|r| r.capsules.first()).expect("a step with the capsule");
    assert!(last.membrane.centroid_m[0] > 2.05e-3, "centroid at {} mm", last.membrane.centroid_m[0] * 1e3);
    // Each step ends at the initial area exactly; what is left is the refinement's, which inserts points on the
    // cubic through their neighbours (measured up to 0.0025% where points are inserted fast).
    let area = records.iter().flat_map(|r| r.capsules.first()).map(|c| c.area_change_pct.abs()).fold(0.0, f64::max);
    println!("largest area change {area}%");
    assert!(area < 1e-2, "the area is held: {area}%");
    // No leak through the membrane: the grad-div stabilisation in the elements it crosses (measured 2% of q
    // at most, against 40% when it is off, below).
    let leak = outcome.capsules[0].max_through_flow_mm2_per_s;
    assert!(leak < 0.05 * 2.0845, "through-flow {leak} mm^2/s");
}

#[test]
fn a_capsule_a_hundred_times_stiffer_than_c4_is_squeezed_through_the_throat_and_leaves() {
    // E = 1 N/m: nearly rigid for this flow, it must be squeezed through a throat 0.61 of its diameter, and then
    // carried to the outlet (its rear reaches x = 4.5 mm at about 1.7 s).
    let (outcome, records) = stiff_c4(1.0, 2.0);
    assert_squeezed_through(1.0, &outcome, &records);
    let left = outcome.capsules[0].left_through_outlet_s.expect("it leaves through the outlet");
    assert!(left > 1.0 && left < 2.0, "left at {left} s");
    // With the capsule gone the flow is the channel's own again.
    let last = records.last().expect("steps");
    let reference = outcome.reference_pressure_drop_pa.expect("a reference solve");
    assert!((last.pressure_drop_pa - reference).abs() < 0.01 * reference, "{} Pa", last.pressure_drop_pa);
    // Past the throat's exit dp relaxes towards the channel's own without alternating from step to step. With
    // the capsule's pressure acting on the step's starting polygon it did: 60, -9.5, 8.9, -3.4, 6.6 Pa, 9 of the
    // first 40 steps past x = 1.95 mm below zero and a step's dp up to 20 times off the mean of its neighbours';
    // on the step's midpoint polygon (`coupling::step::pressure_on_the_midpoint_polygon`) none below zero and
    // at most 0.24 times off, a smooth decay with noise.
    let past: Vec<f64> = records
        .iter()
        .filter(|r| r.capsules.first().is_some_and(|c| c.membrane.centroid_m[0] > 1.95e-3))
        .take(40)
        .map(|r| r.pressure_drop_pa)
        .collect();
    assert_eq!(past.len(), 40);
    println!("dp past the throat: {past:?}");
    assert!(past.iter().all(|dp| *dp > 0.0), "{past:?}");
    for w in past.windows(3) {
        assert!((w[1] - 0.5 * (w[0] + w[2])).abs() < 0.5 * w[1], "dp alternates past the throat: {w:?}");
    }
    // It passed on the axis, as the symmetric channel and capsule have it.
    let off_axis =
        records.iter().flat_map(|r| r.capsules.first()).map(|c| c.membrane.centroid_m[1].abs()).fold(0.0, f64::max);
    assert!(off_axis < 1e-6, "the centroid left the axis by {off_axis} m");
}

#[test]
fn a_capsule_a_thousand_times_stiffer_than_c4_is_squeezed_through_the_throat() {
    // E = 10 N/m: the plan takes the linearly implicit scheme for its spring-back past the throat
    // (`IMPLICIT_CONVECTION_STIFFNESS`).
    let (outcome, records) = stiff_c4(10.0, 0.7);
    assert_squeezed_through(10.0, &outcome, &records);
}

/// The fixed step's recovery after refused tries: a shortened step is kept for `FIXED_STEP_RECOVERY` accepted
/// steps in a row before it doubles back, so a difficulty that lasts is not met again at every other step, and
/// it does come back to the scene's `dt_s` (s) before `end_s`.
fn assert_recovers(records: &[StepRecord], dt_s: f64) {
    let recovery = capflow_solver::run::step::FIXED_STEP_RECOVERY as usize;
    let refused: Vec<usize> = (0..records.len()).filter(|&i| records[i].rejected > 0).collect();
    assert!(!refused.is_empty(), "no refused step left to check the recovery on");
    for &i in &refused {
        let h = records[i].dt_s;
        let after: Vec<f64> = records[i + 1..].iter().take(recovery).map(|r| r.dt_s).collect();
        assert!(after.iter().all(|&d| d <= h * (1.0 + 1e-9)), "after {h} s at {} s: {after:?}", records[i].time_s);
        let back = records[i + 1..].iter().position(|r| (r.dt_s - dt_s).abs() < 1e-12 * dt_s);
        assert!(back.is_some(), "never back to {dt_s} s after {} s", records[i].time_s);
    }
}

/// An ellipse of 0.8 x 0.4 mm with modulus `e` (N/m, the paper's law) in the middle of the straight channel
/// in still water, with C4's numerics (5 ms, the scheme "auto"), to `end_s`.
fn ellipse_in_still_water(e: f64, end_s: f64) -> serde_json::Value {
    let mut v = scene_json("c4.json");
    set(&mut v, "channel.constriction_ratio", json!(1.0));
    set(&mut v, "inflow.flow_rate_mm2_per_s", json!(0.0));
    set(&mut v, "inflow.ramp", json!({"kind": "none", "time_s": 0.2}));
    set(&mut v, "numerics.end_time_s", json!(end_s));
    v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(e);
    v["capsules"][0]["shape"] = json!({"kind": "ellipse", "major_axis_mm": 0.8, "minor_axis_mm": 0.4});
    v["capsules"][0]["centre_mm"] = json!([2.25, 0.0]);
    v
}

#[test]
fn a_stiff_ellipse_relaxes_in_still_water_with_the_scheme_the_plan_chooses() {
    // E = 0.1 N/m: it relaxes in mu R / E = 3 us by the viscous estimate, but its Ohnesorge number is 0.006, so
    // it rings at about 0.2 m/s; dt U^2 / nu = 180 at 5 ms, and the plan takes Newton's method (the
    // semi-implicit scheme folded it at the first step, the linearly implicit one pushed it through the inlet).
    let v = ellipse_in_still_water(0.1, 0.1);
    let plan = capflow_solver::plan::Plan::from_scene(&scene(&v));
    assert_eq!(plan.nonlinear.scheme, capflow_solver::scene::NonlinearScheme::Newton);
    let (outcome, records) = run(&v);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    assert!(all_finite(&records));
    // From rest the membrane Courant cap has no speed to predict from: the first 5 ms step moves points more
    // than a column and is halved (four times, measured), and the shortened step must come back.
    assert_recovers(&records, 5e-3);
    let last = &records.last().unwrap().capsules[0];
    // From D = 0.33 to a circle: the ringing has died out well within 0.1 s (viscous decay time rho R^2 / mu
    // = 0.08 s for the slowest mode, and the step's own damping is far stronger at 5 ms).
    assert!(last.membrane.taylor_deformation < 1e-2, "D = {}", last.membrane.taylor_deformation);
    let area = records.iter().map(|r| r.capsules[0].area_change_pct.abs()).fold(0.0, f64::max);
    println!(
        "largest area change {area}%, {} points at the end, {} steps refused",
        last.membrane.points, outcome.counters.steps_rejected
    );
    // Each step ends at the initial area exactly; what is left is the refinement's, which inserts points on
    // the cubic through their neighbours while the ringing membrane is far from a circle (measured 0.0024%).
    assert!(area < 1e-2, "the area is held: {area}%");
    // A circle of the ellipse's area under uniform tension E lambda: lambda = its perimeter over the ellipse's.
    let (a, b) = (0.4e-3f64, 0.2e-3f64);
    let ellipse = std::f64::consts::PI * (3.0 * (a + b) - ((3.0 * a + b) * (a + 3.0 * b)).sqrt());
    let tension = 0.1 * 2.0 * std::f64::consts::PI * (a * b).sqrt() / ellipse;
    // To 5%: within each element the tension is uniform at once (crate::membrane::relax); the steps from element
    // to element are left to the flow, which evens them out slowly (measured 2.4% above at 0.1 s).
    for t in [last.membrane.max_tension_n_per_m, last.membrane.min_tension_n_per_m] {
        assert!((t / tension - 1.0).abs() < 0.05, "tension {t} N/m against {tension} N/m");
    }
}

#[test]
fn a_relaxed_ellipse_stays_where_it_is_with_a_uniform_tension() {
    // E = 0.01 N/m. Before the stretch was projected element by element (crate::membrane::relax) its
    // tension came to rest ranging over 0.0052-0.0124 N/m point to point, and the currents of that pattern
    // pushed it along the channel, its speed growing thirtyfold per 0.1 s to 0.14 mm/s at 0.6 s (0.01 mm
    // travelled). At rest in still water its centroid must not move and its tension must be uniform.
    let v = ellipse_in_still_water(0.01, 0.6);
    let (outcome, records) = run(&v);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    assert!(all_finite(&records));
    let last = &records.last().unwrap().capsules[0];
    assert!(last.membrane.taylor_deformation < 1e-3, "D = {}", last.membrane.taylor_deformation);
    let drift_mm =
        records.iter().map(|r| (r.capsules[0].membrane.centroid_m[0] - 2.25e-3).abs()).fold(0.0, f64::max) * 1e3;
    assert!(drift_mm < 1e-4, "the centroid moved by {drift_mm} mm");
    // Uniform to 5%: the projection takes out what varies inside an element; what is left is a step of a few
    // percent from element to element, which the flow feels and relaxes, slowly (measured 2.3% at 1 s).
    let (hi, lo) = (last.membrane.max_tension_n_per_m, last.membrane.min_tension_n_per_m);
    assert!(hi / lo < 1.05, "tension from {lo} to {hi} N/m");
}

#[test]
fn a_porous_membrane_and_a_stopped_capsule_are_reported() {
    // E = 1 N/m with segments of half an element (points.max_segment_fraction = 0.5, four times the default) and
    // without the grad-div stabilisation (numerics.grad_div = 0):
    // the capsule stops at the throat's entrance at about 0.35 s, and the flow goes through it, between its
    // points, instead of pushing it: dp stays near 68 Pa where the membrane's entry pressure is 2.65 kPa.
    // Every step is accepted, so the run completes; what it must say is that the membrane leaked and that the
    // capsule is held. Measured 1.14 mm^2/s through the membrane, 54% of the flow rate q = 2.0845 mm^2/s, on the
    // paper's uniform mesh, which this case keeps; on the scene's rows graded 4:1 the same membrane lets 19% of q
    // through (0.39 mm^2/s).
    let mut v = scene_json("c4.json");
    set(&mut v, "numerics.mesh", json!({"resolution": "paper"}));
    v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(1.0);
    v["capsules"][0]["points"]["max_segment_fraction"] = json!(0.5);
    v["capsules"][0]["points"]["min_segment_fraction"] = json!(0.1);
    set(&mut v, "numerics.grad_div", json!(0.0));
    set(&mut v, "numerics.end_time_s", json!(0.5));
    let (outcome, records) = run(&v);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    assert!(all_finite(&records));
    let q_mm2_per_s = 2.0845;
    let leak = outcome.capsules[0].max_through_flow_mm2_per_s;
    assert!(leak > 0.2 * q_mm2_per_s, "through-flow {leak} mm^2/s");
    let warnings = outcome.warnings.join("\n");
    assert!(
        warnings.contains("went through the membrane of capsule 1") && warnings.contains("max_segment_fraction"),
        "{warnings}"
    );
    assert!(warnings.contains("capsule 1 is at rest at x = 1.11"), "{warnings}");
    // C4 itself, to past its peak: a tight membrane (below 1% of q; measured 0.47%) and nothing to warn of.
    let mut c4 = scene_json("c4.json");
    set(&mut c4, "numerics.end_time_s", json!(0.45));
    let (outcome, _) = run(&c4);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    let leak = outcome.capsules[0].max_through_flow_mm2_per_s;
    assert!(leak < 0.01 * q_mm2_per_s, "C4's through-flow {leak} mm^2/s");
    assert!(outcome.warnings.is_empty(), "{:?}", outcome.warnings);
}

#[test]
fn the_adaptive_step_follows_the_capsule_not_the_currents_at_its_membrane() {
    // C4 through the throat with the adaptive step (tolerance 1e-3, up to 10 ms). When the error estimate
    // included the velocity at the membrane, which is kinked in time as points cross element edges, the steps
    // in the throat fell to 20-400 us (2583 steps to 0.6 s). Without the membranes' elements and their
    // neighbours it takes 1.3-5.7 ms there.
    let adaptive = |v: &mut serde_json::Value| {
        set(v, "numerics.time_step", json!({ "kind": "adaptive", "tolerance": 1e-3, "max_dt_s": 0.01 }));
        set(v, "numerics.end_time_s", json!(0.45));
    };
    // On the paper's uniform mesh, where the 5 ms step's error is large. On the scene's rows graded towards the
    // walls it is small already (5 ms 2.4% above 1.25 ms: 18.94 against 18.51 Pa) and this tolerance's adaptive
    // step no closer (18.98 Pa): the wall rows, not the step, were most of the paper mesh's step error
    // (`docs/capsule.md`, "Mesh and step errors do not add").
    let paper_mesh = |v: &mut serde_json::Value| set(v, "numerics.mesh", json!({"resolution": "paper"}));
    let mut v = scene_json("c4.json");
    paper_mesh(&mut v);
    adaptive(&mut v);
    let (outcome, records) = run(&v);
    assert_eq!(outcome.status, RunStatus::Completed, "{}", outcome.reason);
    assert!(all_finite(&records));
    // The reference: a fixed step of 1.25 ms (19.57 Pa); and the scene's own fixed 5 ms.
    let fixed = |dt_s: f64| {
        let mut v = scene_json("c4.json");
        paper_mesh(&mut v);
        set(&mut v, "numerics.time_step.dt_s", json!(dt_s));
        set(&mut v, "numerics.end_time_s", json!(0.45));
        run(&v).0
    };
    let (reference, coarse) = (fixed(1.25e-3), fixed(5e-3));
    let (p, p_ref) = (outcome.peak_pressure_drop_pa, reference.peak_pressure_drop_pa);
    let in_throat: Vec<f64> = records.iter().filter(|r| r.time_s > 0.33 && r.time_s < 0.45).map(|r| r.dt_s).collect();
    let mean_dt = in_throat.iter().sum::<f64>() / in_throat.len() as f64;
    println!(
        "adaptive: {} steps, peak {p:.3} Pa at {:.4} s, mean step in the throat {mean_dt:.2e} s; fixed 1.25 ms: \
         {} steps, peak {p_ref:.3} Pa; fixed 5 ms: peak {:.3} Pa",
        records.len(),
        outcome.peak_time_s,
        reference.counters.steps_accepted,
        coarse.peak_pressure_drop_pa
    );
    // Tolerance 1e-3 on the local error leaves the peak 2.1% above the 1.25 ms one (measured 19.98 against
    // 19.57 Pa) in half the 5 ms step's number of steps (99), where the fixed 5 ms step is 7.3% above it
    // (21.01 Pa): the adaptive step must be at most half as far off.
    let error = |q: f64| (q / p_ref - 1.0).abs();
    assert!(
        error(p) < 0.5 * error(coarse.peak_pressure_drop_pa),
        "adaptive peak {p} Pa, fixed 5 ms {} Pa, against {p_ref} Pa at 1.25 ms",
        coarse.peak_pressure_drop_pa
    );
    assert!((outcome.peak_time_s - reference.peak_time_s).abs() < 0.01);
    // Measured 2.7 ms on average; a step chasing the membrane's currents is ten times shorter.
    assert!(mean_dt > 5e-4, "mean step in the throat {mean_dt} s");
    assert!(records.len() < 250, "{} steps to 0.45 s", records.len());
}
