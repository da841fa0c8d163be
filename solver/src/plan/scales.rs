//! The scene's dimensionless numbers and the stability limits of its time step, for `capflow check` and the
//! start of a run: what the scene is (Reynolds, capillary numbers) and whether the numerics it asks for are
//! within the limits they are known to need.
//!
//! Velocities are taken at full inflow in the throat: the Poiseuille profile's centreline speed there is
//! `1.5 q / w` (`q` the flow rate per unit depth, `w` the throat's gap), and a moving wall's own speed if larger;
//! lengths are the smallest element's sides (across the throat, along the channel).
//!
//! The limits, each measured on this code:
//! - The semi-implicit scheme takes convection explicitly (extrapolated): its step needs `dt U^2 / nu` of order
//!   one or less (an advection-diffusion bound; `nu = mu / rho`). C4 has 0.27 at 5 ms and runs; C4 at ten times
//!   its flow rate has 26 and fails at 0.14 s (`tests/hard_cases.rs` runs it with the linearly implicit scheme).
//! - The paper's explicit coupling needs `dt` below about `mu h / E` (the membrane's force taken at `X_n`).
//! - A capsule that starts away from its equilibrium (a prestressed membrane, the paper's law `T = E lambda`,
//!   on a non-circular outline) drives its own flow as it relaxes, whatever the inflow. Its speed is its initial
//!   Taylor deformation `D` times the smaller of the viscous-capillary speed `T0 / mu` and the
//!   inertial-capillary speed `sqrt(T0 / (rho R))` (`T0` the tension at rest); the Ohnesorge number
//!   `mu / sqrt(rho T0 R)` says which (below 1, inertia: the membrane rings and the flow is fast). The
//!   ellipse of 0.8 x 0.4 mm with E = 0.1 N/m in still water has `D` = 0.33, `Oh` = 0.006, a speed of about
//!   0.2 m/s and `dt U^2 / nu` = 180 at 5 ms: the semi-implicit scheme folds it at the first step, the linearly
//!   implicit one (convecting with the extrapolated velocity of a transient faster than the step) pushes it
//!   through the inlet within 9 ms, Newton's method on the full convection runs it (measured with
//!   `capflow run`, `assets/sweeps/stability.json`'s ellipse cases).
//! - A stiff membrane needs the grad-div stabilisation in the elements it crosses (`crate::coupling::step`):
//!   its stiffness number `E h / (mu U R)`, the Laplace pressure `E / R` over the viscous pressure `mu U / h`
//!   of an element, is about 130 for C4, 1.3e4 for E = 1 N/m and 1.3e5 for E = 10 N/m. Without it those two
//!   stop or break up at the throat's entrance while the flow passes through them; with `gamma` of the order of
//!   `mu` times that number they pass. The softer capsules take a small fixed `gamma` ([`grad_div_pa_s`]).

use crate::membrane::{Membrane, StretchLaw, TensionLaw};
use crate::plan::Plan;
use crate::scene::{CouplingKind, GradDivChoice, NonlinearScheme, Scene, ShapeSpec, TimeStepSpec};
use serde::Serialize;

/// The stiffness number `E h / (mu U R)` from which the plan's grad-div coefficient grows with it: above the
/// Table 1 capsules' (130 to 1520), below E = 1 N/m's (1.3e4).
pub const GRAD_DIV_STIFFNESS: f64 = 3000.0;

/// `gamma / mu` of the `"auto"` grad-div below [`GRAD_DIV_STIFFNESS`]. Without any, C5 (stiffness number 1300)
/// passes at the Table 1 step of 5 ms but stops in the throat at 1.25 ms (its largest dp, 201 Pa, logged at
/// 0.536 s while it sits there) and folds there with an adaptive step (tolerance 1e-3), 5 to 7 mm^2/s passing
/// through its membrane against a flow rate of 2.08; C2 (1520) folds with the adaptive step too. With 30 both
/// pass at every step tried, and the peaks move by less than the step's own error: at 1.25 ms C4 20.59 against
/// 20.30 Pa, C2 133.9 against 135.6 Pa; at 5 ms C4 21.78 / 21.61, C2 141.1 / 137.4, C5 206.7 / 200.1 Pa (the
/// 5 ms step is 5-6% high either way). `gamma / mu` of 100, 300 and 1000 also let C5 pass with the adaptive step
/// (peaks 200.7, 197.5, 198.6 Pa against 197.4 with 30), but at 5 ms 0.75 times the stiffness number raised
/// C4's peak to 22.33 and C5's to 213.4 Pa: the larger the penalty, the larger the step's error.
pub const GRAD_DIV_FLOOR: f64 = 30.0;

