//! Shape measures of a capsule: area, perimeter, centroid and the Taylor deformation of the enclosed region.
//!
//! The equivalent ellipse has the enclosed region's area and central second moments. With `μ1 ≥ μ2` the
//! eigenvalues of the central second-moment tensor `[[∫x²dA, ∫xy dA], [∫xy dA, ∫y²dA]]` (m⁴), an ellipse of
//! semi-axes `a ≥ b` has `μ1 = π a³ b/4`, `μ2 = π a b³/4`, so `a/b = sqrt(μ1/μ2)`, the Taylor deformation is
//! `D = (L - B)/(L + B) = (√μ1 - √μ2)/(√μ1 + √μ2)`, and `a = (4/π)^¼ (μ1³/μ2)^⅛`, `b = (4/π)^¼ (μ2³/μ1)^⅛`.

use serde::Serialize;

use super::curve::{moments, perimeter};

/// Shape and load of one membrane at one instant.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MembraneDiagnostics {
    /// Signed enclosed area (m²; positive for a counter-clockwise outline), per unit depth a volume.
    pub area_m2: f64,
    /// Current perimeter (m).
    pub perimeter_m: f64,
    /// Centroid of the enclosed region `[x, y]` (m).
    pub centroid_m: [f64; 2],
    /// Taylor deformation `(L - B)/(L + B)` of the equivalent ellipse (dimensionless, 0 for a circle).
    pub taylor_deformation: f64,
    /// Full major axis `L` of the equivalent ellipse (m).
    pub major_axis_m: f64,
    /// Full minor axis `B` of the equivalent ellipse (m).
    pub minor_axis_m: f64,
    /// Angle of the equivalent ellipse's major axis from the x axis, in (-π/2, π/2] (rad).
    pub inclination_rad: f64,
    /// Largest segment tension (N/m).
    pub max_tension_n_per_m: f64,
    /// Smallest segment tension (N/m).
    pub min_tension_n_per_m: f64,
    /// Number of Lagrangian points.
    pub points: usize,
}

/// Diagnostics of the polygon `points` (m) carrying segment tensions `tensions` (N/m).
pub fn diagnose(points: &[[f64; 2]], tensions: &[f64]) -> MembraneDiagnostics {
    let origin = points.first().copied().unwrap_or([0.0, 0.0]);
    let [a, mx, my, mxx, mxy, myy] = moments(points, origin);
    let (cx, cy) = if a != 0.0 { (mx / a, my / a) } else { (0.0, 0.0) };
    // Central moments, made positive whatever the orientation.
    let sign = a.signum();
    let ixx = sign * (mxx - a * cx * cx);
    let iyy = sign * (myy - a * cy * cy);
    let ixy = sign * (mxy - a * cx * cy);
    let mean = 0.5 * (ixx + iyy);
    let radius = (0.25 * (ixx - iyy).powi(2) + ixy * ixy).sqrt();
    let (mu1, mu2) = (mean + radius, (mean - radius).max(0.0));
    let (s1, s2) = (mu1.sqrt(), mu2.sqrt());
    let taylor = if s1 + s2 > 0.0 { (s1 - s2) / (s1 + s2) } else { 0.0 };
    let k = (4.0 / std::f64::consts::PI).powf(0.25);
    let (major, minor) = if mu1 > 0.0 && mu2 > 0.0 {
        (2.0 * k * (mu1.powi(3) / mu2).powf(0.125), 2.0 * k * (mu2.powi(3) / mu1).powf(0.125))
    } else {
        (0.0, 0.0)
    };
    let inclination = 0.5 * (2.0 * ixy).atan2(ixx - iyy);
    MembraneDiagnostics {
        area_m2: a,
        perimeter_m: perimeter(points),
        centroid_m: [origin[0] + cx, origin[1] + cy],
        taylor_deformation: taylor,
        major_axis_m: major,
        minor_axis_m: minor,
        inclination_rad: inclination,
        max_tension_n_per_m: tensions.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        min_tension_n_per_m: tensions.iter().copied().fold(f64::INFINITY, f64::min),
        points: points.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn ellipse(a: f64, b: f64, angle: f64, centre: [f64; 2], n: usize) -> Vec<[f64; 2]> {
        let (s, c) = angle.sin_cos();
        (0..n)
            .map(|k| {
                let t = 2.0 * PI * k as f64 / n as f64;
                let (u, v) = (a * t.cos(), b * t.sin());
                [centre[0] + c * u - s * v, centre[1] + s * u + c * v]
            })
            .collect()
    }

    #[test]
    fn circle_and_ellipse_against_exact_values() {
        let r = 1.5e-4;
        let centre = [6e-4, -1e-4];
        let d = diagnose(&ellipse(r, r, 0.0, centre, 4000), &[1.0, 2.0]);
        assert!((d.area_m2 / (PI * r * r) - 1.0).abs() < 1e-5, "{d:?}");
        assert!((d.perimeter_m / (2.0 * PI * r) - 1.0).abs() < 1e-5, "{d:?}");
        assert!(d.taylor_deformation.abs() < 1e-9);
        assert!((d.centroid_m[0] - centre[0]).abs() < 1e-15 && (d.centroid_m[1] - centre[1]).abs() < 1e-15);
        assert_eq!((d.min_tension_n_per_m, d.max_tension_n_per_m, d.points), (1.0, 2.0, 4000));

        let (a, b, angle) = (2e-4, 0.8e-4, 0.4);
        let d = diagnose(&ellipse(a, b, angle, centre, 4000), &[]);
        assert!((d.area_m2 / (PI * a * b) - 1.0).abs() < 1e-5, "{d:?}");
        // Ramanujan's second approximation to the ellipse perimeter (relative error ~ 1e-9 here).
        let h = ((a - b) / (a + b)).powi(2);
        let p = PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()));
        assert!((d.perimeter_m / p - 1.0).abs() < 1e-5, "{d:?} vs {p}");
        assert!((d.taylor_deformation - (a - b) / (a + b)).abs() < 1e-3, "{d:?}");
        assert!((d.major_axis_m / (2.0 * a) - 1.0).abs() < 1e-4, "{d:?}");
        assert!((d.minor_axis_m / (2.0 * b) - 1.0).abs() < 1e-4, "{d:?}");
        assert!((d.inclination_rad - angle).abs() < 1e-9, "{d:?}");
        assert!((d.centroid_m[0] - centre[0]).abs() < 1e-12 && (d.centroid_m[1] - centre[1]).abs() < 1e-12);
    }
}
