//! The scene file: a JSON description of one simulation (channel, fluid, inflow, numerics, output, capsules).
//!
//! Lengths in the file are in millimetres and times in seconds; every field carries its unit in its name
//! (`height_mm`, `time_s`, `viscosity_pa_s`, `density_kg_per_m3`, `modulus_n_per_m`). The solver works in SI
//! units and reads the scene through the conversion methods (`*_m()`, `*_m_per_s()`, [`ChannelSpec::geometry`]).
//!
//! Only `version`, `channel`, `fluid` and `inflow` are required; everything else has a default. A minimal file:
//!
//! ```json
//! {
//!   "version": 1,
//!   "name": "one-capsule",
//!   "channel": {
//!     "height_mm": 1.0,
//!     "length_mm": 4.5,
//!     "constriction_ratio": 0.43,
//!     "throat": { "shape": "cosine", "centre_mm": 1.5, "length_mm": 1.0 }
//!   },
//!   "fluid": { "density_kg_per_m3": 1000.0, "viscosity_pa_s": 0.001 },
//!   "inflow": { "flow_rate_mm2_per_s": 2.0845, "ramp": { "kind": "parabolic", "time_s": 0.2 } },
//!   "numerics": { "mesh": { "resolution": "paper" }, "time_step": { "kind": "fixed", "dt_s": 0.001 } },
//!   "capsules": [
//!     {
//!       "shape": { "kind": "circle", "diameter_mm": 0.3 },
//!       "centre_mm": [0.6, 0.0],
//!       "membrane": { "law": "paper", "modulus_n_per_m": 0.05 }
//!     }
//!   ]
//! }
//! ```
//!
//! [`Scene::from_json_str`] parses and validates. A file that is not valid JSON, or does not match the types,
//! gives one [`SceneError`] naming the JSON path (`channel.throat.centre_mm`) with line and column; unknown fields
//! are rejected everywhere, including inside the tagged `time_step` and `shape` objects, so a misspelt optional
//! field cannot silently fall back to its default. A file that parses is then checked as a whole and *every*
//! problem is reported, each naming the field, the offending value and the allowed range.

use std::fmt::{self, Display, Write as _};

use serde::{Deserialize, Serialize};

use crate::geometry::{ChannelGeometry, ThroatShape};

/// The scene-file format version this build reads and writes.
pub const SCENE_VERSION: u32 = 1;

/// The largest mesh accepted (elements along × across, after refinement). Beyond it the sparse system
/// (about `2(2nx+1)(2ny+1)` velocity and `3 nx ny` pressure unknowns) no longer fits in memory.
pub const MAX_ELEMENTS: usize = 100_000;

/// The largest accepted `numerics.end_time_s` (s); anything longer is taken for a typo.
pub const MAX_END_TIME_S: f64 = 1e4;

/// The largest accepted `numerics.mesh.refinement` factor.
pub const MAX_REFINEMENT: usize = 16;

/// The fewest elements that must lie along the throat for its wall profile to be resolved.
pub const MIN_THROAT_ELEMENTS: f64 = 4.0;

/// Elements along and across the channel in the paper's mesh (Roca, Menezes, Carvalho).
pub const PAPER_ELEMENTS: (usize, usize) = (52, 13);

/// Points on a capsule outline when checking that it fits in the channel and does not overlap another one.
const CHECK_POINTS: usize = 256;

/// Millimetres per metre. Dividing by it (rather than multiplying by 1e-3) gives the correctly rounded metre
/// value, so 4.5 mm becomes exactly the double nearest 0.0045 m.
const MM_PER_M: f64 = 1e3;

// ---------------------------------------------------------------------------------------------------------
// Scene
// ---------------------------------------------------------------------------------------------------------

/// One simulation: the whole content of a scene file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Format version of the file; must equal [`SCENE_VERSION`].
    pub version: u32,
    /// Short name of the scene, e.g. for output folders (free text).
    #[serde(default)]
    pub name: String,
    /// What the scene shows and where its parameters come from (free text).
    #[serde(default)]
    pub description: String,
    /// The channel's walls (mm).
    pub channel: ChannelSpec,
    /// The suspending fluid.
    pub fluid: FluidSpec,
    /// The flow imposed at the inlet.
    pub inflow: InflowSpec,
    /// Tangential speeds of the walls (mm/s); still by default.
    #[serde(default)]
    pub walls: WallsSpec,
    /// Mesh, time stepping and solver settings.
    #[serde(default)]
    pub numerics: NumericsSpec,
    /// What is written and how often.
    #[serde(default)]
    pub output: OutputSpec,
    /// The capsules initially in the channel; none by default.
    #[serde(default)]
    pub capsules: Vec<CapsuleSpec>,
}

impl Scene {
    /// Parses a scene file and validates it, reporting every problem found.
    pub fn from_json_str(text: &str) -> Result<Scene, SceneErrors> {
        let scene = parse(text).map_err(|e| SceneErrors(vec![e]))?;
        scene.validate()?;
        Ok(scene)
    }

    /// The scene as pretty JSON (2-space indent), every field written out; parsing it gives back `self`.
    pub fn to_json_pretty(&self) -> String {
        // Only maps with non-string keys or failing custom `Serialize` impls can make serde_json fail, and the
        // scene has neither; the fallback keeps this total without a panic path.
        serde_json::to_string_pretty(self)
            .unwrap_or_else(|e| serde_json::json!({ "serialization_error": e.to_string() }).to_string())
    }

    /// Checks the scene's values against each other and against what the solver can handle, collecting all
    /// problems rather than stopping at the first.
    pub fn validate(&self) -> Result<(), SceneErrors> {
        let mut c = Checker::default();
        if self.version != SCENE_VERSION {
            c.push(
                "version",
                self.version,
                format!("must be {SCENE_VERSION} (the only scene format this build reads)"),
            );
        }
        let channel = self.channel.check(&mut c);
        self.fluid.check(&mut c);
        self.inflow.check(&mut c);
        self.walls.check(&mut c);
        self.numerics.check(&mut c, channel.as_ref());
        self.output.check(&mut c);
        let outlines: Vec<Option<Vec<[f64; 2]>>> =
            self.capsules.iter().enumerate().map(|(i, capsule)| capsule.check(&mut c, i, channel.as_ref())).collect();
        check_overlaps(&mut c, &self.capsules, &outlines);
        c.finish()
    }
}

/// Deserializes without validating, so that a type error can name its JSON path and position.
fn parse(text: &str) -> Result<Scene, SceneError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let scene: Scene = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        SceneError::from_json(path, e.inner())
    })?;
    // Catches text after the closing brace, e.g. two scenes pasted into one file.
    de.end().map_err(|e| SceneError::from_json(String::new(), &e))?;
    Ok(scene)
}

// ---------------------------------------------------------------------------------------------------------
// Channel
// ---------------------------------------------------------------------------------------------------------

/// The channel's walls: a straight channel with one smooth throat (mm).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelSpec {
    /// Inlet height `H` (mm): the gap between the walls away from the throat.
    pub height_mm: f64,
    /// Channel length `L` (mm), inlet to outlet.
    pub length_mm: f64,
    /// Throat gap / inlet height, in (0, 1]; 1 is a straight channel (dimensionless).
    pub constriction_ratio: f64,
    /// Where the throat is and how its walls look.
    pub throat: ThroatSpec,
}

impl ChannelSpec {
    /// Inlet height `H` (m).
    pub fn height_m(&self) -> f64 {
        self.height_mm / MM_PER_M
    }

    /// Channel length `L` (m).
    pub fn length_m(&self) -> f64 {
        self.length_mm / MM_PER_M
    }

    /// The wall profile in SI metres.
    pub fn geometry(&self) -> ChannelGeometry {
        ChannelGeometry {
            height_m: self.height_m(),
            length_m: self.length_m(),
            constriction_ratio: self.constriction_ratio,
            throat_centre_m: self.throat.centre_m(),
            throat_length_m: self.throat.length_m(),
            throat_shape: self.throat.shape,
        }
    }

