//! The running figures of a run, updated once per accepted step: how many steps, the peak pressure drop, the
//! extra pressure over the no-capsule reference, each capsule's extremes. The run's outcome, the log and the
//! server read them here; nobody tracks them again. They are kept in a run's checkpoint, so that a resumed run's
//! summary goes on counting where the checkpoint was written.

use crate::coupling::CapsuleDiagnostics;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What a run has done so far.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunStatistics {
    /// Accepted steps (the steady solve counts as one).
    pub steps: u64,
    /// When this process started the run, or resumed it (wall clock); not kept in a checkpoint.
    #[serde(skip, default = "Instant::now")]
    pub started: Instant,
    /// Wall time (s) spent on the run before [`RunStatistics::started`], by the processes that ran it up to the
    /// checkpoint it was resumed from; 0 for a run started from t = 0.
    #[serde(default)]
    pub earlier_wall_time_s: f64,
    /// The largest pressure drop of the accepted steps (Pa) and its time (s).
    pub peak: Option<(f64, f64)>,
    /// The pressure drop of the last accepted step (Pa).
    pub last_pressure_drop_pa: f64,
    /// The largest `dp - reference` after the inflow ramp (Pa) and its time (s).
    pub extra: Option<(f64, f64)>,
    /// For each of the scene's capsules: its largest `|area change|` (percent) and Taylor deformation.
    pub capsule_extremes: Vec<(f64, f64)>,
    /// For each of the scene's capsules: its largest flow through the membrane (m^2/s).
    #[serde(default)]
    pub through_flow_m2_per_s: Vec<f64>,
    /// For each of the scene's capsules: `(t (s), centroid x (m))` of the accepted steps over the last
    /// [`TRAIL_WINDOW_S`] (and the one step before it), for [`RunStatistics::trail_speed_m_per_s`].
    #[serde(default)]
    pub centroid_trails: Vec<Vec<(f64, f64)>>,
    /// The latest [`REFUSALS_KEPT`] refused tries at a step, oldest first.
    #[serde(default)]
    pub refusals: Vec<Refusal>,
}

/// How many refused tries a run's summary lists: the latest, as a run that fails does so after its last ones.
pub const REFUSALS_KEPT: usize = 100;

/// A try at a step that was refused, and tried again smaller: `summary.json`'s `refused_steps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Refusal {
    /// Where the step started (s).
    pub time_s: f64,
    /// The size tried (s).
    pub dt_s: f64,
    /// Why it was refused: the solve that did not converge, the physical check that failed, or the local error.
    pub cause: String,
}

/// The time over which a capsule's drift along the channel is measured at the end of a run (s): long enough
/// that a membrane's wobble (E = 10 N/m held at the throat's exit: centroid speeds of 0.14 mm/s, mostly across
/// the channel, while it moved 1.6 um along it in 0.1 s) averages out, short against a passage (about 1 s).
pub const TRAIL_WINDOW_S: f64 = 0.1;

impl RunStatistics {
    /// Nothing done yet, for a scene with `capsules` capsules.
    pub fn new(capsules: usize) -> Self {
        RunStatistics {
            steps: 0,
            started: Instant::now(),
            earlier_wall_time_s: 0.0,
            peak: None,
            last_pressure_drop_pa: 0.0,
            extra: None,
            capsule_extremes: vec![(0.0, 0.0); capsules],
            through_flow_m2_per_s: vec![0.0; capsules],
            centroid_trails: vec![Vec::new(); capsules],
            refusals: Vec::new(),
        }
    }

    /// Notes a refused try at the step from `time_s` of size `dt_s`, and why.
    pub fn refused(&mut self, time_s: f64, dt_s: f64, cause: &str) {
        if self.refusals.len() == REFUSALS_KEPT {
            self.refusals.remove(0);
        }
        self.refusals.push(Refusal { time_s, dt_s, cause: cause.to_string() });
    }

    /// Capsule `capsule`'s (from 0) mean speed along the channel over the last [`TRAIL_WINDOW_S`] of the
    /// accepted steps (m/s): its centroid's displacement over the time between; `None` while the steps it has
    /// been in the channel for span less than the window.
    pub fn trail_speed_m_per_s(&self, capsule: usize) -> Option<f64> {
        let trail = self.centroid_trails.get(capsule)?;
        let (&(t0, x0), &(t1, x1)) = (trail.first()?, trail.last()?);
        (t1 - t0 >= TRAIL_WINDOW_S * (1.0 - 1e-9)).then(|| (x1 - x0) / (t1 - t0))
    }

