//! The plan: the effects a scene calls for, decided once from the scene, and counters of the work done.
//!
//! capflow simulates only what a scene needs. A channel with no capsule and no time-dependent boundary data is
//! one steady solve, not a time loop; a Stokes scene never assembles a convective term; a scene without
//! capsules never builds immersed-boundary data. The [`Plan`] names these choices (the physics, the scheme, the
//! step, the coupling and its linear system, the reference solve, what is written) and the solver consults it
//! rather than the scene, so a test can check both the choice and, through [`WorkCounters`], its cost. The plan
//! is written into every run's `summary.json`.

pub mod scales;

pub use scales::Scales;

use crate::coupling::LinearSystem;
use crate::fluid::NonlinearSettings;
use crate::scene::{ContactRange, CouplingKind, FlowModel, NonlinearScheme, Scene, TimeStepSpec};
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
    /// The time step of a time loop: fixed, or adaptive with its controller's tolerance and bounds.
    pub time_step: TimeStepSpec,
    /// With capsules, the largest fraction of a column a membrane point may move in one step
    /// ([`scales::MEMBRANE_COURANT`]): each step is shortened to it from the points' speed where it starts (a
    /// fixed step halved until within it, an adaptive one cut to it), so the scene's step (fixed, or the
    /// controller's) is an upper bound; `None` without capsules.
    #[serde(default)]
    pub membrane_courant: Option<f64>,
    /// Simulated time the run ends at (s).
    pub end_time_s: f64,
    /// How the convective term is treated in time: Newton's method, one linearly implicit (Oseen) solve, or
    /// explicit (semi-implicit); with Newton's stopping tolerance (relative to the velocity scale) and
    /// iteration limit.
    pub nonlinear: NonlinearSettings,
    /// Number of immersed capsules; zero means no immersed-boundary work at all.
    pub capsules: usize,
    /// Where the membrane force of a step is taken (with capsules): implicit, or the paper's explicit coupling.
    pub coupling: CouplingKind,
    /// The linear system a coupled step is solved by: condensed (symmetric) when the fluid's part is
    /// symmetric, bordered otherwise; `None` without capsules.
    pub linear_system: Option<LinearSystem>,
    /// The reach of the membrane-wall repulsion; `None` when off or without capsules.
    pub wall_contact: Option<ContactRange>,
    /// The grad-div coefficient `gamma` (Pa s) in the elements the membranes cross, 0 when off
    /// ([`scales::grad_div_pa_s`]).
    #[serde(default)]
    pub grad_div_pa_s: f64,
    /// One steady no-capsule solve of the same channel, for the extra pressure the capsules cost.
    pub reference_solve: bool,
    /// Simulated time between saved frames (s) and whether VTK files are written.
    pub frame_interval_s: f64,
    /// VTK files for ParaView are written every frame.
    pub vtk: bool,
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
        let inertia = scene.fluid.model == FlowModel::NavierStokes;
        let nl = &scene.numerics.nonlinear;
        let with_capsules = capsules > 0;
        let scheme = nl.scheme.scheme().unwrap_or_else(|| {
            let timed = time != TimeTreatment::Steady;
            // A capsule relaxing faster than the step from its initial shape needs the full convection
            // (see `scales`); the inflow's own speed decides otherwise.
            if inertia && timed && scales::relaxation_number(scene).is_some_and(|r| r > scales::SEMI_IMPLICIT_LIMIT) {
                return NonlinearScheme::Newton;
            }
            // A capsule stiff enough to spring back faster than the step as it leaves the throat needs the
            // convection implicit too, once per step.
            let stiffest = scales::stiffness_numbers(scene).into_iter().fold(0.0, f64::max);
            if inertia && timed && stiffest >= scales::IMPLICIT_CONVECTION_STIFFNESS {
                return NonlinearScheme::LinearlyImplicit;
            }
            match scales::convection_number(scene) {
                Some(c) if inertia && timed && c <= scales::SEMI_IMPLICIT_LIMIT => NonlinearScheme::SemiImplicit,
                Some(_) if inertia && timed => NonlinearScheme::LinearlyImplicit,
                _ => NonlinearScheme::Newton,
            }
        });
        Plan {
            inertia,
            time,
            time_step: scene.numerics.time_step.clone(),
            membrane_courant: (with_capsules && time != TimeTreatment::Steady).then_some(scales::MEMBRANE_COURANT),
            end_time_s: scene.numerics.end_time_s,
            nonlinear: NonlinearSettings { scheme, tolerance: nl.tolerance, max_iterations: nl.max_iterations },
            capsules,
            coupling: scene.numerics.coupling,
            linear_system: with_capsules.then(|| LinearSystem::for_fluid(inertia, scheme)),
            wall_contact: scene.numerics.wall_contact_range(&scene.channel.geometry()).filter(|_| with_capsules),
            grad_div_pa_s: if with_capsules { scales::grad_div_pa_s(scene) } else { 0.0 },
            reference_solve: with_capsules,
            frame_interval_s: scene.output.frame_interval_s,
            vtk: scene.output.vtk,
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
    /// Numeric factorisations (LU, `L D L^T`, a coupled step's window; the slab elimination of the fluid's part
    /// for a recurring step, `crate::linalg::slabs`, counts as one).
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

/// Wall time (s) each phase of the time steps took so far, summed over the steps (refused tries included), for
/// `capflow bench capsule`. A measurement of this machine, not a result: it is in no log or checkpoint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// The steady reference flow without capsules, solved once (the extra pressure drop's baseline).
    pub reference_s: f64,
    /// The step's right-hand side, history and size (membrane Courant cap), and each point's stencil.
    pub setup_s: f64,
    /// The fluid's right-hand side of the coupled step: boundary values, the explicit convection.
    pub convection_s: f64,
    /// The membrane forces, their Jacobian and the kinematic residuals, at each iterate.
    pub membrane_s: f64,
    /// The linear system of each iterate: its pattern when the points change element, residual and matrix.
    pub assembly_s: f64,
    /// Symbolic analyses of the coupled matrix.
    pub analysis_s: f64,
    /// Numeric factorisations of the coupled matrix.
    pub factorisation_s: f64,
    /// Back-substitutions with the coupled factor (updates, area directions).
    pub solves_s: f64,
    /// The time-error estimate, the physical checks, moving and refining the membranes.
    pub checks_s: f64,
    /// The step's record: pressure drop, capsule diagnostics (mean pressures, through-flow, area).
    pub record_s: f64,
    /// The flow-only steps (no capsule in the channel), whole.
    pub flow_only_s: f64,
}

impl PhaseTimes {
    /// Each phase's name (as `capflow bench capsule` prints it) and time (s), in the order a step runs them.
    pub fn phases(&self) -> [(&'static str, f64); 11] {
        [
            ("reference flow", self.reference_s),
            ("step set-up", self.setup_s),
            ("convection", self.convection_s),
            ("membrane forces", self.membrane_s),
            ("assembly", self.assembly_s),
            ("symbolic analysis", self.analysis_s),
            ("numeric factorisation", self.factorisation_s),
            ("solves", self.solves_s),
            ("checks and moves", self.checks_s),
            ("record", self.record_s),
            ("flow-only steps", self.flow_only_s),
        ]
    }

    /// The sum of the phases (s).
    pub fn total_s(&self) -> f64 {
        self.phases().iter().map(|p| p.1).sum()
    }
}

/// Adds the wall time since `start` to `slot` (s).
pub(crate) fn add_elapsed(slot: &mut f64, start: std::time::Instant) {
    *slot += start.elapsed().as_secs_f64();
}