    /// Checks the channel; returns its geometry when all of it is valid, for the checks that depend on it.
    fn check(&self, c: &mut Checker) -> Option<ChannelGeometry> {
        let height = c.num("channel.height_mm", self.height_mm, |v| v > 0.0, "must be > 0 (inlet height, mm)");
        let length = c.num("channel.length_mm", self.length_mm, |v| v > 0.0, "must be > 0 (inlet to outlet, mm)");
        let ratio = c.num(
            "channel.constriction_ratio",
            self.constriction_ratio,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1] (throat gap / inlet height)",
        );
        let t = &self.throat;
        let centre = c.finite("channel.throat.centre_mm", t.centre_mm);
        let throat_length =
            c.num("channel.throat.length_mm", t.length_mm, |v| v > 0.0, "must be > 0 (throat length, mm)");
        let mut fits = true;
        if centre && throat_length && length {
            let (start, end) = (t.centre_mm - 0.5 * t.length_mm, t.centre_mm + 0.5 * t.length_mm);
            let value = format!("centre_mm {}, length_mm {}", num(t.centre_mm), num(t.length_mm));
            if start < 0.0 {
                fits = false;
                c.push(
                    "channel.throat",
                    &value,
                    format!(
                        "the throat starts at centre_mm - length_mm/2 = {} mm, must be >= 0 (the inlet)",
                        num(start)
                    ),
                );
            }
            if end > self.length_mm {
                fits = false;
                c.push(
                    "channel.throat",
                    &value,
                    format!(
                        "the throat ends at centre_mm + length_mm/2 = {} mm, must be <= channel.length_mm = {} mm \
                         (the outlet)",
                        num(end),
                        num(self.length_mm)
                    ),
                );
            }
        }
        (height && length && ratio && centre && throat_length && fits).then(|| self.geometry())
    }
}

fn default_throat_shape() -> ThroatShape {
    ThroatShape::Cosine
}

/// The throat: where the channel narrows to `constriction_ratio × height_mm` (mm).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThroatSpec {
    /// Wall profile in the throat; `"cosine"` by default.
    #[serde(default = "default_throat_shape")]
    pub shape: ThroatShape,
    /// Distance of the narrowest point from the inlet (mm).
    pub centre_mm: f64,
    /// Length over which the walls depart from the inlet height (mm).
    pub length_mm: f64,
}

impl ThroatSpec {
    /// Distance of the narrowest point from the inlet (m).
    pub fn centre_m(&self) -> f64 {
        self.centre_mm / MM_PER_M
    }

    /// Throat length (m).
    pub fn length_m(&self) -> f64 {
        self.length_mm / MM_PER_M
    }
}

// ---------------------------------------------------------------------------------------------------------
// Fluid, inflow, walls
// ---------------------------------------------------------------------------------------------------------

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
    fn check(&self, c: &mut Checker) {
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

    fn check(&self, c: &mut Checker) {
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

    fn check(&self, c: &mut Checker) {
        c.finite("walls.top_velocity_mm_per_s", self.top_velocity_mm_per_s);
        c.finite("walls.bottom_velocity_mm_per_s", self.bottom_velocity_mm_per_s);
    }
}

// ---------------------------------------------------------------------------------------------------------
// Numerics
// ---------------------------------------------------------------------------------------------------------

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
    /// Range of the membrane-wall repulsion, in local element heights across the channel (dimensionless);
    /// 0.5 by default, 0 turns it off. See `coupling::contact`.
    pub wall_contact_range: f64,
}

impl Default for NumericsSpec {
    fn default() -> Self {
        NumericsSpec {
            mesh: MeshSpec::default(),
            time_step: TimeStepSpec::default(),
            end_time_s: 1.0,
            nonlinear: NonlinearSpec::default(),
            coupling: CouplingKind::default(),
            wall_contact_range: 0.5,
        }
    }
}

impl NumericsSpec {
    fn check(&self, c: &mut Checker, channel: Option<&ChannelGeometry>) {
        self.mesh.check(c, channel);
        c.num(
            "numerics.wall_contact_range",
            self.wall_contact_range,
            |v| (0.0..=4.0).contains(&v),
            "must be in [0, 4] (element heights; 0 turns the wall repulsion off)",
        );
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
}

impl Default for MeshSpec {
    fn default() -> Self {
        MeshSpec { resolution: None, elements_along: None, elements_across: None, refinement: 1 }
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

// serde buffers an internally tagged enum before choosing the variant, which loses the JSON path and position
// of errors inside it; reading all variants' fields into one flat struct keeps both, and the conversion then
// rejects fields that belong to another kind.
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
        match raw.kind {
            TimeStepKind::Fixed => {
                let kind = "fixed";
                reject_fields(
                    kind,
                    "`dt_s`",
                    &[
                        ("tolerance", raw.tolerance),
                        ("initial_dt_s", raw.initial_dt_s),
                        ("min_dt_s", raw.min_dt_s),
                        ("max_dt_s", raw.max_dt_s),
                    ],
                )?;
                Ok(TimeStepSpec::Fixed { dt_s: required(kind, "dt_s", raw.dt_s)? })
            }
            TimeStepKind::Adaptive => {
                reject_fields(
                    "adaptive",
                    "`tolerance`, `initial_dt_s`, `min_dt_s` or `max_dt_s`",
                    &[("dt_s", raw.dt_s)],
                )?;
                Ok(TimeStepSpec::Adaptive {
                    tolerance: raw.tolerance.unwrap_or(ADAPTIVE_DEFAULTS[0]),
                    initial_dt_s: raw.initial_dt_s.unwrap_or(ADAPTIVE_DEFAULTS[1]),
                    min_dt_s: raw.min_dt_s.unwrap_or(ADAPTIVE_DEFAULTS[2]),
                    max_dt_s: raw.max_dt_s.unwrap_or(ADAPTIVE_DEFAULTS[3]),
                })
            }
        }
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

/// The nonlinear solver of each time step.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct NonlinearSpec {
    /// Scheme; Newton by default.
    pub scheme: NonlinearScheme,
    /// Relative residual at which the iteration stops (dimensionless), 1e-8 by default.
    pub tolerance: f64,
    /// Iterations allowed per step before the step is rejected, 20 by default.
    pub max_iterations: u32,
}

impl Default for NonlinearSpec {
    fn default() -> Self {
        NonlinearSpec { scheme: NonlinearScheme::default(), tolerance: 1e-8, max_iterations: 20 }
    }
}

// ---------------------------------------------------------------------------------------------------------
// Output
// ---------------------------------------------------------------------------------------------------------

/// What is written during the run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSpec {
    /// Simulated time between saved frames (s), 0.01 s by default.
    pub frame_interval_s: f64,
    /// Also write VTK files for ParaView; off by default.
    pub vtk: bool,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec { frame_interval_s: 0.01, vtk: false }
    }
}

impl OutputSpec {
    fn check(&self, c: &mut Checker) {
        c.num("output.frame_interval_s", self.frame_interval_s, |v| v > 0.0, "must be > 0 (s)");
    }
}

// ---------------------------------------------------------------------------------------------------------
// Capsules
// ---------------------------------------------------------------------------------------------------------

/// One elastic capsule: its rest shape, position and membrane.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CapsuleSpec {
    /// Rest (initial) shape (mm).
    pub shape: ShapeSpec,
    /// Position of the shape's centre `[x, y]` (mm); `x` from the inlet, `y` from the channel axis.
    pub centre_mm: [f64; 2],
    /// Membrane mechanics.
    pub membrane: MembraneSpec,
    /// Membrane discretisation.
    #[serde(default)]
    pub points: PointsSpec,
}

impl CapsuleSpec {
    /// Position of the centre (m).
    pub fn centre_m(&self) -> [f64; 2] {
        [self.centre_mm[0] / MM_PER_M, self.centre_mm[1] / MM_PER_M]
    }

    /// The rest outline with `n` points, counter-clockwise (m).
    pub fn outline_m(&self, n: usize) -> Vec<[f64; 2]> {
        self.shape.outline_m(self.centre_m(), n)
    }

