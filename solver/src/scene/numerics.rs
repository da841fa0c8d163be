//! The `numerics` part of a scene file: mesh, time stepping, the nonlinear solver and the coupling, and their
//! checks.

use serde::{Deserialize, Serialize};

use super::check::{kebab, num, Checker};
use super::tagged::TaggedFields;
use super::{MAX_ELEMENTS, MAX_END_TIME_S, MAX_GRADING_RATIO, MAX_REFINEMENT, MIN_THROAT_ELEMENTS, PAPER_ELEMENTS};
use crate::geometry::ChannelGeometry;
use crate::mesh::Grading;

/// How fluid and capsule membranes are coupled within a time step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CouplingKind {
    /// Membrane forces from the start of the step (`"explicit"`): cheap, but needs small steps for stiff membranes.
    Explicit,
    /// Membrane forces at the end of the step, solved with the flow (`"implicit"`).
    #[default]
    Implicit,
}

/// Mesh, time stepping and solver settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct NumericsSpec {
    /// The fluid mesh; the paper's 52 × 13 elements by default.
    pub mesh: MeshSpec,
    /// Time-step control; adaptive by default.
    pub time_step: TimeStepSpec,
    /// Simulated time (s); 1 s by default.
    pub end_time_s: f64,
    /// The nonlinear solver in each time step.
    pub nonlinear: NonlinearSpec,
    /// Fluid–membrane coupling; implicit by default.
    pub coupling: CouplingKind,
    /// Range of the membrane-wall repulsion in micrometres, the same along the whole channel and on every mesh;
    /// by default (neither this nor `wall_contact_range` given) `1 / 26` of the throat's gap, 16.5 um in the
    /// paper's channel ([`DEFAULT_WALL_CONTACT_GAP_FRACTION`]). See `coupling::contact`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_contact_range_um: Option<f64>,
    /// Range of the membrane-wall repulsion in heights of the local row of elements at the wall
    /// (dimensionless), instead of micrometres; 0 turns the repulsion off. A range tied to the mesh shrinks with
    /// the elements, so the peak dp does not converge under refinement (`docs/capsule.md`); None by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_contact_range: Option<f64>,
    /// Grad-div stabilisation in the elements the membranes cross, `gamma (div u, div v)` with `gamma` as a
    /// multiple of the viscosity (dimensionless, >= 0; 0 turns it off), or `"auto"` (the default) for the plan's
    /// choice, `crate::plan::scales::grad_div_pa_s`. It keeps a stiff membrane impermeable: see `crate::coupling::step`.
    pub grad_div: GradDivChoice,
    /// Factorise the whole coupled matrix at every step (`true`) instead of eliminating the fluid's part once,
    /// slab by slab, and factorising only the window of element columns the membranes cross (the default, for
    /// fixed steps; `crate::linalg::slabs`). Both give the same solution to round-off; this is for comparing
    /// their cost (`capflow bench capsule`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub whole_matrix: bool,
}

/// The grad-div stabilisation asked for: the plan's choice, or `gamma / mu`. Written as `"auto"` or a number.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum GradDivChoice {
    /// The plan chooses (`"auto"`).
    #[default]
    Auto,
    /// `gamma / mu` (dimensionless).
    Factor(f64),
}

impl Serialize for GradDivChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            GradDivChoice::Auto => s.serialize_str("auto"),
            GradDivChoice::Factor(g) => s.serialize_f64(*g),
        }
    }
}

