//! The `fluid`, `inflow` and `walls` parts of a scene file: what flows, how it enters and how the walls move,
//! and their checks.

use serde::{Deserialize, Serialize};

use super::check::Checker;
use super::MM_PER_M;

/// Which momentum equation governs the fluid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlowModel {
    /// Incompressible Navier–Stokes, with inertia (`"navier-stokes"`).
    #[default]
    NavierStokes,
    /// Stokes flow, inertia neglected (`"stokes"`).
    Stokes,
}

/// The suspending fluid (also inside the capsules).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidSpec {
    /// Density (kg/m³).
    pub density_kg_per_m3: f64,
    /// Dynamic viscosity (Pa·s).
    pub viscosity_pa_s: f64,
    /// Momentum equation; Navier–Stokes by default.
    #[serde(default)]
    pub model: FlowModel,
}

impl FluidSpec {
    pub(super) fn check(&self, c: &mut Checker) {
        c.num("fluid.density_kg_per_m3", self.density_kg_per_m3, |v| v > 0.0, "must be > 0 (kg/m³)");
        c.num("fluid.viscosity_pa_s", self.viscosity_pa_s, |v| v > 0.0, "must be > 0 (Pa·s)");
    }
}

/// The inflow: a parabolic (Poiseuille) profile at the inlet, given by exactly one of its flow rate per unit
/// depth or its mean velocity, switched on by a ramp.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InflowSpec {
    /// Flow rate per unit depth `q` (mm²/s); the mean velocity is `q / H`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_rate_mm2_per_s: Option<f64>,
    /// Mean velocity over the inlet (mm/s); the centreline velocity is 1.5 times this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_velocity_mm_per_s: Option<f64>,
    /// How the inflow is switched on; a 0.2 s parabolic ramp by default.
    #[serde(default)]
    pub ramp: RampSpec,
}

impl InflowSpec {
    /// Steady mean inlet velocity (m/s) for an inlet of height `height_m` (m). Validation guarantees exactly one
    /// of the two inputs; were both given, the flow rate would win, and with neither the inflow is still.
    pub fn mean_velocity_m_per_s(&self, height_m: f64) -> f64 {
        match (self.flow_rate_mm2_per_s, self.mean_velocity_mm_per_s) {
            (Some(q), _) => q / (MM_PER_M * MM_PER_M) / height_m,
            (None, Some(u)) => u / MM_PER_M,
            (None, None) => 0.0,
        }
    }

    pub(super) fn check(&self, c: &mut Checker) {
        match (self.flow_rate_mm2_per_s, self.mean_velocity_mm_per_s) {
            (Some(_), Some(_)) => c.push(
                "inflow",
                "both given",
                "give exactly one of flow_rate_mm2_per_s and mean_velocity_mm_per_s, not both",
            ),
            (None, None) => c.push(
                "inflow",
                "neither given",
                "give exactly one of flow_rate_mm2_per_s (mm²/s) and mean_velocity_mm_per_s (mm/s)",
            ),
            (Some(q), None) => {
                c.num("inflow.flow_rate_mm2_per_s", q, |v| v >= 0.0, "must be >= 0 (mm²/s, + = downstream)");
            }
            (None, Some(u)) => {
                c.num("inflow.mean_velocity_mm_per_s", u, |v| v >= 0.0, "must be >= 0 (mm/s, + = downstream)");
            }
        }
        let ramp = &self.ramp;
        if ramp.kind == RampKind::None {
            c.finite("inflow.ramp.time_s", ramp.time_s);
        } else {
            c.num("inflow.ramp.time_s", ramp.time_s, |v| v > 0.0, "must be > 0 (s) unless the ramp kind is none");
        }
    }
}

/// How the inflow rises from rest to its steady value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RampKind {
    /// `s (2 - s)` with `s = t / T`: reaches the steady value at `T` with zero slope (`"parabolic"`).
    #[default]
    Parabolic,
    /// `tanh(beta t / T)`, 0.99 of the steady value at `T`: a faster start, as in the paper's Fig. 2 (`"tanh"`).
    Tanh,
    /// The steady value from `t = 0` (`"none"`).
    None,
}

