//! What a run reports: each accepted step's record, how the run ended, and why it could not go on; and the
//! observers that watch it.

use crate::coupling::{CapsuleDiagnostics, Outside};
use crate::plan::WorkCounters;
use crate::run::{Refusal, Simulation};
use serde::{Deserialize, Serialize};

/// Why a run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The time step fell below the smallest allowed one.
    #[error("the time step fell to {dt_s:.3e} s at t = {t_s:.6} s, below the minimum {min_dt_s:.3e} s: {cause}")]
    StepTooSmall {
        /// Time reached (s).
        t_s: f64,
        /// The step that would be needed (s).
        dt_s: f64,
        /// The smallest allowed step (s).
        min_dt_s: f64,
        /// The last failure.
        cause: String,
    },
    /// A fixed step failed at every size tried: halved [`crate::run::step::FIXED_STEP_HALVINGS`] times.
    #[error("the fixed step dt = {dt_s:.3e} s failed at t = {t_s:.6} s, and so did every half of it down to {smallest_s:.3e} s; the last try: {cause} (use a numerics.time_step.dt_s below {smallest_s:.1e} s, or an adaptive step)")]
    FixedStepFailed {
        /// Time reached (s).
        t_s: f64,
        /// The fixed step (s).
        dt_s: f64,
        /// The smallest step tried (s).
        smallest_s: f64,
        /// Why the last try failed.
        cause: String,
    },
    /// A stop was asked for while a step was being solved ([`Simulation::cancel_with`]).
    #[error("stopped on request at t = {t_s:.6} s, during a step")]
    Stopped {
        /// Time of the last accepted step (s).
        t_s: f64,
    },
    /// The solution blew up.
    #[error("the run diverged at t = {t_s:.6} s: {cause}")]
    Diverged {
        /// Time reached (s).
        t_s: f64,
        /// What was seen.
        cause: String,
    },
    /// A capsule left the channel through the inlet or the outlet.
    #[error("capsule {capsule} left the channel at t = {t_s:.6} s: a membrane point is {cause} (a capsule leaving through the outlet is taken out of the flow in the last element column; a point anywhere else outside means the capsule reached the inlet, or the membrane blew up: the step is too large for the explicit coupling)")]
    CapsuleLeft {
        /// Time reached (s).
        t_s: f64,
        /// Which capsule (1-based).
        capsule: usize,
        /// Where the point went.
        cause: Outside,
    },
    /// A solve failed in a way a smaller step cannot fix.
    #[error(transparent)]
    Solve(#[from] crate::fluid::SolveError),
}

/// One accepted step, as written to the run log. SI units.
#[derive(Clone, Debug, Serialize)]
pub struct StepRecord {
    /// Step number (1 for the first step; the steady solve is step 1 at t = 0).
    pub step: u64,
    /// Time at the end of the step (s).
    pub time_s: f64,
    /// Step size (s); 0 for a steady solve.
    pub dt_s: f64,
    /// Mean inflow velocity `V(t)` (m/s).
    pub inflow_velocity_m_per_s: f64,
    /// Pressure drop `dp` (Pa).
    pub pressure_drop_pa: f64,
    /// Newton iterations (1 for a linear solve).
    pub newton_iterations: u32,
    /// Last Newton residual (N/m per unit width), 0 for a linear solve.
    pub residual: f64,
    /// Estimated relative local error of the step, if estimated.
    pub error_estimate: Option<f64>,
    /// Steps rejected before this one was accepted.
    pub rejected: u32,
    /// Wall-clock time since the run started (s).
    pub wall_time_s: f64,
    /// Each capsule's diagnostics at the end of the step.
    pub capsules: Vec<CapsuleDiagnostics>,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunStatus {
    /// Not finished yet.
    Running,
    /// Reached the end time (or the steady solution).
    Completed,
    /// Stopped on request.
    Stopped,
    /// Failed; the reason says why.
    Failed,
}

/// The end of a run: status, reason, and the headline numbers.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunOutcome {
    /// How it ended.
    pub status: RunStatus,
    /// Why, in words.
    pub reason: String,
    /// Time reached (s).
    pub time_s: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Largest pressure drop seen (Pa) and when (s).
    pub peak_pressure_drop_pa: f64,
    /// Time of the peak (s).
    pub peak_time_s: f64,
    /// Pressure drop at the last step (Pa).
    pub final_pressure_drop_pa: f64,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Work done.
    pub counters: WorkCounters,
    /// The steady pressure drop of the same channel and flow without capsules (Pa), when there are capsules.
    #[serde(default)]
    pub reference_pressure_drop_pa: Option<f64>,
    /// The extra pressure the capsules cost (Pa): the largest `dp - reference` after the inflow ramp has ended.
    #[serde(default)]
    pub extra_pressure_pa: Option<f64>,
    /// Time of that largest extra pressure (s).
    #[serde(default)]
    pub extra_pressure_time_s: Option<f64>,
    /// Each capsule's headline numbers.
    #[serde(default)]
    pub capsules: Vec<CapsuleSummary>,
    /// What makes the result doubtful although every step was accepted, each naming the setting to change.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// The latest refused tries at a step ([`crate::run::REFUSALS_KEPT`] at most): where, how
    /// long, why. A step refused and tried again at half its size is here once per try.
    #[serde(default)]
    pub refused_steps: Vec<Refusal>,
}