impl<'de> Deserialize<'de> for GradDivChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = GradDivChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"auto\" or a number (gamma / mu)")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<GradDivChoice, E> {
                if v == "auto" {
                    Ok(GradDivChoice::Auto)
                } else {
                    Err(E::custom(format!("expected \"auto\" or a number (gamma / mu), got \"{v}\"")))
                }
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<GradDivChoice, E> {
                Ok(GradDivChoice::Factor(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<GradDivChoice, E> {
                Ok(GradDivChoice::Factor(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<GradDivChoice, E> {
                Ok(GradDivChoice::Factor(v as f64))
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The largest membrane-wall repulsion range in micrometres: a tenth of a millimetre, beyond any film a capsule
/// slides on in these channels.
pub const MAX_WALL_CONTACT_RANGE_UM: f64 = 100.0;

/// The default range of the membrane-wall repulsion as a fraction of the throat's gap: 16.5 um in the paper's
/// channel, half the paper mesh's element height at the throat's centre, where the range in element heights
/// was set before the range had a length (`docs/capsule.md`, "The wall contact model", for the peak's
/// dependence on it).
pub const DEFAULT_WALL_CONTACT_GAP_FRACTION: f64 = 1.0 / 26.0;

/// The reach of the membrane-wall repulsion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactRange {
    /// A length (m), the same along the channel and on every mesh.
    Metres(f64),
    /// A number of heights of the local row of elements at the wall (dimensionless).
    ElementHeights(f64),
}

impl Default for NumericsSpec {
    fn default() -> Self {
        NumericsSpec {
            mesh: MeshSpec::default(),
            time_step: TimeStepSpec::default(),
            end_time_s: 1.0,
            nonlinear: NonlinearSpec::default(),
            coupling: CouplingKind::default(),
            wall_contact_range_um: None,
            wall_contact_range: None,
            grad_div: GradDivChoice::Auto,
            whole_matrix: false,
        }
    }
}

impl NumericsSpec {
    /// The membrane-wall repulsion's range: in metres (given in micrometres, or the default fraction of the throat's
    /// gap), or in element heights when the scene asks so; `None` when turned off.
    pub fn wall_contact_range(&self, geometry: &ChannelGeometry) -> Option<ContactRange> {
        match (self.wall_contact_range, self.wall_contact_range_um) {
            (Some(r), _) if r <= 0.0 => None,
            (Some(r), _) => Some(ContactRange::ElementHeights(r)),
            (None, Some(um)) => Some(ContactRange::Metres(um * 1e-6)),
            (None, None) => Some(ContactRange::Metres(
                DEFAULT_WALL_CONTACT_GAP_FRACTION * 2.0 * geometry.half_height_m(geometry.throat_centre_m),
            )),
        }
    }

    pub(super) fn check(&self, c: &mut Checker, channel: Option<&ChannelGeometry>) {
        self.mesh.check(c, channel);
        if let Some(range) = self.wall_contact_range {
            c.num(
                "numerics.wall_contact_range",
                range,
                |v| (0.0..=4.0).contains(&v),
                "must be in [0, 4] (element heights; 0 turns the wall repulsion off)",
            );
        }
        if let Some(um) = self.wall_contact_range_um {
            if c.num(
                "numerics.wall_contact_range_um",
                um,
                |v| v > 0.0 && v <= MAX_WALL_CONTACT_RANGE_UM,
                format!("must be in (0, {}] (micrometres)", num(MAX_WALL_CONTACT_RANGE_UM)),
            ) {
                if let Some(range) = self.wall_contact_range {
                    c.push(
                        "numerics.wall_contact_range_um",
                        num(um),
                        format!(
                            "give the range either in micrometres or in element heights, not both \
                             (numerics.wall_contact_range = {})",
                            num(range)
                        ),
                    );
                }
            }
        }
        if let GradDivChoice::Factor(g) = self.grad_div {
            c.num(
                "numerics.grad_div",
                g,
                |v| (0.0..=1e9).contains(&v),
                "must be \"auto\" or in [0, 1e9] (gamma / mu; 0 turns the grad-div stabilisation off)",
            );
        }
        let end_time = c.num(
            "numerics.end_time_s",
            self.end_time_s,
            |v| v > 0.0 && v <= MAX_END_TIME_S,
            format!("must be in (0, {}] (s)", num(MAX_END_TIME_S)),
        );
        match &self.time_step {
            TimeStepSpec::Fixed { dt_s } => {
                if c.num("numerics.time_step.dt_s", *dt_s, |v| v > 0.0, "must be > 0 (s)")
                    && end_time
                    && *dt_s > self.end_time_s
                {
                    c.push(
                        "numerics.time_step.dt_s",
                        num(*dt_s),
                        format!("must be <= numerics.end_time_s = {} s", num(self.end_time_s)),
                    );
                }
            }
            TimeStepSpec::Adaptive { tolerance, initial_dt_s, min_dt_s, max_dt_s } => {
                c.num(
                    "numerics.time_step.tolerance",
                    *tolerance,
                    |v| v > 0.0 && v < 1.0,
                    "must be in (0, 1) (relative local error per step)",
                );
                let min = c.num("numerics.time_step.min_dt_s", *min_dt_s, |v| v > 0.0, "must be > 0 (s)");
                let mut initial = c.finite("numerics.time_step.initial_dt_s", *initial_dt_s);
                let max = c.finite("numerics.time_step.max_dt_s", *max_dt_s);
                if min && initial && initial_dt_s < min_dt_s {
                    initial = false;
                    c.push(
                        "numerics.time_step.initial_dt_s",
                        num(*initial_dt_s),
                        format!("must be >= numerics.time_step.min_dt_s = {} s", num(*min_dt_s)),
                    );
                }
                if max && initial && max_dt_s < initial_dt_s {
                    c.push(
                        "numerics.time_step.max_dt_s",
                        num(*max_dt_s),
                        format!("must be >= numerics.time_step.initial_dt_s = {} s", num(*initial_dt_s)),
                    );
                }
            }
        }
        let n = &self.nonlinear;
        c.num(
            "numerics.nonlinear.tolerance",
            n.tolerance,
            |v| v > 0.0 && v < 1.0,
            "must be in (0, 1) (relative residual)",
        );
        c.int("numerics.nonlinear.max_iterations", n.max_iterations as usize, 1, Some(100), "iterations per step");
    }
}

/// A named mesh resolution, relative to the paper's mesh of 52 elements along the channel and 13 across.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Resolution {
    /// The paper's mesh, 52 × 13 (`"paper"`).
    Paper,
    /// Twice as fine in each direction, 104 × 26 (`"paper-x2"`).
    PaperX2,
    /// Four times as fine, 208 × 52 (`"paper-x4"`).
    PaperX4,
    /// Eight times as fine, 416 × 104 (`"paper-x8"`).
    PaperX8,
}

impl Resolution {
    /// Elements (along, across) of this resolution, before `refinement`.
    pub fn elements(self) -> (usize, usize) {
        let k = match self {
            Resolution::Paper => 1,
            Resolution::PaperX2 => 2,
            Resolution::PaperX4 => 4,
            Resolution::PaperX8 => 8,
        };
        (PAPER_ELEMENTS.0 * k, PAPER_ELEMENTS.1 * k)
    }
}

/// The fluid mesh: a named resolution or explicit element counts, times a refinement factor.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MeshSpec {
    /// A named resolution; excludes `elements_along` and `elements_across`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resolution: Option<Resolution>,
    /// Elements along the channel (x); 52 when not given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub elements_along: Option<usize>,
    /// Elements across the channel (y); 13 when not given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub elements_across: Option<usize>,
    /// Factor applied to both counts, 1 to 16; 1 by default.
    pub refinement: usize,
    /// Rows packed towards the walls, columns towards the throat ([`crate::mesh::grading`]); uniform by default.
    #[serde(skip_serializing_if = "Grading::is_uniform")]
    pub grading: Grading,
}

impl Default for MeshSpec {
    fn default() -> Self {
        MeshSpec {
            resolution: None,
            elements_along: None,
            elements_across: None,
            refinement: 1,
            grading: Grading::UNIFORM,
        }
    }
}

impl MeshSpec {
    /// Elements (along, across) of the mesh, refinement included. Saturates instead of overflowing, so an
    /// absurd count is caught by validation rather than wrapping around.
    pub fn elements(&self) -> (usize, usize) {
        let (nx, ny) = match self.resolution {
            Some(r) => r.elements(),
            None => (self.elements_along.unwrap_or(PAPER_ELEMENTS.0), self.elements_across.unwrap_or(PAPER_ELEMENTS.1)),
        };
        (nx.saturating_mul(self.refinement), ny.saturating_mul(self.refinement))
    }

    /// The mesh of `geometry` this spec describes.
    pub fn build(&self, geometry: &ChannelGeometry) -> crate::mesh::Mesh {
        let (nx, ny) = self.elements();
        crate::mesh::Mesh::graded(geometry, nx, ny, self.grading)
    }

    fn check(&self, c: &mut Checker, channel: Option<&ChannelGeometry>) {
        let mut ok = true;
        if let Some(resolution) = self.resolution {
            if self.elements_along.is_some() || self.elements_across.is_some() {
                ok = false;
                c.push(
                    "numerics.mesh.resolution",
                    kebab(&resolution),
                    "give either resolution or elements_along/elements_across, not both",
                );
            }
        }
        if let Some(n) = self.elements_along {
            ok &= c.int("numerics.mesh.elements_along", n, 2, None, "elements along the channel");
        }
        if let Some(n) = self.elements_across {
            ok &= c.int("numerics.mesh.elements_across", n, 2, None, "elements across the channel");
        }
        ok &= c.int("numerics.mesh.refinement", self.refinement, 1, Some(MAX_REFINEMENT), "factor on both counts");
        for (field, ratio) in [
            ("numerics.mesh.grading.wall_ratio", self.grading.wall_ratio),
            ("numerics.mesh.grading.throat_ratio", self.grading.throat_ratio),
        ] {
            ok &= c.num(
                field,
                ratio,
                |r| (1.0..=MAX_GRADING_RATIO).contains(&r),
                format!("must be in [1, {MAX_GRADING_RATIO}] (largest element size over smallest; 1 is uniform)"),
            );
        }
        if !ok {
            // The derived checks below would only repeat the problem in other words.
            return;
        }
        let (nx, ny) = self.elements();
        let total = nx.saturating_mul(ny);
        if total > MAX_ELEMENTS {
            let (fx, fy) = (nx as f64, ny as f64);
            let velocity = 2.0 * (2.0 * fx + 1.0) * (2.0 * fy + 1.0);
            let pressure = 3.0 * fx * fy;
            c.push(
                "numerics.mesh",
                format!("{nx} x {ny} elements"),
                format!(
                    "must have at most {MAX_ELEMENTS} elements; this one has {total}, about {velocity:.0} velocity \
                     and {pressure:.0} pressure unknowns, which would not fit in memory"
                ),
            );
        }
        if let Some(g) = channel.filter(|g| !g.is_straight()) {
            let across_throat = nx as f64 * g.throat_length_m / g.length_m;
            if across_throat < MIN_THROAT_ELEMENTS {
                c.push(
                    "numerics.mesh",
                    format!("{nx} elements along"),
                    format!(
                        "mesh too coarse to resolve the throat: {} elements along the throat (elements along × \
                         throat length / channel length), need at least {MIN_THROAT_ELEMENTS}",
                        num((across_throat * 100.0).round() / 100.0)
                    ),
                );
            }
        }
    }
}

/// Time-step control. In the file an object tagged by `kind`: `{"kind": "fixed", "dt_s": 0.001}` or
/// `{"kind": "adaptive", "tolerance": 1e-4}` (missing adaptive fields take their defaults).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "RawTimeStep")]
pub enum TimeStepSpec {
    /// A constant step.
    Fixed {
        /// Time step (s).
        dt_s: f64,
    },
    /// A step chosen from an estimate of the local time-integration error.
    Adaptive {
        /// Accepted relative local error per step (dimensionless), 1e-4 by default.
        tolerance: f64,
        /// First step (s), 1e-4 s by default.
        initial_dt_s: f64,
        /// Smallest step before giving up (s), 1e-7 s by default.
        min_dt_s: f64,
        /// Largest step (s), 1e-2 s by default.
        max_dt_s: f64,
    },
}

/// Defaults of the adaptive step: tolerance, initial, smallest and largest step (s).
const ADAPTIVE_DEFAULTS: [f64; 4] = [1e-4, 1e-4, 1e-7, 1e-2];

impl Default for TimeStepSpec {
    fn default() -> Self {
        let [tolerance, initial_dt_s, min_dt_s, max_dt_s] = ADAPTIVE_DEFAULTS;
        TimeStepSpec::Adaptive { tolerance, initial_dt_s, min_dt_s, max_dt_s }
    }
}

/// The `kind` tag of [`TimeStepSpec`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum TimeStepKind {
    Fixed,
    Adaptive,
}

/// Every kind's fields, read flat (see [`super::tagged`]).
#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = r#"a time-step object such as {"kind": "fixed", "dt_s": 0.001}"#)]
struct RawTimeStep {
    kind: TimeStepKind,
    dt_s: Option<f64>,
    tolerance: Option<f64>,
    initial_dt_s: Option<f64>,
    min_dt_s: Option<f64>,
    max_dt_s: Option<f64>,
}

impl TryFrom<RawTimeStep> for TimeStepSpec {
    type Error = String;

    fn try_from(raw: RawTimeStep) -> Result<Self, String> {
        let fields = [
            ("dt_s", raw.dt_s),
            ("tolerance", raw.tolerance),
            ("initial_dt_s", raw.initial_dt_s),
            ("min_dt_s", raw.min_dt_s),
            ("max_dt_s", raw.max_dt_s),
        ];
        Ok(match raw.kind {
            TimeStepKind::Fixed => {
                let f = TaggedFields::of_kind("fixed", &["dt_s"], &fields)?;
                TimeStepSpec::Fixed { dt_s: f.required("dt_s")? }
            }
            TimeStepKind::Adaptive => {
                let own = ["tolerance", "initial_dt_s", "min_dt_s", "max_dt_s"];
                let f = TaggedFields::of_kind("adaptive", &own, &fields)?;
                let [tolerance, initial_dt_s, min_dt_s, max_dt_s] =
                    std::array::from_fn(|i| f.or(own[i], ADAPTIVE_DEFAULTS[i]));
                TimeStepSpec::Adaptive { tolerance, initial_dt_s, min_dt_s, max_dt_s }
            }
        })
    }
}

/// The scheme that solves the nonlinear system of each time step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NonlinearScheme {
    /// Full Newton iteration (`"newton"`).
    #[default]
    Newton,
    /// One linear solve per step, the nonlinear terms linearised about the previous step (`"linearly-implicit"`).
    LinearlyImplicit,
    /// The convective term explicit, at the velocity extrapolated from the last two steps, the rest implicit
    /// (`"semi-implicit"`, the IMEX BDF2 scheme): second order like the others, and the matrix of every step is
    /// the symmetric Stokes one, `a0/dt M + S` (plus the membrane's symmetric stiffness), factorised `L D L^T` at
    /// a third of an LU's cost and, without capsules and at a fixed step, once for the whole run. Stable while
    /// the viscous term dominates (`dt |u|^2 / nu` of order one or less; at the paper's Re ~ 2 that allows
    /// steps of ~30 ms).
    SemiImplicit,
}

impl NonlinearScheme {
    /// The scheme's name in a scene file.
    pub fn name(&self) -> &'static str {
        match self {
            NonlinearScheme::Newton => "newton",
            NonlinearScheme::LinearlyImplicit => "linearly-implicit",
            NonlinearScheme::SemiImplicit => "semi-implicit",
        }
    }
}

/// The scheme a scene asks for: one of the schemes, or `"auto"`, the plan's choice from the scene's numbers
/// ([`crate::plan::Scales`]): with inertia in a time loop, the semi-implicit scheme while its explicit
/// convection is within its limit (`dt U^2 / nu` at most [`crate::plan::scales::SEMI_IMPLICIT_LIMIT`]), the
/// linearly implicit one beyond; Newton when a capsule relaxes from its initial shape faster than that limit
/// allows ([`crate::plan::scales`]), and otherwise (a steady solve, Stokes flow).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SchemeChoice {
    /// The plan chooses (`"auto"`).
    Auto,
    /// Full Newton iteration (`"newton"`), the default.
    #[default]
    Newton,
    /// One linear solve per step (`"linearly-implicit"`).
    LinearlyImplicit,
    /// The convective term explicit (`"semi-implicit"`).
    SemiImplicit,
}

impl SchemeChoice {
    /// The scheme asked for, `None` for the plan's choice.
    pub fn scheme(self) -> Option<NonlinearScheme> {
        match self {
            SchemeChoice::Auto => None,
            SchemeChoice::Newton => Some(NonlinearScheme::Newton),
            SchemeChoice::LinearlyImplicit => Some(NonlinearScheme::LinearlyImplicit),
            SchemeChoice::SemiImplicit => Some(NonlinearScheme::SemiImplicit),
        }
    }
}

/// The nonlinear solver of each time step.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct NonlinearSpec {
    /// Scheme; Newton by default, `"auto"` for the plan's choice.
    pub scheme: SchemeChoice,
    /// Relative residual at which the iteration stops (dimensionless), 1e-8 by default.
    pub tolerance: f64,
    /// Newton's (and the coupled step's) iterations allowed per step before the step is rejected, 20 by default.
    /// A flow without capsules first iterates on the factor of its linear part, with a limit of its own
    /// (`crate::fluid::solve::DEFECT_CORRECTION_ITERATIONS`), and hands over to Newton where that does not
    /// contract.
    pub max_iterations: u32,
}

impl Default for NonlinearSpec {
    fn default() -> Self {
        NonlinearSpec { scheme: SchemeChoice::default(), tolerance: 1e-8, max_iterations: 20 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_elements() {
        let mesh = |resolution, along, across, refinement| MeshSpec {
            resolution,
            elements_along: along,
            elements_across: across,
            refinement,
            grading: Grading::UNIFORM,
        };
        assert_eq!(MeshSpec::default().elements(), (52, 13));
        assert_eq!(mesh(Some(Resolution::PaperX4), None, None, 1).elements(), (208, 52));
        assert_eq!(mesh(Some(Resolution::PaperX8), None, None, 2).elements(), (832, 208));
        assert_eq!(mesh(None, Some(30), None, 3).elements(), (90, 39));
        assert_eq!(mesh(None, Some(usize::MAX), Some(2), 16).elements().0, usize::MAX);
        let json = serde_json::to_string(&mesh(Some(Resolution::PaperX2), None, None, 1)).unwrap();
        assert_eq!(json, r#"{"resolution":"paper-x2","refinement":1}"#);
    }
}