    /// Checks one capsule; returns its outline for the overlap check when it is valid and fits.
    fn check(&self, c: &mut Checker, i: usize, channel: Option<&ChannelGeometry>) -> Option<Vec<[f64; 2]>> {
        let p = format!("capsules[{i}]");
        let shape = self.shape.check(c, &format!("{p}.shape"));
        let cx = c.finite(format!("{p}.centre_mm[0]"), self.centre_mm[0]);
        let cy = c.finite(format!("{p}.centre_mm[1]"), self.centre_mm[1]);

        let m = &self.membrane;
        let mp = format!("{p}.membrane");
        c.num(format!("{mp}.modulus_n_per_m"), m.modulus_n_per_m, |v| v > 0.0, "must be > 0 (N/m)");
        c.num(format!("{mp}.bending_modulus_n_m"), m.bending_modulus_n_m, |v| v >= 0.0, "must be >= 0 (N·m)");
        c.finite(format!("{mp}.spontaneous_curvature_per_mm"), m.spontaneous_curvature_per_mm);

        let pts = &self.points;
        let pp = format!("{p}.points");
        c.int(format!("{pp}.initial"), pts.initial, 8, Some(10_000), "points on the outline");
        let max_ok = c.num(
            format!("{pp}.max_segment_fraction"),
            pts.max_segment_fraction,
            |v| v > 0.0 && v <= 2.0,
            "must be in (0, 2] (longest segment / local element size)",
        );
        if c.num(
            format!("{pp}.min_segment_fraction"),
            pts.min_segment_fraction,
            |v| v > 0.0,
            "must be > 0 (shortest segment / local element size)",
        ) && max_ok
            && pts.min_segment_fraction >= pts.max_segment_fraction
        {
            c.push(
                format!("{pp}.min_segment_fraction"),
                num(pts.min_segment_fraction),
                format!("must be < {pp}.max_segment_fraction = {}", num(pts.max_segment_fraction)),
            );
        }

        if !(shape && cx && cy) {
            return None;
        }
        let outline = self.outline_m(CHECK_POINTS);
        if let Some(g) = channel {
            if let Some(problem) = wall_contact(g, &outline) {
                c.push(
                    format!("{p}.centre_mm"),
                    format!("[{}, {}]", num(self.centre_mm[0]), num(self.centre_mm[1])),
                    format!("capsule does not fit in the channel: {problem}"),
                );
                return None;
            }
        }
        Some(outline)
    }
}

/// Where an outline leaves the channel's interior, or `None` when every point is strictly inside.
fn wall_contact(g: &ChannelGeometry, outline: &[[f64; 2]]) -> Option<String> {
    // Report the deepest point, which tells the user which way and how far to move the capsule.
    let (worst, margin, limit) = outline
        .iter()
        .map(|&[x, y]| {
            let h = g.half_height_m(x);
            let candidates = [
                (x, "the inlet at x = 0 mm".to_string()),
                (g.length_m - x, format!("the outlet at x = {} mm", num(round_mm(g.length_m)))),
                (h - y, format!("the upper wall at y = {} mm", num(round_mm(h)))),
                (h + y, format!("the lower wall at y = {} mm", num(round_mm(-h)))),
            ];
            let (margin, limit) =
                candidates.into_iter().min_by(|a, b| a.0.total_cmp(&b.0)).unwrap_or((f64::INFINITY, String::new()));
            ([x, y], margin, limit)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    (margin <= 0.0).then(|| {
        format!(
            "its outline reaches ({}, {}) mm, at or beyond {limit}",
            num(round_mm(worst[0])),
            num(round_mm(worst[1]))
        )
    })
}

/// Reports pairs of capsules whose outlines overlap, on the later capsule of each pair.
fn check_overlaps(c: &mut Checker, capsules: &[CapsuleSpec], outlines: &[Option<Vec<[f64; 2]>>]) {
    for (j, b) in outlines.iter().enumerate() {
        let Some(b) = b else { continue };
        for (i, a) in outlines[..j].iter().enumerate() {
            let Some(a) = a else { continue };
            if let Some(at) = overlap(a, b) {
                let centre = capsules[j].centre_mm;
                c.push(
                    format!("capsules[{j}].centre_mm"),
                    format!("[{}, {}]", num(centre[0]), num(centre[1])),
                    format!(
                        "capsule overlaps capsules[{i}] near ({}, {}) mm; capsules must start apart",
                        num(round_mm(at[0])),
                        num(round_mm(at[1]))
                    ),
                );
            }
        }
    }
}

/// A point where two closed outlines overlap, or `None` when they are disjoint.
fn overlap(a: &[[f64; 2]], b: &[[f64; 2]]) -> Option<[f64; 2]> {
    let (amin, amax) = bounding_box(a);
    let (bmin, bmax) = bounding_box(b);
    if amax[0] < bmin[0] || bmax[0] < amin[0] || amax[1] < bmin[1] || bmax[1] < amin[1] {
        return None;
    }
    if let Some(&p) = a.iter().find(|&&p| inside_polygon(p, b)).or_else(|| b.iter().find(|&&p| inside_polygon(p, a))) {
        return Some(p);
    }
    // Two thin shapes can cross with no vertex of either inside the other.
    for (a0, a1) in edges(a) {
        if edges(b).any(|(b0, b1)| segments_cross(a0, a1, b0, b1)) {
            return Some([0.5 * (a0[0] + a1[0]), 0.5 * (a0[1] + a1[1])]);
        }
    }
    None
}

fn bounding_box(points: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    points.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| {
        ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
    })
}

fn edges(points: &[[f64; 2]]) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
    points.iter().zip(points.iter().cycle().skip(1)).map(|(&p, &q)| (p, q))
}