/// The inflow's start-up ramp.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RampSpec {
    /// Ramp shape; parabolic by default.
    pub kind: RampKind,
    /// Ramp time `T` (s); 0.2 s by default, ignored for kind none.
    pub time_s: f64,
}

impl Default for RampSpec {
    fn default() -> Self {
        RampSpec { kind: RampKind::Parabolic, time_s: 0.2 }
    }
}

impl RampSpec {
    /// Fraction of the steady inflow at time `t_s` (s), in [0, 1]; 0 before `t = 0` for the rising ramps.
    pub fn factor(&self, t_s: f64) -> f64 {
        if self.kind == RampKind::None {
            return 1.0;
        }
        if t_s.is_nan() || t_s < 0.0 {
            return 0.0;
        }
        // A zero or negative ramp time fails validation; treat it as "no ramp" rather than dividing by it.
        if self.time_s.is_nan() || self.time_s <= 0.0 {
            return 1.0;
        }
        let s = t_s / self.time_s;
        match self.kind {
            RampKind::Parabolic => {
                let s = s.min(1.0);
                s * (2.0 - s)
            }
            RampKind::Tanh => (tanh_ramp_beta() * s).tanh(),
            RampKind::None => 1.0,
        }
    }

    /// When the ramp is over (s): its time, or 0 for kind none.
    pub fn end_time_s(&self) -> f64 {
        if self.kind == RampKind::None {
            0.0
        } else {
            self.time_s
        }
    }

    /// True unless the inflow is steady from the start (kind none).
    pub fn is_time_dependent(&self) -> bool {
        self.kind != RampKind::None
    }
}

/// `beta = atanh(0.99)`, so that the tanh ramp is at 99 % of the steady value at the ramp time.
fn tanh_ramp_beta() -> f64 {
    0.99_f64.atanh()
}

/// Tangential speeds of the channel walls (mm/s); positive moves downstream (towards the outlet).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct WallsSpec {
    /// Speed of the upper wall (mm/s).
    pub top_velocity_mm_per_s: f64,
    /// Speed of the lower wall (mm/s).
    pub bottom_velocity_mm_per_s: f64,
}

impl WallsSpec {
    /// True when either wall slides.
    pub fn is_moving(&self) -> bool {
        self.top_velocity_mm_per_s != 0.0 || self.bottom_velocity_mm_per_s != 0.0
    }

    /// Speed of the upper wall (m/s).
    pub fn top_velocity_m_per_s(&self) -> f64 {
        self.top_velocity_mm_per_s / MM_PER_M
    }

    /// Speed of the lower wall (m/s).
    pub fn bottom_velocity_m_per_s(&self) -> f64 {
        self.bottom_velocity_mm_per_s / MM_PER_M
    }

    pub(super) fn check(&self, c: &mut Checker) {
        c.finite("walls.top_velocity_mm_per_s", self.top_velocity_mm_per_s);
        c.finite("walls.bottom_velocity_mm_per_s", self.bottom_velocity_mm_per_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_factors() {
        let t = 0.2;
        let parabolic = RampSpec { kind: RampKind::Parabolic, time_s: t };
        let tanh = RampSpec { kind: RampKind::Tanh, time_s: t };
        let none = RampSpec { kind: RampKind::None, time_s: t };
        for ramp in [&parabolic, &tanh] {
            assert_eq!(ramp.factor(0.0), 0.0);
            assert_eq!(ramp.factor(-1.0), 0.0);
            assert!(ramp.is_time_dependent());
        }
        assert_eq!(parabolic.factor(t), 1.0);
        assert_eq!(parabolic.factor(3.0 * t), 1.0);
        let e = 1e-6;
        // One-sided slope at T is e/T², against 2/T at the start.
        assert!((parabolic.factor(t) - parabolic.factor(t - e)) / e < 1e-4, "zero slope at T");
        assert!((parabolic.factor(0.5 * t) - 0.75).abs() < 1e-15);
        assert!((tanh.factor(t) - 0.99).abs() < 1e-12);
        assert!(tanh.factor(0.25 * t) > parabolic.factor(0.25 * t), "tanh rises faster");
        assert!(tanh.factor(10.0 * t) <= 1.0);
        assert_eq!(none.factor(0.0), 1.0);
        assert!(!none.is_time_dependent());
    }
}
