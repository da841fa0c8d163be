//! Graded meshes: the node columns packed towards the throat, the node rows towards the walls.
//!
//! A capsule's pressure drop is decided where it squeezes: in the throat, on the thin films between membrane
//! and walls. Measured on C4 to 0.45 s (5 ms steps, wall repulsion at 16.5 um): doubling the elements across the
//! channel moves the peak dp from 21.27 to 19.01 Pa, doubling them along it only to 20.81 Pa, against 18.44 Pa
//! on four times the paper mesh. So the rows are packed towards the walls and the columns towards the throat,
//! by smooth maps of the uniform grid: a smooth map keeps the isoparametric elements' orders of convergence
//! under refinement (the mesh of `2 nx x 2 ny` elements samples the same map twice as finely).
//!
//! *Across*, the relative height `s = y / h(x)` of row coordinate `eta` in `[-1, 1]` is
//!
//! ```text
//! S(eta) = (eta + (r - 1) (eta - eta^3 / 3)) / (1 + 2 (r - 1) / 3),    S'(eta) ~ 1 + (r - 1) (1 - eta^2),
//! ```
//!
//! so the rows at the axis are `r = wall_ratio` times as tall as those at the walls.
//!
//! *Along*, the element density is `rho(x) = 1 + (r - 1) w(x)` with `r = throat_ratio` and `w` a plateau of
//! one over the throat (`|x - x_c| <= l_t / 2`) that falls to zero over half a throat length on each side as
//! `cos^2` (so `rho` has a continuous slope); the node columns sit at equal steps of `G(x) = int_0^x rho`.
//! The elements in the throat are `r` times narrower than those away from it.

use crate::geometry::ChannelGeometry;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// How the mesh is graded; both ratios 1 (the default) is the uniform mesh.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Grading {
    /// Height of the rows at the axis over the height of the rows at the walls (dimensionless, at least 1).
    pub wall_ratio: f64,
    /// Width of the columns away from the throat over their width in it (dimensionless, at least 1).
    pub throat_ratio: f64,
}

impl Default for Grading {
    fn default() -> Self {
        Grading::UNIFORM
    }
}

impl Grading {
    /// The uniform mesh.
    pub const UNIFORM: Grading = Grading { wall_ratio: 1.0, throat_ratio: 1.0 };

    /// True for the uniform mesh (the scene then leaves `grading` out).
    pub fn is_uniform(&self) -> bool {
        self.wall_ratio == 1.0 && self.throat_ratio == 1.0
    }

    /// The relative heights `s` of the `rows` node rows, from the lower wall (-1) to the upper (1).
    pub fn node_rows(&self, rows: usize) -> Vec<f64> {
        let r = self.wall_ratio;
        (0..rows)
            .map(|j| {
                let eta = -1.0 + 2.0 * j as f64 / (rows - 1) as f64;
                if r == 1.0 {
                    // The uniform mesh to the last bit, as before grading existed.
                    eta
                } else {
                    (eta + (r - 1.0) * (eta - eta * eta * eta / 3.0)) / (1.0 + 2.0 * (r - 1.0) / 3.0)
                }
            })
            .collect()
    }

    /// The abscissae (m) of the `columns` node columns of `geometry`, from the inlet to the outlet.
    pub fn node_columns(&self, geometry: &ChannelGeometry, columns: usize) -> Vec<f64> {
        let length = geometry.length_m;
        let last = (columns - 1) as f64;
        if self.throat_ratio == 1.0 {
            return (0..columns).map(|i| length * i as f64 / last).collect();
        }
        let g = |x: f64| self.cumulative_density(geometry, x);
        let total = g(length);
        (0..columns)
            .map(|i| match i {
                0 => 0.0,
                _ if i == columns - 1 => length,
                _ => {
                    // G is increasing with slope at least 1: bisection to round-off.
                    let target = total * i as f64 / last;
                    let (mut lo, mut hi) = (0.0, length);
                    for _ in 0..200 {
                        let mid = 0.5 * (lo + hi);
                        if g(mid) < target {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                        if hi - lo <= 1e-15 * length {
                            break;
                        }
                    }
                    0.5 * (lo + hi)
                }
            })
            .collect()
    }

    /// `G(x) = int_0^x rho` (m), the element density's integral along the channel.
    fn cumulative_density(&self, geometry: &ChannelGeometry, x: f64) -> f64 {
        let plateau = 0.5 * geometry.throat_length_m;
        let taper = 0.5 * geometry.throat_length_m;
        // W(u) = int_0^u w for the even plateau-and-taper w of u = x - x_c, odd in u.
        let w_integral = |u: f64| {
            let a = u.abs();
            let k = PI / (2.0 * taper);
            let v = if a <= plateau {
                a
            } else if a <= plateau + taper {
                let t = a - plateau;
                plateau + 0.5 * t + (2.0 * k * t).sin() / (4.0 * k)
            } else {
                plateau + 0.5 * taper
            };
            v.copysign(u)
        };
        let c = geometry.throat_centre_m;
        x + (self.throat_ratio - 1.0) * (w_integral(x - c) - w_integral(-c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::tests::paper;

    #[test]
    fn uniform_grading_is_the_uniform_grid() {
        let g = paper();
        let xs = Grading::UNIFORM.node_columns(&g, 105);
        let ss = Grading::UNIFORM.node_rows(27);
        assert_eq!(xs[52], g.length_m * 52.0 / 104.0);
        assert_eq!(ss[0], -1.0);
        assert_eq!(ss[26], 1.0);
    }

    #[test]
    fn the_ratios_are_the_ratios_of_element_sizes() {
        let g = paper();
        let grading = Grading { wall_ratio: 3.0, throat_ratio: 2.0 };
        // Fine enough that the element sizes sample S' and 1 / rho at their extremes.
        let ss = grading.node_rows(2001);
        let (wall, axis) = (ss[1] - ss[0], ss[1001] - ss[1000]);
        assert!((axis / wall - 3.0).abs() < 1e-2, "wall ratio {}", axis / wall);
        assert!((ss[0] + 1.0).abs() < 1e-15 && (ss[2000] - 1.0).abs() < 1e-15);
        let xs = grading.node_columns(&g, 4501);
        let width = |x: f64| {
            let i = xs.iter().position(|&c| c >= x).unwrap();
            xs[i] - xs[i - 1]
        };
        let ratio = width(0.2e-3) / width(g.throat_centre_m);
        assert!((ratio - 2.0).abs() < 1e-2, "throat ratio {ratio}");
        assert!(xs.windows(2).all(|w| w[1] > w[0]));
        assert_eq!((xs[0], xs[4500]), (0.0, g.length_m));
    }
}