/// Even-odd rule: true when `p` is strictly inside the closed polygon.
fn inside_polygon(p: [f64; 2], polygon: &[[f64; 2]]) -> bool {
    let mut inside = false;
    for (a, b) in edges(polygon) {
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

fn segments_cross(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    let (d1, d2) = (orient(b0, b1, a0), orient(b0, b1, a1));
    let (d3, d4) = (orient(a0, a1, b0), orient(a0, a1, b1));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Metres to millimetres, rounded to 1 µm for messages.
fn round_mm(v_m: f64) -> f64 {
    (v_m * MM_PER_M * 1e3).round() / 1e3
}

/// Coefficients of the Evans–Fung red-cell profile (Evans & Fung 1972), thickness / radius.
const EVANS_FUNG: [f64; 3] = [0.207, 2.003, -1.123];

/// A capsule's rest shape (mm). In the file an object tagged by `kind`:
/// `{"kind": "circle", "diameter_mm": 0.3}`, `{"kind": "ellipse", "major_axis_mm": 0.4, "minor_axis_mm": 0.2,
/// "angle_deg": 30}` or `{"kind": "biconcave", "diameter_mm": 0.3}`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "RawShape")]
pub enum ShapeSpec {
    /// A circle of diameter `diameter_mm` (mm).
    Circle {
        /// Diameter (mm).
        diameter_mm: f64,
    },
    /// An ellipse with full axis lengths (mm), the major axis at `angle_deg` counter-clockwise from the x axis.
    Ellipse {
        /// Full length of the major axis (mm).
        major_axis_mm: f64,
        /// Full length of the minor axis (mm), at most the major axis.
        minor_axis_mm: f64,
        /// Angle of the major axis from the flow direction x, counter-clockwise (degrees), 0 by default.
        angle_deg: f64,
    },
    /// The cross-section of a resting red blood cell through its axis, the Evans–Fung profile scaled to
    /// `diameter_mm` (mm), lying along the flow direction:
    /// with `R = d/2` and `r = x/R`, the walls are at `y = ±(R/2) sqrt(1 - r²) (c0 + c2 r² + c4 r⁴)`,
    /// `c0 = 0.207`, `c2 = 2.003`, `c4 = -1.123`. `sqrt(1 - r²)(…)` is the cell's full thickness over `R`
    /// (0.207 at the dimple, at most about 0.66 towards the rim), hence `R/2` for each wall.
    Biconcave {
        /// Rim-to-rim diameter (mm).
        diameter_mm: f64,
    },
}

impl ShapeSpec {
    /// `n` points counter-clockwise around the closed outline centred at `centre_m` (m); the last point is not a
    /// repeat of the first.
    pub fn outline_m(&self, centre_m: [f64; 2], n: usize) -> Vec<[f64; 2]> {
        let [cx, cy] = centre_m;
        let theta = |k: usize| 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        match *self {
            ShapeSpec::Circle { diameter_mm } => {
                let r = 0.5 * diameter_mm / MM_PER_M;
                (0..n).map(theta).map(|t| [cx + r * t.cos(), cy + r * t.sin()]).collect()
            }
            ShapeSpec::Ellipse { major_axis_mm, minor_axis_mm, angle_deg } => {
                let (a, b) = (0.5 * major_axis_mm / MM_PER_M, 0.5 * minor_axis_mm / MM_PER_M);
                let (s, c) = angle_deg.to_radians().sin_cos();
                (0..n)
                    .map(theta)
                    .map(|t| {
                        let (u, v) = (a * t.cos(), b * t.sin());
                        [cx + c * u - s * v, cy + s * u + c * v]
                    })
                    .collect()
            }
            ShapeSpec::Biconcave { diameter_mm } => {
                let r0 = 0.5 * diameter_mm / MM_PER_M;
                let [c0, c2, c4] = EVANS_FUNG;
                (0..n)
                    .map(theta)
                    .map(|t| {
                        // x = R cos t makes ±sqrt(1 - r²) equal to sin t: upper wall for t in (0, π), so
                        // increasing t walks counter-clockwise.
                        let r2 = t.cos() * t.cos();
                        [cx + r0 * t.cos(), cy + 0.5 * r0 * t.sin() * (c0 + c2 * r2 + c4 * r2 * r2)]
                    })
                    .collect()
            }
        }
    }

    /// Exact area enclosed by the outline (m²).
    pub fn area_m2(&self) -> f64 {
        use std::f64::consts::PI;
        match *self {
            ShapeSpec::Circle { diameter_mm } => PI * (diameter_mm / MM_PER_M).powi(2) / 4.0,
            ShapeSpec::Ellipse { major_axis_mm, minor_axis_mm, .. } => {
                PI * (major_axis_mm / MM_PER_M) * (minor_axis_mm / MM_PER_M) / 4.0
            }
            ShapeSpec::Biconcave { diameter_mm } => {
                // 2 ∫ y dx = R² ∫₋₁¹ sqrt(1 - r²)(c0 + c2 r² + c4 r⁴) dr, and the three moments of sqrt(1 - r²)
                // are π/2, π/8 and π/16.
                let r0 = 0.5 * diameter_mm / MM_PER_M;
                let [c0, c2, c4] = EVANS_FUNG;
                r0 * r0 * PI * (c0 / 2.0 + c2 / 8.0 + c4 / 16.0)
            }
        }
    }

    /// Checks the shape's dimensions under `path`; true when they are usable.
    fn check(&self, c: &mut Checker, path: &str) -> bool {
        match *self {
            ShapeSpec::Circle { diameter_mm } | ShapeSpec::Biconcave { diameter_mm } => {
                c.num(format!("{path}.diameter_mm"), diameter_mm, |v| v > 0.0, "must be > 0 (mm)")
            }
            ShapeSpec::Ellipse { major_axis_mm, minor_axis_mm, angle_deg } => {
                let major = c.num(format!("{path}.major_axis_mm"), major_axis_mm, |v| v > 0.0, "must be > 0 (mm)");
                let mut minor = c.num(format!("{path}.minor_axis_mm"), minor_axis_mm, |v| v > 0.0, "must be > 0 (mm)");
                if major && minor && minor_axis_mm > major_axis_mm {
                    minor = false;
                    c.push(
                        format!("{path}.minor_axis_mm"),
                        num(minor_axis_mm),
                        format!("must be <= {path}.major_axis_mm = {} mm", num(major_axis_mm)),
                    );
                }
                let angle = c.finite(format!("{path}.angle_deg"), angle_deg);
                major && minor && angle
            }
        }
    }
}

/// The `kind` tag of [`ShapeSpec`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum ShapeKind {
    Circle,
    Ellipse,
    Biconcave,
}

// See RawTimeStep for why the tagged enum is read through a flat struct.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = r#"a shape object such as {"kind": "circle", "diameter_mm": 0.3}"#)]
struct RawShape {
    kind: ShapeKind,
    diameter_mm: Option<f64>,
    major_axis_mm: Option<f64>,
    minor_axis_mm: Option<f64>,
    angle_deg: Option<f64>,
}

impl TryFrom<RawShape> for ShapeSpec {
    type Error = String;

    fn try_from(raw: RawShape) -> Result<Self, String> {
        match raw.kind {
            ShapeKind::Circle | ShapeKind::Biconcave => {
                let kind = if raw.kind == ShapeKind::Circle { "circle" } else { "biconcave" };
                reject_fields(
                    kind,
                    "`diameter_mm`",
                    &[
                        ("major_axis_mm", raw.major_axis_mm),
                        ("minor_axis_mm", raw.minor_axis_mm),
                        ("angle_deg", raw.angle_deg),
                    ],
                )?;
                let diameter_mm = required(kind, "diameter_mm", raw.diameter_mm)?;
                Ok(if raw.kind == ShapeKind::Circle {
                    ShapeSpec::Circle { diameter_mm }
                } else {
                    ShapeSpec::Biconcave { diameter_mm }
                })
            }
            ShapeKind::Ellipse => {
                let kind = "ellipse";
                reject_fields(
                    kind,
                    "`major_axis_mm`, `minor_axis_mm` or `angle_deg`",
                    &[("diameter_mm", raw.diameter_mm)],
                )?;
                Ok(ShapeSpec::Ellipse {
                    major_axis_mm: required(kind, "major_axis_mm", raw.major_axis_mm)?,
                    minor_axis_mm: required(kind, "minor_axis_mm", raw.minor_axis_mm)?,
                    angle_deg: raw.angle_deg.unwrap_or(0.0),
                })
            }
        }
    }
}

/// The field of a tagged object that its kind needs.
fn required(kind: &str, field: &str, value: Option<f64>) -> Result<f64, String> {
    value.ok_or_else(|| format!("missing field `{field}` (needed by kind `{kind}`)"))
}

/// Fails on the first present field that belongs to another kind; worded like serde's own unknown-field error so
/// that the path gets the field appended.
fn reject_fields(kind: &str, expected: &str, fields: &[(&str, Option<f64>)]) -> Result<(), String> {
    match fields.iter().find(|(_, value)| value.is_some()) {
        Some((field, _)) => Err(format!("unknown field `{field}` for kind `{kind}`, expected {expected}")),
        None => Ok(()),
    }
}

/// How the membrane's tension depends on its stretch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TensionLaw {
    /// The tension law of the paper (Roca, Menezes, Carvalho) (`"paper"`).
    #[default]
    Paper,
    /// Linear in the stretch (`"hookean"`).
    Hookean,
    /// Neo-Hookean, softening at large stretch (`"neo-hookean"`).
    NeoHookean,
}

/// The capsule membrane's mechanics.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MembraneSpec {
    /// Tension law; the paper's by default.
    #[serde(default)]
    pub law: TensionLaw,
    /// Elastic (stretching) modulus of the membrane (N/m).
    pub modulus_n_per_m: f64,
    /// Bending modulus (N·m), 0 (no bending stiffness) by default.
    #[serde(default)]
    pub bending_modulus_n_m: f64,
    /// Curvature of the stress-free membrane (1/mm), 0 by default.
    #[serde(default)]
    pub spontaneous_curvature_per_mm: f64,
}

impl MembraneSpec {
    /// Curvature of the stress-free membrane (1/m).
    pub fn spontaneous_curvature_per_m(&self) -> f64 {
        self.spontaneous_curvature_per_mm * MM_PER_M
    }
}

