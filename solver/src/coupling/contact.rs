//! Membrane-wall repulsion: the lubrication film a capsule slides on, where the mesh cannot resolve it.
//!
//! A capsule larger than the throat slides through it on a thin film of fluid between membrane and wall. For
//! the paper's capsules that film is about `r Ca^(2/3)` thick (Bretherton; `Ca = mu U / E ~ 3e-4`), about a
//! micrometre, thirty times thinner than the elements across the throat. Unresolved, the film closes: a
//! membrane point next to a wall moves with the no-slip velocity there, nearly zero, the membrane is pinned
//! and the capsule clogs the throat (measured without this force: C4 stops at the throat's exit with dp rising
//! past 170 Pa). So, as capsule simulations commonly do, a short-range repulsion keeps each membrane point off
//! the walls by a fraction of an element (the range is half an element height by default), so the film stays
//! open:
//!
//! ```text
//! f(d) = (E / delta) (delta / d - 1)   for d < delta, 0 beyond       (force per unit membrane length, Pa)
//! ```
//!
//! `d` is the point's distance to the nearer wall (the vertical gap times the cosine of the wall's slope),
//! `delta` the range, a number of local element heights across the channel (`numerics.wall_contact_range`),
//! `E` the membrane modulus, so that the repulsion balances the membrane's own Laplace pressures `E / r` at a
//! fraction of `delta`. The force acts along the wall's normal, on the point's share of the membrane length;
//! its Jacobian enters the implicit coupling, so it does not limit the time step.

use crate::geometry::ChannelGeometry;
use crate::membrane::{JacobianBlock, Membrane};

/// The membrane-wall repulsion of one scene.
#[derive(Clone, Copy, Debug)]
pub struct WallContact {
    /// The channel's walls.
    pub geometry: ChannelGeometry,
    /// Range in element heights (dimensionless).
    pub range_elements: f64,
    /// Elements across the channel.
    pub ny: usize,
}

impl WallContact {
    /// Adds the repulsion on each point of `membrane` to `forces` (N/m) and, if given, its 2x2 Jacobian blocks
    /// `dF_k / dX_k` (N/m^2) to `jacobian`; returns how many points are within range of a wall.
    pub fn add(
        &self,
        membrane: &Membrane,
        forces: &mut [[f64; 2]],
        mut jacobian: Option<&mut Vec<JacobianBlock>>,
    ) -> usize {
        let mut active = 0;
        let modulus = membrane.modulus_n_per_m();
        let p = membrane.points();
        let n = p.len();
        for k in 0..n {
            let x = p[k];
            let h = self.geometry.half_height_m(x[0]);
            let slope = self.geometry.half_height_slope(x[0]);
            let delta = self.range_elements * 2.0 * h / self.ny as f64;
            let root = (1.0 + slope * slope).sqrt();
            // The nearer wall, its inward normal and the distance to it.
            let (gap, normal) = if x[1] >= 0.0 {
                (h - x[1], [slope / root, -1.0 / root])
            } else {
                (h + x[1], [slope / root, 1.0 / root])
            };
            let d = (gap / root).max(0.02 * delta);
            if d >= delta {
                continue;
            }
            active += 1;
            let length = 0.5 * (dist(p[(k + n - 1) % n], x) + dist(x, p[(k + 1) % n]));
            let f = modulus / delta * (delta / d - 1.0) * length;
            forces[k][0] += f * normal[0];
            forces[k][1] += f * normal[1];
            if let Some(j) = jacobian.as_deref_mut() {
                let df = -modulus / (d * d) * length;
                let block = [
                    [df * normal[0] * normal[0], df * normal[0] * normal[1]],
                    [df * normal[1] * normal[0], df * normal[1] * normal[1]],
                ];
                j.push((k, k, block));
            }
        }
        active
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::tests::paper;
    use crate::membrane::StretchLaw;

    #[test]
    fn pushes_points_off_the_walls_only_within_range() {
        let g = paper();
        let c = WallContact { geometry: g, range_elements: 1.0, ny: 13 };
        let h = 0.5e-3;
        let delta = 2.0 * h / 13.0;
        // A square whose top edge is half a range below the upper wall, away from the throat.
        let top = h - 0.5 * delta;
        let pts = vec![[0.2e-3, top - 0.2e-3], [0.4e-3, top - 0.2e-3], [0.4e-3, top], [0.2e-3, top]];
        let m = Membrane::with_law(pts, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
        let mut f = vec![[0.0; 2]; 4];
        let mut j = Vec::new();
        c.add(&m, &mut f, Some(&mut j));
        assert_eq!(f[0], [0.0, 0.0]);
        assert_eq!(f[1], [0.0, 0.0]);
        // f = E/delta (2 - 1) times the point's length share 0.2 mm: downwards, away from the wall.
        let expected = 0.01 / delta * 0.2e-3;
        assert!((f[2][1] + expected).abs() < 1e-12 * expected && f[2][0].abs() < 1e-18, "{:?}", f[2]);
        assert_eq!(j.len(), 2);
        // The Jacobian block is the derivative along the normal: a small step towards the wall.
        let eps = 1e-9;
        let mut moved = m.points().to_vec();
        moved[2][1] += eps;
        let m2 = Membrane::with_law(moved, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
        let mut f2 = vec![[0.0; 2]; 4];
        c.add(&m2, &mut f2, None);
        let fd = (f2[2][1] - f[2][1]) / eps;
        // The block leaves out the change of the point's length share (here d(length)/dy = 1/2, a 5% term
        // for this coarse square, O(ds/delta) smaller on a refined membrane); with it the two agree.
        let length_term = -(0.01 / delta) * (delta / (0.5 * delta) - 1.0) * 0.5;
        assert!((fd - (j[0].2[1][1] + length_term)).abs() < 1e-4 * fd.abs(), "{fd} vs {}", j[0].2[1][1]);
    }
}
