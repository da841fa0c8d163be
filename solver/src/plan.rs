//! The plan: the effects a scene calls for, decided once from the scene, and counters of the work done.
//!
//! capflow simulates only what a scene needs. A channel with no capsule and no time-dependent boundary data is
//! one steady solve, not a time loop; a Stokes scene never assembles a convective term; a scene without
//! capsules never builds immersed-boundary data. The [`Plan`] names these choices and the solver consults it
//! rather than the scene, so a test can check both the choice and, through [`WorkCounters`], its cost.

use crate::scene::{FlowModel, NonlinearScheme, Scene, TimeStepSpec};
use serde::{Deserialize, Serialize};

/// How the time axis is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeTreatment {
    /// Nothing depends on time: one steady solve.
    Steady,
    /// A time loop with a fixed step.
    FixedStep,
    /// A time loop with steps chosen from a local error estimate.
    AdaptiveStep,
}

/// The effects a scene calls for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The convective term `rho u . grad u` is assembled (Navier-Stokes); otherwise Stokes.
    pub inertia: bool,
    /// Steady solve or time loop.
    pub time: TimeTreatment,
    /// How the convective term is treated in time: Newton's method or one linearly implicit (Oseen) solve.
    pub nonlinear_scheme: NonlinearScheme,
    /// Number of immersed capsules; zero means no immersed-boundary work at all.
    pub capsules: usize,
    /// Some wall moves tangentially (a shear-flow scene).
    pub moving_walls: bool,
    /// Some membrane has bending rigidity.
    pub bending: bool,
    /// The inflow follows a ramp in time.
    pub ramped_inflow: bool,
}

impl Plan {
    /// Derives the plan of a validated scene.
    pub fn from_scene(scene: &Scene) -> Self {
        let ramped_inflow = scene.inflow.ramp.is_time_dependent();
        let capsules = scene.capsules.len();
        let time = if !ramped_inflow && capsules == 0 {
            TimeTreatment::Steady
        } else {
            match scene.numerics.time_step {
                TimeStepSpec::Fixed { .. } => TimeTreatment::FixedStep,
                TimeStepSpec::Adaptive { .. } => TimeTreatment::AdaptiveStep,
            }
        };
        Plan {
            inertia: scene.fluid.model == FlowModel::NavierStokes,
            time,
            nonlinear_scheme: scene.numerics.nonlinear.scheme,
            capsules,
            moving_walls: scene.walls.is_moving(),
            bending: scene.capsules.iter().any(|c| c.membrane.bending_modulus_n_m > 0.0),
            ramped_inflow,
        }
    }

    /// True when the run is a single steady solve.
    pub fn is_steady(&self) -> bool {
        self.time == TimeTreatment::Steady
    }
}

/// Counters of the expensive operations, written into the run summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WorkCounters {
    /// Assemblies of a system matrix (linear operators or a Jacobian).
    pub matrix_assemblies: u64,
    /// Assemblies of a right-hand side or residual vector.
    pub vector_assemblies: u64,
    /// Symbolic LU analyses (once per run).
    pub symbolic_factorisations: u64,
    /// Numeric LU factorisations.
    pub numeric_factorisations: u64,
    /// Triangular solve pairs with an LU factorisation.
    pub solves: u64,
    /// Newton iterations (each one factorisation and one solve).
    pub newton_iterations: u64,
    /// Accepted time steps.
    pub steps_accepted: u64,
    /// Rejected time steps (error estimate too large or a failed nonlinear solve).
    pub steps_rejected: u64,
}
