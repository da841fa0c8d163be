//! The `output` part of a scene file: what a run writes and how often.

use serde::{Deserialize, Serialize};

use super::check::Checker;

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
    pub(super) fn check(&self, c: &mut Checker) {
        c.num("output.frame_interval_s", self.frame_interval_s, |v| v > 0.0, "must be > 0 (s)");
    }
}