/// How the membrane is discretised: the initial number of points, and the segment lengths, as fractions of the
/// local fluid element size, beyond which segments are split or merged.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PointsSpec {
    /// Points on the outline at the start, 8 to 10000; 24 by default.
    pub initial: usize,
    /// A segment longer than this fraction of the local element size is split (dimensionless), 0.125 by default:
    /// each membrane point is a point load on the fluid, and loads spaced by half an element stir spurious
    /// currents of 14 mm/s around a still capsule with E = 0.01 N/m, an eighth of an element 0.13 mm/s.
    pub max_segment_fraction: f64,
    /// A segment shorter than this fraction is merged with a neighbour (dimensionless), 0.025 by default.
    pub min_segment_fraction: f64,
    /// Hold the enclosed area at its initial value at the end of every step (true by default): the capsule's
    /// pressure imposes it exactly (`crate::coupling::area`). The fluid inside an impermeable capsule is
    /// incompressible, so its area is a constant of the motion; with `false` the pressure only imposes
    /// `dA/dt = 0` at the start of each step, and the positions drift (about 2% over C4's passage at 5 ms).
    pub conserve_area: bool,
}

impl Default for PointsSpec {
    fn default() -> Self {
        PointsSpec { initial: 24, max_segment_fraction: 0.125, min_segment_fraction: 0.025, conserve_area: true }
    }
}

// ---------------------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------------------

/// One problem in a scene file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", self.describe())]
pub struct SceneError {
    /// JSON path of the offending field, e.g. `channel.throat.centre_mm` or `capsules[0].shape`; "" for the
    /// document as a whole.
    pub path: String,
    /// The offending value as text; "" when there is none (missing field, malformed JSON).
    pub value: String,
    /// What is wrong and what is allowed.
    pub message: String,
    /// Line in the file (1-based), for errors found while parsing.
    pub line: Option<usize>,
    /// Column in the line (1-based), for errors found while parsing.
    pub column: Option<usize>,
}

impl SceneError {
    /// A validation error: no position, since the file has already been turned into values.
    fn new(path: impl Into<String>, value: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError { path: path.into(), value: value.into(), message: message.into(), line: None, column: None }
    }

    /// A parse error from serde_json at `path` (as serde_path_to_error writes it).
    fn from_json(path: String, e: &serde_json::Error) -> Self {
        let (line, column) = (e.line(), e.column());
        let mut message = e.to_string();
        // serde_json appends the position to its message; we keep it in its own fields instead.
        if line > 0 {
            let suffix = format!(" at line {line} column {column}");
            if let Some(stripped) = message.strip_suffix(&suffix) {
                message = stripped.to_string();
            }
        }
        // serde_path_to_error writes "." for the root and "?" for a key it never got to read (malformed JSON);
        // the enclosing object is the most we know then.
        let mut path = path;
        while path.ends_with('?') {
            path.pop();
            if path.ends_with('.') {
                path.pop();
            }
        }
        if path == "." {
            path.clear();
        }
        // serde reports a missing field (and an unknown one found by our tagged-object conversions) on the
        // enclosing object; naming the field itself points straight at what to add or remove.
        for prefix in ["missing field `", "unknown field `"] {
            if let Some(field) = message.strip_prefix(prefix).and_then(|rest| rest.split('`').next()) {
                let ends_with_field = path == field || path.ends_with(&format!(".{field}"));
                if !field.is_empty() && !ends_with_field {
                    path = if path.is_empty() { field.to_string() } else { format!("{path}.{field}") };
                }
            }
        }
        SceneError {
            path,
            value: String::new(),
            message,
            line: (line > 0).then_some(line),
            column: (line > 0).then_some(column),
        }
    }

    fn describe(&self) -> String {
        let mut s = String::new();
        if let (Some(line), Some(column)) = (self.line, self.column) {
            let _ = write!(s, "line {line}, column {column}: ");
        }
        if !self.path.is_empty() {
            s.push_str(&self.path);
            if !self.value.is_empty() {
                let _ = write!(s, " = {}", self.value);
            }
            s.push_str(": ");
        }
        s.push_str(&self.message);
        s
    }
}

/// All problems found in a scene file, in file order for parse errors and field order for validation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneErrors(pub Vec<SceneError>);

impl SceneErrors {
    /// The individual problems.
    pub fn errors(&self) -> &[SceneError] {
        &self.0
    }
}

impl Display for SceneErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SceneErrors {}

/// Collects validation errors.
#[derive(Default)]
struct Checker {
    errors: Vec<SceneError>,
}

impl Checker {
    fn push(&mut self, path: impl Into<String>, value: impl ToString, message: impl Into<String>) {
        self.errors.push(SceneError::new(path, value.to_string(), message));
    }

    /// True when `v` is finite; reports it otherwise.
    fn finite(&mut self, path: impl Into<String>, v: f64) -> bool {
        if !v.is_finite() {
            self.push(path, num(v), "must be a finite number");
        }
        v.is_finite()
    }

    /// True when `v` is finite and satisfies `ok`; reports `rule` otherwise.
    fn num(&mut self, path: impl Into<String>, v: f64, ok: impl FnOnce(f64) -> bool, rule: impl Into<String>) -> bool {
        let path = path.into();
        if !self.finite(path.clone(), v) {
            return false;
        }
        if !ok(v) {
            self.push(path, num(v), rule);
            return false;
        }
        true
    }

    /// True when the count `v` is at least `min` and at most `max` (if given); reports the limits and what is
    /// counted otherwise.
    fn int(&mut self, path: impl Into<String>, v: usize, min: usize, max: Option<usize>, what: &str) -> bool {
        let ok = v >= min && max.is_none_or(|max| v <= max);
        if !ok {
            let rule = match max {
                Some(max) => format!("must be in [{min}, {max}] ({what})"),
                None => format!("must be >= {min} ({what})"),
            };
            self.push(path, v, rule);
        }
        ok
    }

    fn finish(self) -> Result<(), SceneErrors> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(SceneErrors(self.errors))
        }
    }
}