/// `gamma` of the `"auto"` grad-div over `mu` times the stiffness number: an order-one constant, measured
/// (`capflow run` of `c4.json` with the modulus replaced). E = 1 N/m passes the throat with 0.75 and 1.0 of it
/// (1000 mu, 0.08 of it, fails at 0.41 s), E = 10 N/m with 0.75 and the linearly implicit scheme. Larger ones
/// leak less and err more: E = 1's largest through-flow at 0.75, 1.5, 3 and 6 of it is 2.1e-3, 1.4e-3, 9.7e-4
/// and 8.4e-4 mm^2/s, its peak 1794, 1828, 1872 and 1927 Pa. With the
/// semi-implicit scheme E = 10's spring-back past the throat fails with 0.75 and 1.0 and passes with 0.77: that
/// is the scheme's doing ([`IMPLICIT_CONVECTION_STIFFNESS`]), not this constant's.
pub const GRAD_DIV_COEFFICIENT: f64 = 0.75;

/// The stiffness number from which `"auto"` takes the linearly implicit scheme (the convection implicit, one solve
/// a step): a capsule squeezed by the throat springs back as it leaves it, at the membrane's own speed. E = 10 N/m
/// (1.3e5) with the semi-implicit scheme passes the throat and fails 0.03 s after leaving it (0.63 s at 5 ms);
/// with the linearly implicit scheme it completes the second in 30 s of wall time, with Newton's method in 71 s
/// (the same peak to 1%). E = 1 N/m (1.3e4) completes with the semi-implicit scheme (9 s).
pub const IMPLICIT_CONVECTION_STIFFNESS: f64 = 5e4;

/// The plan's cap on the step of a scene with capsules: the largest fraction of its column's width (along the
/// channel) a membrane point may move in one step, at the speed it moves with where the step starts. The coupling
/// is evaluated at `X_n` (`B` and `B^T` in the elements the points start in), so a step that moves points across
/// more than an element is refused (`crate::run::step`); a step ten times C4's flow rate asks for 5 ms where the
/// points move 0.09 to 0.17 mm a step against columns of 0.087 mm, and 56 of its steps were refused before this
/// cap, each costing a solve. Half a column leaves a factor of two for the points' acceleration over the step.
/// At C4's flow rate the throat's centreline speed moves points 0.42 of a column in 5 ms: C1 and C4 are not
/// capped, while the stiffer C2 and C5 take a few steps cut to the cap where their fronts enter the throat and
/// runs of 2.5 ms steps (a run of capped fixed steps is halved, `crate::run::step`) as they spring back past it
/// (204 and 208 steps for the second instead of 200).
pub const MEMBRANE_COURANT: f64 = 0.5;

/// The largest `dt U^2 / nu` accepted without a warning for the semi-implicit scheme.
pub const SEMI_IMPLICIT_LIMIT: f64 = 2.0;

