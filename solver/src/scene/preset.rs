//! Resolution presets: named sets of the numerics that decide a run's accuracy and cost, the mesh and the step.
//!
//! Each preset is a point of `capflow study accuracy`'s measurements: what it costs and how far its peak dp is
//! from the converged value are measured by the study and written to `assets/presets.json`, never typed by
//! hand; the page shows them beside its choice of preset, and `capflow run --preset NAME` applies one. The
//! settings themselves are here, as code, so that a preset means the same in every scene:
//!
//! | preset | mesh | step |
//! | --- | --- | --- |
//! | `draft` | 26 x 7, rows graded 4:1 towards the walls | fixed 5 ms |
//! | `paper` | 52 x 13, uniform (the paper's) | fixed 5 ms |
//! | `standard` | 52 x 13, rows graded 4:1 (the Table 1 scenes' own) | fixed 5 ms |
//! | `fine` | 52 x 16, rows graded 4:1 | fixed 2.5 ms |
//! | `reference` | 104 x 26, rows graded 4:1 | fixed 1.25 ms |
//!
//! The rows are graded towards the walls because C4's mesh error is the films between capsule and walls
//! (`docs/capsule.md`, "Graded meshes"); the membrane's point spacing is left to the scene, as its own error is
//! already below 0.1% at the scenes' eighth of an element.

use serde::{Deserialize, Serialize};

use super::numerics::{MeshSpec, TimeStepSpec};
use super::Scene;
use crate::mesh::Grading;

/// A named resolution preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// A quick look: a coarse graded mesh and 5 ms steps.
    Draft,
    /// The paper's mesh and the Table 1 scenes' 5 ms step.
    Paper,
    /// The paper's element counts with the rows graded towards the walls, and its step.
    Standard,
    /// A graded mesh a little finer than the paper's and 2.5 ms steps.
    Fine,
    /// A graded mesh twice the paper's each way and 1.25 ms steps.
    Reference,
}

impl Preset {
    /// Every preset, from the cheapest.
    pub const ALL: [Preset; 5] = [Preset::Draft, Preset::Paper, Preset::Standard, Preset::Fine, Preset::Reference];

    /// Its name as scenes, the command line and the page spell it (`"fine"`).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Draft => "draft",
            Preset::Paper => "paper",
            Preset::Standard => "standard",
            Preset::Fine => "fine",
            Preset::Reference => "reference",
        }
    }

    /// The preset called `name`, if any.
    pub fn from_name(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Elements (along, across), the rows' grading towards the walls, and the fixed step (s).
    fn settings(self) -> (usize, usize, f64, f64) {
        match self {
            Preset::Draft => (26, 7, 4.0, 0.005),
            Preset::Paper => (52, 13, 1.0, 0.005),
            Preset::Standard => (52, 13, 4.0, 0.005),
            Preset::Fine => (52, 16, 4.0, 0.0025),
            Preset::Reference => (104, 26, 4.0, 0.00125),
        }
    }

    /// The mesh this preset runs on.
    pub fn mesh(self) -> MeshSpec {
        let (nx, ny, wall_ratio, _) = self.settings();
        MeshSpec {
            resolution: None,
            elements_along: Some(nx),
            elements_across: Some(ny),
            refinement: 1,
            grading: Grading { wall_ratio, throat_ratio: 1.0 },
        }
    }

    /// The step this preset takes.
    pub fn time_step(self) -> TimeStepSpec {
        TimeStepSpec::Fixed { dt_s: self.settings().3 }
    }

    /// The settings in words, for tables and the page: "52 x 16 elements, rows 4:1 towards the walls, 2.5 ms".
    pub fn describe(self) -> String {
        let (nx, ny, wall_ratio, dt_s) = self.settings();
        let grading =
            if wall_ratio == 1.0 { "uniform".to_string() } else { format!("rows {wall_ratio}:1 towards the walls") };
        format!("{nx} x {ny} elements, {grading}, {} ms steps", dt_s * 1e3)
    }

    /// The same settings as overrides of a scene file's fields (dotted paths, as sweep files write them).
    pub fn overrides(self) -> serde_json::Value {
        serde_json::json!({
            "numerics.mesh": self.mesh(),
            "numerics.time_step": self.time_step(),
        })
    }

    /// Sets `scene`'s mesh and step to this preset's (unchecked: validate the scene after).
    pub fn apply(self, scene: &mut Scene) {
        scene.numerics.mesh = self.mesh();
        scene.numerics.time_step = self.time_step();
    }

    /// The preset whose mesh and step `scene` has, if any.
    pub fn of(scene: &Scene) -> Option<Preset> {
        let (nx, ny) = scene.numerics.mesh.elements();
        Preset::ALL.into_iter().find(|p| {
            let mesh = p.mesh();
            (nx, ny) == mesh.elements()
                && scene.numerics.mesh.grading == mesh.grading
                && scene.numerics.time_step == p.time_step()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preset_applied_is_recognised_and_c4_is_the_standard_preset() {
        let mut scene = Scene::from_json_str(include_str!("../../../assets/scenes/c4.json")).unwrap();
        assert_eq!(Preset::of(&scene), Some(Preset::Standard));
        for p in Preset::ALL {
            p.apply(&mut scene);
            assert!(scene.validate().is_ok(), "{}", p.name());
            assert_eq!(Preset::of(&scene), Some(p));
            assert_eq!(Preset::from_name(p.name()), Some(p));
        }
        assert_eq!(Preset::Fine.describe(), "52 x 16 elements, rows 4:1 towards the walls, 2.5 ms steps");
        assert_eq!(Preset::from_name("x4"), None);
    }
}