/// The flow through a membrane, as a fraction of the channel's flow rate, beyond which a run warns: a capsule
/// that lets that much through is not the impermeable membrane of the model (C4 at most 0.003; a stiff capsule
/// with segments of half an element stopped at the throat 0.40, `tests/hard_cases.rs`).
pub const THROUGH_FLOW_WARNING: f64 = 0.05;

/// The warnings of a run's capsules: a membrane that let more than [`THROUGH_FLOW_WARNING`] of the flow rate
/// `flow_rate_m2_per_s` (m^2/s per unit depth) through, naming the capsule and the setting. None without a flow.
pub fn through_flow_warnings(capsules: &[CapsuleSummary], flow_rate_m2_per_s: f64) -> Vec<String> {
    if flow_rate_m2_per_s.abs() <= 0.0 {
        return Vec::new();
    }
    capsules
        .iter()
        .enumerate()
        .filter(|(_, c)| c.max_through_flow_mm2_per_s * 1e-6 > THROUGH_FLOW_WARNING * flow_rate_m2_per_s.abs())
        .map(|(i, c)| {
            format!(
                "up to {:.3} mm^2/s went through the membrane of capsule {} between its points, {:.0}% of the flow \
                 rate: the membrane leaked and the pressure across it is too low; use a smaller \
                 capsules[{i}].points.max_segment_fraction, or a numerics.grad_div (\"auto\" or a larger one)",
                c.max_through_flow_mm2_per_s,
                i + 1,
                100.0 * c.max_through_flow_mm2_per_s * 1e-6 / flow_rate_m2_per_s.abs()
            )
        })
        .collect()
}

/// The headline numbers of one capsule in a run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CapsuleSummary {
    /// Area change since `t = 0` at the last step (percent).
    pub final_area_change_pct: f64,
    /// Largest `|area change|` over the run (percent).
    pub max_abs_area_change_pct: f64,
    /// Points at the last step.
    pub final_points: usize,
    /// Points moved back from a wall over the run.
    pub wall_contacts: u64,
    /// Largest Taylor deformation over the run.
    pub max_taylor_deformation: f64,
    /// Largest flow through the membrane over the run (mm^2/s per unit depth): fluid crossing the polygon
    /// between its points (`crate::coupling::capsule::through_flow`).
    #[serde(default)]
    pub max_through_flow_mm2_per_s: f64,
    /// When the capsule left through the outlet (s); `None` while it is in the channel. The "final" figures
    /// above are then those of its last step in the channel.
    #[serde(default)]
    pub left_through_outlet_s: Option<f64>,
}

/// Something that watches a run: the run log, the VTK series, the server's frame publisher.
pub trait Observer {
    /// Called once before the first step.
    fn started(&mut self, _sim: &Simulation) -> std::io::Result<()> {
        Ok(())
    }
    /// Called after every accepted step.
    fn step(&mut self, sim: &Simulation, record: &StepRecord) -> std::io::Result<()>;
    /// Called once at the end, whatever the outcome.
    fn finished(&mut self, _sim: &Simulation, _outcome: &RunOutcome) -> std::io::Result<()> {
        Ok(())
    }
}