/// A scene's dimensionless numbers and step limits, SI units.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scales {
    /// The largest speed expected (m/s): the centreline speed in the throat at full inflow, or a wall's.
    pub velocity_m_per_s: f64,
    /// The smallest element side (m).
    pub element_m: f64,
    /// Reynolds number `rho q / mu` of the channel (its mean velocity times its height over `nu`).
    pub reynolds: f64,
    /// Each capsule's capillary number `mu U / E`.
    pub capillary: Vec<f64>,
    /// Each capsule's relaxation time `mu R / E` (s), `R` its equivalent radius.
    pub relaxation_s: Vec<f64>,
    /// The step (s): the fixed step, or the adaptive step's largest.
    pub dt_s: Option<f64>,
    /// Courant number `U dt / h`.
    pub courant: Option<f64>,
    /// The smallest column's width along the channel (m).
    pub column_m: f64,
    /// The step the plan's membrane Courant cap allows a capsule moving at `U` across the smallest column (s):
    /// [`MEMBRANE_COURANT`] `column / U`; `None` without capsules or flow.
    pub membrane_courant_step_s: Option<f64>,
    /// `dt U^2 / nu`, the explicit convection's number (with inertia).
    pub convection: Option<f64>,
    /// The explicit coupling's step limit `mu h / E` (s) for the stiffest membrane.
    pub explicit_coupling_limit_s: Option<f64>,
    /// Each capsule's Ohnesorge number `mu / sqrt(rho T0 R)` (`T0` its tension at rest; infinite without).
    pub ohnesorge: Vec<f64>,
    /// Each capsule's relaxation speed (m/s): its initial deformation times the smaller of `T0 / mu` and
    /// `sqrt(T0 / (rho R))`; 0 for a capsule that starts at rest in its equilibrium.
    pub relaxation_speed_m_per_s: Vec<f64>,
    /// `dt U_r^2 / nu` of the fastest relaxation speed `U_r` (with inertia).
    pub relaxation_convection: Option<f64>,
    /// Each capsule's stiffness number `E h / (mu U R)`: its Laplace pressure over an element's viscous pressure.
    pub stiffness: Vec<f64>,
}

impl Scales {
    /// The numbers of `scene`, run as `plan` says.
    pub fn of(scene: &Scene, plan: &Plan) -> Self {
        let (velocity, row, column, q) = velocity_sizes_and_flow_rate(scene);
        let element = row.min(column);
        let (mu, rho) = (scene.fluid.viscosity_pa_s, scene.fluid.density_kg_per_m3);
        let moduli: Vec<f64> = scene.capsules.iter().map(|c| c.membrane.modulus_n_per_m).collect();
        let dt = step(scene).filter(|_| !plan.is_steady());
        let stiffest = moduli.iter().copied().fold(0.0, f64::max);
        let relaxation = relaxation_speeds(scene);
        Scales {
            velocity_m_per_s: velocity,
            element_m: element,
            reynolds: rho * q / mu,
            capillary: moduli.iter().map(|e| mu * velocity / e).collect(),
            relaxation_s: scene.capsules.iter().zip(&moduli).map(|(c, e)| mu * radius(&c.shape) / e).collect(),
            dt_s: dt,
            courant: dt.map(|dt| velocity * dt / element),
            column_m: column,
            membrane_courant_step_s: plan.membrane_courant.filter(|_| velocity > 0.0).map(|c| c * column / velocity),
            convection: convection_number(scene).filter(|_| plan.inertia && dt.is_some()),
            explicit_coupling_limit_s: (stiffest > 0.0).then(|| mu * element / stiffest),
            ohnesorge: relaxation.iter().map(|r| r.0).collect(),
            relaxation_speed_m_per_s: relaxation.iter().map(|r| r.1).collect(),
            relaxation_convection: relaxation_convection(scene, &relaxation).filter(|_| plan.inertia && dt.is_some()),
            stiffness: stiffness_numbers(scene),
        }
    }

    /// What the scene forces outside a known stability limit, each naming the numbers and the setting.
    pub fn warnings(&self, plan: &Plan) -> Vec<String> {
        let mut w = Vec::new();
        if let (Some(c), Some(dt)) = (self.convection, self.dt_s) {
            if plan.inertia && plan.nonlinear.scheme == NonlinearScheme::SemiImplicit && c > SEMI_IMPLICIT_LIMIT {
                w.push(format!(
                    "the semi-implicit scheme takes convection explicitly, and dt U^2 / nu = {c:.3} here (U = {:.3} \
                     mm/s, dt = {dt:.3e} s) is above {SEMI_IMPLICIT_LIMIT}: expect it to diverge; use \
                     numerics.nonlinear.scheme = \"linearly-implicit\", or a numerics.time_step.dt_s below {:.1e} s",
                    self.velocity_m_per_s * 1e3,
                    dt * SEMI_IMPLICIT_LIMIT / c
                ));
            }
        }
        if let (Some(c), Some(dt)) = (self.relaxation_convection, self.dt_s) {
            if plan.inertia && plan.nonlinear.scheme != NonlinearScheme::Newton && c > SEMI_IMPLICIT_LIMIT {
                let speed = self.relaxation_speed_m_per_s.iter().copied().fold(0.0, f64::max);
                w.push(format!(
                    "a capsule relaxes from its initial shape at about {:.3} mm/s, and dt U^2 / nu = {c:.3} for it \
                     (dt = {dt:.3e} s) is above {SEMI_IMPLICIT_LIMIT}: the {} scheme convects with a velocity \
                     extrapolated across a transient faster than the step; expect it to fold the membrane; use \
                     numerics.nonlinear.scheme = \"newton\" (or \"auto\"), or a numerics.time_step.dt_s below \
                     {:.1e} s",
                    speed * 1e3,
                    plan.nonlinear.scheme.name(),
                    dt * SEMI_IMPLICIT_LIMIT / c
                ));
            }
        }
        if let (Some(limit), Some(dt)) = (self.explicit_coupling_limit_s, self.dt_s) {
            if plan.capsules > 0 && plan.coupling == CouplingKind::Explicit && dt > limit {
                w.push(format!(
                    "the explicit coupling's step limit is about mu h / E = {limit:.1e} s here, below dt = {dt:.3e} s: \
                     expect the membrane to blow up; use numerics.coupling = \"implicit\", or a \
                     numerics.time_step.dt_s below {limit:.1e} s"
                ));
            }
        }
        w
    }
}