    /// Counts an accepted step ending at `t_s` with pressure drop `dp_pa`: the peak; the extra pressure over
    /// `reference_pa` once `t_s` is past `ramp_end_s`; the capsules' extremes from their diagnostics.
    pub fn record(
        &mut self,
        t_s: f64,
        dp_pa: f64,
        reference_pa: Option<f64>,
        ramp_end_s: f64,
        capsules: &[CapsuleDiagnostics],
    ) {
        self.steps += 1;
        if self.peak.is_none_or(|(peak, _)| dp_pa > peak) {
            self.peak = Some((dp_pa, t_s));
        }
        self.last_pressure_drop_pa = dp_pa;
        if let Some(reference) = reference_pa {
            if t_s >= ramp_end_s && self.extra.is_none_or(|(e, _)| dp_pa - reference > e) {
                self.extra = Some((dp_pa - reference, t_s));
            }
        }
        for d in capsules {
            let ext = &mut self.capsule_extremes[d.capsule - 1];
            ext.0 = ext.0.max(d.area_change_pct.abs());
            ext.1 = ext.1.max(d.membrane.taylor_deformation);
            if let Some(q) = self.through_flow_m2_per_s.get_mut(d.capsule - 1) {
                *q = q.max(d.through_flow_m2_per_s);
            }
            if self.centroid_trails.len() < d.capsule {
                self.centroid_trails.resize(d.capsule, Vec::new());
            }
            let trail = &mut self.centroid_trails[d.capsule - 1];
            trail.push((t_s, d.membrane.centroid_m[0]));
            // Keep the last step at or before the window's start, so that the trail spans the whole window.
            let start = t_s - TRAIL_WINDOW_S;
            let keep_from = trail.iter().rposition(|&(t, _)| t <= start + 1e-12).unwrap_or(0);
            trail.drain(..keep_from);
        }
    }

    /// Wall-clock time the run has taken so far (s): since it started, plus what it took before the checkpoint it
    /// was resumed from.
    pub fn wall_time_s(&self) -> f64 {
        self.earlier_wall_time_s + self.started.elapsed().as_secs_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::MembraneDiagnostics;

    fn at(x_m: f64) -> CapsuleDiagnostics {
        CapsuleDiagnostics {
            capsule: 1,
            membrane: MembraneDiagnostics {
                area_m2: 1e-7,
                perimeter_m: 1e-3,
                centroid_m: [x_m, 0.0],
                taylor_deformation: 0.0,
                major_axis_m: 0.0,
                minor_axis_m: 0.0,
                inclination_rad: 0.0,
                max_tension_n_per_m: 0.0,
                min_tension_n_per_m: 0.0,
                points: 24,
            },
            area_change_pct: 0.0,
            centroid_velocity_m_per_s: [0.0; 2],
            pressure_inside_pa: 0.0,
            pressure_outside_pa: 0.0,
            wall_contacts: 0,
            restored_area_pct: 0.0,
            through_flow_m2_per_s: 0.0,
        }
    }

    #[test]
    fn the_trail_speed_is_the_drift_over_the_last_window_and_needs_a_whole_window() {
        let mut stats = RunStatistics::new(1);
        // Steps of 5 ms, the centroid moving at 2 mm/s, then held still from t = 0.5 s.
        let x = |t: f64| 1e-3 + 2e-3 * t.min(0.5);
        let mut t = 0.0;
        for k in 1..=200 {
            t = 0.005 * k as f64;
            stats.record(t, 0.0, None, 0.0, &[at(x(t))]);
            if k == 10 {
                assert_eq!(stats.trail_speed_m_per_s(0), None, "at {t} s, half a window");
            }
            if k == 60 {
                // The window from 0.2 to 0.3 s: 2 mm/s, to round-off (the motion is linear).
                assert!((stats.trail_speed_m_per_s(0).unwrap() - 2e-3).abs() < 1e-12);
            }
        }
        assert_eq!(t, 1.0);
        assert_eq!(stats.trail_speed_m_per_s(0), Some(0.0));
        // The trail holds the window and one step, not the run.
        assert!(stats.centroid_trails[0].len() <= 22, "{}", stats.centroid_trails[0].len());
        // Across the moment it stopped: 0.45 to 0.55 s, half the window at 2 mm/s.
        let mut stats = RunStatistics::new(1);
        for k in 1..=110 {
            let t = 0.005 * k as f64;
            stats.record(t, 0.0, None, 0.0, &[at(x(t))]);
        }
        assert!((stats.trail_speed_m_per_s(0).unwrap() - 1e-3).abs() < 1e-9);
    }
}
