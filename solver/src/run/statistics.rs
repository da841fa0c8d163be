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
}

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
        }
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
        }
    }

    /// Wall-clock time the run has taken so far (s): since it started, plus what it took before the checkpoint it
    /// was resumed from.
    pub fn wall_time_s(&self) -> f64 {
        self.earlier_wall_time_s + self.started.elapsed().as_secs_f64()
    }
}