/// Each capsule's stiffness number `E h / (mu U R)` (`U` the largest speed, `h` the smallest element side, `R`
/// the capsule's equivalent radius); 0 in still fluid, where no flow squeezes the capsule.
pub fn stiffness_numbers(scene: &Scene) -> Vec<f64> {
    let (velocity, row, column, _) = velocity_sizes_and_flow_rate(scene);
    let element = row.min(column);
    let mu = scene.fluid.viscosity_pa_s;
    scene
        .capsules
        .iter()
        .map(|c| {
            if velocity > 0.0 {
                c.membrane.modulus_n_per_m * element / (mu * velocity * radius(&c.shape))
            } else {
                0.0
            }
        })
        .collect()
}

/// The grad-div coefficient `gamma` (Pa s) of the elements the membranes cross, 0 for none.
///
/// `"auto"`: [`GRAD_DIV_COEFFICIENT`] times the viscosity times the stiffest capsule's stiffness number
/// `E h / (mu U R)` when that is at least [`GRAD_DIV_STIFFNESS`], else [`GRAD_DIV_FLOOR`] times the viscosity.
/// The element pressure is linear and cannot hold the Laplace jump where a membrane crosses an element; the jump
/// then drives a divergence in the element that takes fluid in on one side of the membrane and gives it back on
/// the other, at a rate of about `(E / R) h / (mu + gamma)` per unit length. `gamma` of order `E h / (U R)` keeps
/// it below the flow's own `U` for the stiff capsules. The softer ones take a fixed small penalty: enough to
/// keep C2 and C5 impermeable at small steps, small enough that the 5 ms step's error is not enlarged (both
/// measured, [`GRAD_DIV_FLOOR`]). The growth with the stiffness number is derived: the part of the jump the
/// element pressure cannot hold, of order `E / R`, drives a divergence of order `(E / R) / (mu + gamma)` in the
/// element and a leak across the membrane of `h` times that, which stays a fraction of `U` only with `gamma` of
/// order `mu E h / (mu U R)`. The constants ([`GRAD_DIV_COEFFICIENT`], the threshold and the floor) are measured,
/// the smallest that hold the stiff capsules, since a larger penalty enlarges the step's error (docs/capsule.md).
pub fn grad_div_pa_s(scene: &Scene) -> f64 {
    let mu = scene.fluid.viscosity_pa_s;
    match scene.numerics.grad_div {
        GradDivChoice::Factor(g) => g * mu,
        GradDivChoice::Auto => {
            let s = stiffness_numbers(scene).into_iter().fold(0.0, f64::max);
            if s >= GRAD_DIV_STIFFNESS {
                GRAD_DIV_COEFFICIENT * s * mu
            } else {
                GRAD_DIV_FLOOR * mu
            }
        }
    }
}

/// A capsule's equivalent radius (m).
fn radius(shape: &ShapeSpec) -> f64 {
    match *shape {
        ShapeSpec::Circle { diameter_mm } | ShapeSpec::Biconcave { diameter_mm } => 0.5e-3 * diameter_mm,
        ShapeSpec::Ellipse { major_axis_mm, minor_axis_mm, .. } => 0.5e-3 * (major_axis_mm * minor_axis_mm).sqrt(),
    }
}

