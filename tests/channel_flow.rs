//! The paper's channel without a capsule under its two inflow ramps: the pressure drop rises with the inflow,
//! overshoots slightly (the paper's Fig. 6 shows it too: the fluid must be accelerated), and settles to the
//! steady value; the outlet carries the inlet's flow.

mod common;

use capflow_solver::run::{Observer, RunStatus, Simulation, StepRecord};
use serde_json::json;

struct Trace(Vec<StepRecord>);

impl Observer for Trace {
    fn step(&mut self, _: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        self.0.push(r.clone());
        Ok(())
    }
}

fn steady_dp() -> f64 {
    let mut s = common::scene_json("no-capsule.json");
    common::set(&mut s, "inflow.ramp.kind", json!("none"));
    Simulation::new(common::scene(&s)).step().expect("steady").pressure_drop_pa
}

#[test]
fn ramped_flow_settles_to_the_steady_pressure_drop() {
    let steady = steady_dp();
    for ramp in ["parabolic", "tanh"] {
        let mut s = common::scene_json("no-capsule.json");
        common::set(&mut s, "inflow.ramp.kind", json!(ramp));
        let mut sim = Simulation::new(common::scene(&s));
        let mut trace = Trace(Vec::new());
        let out = sim.run(&mut [&mut trace], None);
        assert_eq!(out.status, RunStatus::Completed, "{}", out.reason);
        let rows = &trace.0;
        // Rising with the inflow during the first quarter of the ramp. (Not through the whole ramp: dp is the
        // viscous part, growing with V(t), plus the inertial rho L dV/dt, which falls as the ramp levels off,
        // hence the overshoot before t = 0.2 s.)
        let early: Vec<f64> = rows.iter().filter(|r| r.time_s <= 0.05).map(|r| r.pressure_drop_pa).collect();
        assert!(early.len() > 5);
        assert!(early.windows(2).all(|w| w[1] > w[0]), "{ramp}: dp not increasing early in the ramp: {early:?}");
        // Settled: after 0.8 s of steady inflow the transient (viscous time H^2/(nu pi^2) ~ 0.1 s) is gone.
        let last = rows.last().unwrap();
        let rel = (last.pressure_drop_pa - steady).abs() / steady;
        eprintln!(
            "{ramp}: peak dp {:.6} Pa at {:.4} s, final {:.7} Pa, steady {steady:.7} Pa, {} steps, {} rejected",
            out.peak_pressure_drop_pa, out.peak_time_s, last.pressure_drop_pa, out.steps, out.counters.steps_rejected
        );
        assert!(rel < 1e-4, "{ramp}: final dp differs from the steady one by {rel:e}");
        // The overshoot is the inertia of the accelerating fluid: present, and small.
        assert!(out.peak_pressure_drop_pa > steady && out.peak_pressure_drop_pa < 1.2 * steady);
        assert!(out.peak_time_s < 0.2, "the overshoot comes during the ramp");
        // Mass: the outlet carries what the inlet takes in, to round-off (each element conserves mass, the walls
        // are closed). The inlet takes in q = 2.0845 mm^2/s to the interpolation of the parabola at the inlet's
        // nodes: exact on uniform rows, 6.6e-6 below on the scene's rows graded 4:1 (the element map is quadratic
        // in y there, so the parabola in y is a quartic in the reference coordinate), so 2e-5 bounds it.
        let (inflow, outflow) =
            (sim.problem().inlet_flow_rate(sim.solution()), sim.problem().outlet_flow_rate(sim.solution()));
        assert!((outflow - inflow).abs() < 1e-10 * inflow, "outlet {outflow:e} against inlet {inflow:e} m^2/s");
        assert!((inflow - 2.0845e-6).abs() < 2e-5 * 2.0845e-6, "inlet flow rate {inflow:e} m^2/s");
    }
}
