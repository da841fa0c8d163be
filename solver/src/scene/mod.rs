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
//! [`Scene::from_json_str`] parses and validates, and reports *every* problem it finds, each naming its JSON path
//! (`channel.throat.centre_mm`), the offending value and the allowed range: malformed JSON gives one
//! [`SceneError`] with line and column; an unknown field, a misspelt kind or a wrongly typed value is reported
//! with its path and position and left out, and the rest of the file is read on (`parse.rs`); what was read
//! is then checked as a whole. Unknown fields are rejected everywhere, including inside the tagged `time_step`
//! and `shape` objects, so a misspelt optional field cannot silently fall back to its default.
//!
//! One file per part of the scene file, each with its serde types and their checks: `channel.rs`, `flow.rs`
//! (fluid, inflow, walls), `numerics.rs`, `output.rs`, `capsule.rs` and its `shape.rs`. `parse.rs` reads the
//! JSON (with `path.rs` for JSON paths and positions, `tagged.rs` for the tagged `time_step` and `shape`
//! objects), `check.rs` holds the validation helpers and `error.rs` the errors.

mod capsule;
mod channel;
mod check;
mod error;
mod flow;
mod numerics;
mod output;
mod parse;
mod path;
mod preset;
mod shape;
mod tagged;
#[cfg(test)]
mod testing;

use serde::{Deserialize, Serialize};

use check::Checker;

pub use capsule::{CapsuleSpec, MembraneLawKind, MembraneSpec, PointsSpec};
pub use channel::{ChannelSpec, ThroatSpec};
pub use error::{SceneError, SceneErrors};
pub use flow::{FlowModel, FluidSpec, InflowSpec, RampKind, RampSpec, WallsSpec};
pub use numerics::{
    ContactRange, CouplingKind, GradDivChoice, MeshSpec, NonlinearScheme, NonlinearSpec, NumericsSpec, Resolution,
    SchemeChoice, TimeStepSpec,
};
pub use output::OutputSpec;
pub use preset::Preset;
pub use shape::ShapeSpec;

/// The scene-file format version this build reads and writes.
pub const SCENE_VERSION: u32 = 1;

/// The largest mesh accepted (elements along × across, after refinement). Beyond it the sparse system
/// (about `2(2nx+1)(2ny+1)` velocity and `3 nx ny` pressure unknowns) no longer fits in memory.
pub const MAX_ELEMENTS: usize = 100_000;

/// The largest accepted `numerics.end_time_s` (s); anything longer is taken for a typo.
pub const MAX_END_TIME_S: f64 = 1e4;

/// The largest accepted `numerics.mesh.refinement` factor.
pub const MAX_REFINEMENT: usize = 16;

/// The largest grading ratio of a mesh (`numerics.mesh.grading`): beyond it the largest elements are too coarse
/// for the smallest ones' accuracy to matter.
pub const MAX_GRADING_RATIO: f64 = 8.0;

/// The fewest elements that must lie along the throat for its wall profile to be resolved.
pub const MIN_THROAT_ELEMENTS: f64 = 4.0;

/// Elements along and across the channel in the paper's mesh (Roca, Menezes, Carvalho).
pub const PAPER_ELEMENTS: (usize, usize) = (52, 13);

/// Millimetres per metre. Dividing by it (rather than multiplying by 1e-3) gives the correctly rounded metre
/// value, so 4.5 mm becomes exactly the double nearest 0.0045 m.
const MM_PER_M: f64 = 1e3;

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
    /// Parses a scene file and validates it, reporting every problem found: the parse errors (see [`parse`])
    /// in the order they were found, then those of the checks on what could be read.
    pub fn from_json_str(text: &str) -> Result<Scene, SceneErrors> {
        let (scene, mut errors) = parse::read(text);
        if let Some(Err(e)) = scene.as_ref().map(Scene::validate) {
            errors.extend(e.0);
        }
        match scene {
            Some(scene) if errors.is_empty() => Ok(scene),
            _ => Err(SceneErrors(errors)),
        }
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
        capsule::check_overlaps(&mut c, &self.capsules, &outlines);
        c.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::testing::{base, errors_of, Mutation, NO_CAPSULE, STRAIGHT};
    use super::*;
    use crate::geometry::ThroatShape;
    use serde_json::json;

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
        assert_eq!(s.numerics.grad_div, GradDivChoice::Auto);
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
        v["numerics"]["grad_div"] = json!(250.0);
        v["numerics"]["wall_contact_range_um"] = json!(12.5);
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
        assert!(pretty.contains("\"grad_div\": \"auto\""), "{pretty}");
    }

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
            (|v| v["numerics"]["mesh"]["resolution"] = json!("paper"), "numerics.mesh.resolution", "not both"),
            (
                |v| v["numerics"]["mesh"] = json!({ "resolution": "paper", "elements_across": 20 }),
                "numerics.mesh.resolution",
                "not both",
            ),
            (|v| v["numerics"]["mesh"] = json!({ "elements_along": 1 }), "numerics.mesh.elements_along", ">= 2"),
            (|v| v["numerics"]["mesh"] = json!({ "elements_across": 1 }), "numerics.mesh.elements_across", ">= 2"),
            (|v| v["numerics"]["grad_div"] = json!(-1), "numerics.grad_div", "\"auto\" or in [0, 1e9]"),
            (|v| v["numerics"]["wall_contact_range_um"] = json!(0), "numerics.wall_contact_range_um", "(0, 100]"),
            (
                |v| {
                    v["numerics"]["wall_contact_range_um"] = json!(10);
                    v["numerics"]["wall_contact_range"] = json!(1.0);
                },
                "numerics.wall_contact_range_um",
                "not both (numerics.wall_contact_range = 1)",
            ),
            (|v| v["numerics"]["grad_div"] = json!(2e9), "numerics.grad_div", "\"auto\" or in [0, 1e9]"),
            (
                |v| v["numerics"]["mesh"]["grading"] = json!({ "wall_ratio": 0.5 }),
                "numerics.mesh.grading.wall_ratio",
                "must be in [1, 8]",
            ),
            (
                |v| v["numerics"]["mesh"]["grading"] = json!({ "throat_ratio": 20 }),
                "numerics.mesh.grading.throat_ratio",
                "must be in [1, 8]",
            ),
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
}