/// The largest speed expected (m/s), the smallest row's height and column's width (m) and the flow rate per unit
/// depth (m^2/s) of `scene`.
fn velocity_sizes_and_flow_rate(scene: &Scene) -> (f64, f64, f64, f64) {
    let geometry = scene.channel.geometry();
    let (nx, ny) = scene.numerics.mesh.elements();
    let grading = scene.numerics.mesh.grading;
    let gap_m = 2.0 * geometry.half_height_m(geometry.throat_centre_m);
    // The smallest row (at the walls) and column (in the throat) of a graded mesh.
    let rows = grading.node_rows(2 * ny + 1);
    let columns = grading.node_columns(&geometry, 2 * nx + 1);
    let row = if grading.wall_ratio == 1.0 { gap_m / ny as f64 } else { 0.5 * gap_m * (rows[2] - rows[0]) };
    let column = if grading.throat_ratio == 1.0 {
        geometry.length_m / nx as f64
    } else {
        columns.windows(3).step_by(2).map(|w| w[2] - w[0]).fold(f64::INFINITY, f64::min)
    };
    let q = scene.inflow.mean_velocity_m_per_s(geometry.height_m) * geometry.height_m;
    let walls = scene.walls.top_velocity_m_per_s().abs().max(scene.walls.bottom_velocity_m_per_s().abs());
    ((1.5 * q / gap_m).max(walls), row, column, q)
}

/// The step (s): the fixed step, or the adaptive step's largest.
fn step(scene: &Scene) -> Option<f64> {
    Some(match scene.numerics.time_step {
        TimeStepSpec::Fixed { dt_s } => dt_s,
        TimeStepSpec::Adaptive { max_dt_s, .. } => max_dt_s,
    })
}

/// `dt U^2 / nu` of the scene's step, whether or not it has inertia (for the plan's choice of scheme).
pub fn convection_number(scene: &Scene) -> Option<f64> {
    let (velocity, ..) = velocity_sizes_and_flow_rate(scene);
    let nu = scene.fluid.viscosity_pa_s / scene.fluid.density_kg_per_m3;
    step(scene).map(|dt| dt * velocity * velocity / nu)
}

/// Each capsule's Ohnesorge number and relaxation speed (m/s), see the module docs.
fn relaxation_speeds(scene: &Scene) -> Vec<(f64, f64)> {
    let (mu, rho) = (scene.fluid.viscosity_pa_s, scene.fluid.density_kg_per_m3);
    scene
        .capsules
        .iter()
        .map(|c| {
            let membrane = Membrane::from_spec(c);
            let radius = (membrane.enclosed_area() / std::f64::consts::PI).sqrt();
            let rest_tension = StretchLaw::from_spec(&c.membrane).tension(1.0);
            if rest_tension <= 0.0 {
                return (f64::INFINITY, 0.0);
            }
            // A polygon of a circle has a deformation of round-off.
            let deformation =
                Some(membrane.diagnostics().taylor_deformation.abs()).filter(|d| *d > 1e-9).unwrap_or(0.0);
            let speed = (rest_tension / mu).min((rest_tension / (rho * radius)).sqrt());
            (mu / (rho * rest_tension * radius).sqrt(), deformation * speed)
        })
        .collect()
}

/// `dt U_r^2 / nu` of the scene's fastest relaxing capsule, whether or not it has inertia (for the plan's
/// choice of scheme); `None` without a step.
pub fn relaxation_number(scene: &Scene) -> Option<f64> {
    relaxation_convection(scene, &relaxation_speeds(scene))
}

/// `dt U_r^2 / nu` of the fastest of the capsules' `(Ohnesorge, relaxation speed)` of `scene`.
fn relaxation_convection(scene: &Scene, relaxation: &[(f64, f64)]) -> Option<f64> {
    let speed = relaxation.iter().map(|r| r.1).fold(0.0, f64::max);
    let nu = scene.fluid.viscosity_pa_s / scene.fluid.density_kg_per_m3;
    step(scene).map(|dt| dt * speed * speed / nu)
}