/// A number for messages: plain notation for everyday magnitudes, exponent notation for tiny or huge ones.
fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The kebab-case JSON spelling of a unit enum value.
fn kebab<T: Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(s)) => s,
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    const NO_CAPSULE: &str = include_str!("../../assets/scenes/no-capsule.json");
    const STRAIGHT: &str = include_str!("../../assets/scenes/straight.json");

    /// Signed area of a closed polygon (positive when counter-clockwise).
    fn polygon_area(points: &[[f64; 2]]) -> f64 {
        0.5 * edges(points).map(|(p, q)| p[0] * q[1] - q[0] * p[1]).sum::<f64>()
    }

    /// The no-capsule scene with one small circular capsule upstream of the throat: valid, and exercising the
    /// capsule checks.
    fn base() -> Value {
        let mut v: Value = serde_json::from_str(NO_CAPSULE).unwrap();
        v["capsules"] = json!([{
            "shape": { "kind": "circle", "diameter_mm": 0.3 },
            "centre_mm": [0.6, 0.0],
            "membrane": { "law": "paper", "modulus_n_per_m": 0.05 }
        }]);
        v
    }

    fn errors_of(v: &Value) -> Vec<SceneError> {
        match Scene::from_json_str(&v.to_string()) {
            Ok(_) => Vec::new(),
            Err(e) => e.0,
        }
    }

    fn parse_error(text: &str) -> SceneError {
        let errors = Scene::from_json_str(text).expect_err("should not parse").0;
        assert_eq!(errors.len(), 1, "{errors:?}");
        errors.into_iter().next().unwrap()
    }

    #[test]
    fn asset_scenes_parse_and_validate() {
        let scene = Scene::from_json_str(NO_CAPSULE).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(scene.name, "no-capsule");
        assert_eq!(scene.channel.constriction_ratio, 0.43);
        assert_eq!(scene.numerics.mesh.elements(), (52, 13));
        assert_eq!(scene.numerics.time_step, TimeStepSpec::default());
        assert!(scene.capsules.is_empty());
        assert!((scene.inflow.mean_velocity_m_per_s(scene.channel.height_m()) - 2.0845e-3).abs() < 1e-15);

        let straight = Scene::from_json_str(STRAIGHT).unwrap_or_else(|e| panic!("{e}"));
        assert!(straight.channel.geometry().is_straight());
        assert_eq!(straight.fluid.model, FlowModel::Stokes);
        assert!(!straight.inflow.ramp.is_time_dependent());
        assert!(Scene::from_json_str(&base().to_string()).is_ok());
    }

    #[test]
    fn geometry_is_in_metres() {
        let scene = Scene::from_json_str(NO_CAPSULE).unwrap();
        let g = scene.channel.geometry();
        assert_eq!(g.height_m, 1e-3);
        assert_eq!(g.length_m, 4.5e-3);
        assert_eq!(g.throat_centre_m, 1.5e-3);
        assert_eq!(g.throat_length_m, 1e-3);
        assert!((2.0 * g.half_height_m(1.5e-3) - 0.43e-3).abs() < 1e-15);
    }

    #[test]
    fn defaults_fill_a_minimal_file() {
        let text = r#"{
            "version": 1,
            "channel": { "height_mm": 1, "length_mm": 4.5, "constriction_ratio": 0.43,
                         "throat": { "centre_mm": 1.5, "length_mm": 1 } },
            "fluid": { "density_kg_per_m3": 1000, "viscosity_pa_s": 0.001 },
            "inflow": { "mean_velocity_mm_per_s": 3 },
            "numerics": { "time_step": { "kind": "adaptive", "tolerance": 1e-3 }, "mesh": { "elements_along": 60 } }
        }"#;
        let s = Scene::from_json_str(text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.channel.throat.shape, ThroatShape::Cosine);
        assert_eq!(s.fluid.model, FlowModel::NavierStokes);
        assert_eq!(s.inflow.ramp, RampSpec { kind: RampKind::Parabolic, time_s: 0.2 });
        assert!(!s.walls.is_moving());
        assert_eq!(s.numerics.mesh.elements(), (60, 13));
        assert_eq!(
            s.numerics.time_step,
            TimeStepSpec::Adaptive { tolerance: 1e-3, initial_dt_s: 1e-4, min_dt_s: 1e-7, max_dt_s: 1e-2 }
        );
        assert_eq!(s.numerics.end_time_s, 1.0);
        assert_eq!(s.numerics.nonlinear, NonlinearSpec::default());
        assert_eq!(s.numerics.coupling, CouplingKind::Implicit);
        assert_eq!(s.output, OutputSpec { frame_interval_s: 0.01, vtk: false });
        assert!((s.inflow.mean_velocity_m_per_s(1e-3) - 3e-3).abs() < 1e-15);
    }

    #[test]
    fn round_trip() {
        let mut v = base();
        v["walls"] = json!({ "top_velocity_mm_per_s": 0.5, "bottom_velocity_mm_per_s": -0.25 });
        v["numerics"]["time_step"] = json!({ "kind": "fixed", "dt_s": 0.0005 });
        v["numerics"]["mesh"] = json!({ "elements_along": 80, "elements_across": 20, "refinement": 2 });
        v["numerics"]["nonlinear"]["scheme"] = json!("linearly-implicit");
        v["numerics"]["coupling"] = json!("explicit");
        v["inflow"]["ramp"] = json!({ "kind": "tanh", "time_s": 0.1 });
        v["output"]["vtk"] = json!(true);
        let capsules = v["capsules"].as_array_mut().unwrap();
        capsules.push(json!({
            "shape": { "kind": "ellipse", "major_axis_mm": 0.3, "minor_axis_mm": 0.15, "angle_deg": 30 },
            "centre_mm": [2.5, 0.1],
            "membrane": { "law": "neo-hookean", "modulus_n_per_m": 0.1, "bending_modulus_n_m": 1e-12,
                          "spontaneous_curvature_per_mm": 2.5 },
            "points": { "initial": 64, "max_segment_fraction": 0.8, "min_segment_fraction": 0.2 }
        }));
        capsules.push(json!({
            "shape": { "kind": "biconcave", "diameter_mm": 0.25 },
            "centre_mm": [3.5, -0.2],
            "membrane": { "law": "hookean", "modulus_n_per_m": 0.02 }
        }));
        for text in [NO_CAPSULE.to_string(), STRAIGHT.to_string(), v.to_string()] {
            let scene = Scene::from_json_str(&text).unwrap_or_else(|e| panic!("{e}"));
            let again = Scene::from_json_str(&scene.to_json_pretty()).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(scene, again);
        }
        let pretty = Scene::from_json_str(NO_CAPSULE).unwrap().to_json_pretty();
        assert!(pretty.contains("\n  \"channel\": {\n    \"height_mm\": 1.0,"), "{pretty}");
        assert!(pretty.contains("\"kind\": \"adaptive\""), "{pretty}");
    }

    type Mutation = fn(&mut Value);

    #[test]
    fn each_check_reports_its_own_error() {
        let cases: &[(Mutation, &str, &str)] = &[
            (|v| v["version"] = json!(2), "version", "must be 1"),
            (|v| v["channel"]["height_mm"] = json!(0), "channel.height_mm", "> 0"),
            (|v| v["channel"]["length_mm"] = json!(-1), "channel.length_mm", "> 0"),
            (|v| v["channel"]["constriction_ratio"] = json!(1.3), "channel.constriction_ratio", "(0, 1]"),
            (|v| v["channel"]["constriction_ratio"] = json!(0), "channel.constriction_ratio", "(0, 1]"),
            (|v| v["channel"]["throat"]["length_mm"] = json!(0), "channel.throat.length_mm", "> 0"),
            (|v| v["channel"]["throat"]["centre_mm"] = json!(0.2), "channel.throat", ">= 0"),
            (|v| v["channel"]["throat"]["centre_mm"] = json!(4.2), "channel.throat", "<= channel.length_mm = 4.5"),
            (|v| v["fluid"]["density_kg_per_m3"] = json!(0), "fluid.density_kg_per_m3", "> 0"),
            (|v| v["fluid"]["viscosity_pa_s"] = json!(-1e-3), "fluid.viscosity_pa_s", "> 0"),
            (|v| v["inflow"]["mean_velocity_mm_per_s"] = json!(1), "inflow", "exactly one"),
            (
                |v| {
                    v["inflow"].as_object_mut().unwrap().remove("flow_rate_mm2_per_s");
                },
                "inflow",
                "exactly one",
            ),
            (|v| v["inflow"]["flow_rate_mm2_per_s"] = json!(-1), "inflow.flow_rate_mm2_per_s", ">= 0"),
            (
                |v| {
                    v["inflow"].as_object_mut().unwrap().remove("flow_rate_mm2_per_s");
                    v["inflow"]["mean_velocity_mm_per_s"] = json!(-2);
                },
                "inflow.mean_velocity_mm_per_s",
                ">= 0",
            ),
            (|v| v["inflow"]["ramp"]["time_s"] = json!(0), "inflow.ramp.time_s", "> 0"),
            (|v| v["numerics"]["mesh"]["elements_along"] = json!(60), "numerics.mesh.resolution", "not both"),
            (|v| v["numerics"]["mesh"]["elements_across"] = json!(20), "numerics.mesh.resolution", "not both"),
            (|v| v["numerics"]["mesh"] = json!({ "elements_along": 1 }), "numerics.mesh.elements_along", ">= 2"),
            (|v| v["numerics"]["mesh"] = json!({ "elements_across": 1 }), "numerics.mesh.elements_across", ">= 2"),
            (|v| v["numerics"]["mesh"]["refinement"] = json!(0), "numerics.mesh.refinement", "[1, 16]"),
            (|v| v["numerics"]["mesh"]["refinement"] = json!(17), "numerics.mesh.refinement", "[1, 16]"),
            (|v| v["numerics"]["mesh"] = json!({ "elements_along": 10 }), "numerics.mesh", "at least 4"),
            (
                |v| v["numerics"]["mesh"] = json!({ "resolution": "paper-x8", "refinement": 4 }),
                "numerics.mesh",
                "at most 100000 elements; this one has 692224",
            ),
            (|v| v["numerics"]["time_step"] = json!({ "kind": "fixed", "dt_s": 0 }), "numerics.time_step.dt_s", "> 0"),
            (
                |v| v["numerics"]["time_step"] = json!({ "kind": "fixed", "dt_s": 2 }),
                "numerics.time_step.dt_s",
                "<= numerics.end_time_s = 1",
            ),
            (|v| v["numerics"]["time_step"]["tolerance"] = json!(1), "numerics.time_step.tolerance", "(0, 1)"),
            (|v| v["numerics"]["time_step"]["min_dt_s"] = json!(0), "numerics.time_step.min_dt_s", "> 0"),
            (
                |v| v["numerics"]["time_step"]["initial_dt_s"] = json!(1e-8),
                "numerics.time_step.initial_dt_s",
                ">= numerics.time_step.min_dt_s = 1e-7",
            ),
            (
                |v| v["numerics"]["time_step"]["max_dt_s"] = json!(1e-5),
                "numerics.time_step.max_dt_s",
                ">= numerics.time_step.initial_dt_s = 0.0001",
            ),
            (|v| v["numerics"]["end_time_s"] = json!(0), "numerics.end_time_s", "(0, 10000]"),
            (|v| v["numerics"]["end_time_s"] = json!(1e5), "numerics.end_time_s", "(0, 10000]"),
            (|v| v["numerics"]["nonlinear"]["tolerance"] = json!(0), "numerics.nonlinear.tolerance", "(0, 1)"),
            (
                |v| v["numerics"]["nonlinear"]["max_iterations"] = json!(0),
                "numerics.nonlinear.max_iterations",
                "[1, 100]",
            ),
            (
                |v| v["numerics"]["nonlinear"]["max_iterations"] = json!(101),
                "numerics.nonlinear.max_iterations",
                "[1, 100]",
            ),
            (|v| v["output"]["frame_interval_s"] = json!(0), "output.frame_interval_s", "> 0"),
            (
                |v| v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(0),
                "capsules[0].membrane.modulus_n_per_m",
                "> 0",
            ),
            (
                |v| v["capsules"][0]["membrane"]["bending_modulus_n_m"] = json!(-1e-12),
                "capsules[0].membrane.bending_modulus_n_m",
                ">= 0",
            ),
            (|v| v["capsules"][0]["shape"]["diameter_mm"] = json!(0), "capsules[0].shape.diameter_mm", "> 0"),
            (
                |v| v["capsules"][0]["shape"] = json!({ "kind": "biconcave", "diameter_mm": -1 }),
                "capsules[0].shape.diameter_mm",
                "> 0",
            ),
            (
                |v| v["capsules"][0]["shape"] = json!({ "kind": "ellipse", "major_axis_mm": 0, "minor_axis_mm": 0.1 }),
                "capsules[0].shape.major_axis_mm",
                "> 0",
            ),
            (
                |v| v["capsules"][0]["shape"] = json!({ "kind": "ellipse", "major_axis_mm": 0.2, "minor_axis_mm": 0 }),
                "capsules[0].shape.minor_axis_mm",
                "> 0",
            ),
            (
                |v| {
                    v["capsules"][0]["shape"] = json!({ "kind": "ellipse", "major_axis_mm": 0.2, "minor_axis_mm": 0.3 })
                },
                "capsules[0].shape.minor_axis_mm",
                "<= capsules[0].shape.major_axis_mm = 0.2",
            ),
            (|v| v["capsules"][0]["points"] = json!({ "initial": 4 }), "capsules[0].points.initial", "[8, 10000]"),
            (|v| v["capsules"][0]["points"] = json!({ "initial": 20000 }), "capsules[0].points.initial", "[8, 10000]"),
            (
                |v| v["capsules"][0]["points"] = json!({ "min_segment_fraction": 0 }),
                "capsules[0].points.min_segment_fraction",
                "> 0",
            ),
            (
                |v| v["capsules"][0]["points"] = json!({ "min_segment_fraction": 0.6 }),
                "capsules[0].points.min_segment_fraction",
                "< capsules[0].points.max_segment_fraction = 0.125",
            ),
            (
                |v| v["capsules"][0]["points"] = json!({ "max_segment_fraction": 3 }),
                "capsules[0].points.max_segment_fraction",
                "(0, 2]",
            ),
            (
                |v| v["capsules"][0]["centre_mm"] = json!([0.6, 0.4]),
                "capsules[0].centre_mm",
                "capsule does not fit in the channel: its outline reaches (0.6, 0.55) mm, at or beyond the upper wall",
            ),
            (
                |v| v["capsules"][0]["centre_mm"] = json!([0.1, 0.0]),
                "capsules[0].centre_mm",
                "does not fit in the channel: its outline reaches (-0.05, 0) mm, at or beyond the inlet",
            ),
            (
                |v| v["capsules"][0]["centre_mm"] = json!([4.4, 0.0]),
                "capsules[0].centre_mm",
                "at or beyond the outlet at x = 4.5 mm",
            ),
            (
                // Fits the inlet height but not the throat's gap of 0.43 mm.
                |v| v["capsules"][0]["centre_mm"] = json!([1.5, -0.1]),
                "capsules[0].centre_mm",
                "the lower wall at y = -0.215 mm",
            ),
            (
                |v| {
                    let second = v["capsules"][0].clone();
                    v["capsules"].as_array_mut().unwrap().push(second);
                    v["capsules"][1]["centre_mm"] = json!([0.8, 0.1]);
                },
                "capsules[1].centre_mm",
                "capsule overlaps capsules[0]",
            ),
            (
                // A thin cross: neither outline has a vertex inside the other, only the edges cross.
                |v| {
                    v["capsules"][0]["shape"] =
                        json!({ "kind": "ellipse", "major_axis_mm": 0.6, "minor_axis_mm": 0.0005 });
                    let mut second = v["capsules"][0].clone();
                    second["shape"]["angle_deg"] = json!(90);
                    v["capsules"].as_array_mut().unwrap().push(second);
                },
                "capsules[1].centre_mm",
                "capsule overlaps capsules[0]",
            ),
        ];
        for (i, (mutate, path, limit)) in cases.iter().enumerate() {
            let mut v = base();
            mutate(&mut v);
            let errors = errors_of(&v);
            assert_eq!(errors.len(), 1, "case {i} ({path}): {errors:#?}");
            let e = &errors[0];
            assert_eq!(e.path, *path, "case {i}: {e}");
            assert!(e.message.contains(limit), "case {i}: `{e}` does not mention `{limit}`");
            assert!(e.line.is_none() && e.column.is_none());
            if !path.ends_with("resolution") && *path != "inflow" {
                assert!(!e.value.is_empty(), "case {i}: {e}");
            }
        }
    }

    #[test]
    fn capsules_apart_do_not_overlap() {
        let mut v = base();
        let mut second = v["capsules"][0].clone();
        second["centre_mm"] = json!([3.0, 0.2]);
        v["capsules"].as_array_mut().unwrap().push(second);
        assert!(errors_of(&v).is_empty());
    }

    #[test]
    fn display_names_field_value_and_limit() {
        let mut v = base();
        v["channel"]["constriction_ratio"] = json!(1.3);
        let errors = Scene::from_json_str(&v.to_string()).unwrap_err();
        assert_eq!(
            errors.to_string(),
            "channel.constriction_ratio = 1.3: must be in (0, 1] (throat gap / inlet height)"
        );
    }

    #[test]
    fn non_finite_numbers_are_rejected() {
        let mut scene = Scene::from_json_str(NO_CAPSULE).unwrap();
        scene.walls.top_velocity_mm_per_s = f64::NAN;
        scene.channel.height_mm = f64::INFINITY;
        scene.numerics.time_step = TimeStepSpec::Fixed { dt_s: f64::NAN };
        let errors = scene.validate().unwrap_err();
        let paths: Vec<&str> = errors.errors().iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["channel.height_mm", "walls.top_velocity_mm_per_s", "numerics.time_step.dt_s"]);
        assert!(errors.errors().iter().all(|e| e.message == "must be a finite number"));
    }

    #[test]
    fn several_errors_are_all_reported() {
        let mut v = base();
        v["version"] = json!(3);
        v["fluid"]["viscosity_pa_s"] = json!(0);
        v["numerics"]["end_time_s"] = json!(-1);
        v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(-5);
        let errors = Scene::from_json_str(&v.to_string()).unwrap_err();
        let paths: Vec<&str> = errors.errors().iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            ["version", "fluid.viscosity_pa_s", "numerics.end_time_s", "capsules[0].membrane.modulus_n_per_m"]
        );
        assert_eq!(errors.to_string().lines().count(), 4);
    }

    #[test]
    fn malformed_json_reports_line_and_column() {
        let e = parse_error("{\n  \"version\": 1,\n  \"name\": \"x\"\n  \"channel\": {}\n}");
        assert_eq!((e.line, e.column), (Some(4), Some(3)), "{e}");
        assert_eq!(e.path, "");
        assert!(e.to_string().starts_with("line 4, column 3: "), "{e}");
        assert!(!e.message.contains("at line"), "{e}");

        let e = parse_error("{\"version\": 1,");
        assert!(e.line.is_some() && e.message.contains("EOF"), "{e}");

        let e = parse_error(&format!("{NO_CAPSULE}\n{{}}"));
        assert!(e.message.contains("trailing"), "{e}");
        assert_eq!(e.path, "");
    }

    #[test]
    fn type_errors_name_path_and_position() {
        let mut v = base();
        v["channel"]["throat"]["centre_mm"] = json!("middle");
        let e = parse_error(&serde_json::to_string_pretty(&v).unwrap());
        assert_eq!(e.path, "channel.throat.centre_mm");
        assert!(e.message.contains("invalid type") && e.line.is_some(), "{e}");

        let mut v = base();
        v["capsules"][0]["shape"]["diameter_mm"] = json!("big");
        let e = parse_error(&serde_json::to_string_pretty(&v).unwrap());
        assert_eq!(e.path, "capsules[0].shape.diameter_mm", "{e}");
        assert!(e.line.is_some(), "{e}");

        let mut v = base();
        v["fluid"]["model"] = json!("euler");
        let e = parse_error(&v.to_string());
        assert_eq!(e.path, "fluid.model");
        assert!(e.message.contains("unknown variant `euler`"), "{e}");
    }

    #[test]
    fn unknown_fields_are_rejected_everywhere() {
        let cases: &[(Mutation, &str)] = &[
            (|v| v["colour"] = json!("red"), "colour"),
            (|v| v["channel"]["throat"]["width_mm"] = json!(1), "channel.throat.width_mm"),
            (|v| v["numerics"]["mesh"]["levels"] = json!(1), "numerics.mesh.levels"),
            (|v| v["numerics"]["time_step"]["safety"] = json!(0.9), "numerics.time_step.safety"),
            (|v| v["numerics"]["time_step"]["dt_s"] = json!(0.001), "numerics.time_step.dt_s"),
            (
                |v| v["numerics"]["time_step"] = json!({ "kind": "fixed", "dt_s": 0.001, "max_dt_s": 0.01 }),
                "numerics.time_step.max_dt_s",
            ),
            (|v| v["capsules"][0]["shape"]["radius_mm"] = json!(0.1), "capsules[0].shape.radius_mm"),
            (|v| v["capsules"][0]["shape"]["minor_axis_mm"] = json!(0.1), "capsules[0].shape.minor_axis_mm"),
            (|v| v["capsules"][0]["membrane"]["poisson"] = json!(0.5), "capsules[0].membrane.poisson"),
        ];
        for (mutate, path) in cases {
            let mut v = base();
            mutate(&mut v);
            let e = parse_error(&serde_json::to_string_pretty(&v).unwrap());
            assert_eq!(e.path, *path, "{e}");
            assert!(e.message.starts_with("unknown field"), "{e}");
            assert!(e.line.is_some() && e.column.is_some(), "{e}");
        }
    }

    #[test]
    fn missing_fields_are_named() {
        let cases: &[(Mutation, &str)] = &[
            (|v| drop(v.as_object_mut().unwrap().remove("version")), "version"),
            (|v| drop(v["channel"].as_object_mut().unwrap().remove("height_mm")), "channel.height_mm"),
            (|v| drop(v["channel"]["throat"].as_object_mut().unwrap().remove("centre_mm")), "channel.throat.centre_mm"),
            (|v| drop(v["capsules"][0]["shape"].as_object_mut().unwrap().remove("kind")), "capsules[0].shape.kind"),
            (
                |v| drop(v["capsules"][0]["shape"].as_object_mut().unwrap().remove("diameter_mm")),
                "capsules[0].shape.diameter_mm",
            ),
            (|v| v["numerics"]["time_step"] = json!({ "kind": "fixed" }), "numerics.time_step.dt_s"),
            (
                |v| drop(v["capsules"][0]["membrane"].as_object_mut().unwrap().remove("modulus_n_per_m")),
                "capsules[0].membrane.modulus_n_per_m",
            ),
        ];
        for (mutate, path) in cases {
            let mut v = base();
            mutate(&mut v);
            let e = parse_error(&v.to_string());
            assert_eq!(e.path, *path, "{e}");
            assert!(e.message.starts_with("missing field"), "{e}");
        }
    }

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

    #[test]
    fn mesh_elements() {
        let mesh = |resolution, along, across, refinement| MeshSpec {
            resolution,
            elements_along: along,
            elements_across: across,
            refinement,
        };
        assert_eq!(MeshSpec::default().elements(), (52, 13));
        assert_eq!(mesh(Some(Resolution::PaperX4), None, None, 1).elements(), (208, 52));
        assert_eq!(mesh(Some(Resolution::PaperX8), None, None, 2).elements(), (832, 208));
        assert_eq!(mesh(None, Some(30), None, 3).elements(), (90, 39));
        assert_eq!(mesh(None, Some(usize::MAX), Some(2), 16).elements().0, usize::MAX);
        let json = serde_json::to_string(&mesh(Some(Resolution::PaperX2), None, None, 1)).unwrap();
        assert_eq!(json, r#"{"resolution":"paper-x2","refinement":1}"#);
    }

    #[test]
    fn outlines_are_counter_clockwise_and_match_the_area() {
        let shapes = [
            ShapeSpec::Circle { diameter_mm: 0.3 },
            ShapeSpec::Ellipse { major_axis_mm: 0.4, minor_axis_mm: 0.1, angle_deg: 30.0 },
            ShapeSpec::Biconcave { diameter_mm: 0.3 },
        ];
        let centre = [1e-3, -2e-4];
        for shape in &shapes {
            let outline = shape.outline_m(centre, 2000);
            assert_eq!(outline.len(), 2000);
            let area = polygon_area(&outline);
            assert!(area > 0.0, "{shape:?} is clockwise");
            assert!((area / shape.area_m2() - 1.0).abs() < 1e-3, "{shape:?}: {area} vs {}", shape.area_m2());
            let (lo, hi) = bounding_box(&outline);
            assert!(
                ((hi[0] + lo[0]) / 2.0 - centre[0]).abs() < 1e-9 && ((hi[1] + lo[1]) / 2.0 - centre[1]).abs() < 1e-9
            );
        }
        // The red cell's proportions: dimple and rim thickness over diameter (0.81 and 2.57 µm for 7.82 µm).
        let rbc = ShapeSpec::Biconcave { diameter_mm: 7.82e-3 };
        let outline = rbc.outline_m([0.0, 0.0], 4000);
        let (lo, hi) = bounding_box(&outline);
        assert!(((hi[0] - lo[0]) - 7.82e-6).abs() < 1e-12);
        assert!(((hi[1] - lo[1]) - 2.57e-6).abs() < 0.02e-6, "{}", hi[1] - lo[1]);
        assert!((2.0 * outline[1000][1] - 0.81e-6).abs() < 0.01e-6, "{}", outline[1000][1]);
    }
}
