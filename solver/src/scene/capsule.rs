//! The `capsules` part of a scene file: each capsule's position, membrane mechanics and discretisation, and
//! the checks that it fits in the channel and does not overlap another one (its outline is in [`super::shape`]).

use serde::{Deserialize, Serialize};

use super::check::{num, round_mm, Checker};
use super::shape::ShapeSpec;
use super::MM_PER_M;
use crate::geometry::ChannelGeometry;
use crate::membrane::curve;

/// Points on a capsule outline when checking that it fits in the channel and does not overlap another one.
const CHECK_POINTS: usize = 256;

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
    pub(super) fn check(&self, c: &mut Checker, i: usize, channel: Option<&ChannelGeometry>) -> Option<Vec<[f64; 2]>> {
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
pub(super) fn check_overlaps(c: &mut Checker, capsules: &[CapsuleSpec], outlines: &[Option<Vec<[f64; 2]>>]) {
    for (j, b) in outlines.iter().enumerate() {
        let Some(b) = b else { continue };
        for (i, a) in outlines[..j].iter().enumerate() {
            let Some(a) = a else { continue };
            if let Some(at) = curve::polygons_overlap(a, b) {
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

/// Which law gives the membrane's tension from its stretch: the scene's name for it (`membrane.law`); the laws
/// themselves are in `crate::membrane::law`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MembraneLawKind {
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
    pub law: MembraneLawKind,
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
    /// After every step, project the stretch, element by element, onto a linear function of the arc length
    /// (true by default; false for the paper's method as it is): the tangential relaxation the fluid cannot
    /// resolve below an element, see `crate::membrane::relax`.
    pub tangential_relaxation: bool,
}

impl Default for PointsSpec {
    fn default() -> Self {
        PointsSpec {
            initial: 24,
            max_segment_fraction: 0.125,
            min_segment_fraction: 0.025,
            conserve_area: true,
            tangential_relaxation: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{base, errors_of};
    use serde_json::json;

    #[test]
    fn capsules_apart_do_not_overlap() {
        let mut v = base();
        let mut second = v["capsules"][0].clone();
        second["centre_mm"] = json!([3.0, 0.2]);
        v["capsules"].as_array_mut().unwrap().push(second);
        assert!(errors_of(&v).is_empty());
    }
}
