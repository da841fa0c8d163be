//! A capsule's rest shape (circle, ellipse, the red cell's biconcave profile): its outline, area and checks.

use serde::{Deserialize, Serialize};

use super::check::{num, Checker};
use super::tagged::TaggedFields;
use super::MM_PER_M;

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
    pub(super) fn check(&self, c: &mut Checker, path: &str) -> bool {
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

/// Every kind's fields, read flat (see [`super::tagged`]).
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
        let fields = [
            ("diameter_mm", raw.diameter_mm),
            ("major_axis_mm", raw.major_axis_mm),
            ("minor_axis_mm", raw.minor_axis_mm),
            ("angle_deg", raw.angle_deg),
        ];
        Ok(match raw.kind {
            ShapeKind::Circle => {
                let f = TaggedFields::of_kind("circle", &["diameter_mm"], &fields)?;
                ShapeSpec::Circle { diameter_mm: f.required("diameter_mm")? }
            }
            ShapeKind::Biconcave => {
                let f = TaggedFields::of_kind("biconcave", &["diameter_mm"], &fields)?;
                ShapeSpec::Biconcave { diameter_mm: f.required("diameter_mm")? }
            }
            ShapeKind::Ellipse => {
                let f = TaggedFields::of_kind("ellipse", &["major_axis_mm", "minor_axis_mm", "angle_deg"], &fields)?;
                ShapeSpec::Ellipse {
                    major_axis_mm: f.required("major_axis_mm")?,
                    minor_axis_mm: f.required("minor_axis_mm")?,
                    angle_deg: f.or("angle_deg", 0.0),
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::curve::{bounding_box, signed_area};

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
            let area = signed_area(&outline);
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
