//! Membrane-wall repulsion: the lubrication film a capsule slides on, where the mesh cannot resolve it.
//!
//! A capsule larger than the throat slides through it on a thin film of fluid between membrane and wall. For
//! the paper's capsules that film is about `r Ca^(2/3)` thick (Bretherton; `Ca = mu U / E ~ 3e-4`), about a
//! micrometre, thirty times thinner than the elements across the throat. Unresolved, the film closes: a
//! membrane point next to a wall moves with the no-slip velocity there, nearly zero, the membrane is pinned
//! and the capsule clogs the throat (measured without this force: C4 stops at the throat's exit with dp rising
//! past 170 Pa). So, as capsule simulations commonly do, a short-range repulsion keeps each membrane point off
//! the walls by a short range (by default 1/26 of the throat's gap, 16.5 um in the paper's channel), so the film
//! stays open:
//!
//! ```text
//! f(d) = (E / delta) (delta / d + d / delta - 2)   for d < delta, 0 beyond   (force per unit membrane length, Pa)
//! ```
//!
//! `d` is the point's distance to the nearer wall (the vertical gap times the cosine of the wall's slope),
//! `delta` the range, a length the same on every mesh (`numerics.wall_contact_range_um`; by default 1/26 of the
//! throat's gap, 16.5 um in the paper's channel), or a number of local element heights
//! (`numerics.wall_contact_range`),
//! `E` the membrane modulus, so that the repulsion balances the membrane's own Laplace pressures `E / r` at a
//! fraction of `delta`. The force acts along the wall's normal, on the point's share of the membrane length;
//! its Jacobian enters the implicit coupling, so it does not limit the time step.
//!
//! The term `d / delta - 2` makes the force and its slope both vanish at `d = delta`, so that a point crossing
//! the edge of the range sees a smooth force. With the plain `delta / d - 1` the slope jumps from `-E / delta^2`
//! to zero there, and a loaded point sits near that edge (about `0.92 delta` for C4's Laplace load, an estimate).
//! With it a stiff membrane (E = 10 N/m) held against the walls of a graded mesh had steps whose Newton
//! iterations did not converge at any halving (measured: 16 refused tries and a capsule stuck at the throat's
//! exit); with the smooth form none, and the capsule leaves. The smooth force is the plain one times
//! `1 - d / delta`: the same at the wall, weaker across the range.

use crate::geometry::ChannelGeometry;
use crate::membrane::{JacobianBlock, Membrane};
use crate::scene::ContactRange;

/// The membrane-wall repulsion of one scene.
#[derive(Clone, Copy, Debug)]
pub struct WallContact {
    /// The channel's walls.
    pub geometry: ChannelGeometry,
    /// The range: a length, or a number of heights of the wall row of elements.
    pub range: ContactRange,
    /// The channel's height in heights of the row of elements at the wall ([`crate::mesh::Mesh::wall_rows`]:
    /// the elements across the channel on a uniform mesh).
    pub wall_rows: f64,
}

/// What the repulsion of one membrane point holds over a step, taken where the step starts: the nearer wall,
/// the range there and the point's share of the membrane length.
///
/// The force is the gradient of a potential of the distance to that wall, `F = f(d) grad d`, with the
/// distance the vertical gap times the cosine of the wall's slope, `d = (h(x) - sigma y) / sqrt(1 + h'(x)^2)`
/// (`grad d` is the wall's normal up to the gap's own slope). With the range and the length share held over the
/// step the point's force depends on that point alone, and the 2x2 block `f'(d) grad d grad d^T + f(d) grad^2 d`
/// is its whole derivative, and symmetric, as the condensed system needs: Newton's iterations of a step in
/// contact converge quadratically. (The block `f'(d) n n^T` alone misses terms of the order of the range over the
/// wall's radius of curvature: measured on C5 in the converging part of the throat, 16% of the force change,
/// and the iterations converged linearly, by a factor of 0.5 per iteration; 40 of C4's 52 contact steps ended
/// at the iteration cap. The distance frozen as its tangent line, or its Taylor quadratic, where the step
/// starts converges too, but moves the peak dp of C2 at 5 ms steps by 11% and 4%: a point slides up to
/// 0.05 mm along the wall in one step, more than the range.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactFrame {
    /// The nearer wall where the step starts: 1 for the upper, -1 for the lower.
    sigma: f64,
    /// The range `delta` there (m).
    delta: f64,
    /// The point's share of the membrane length (m).
    length: f64,
}

/// The distance of `x` to a wall (m), its gradient (dimensionless, into the fluid) and its Hessian (1/m).
fn distance(geometry: &ChannelGeometry, sigma: f64, x: [f64; 2]) -> (f64, [f64; 2], [[f64; 2]; 2]) {
    let [h, h1, h2, h3] = geometry.half_height_derivatives(x[0]);
    // d = gap c(x), gap = h - sigma y, c = (1 + h'^2)^(-1/2).
    let q = 1.0 + h1 * h1;
    let c = q.powf(-0.5);
    let c1 = -h1 * h2 * q.powf(-1.5);
    let c2 = -(h2 * h2 + h1 * h3) * q.powf(-1.5) + 3.0 * h1 * h1 * h2 * h2 * q.powf(-2.5);
    let gap = h - sigma * x[1];
    let grad = [h1 * c + gap * c1, -sigma * c];
    let hessian = [[h2 * c + 2.0 * h1 * c1 + gap * c2, -sigma * c1], [-sigma * c1, 0.0]];
    (gap * c, grad, hessian)
}

impl WallContact {
    /// The range `delta` (m) at abscissa `x` (m).
    pub fn range_at(&self, x: f64) -> f64 {
        match self.range {
            ContactRange::Metres(m) => m,
            // Not `r * element_height_at(x)`: this order of operations is the one the runs measured before a
            // range in metres existed, kept so that they repeat to the last bit.
            ContactRange::ElementHeights(r) => r * 2.0 * self.geometry.half_height_m(x) / self.wall_rows,
        }
    }

    /// The range at abscissa `x` (m) in heights of the local wall row of elements.
    pub fn range_in_element_heights(&self, x: f64) -> f64 {
        match self.range {
            ContactRange::Metres(m) => m / self.element_height_at(x),
            ContactRange::ElementHeights(r) => r,
        }
    }

    /// The height of the elements across the channel at abscissa `x` (m).
    pub fn element_height_at(&self, x: f64) -> f64 {
        2.0 * self.geometry.half_height_m(x) / self.wall_rows
    }

    /// The frame of each point of `membrane` for a step that starts at its current positions.
    pub fn frames(&self, membrane: &Membrane) -> Vec<ContactFrame> {
        let p = membrane.points();
        let n = p.len();
        (0..n)
            .map(|k| {
                let x = p[k];
                ContactFrame {
                    sigma: if x[1] >= 0.0 { 1.0 } else { -1.0 },
                    delta: self.range_at(x[0]),
                    length: 0.5 * (dist(p[(k + n - 1) % n], x) + dist(x, p[(k + 1) % n])),
                }
            })
            .collect()
    }

    /// Adds the repulsion on each point of `membrane` to `forces` (N/m, as the membrane's own) and, if given,
    /// its 2x2 Jacobian blocks `dF_k / dX_k` (N/m^2) to `jacobian`; returns how many points are within range of
    /// a wall. `frames` are the points' frames of this step ([`WallContact::frames`]).
    pub fn add(
        &self,
        membrane: &Membrane,
        frames: &[ContactFrame],
        forces: &mut [[f64; 2]],
        mut jacobian: Option<&mut Vec<JacobianBlock>>,
    ) -> usize {
        let mut active = 0;
        let modulus = membrane.modulus_n_per_m();
        for (k, (&x, fr)) in membrane.points().iter().zip(frames).enumerate() {
            let (distance, grad, hessian) = distance(&self.geometry, fr.sigma, x);
            if distance >= fr.delta {
                continue;
            }
            active += 1;
            // Closer than 2% of the range (or through the wall) the force's magnitude is held at its value
            // there: a point past the wall is pushed back as hard as one at the floor, and the force stays
            // bounded (the potential goes on linearly).
            let floor = 0.02 * fr.delta;
            let d = distance.max(floor);
            let f = modulus / fr.delta * (fr.delta / d + d / fr.delta - 2.0) * fr.length;
            forces[k][0] += f * grad[0];
            forces[k][1] += f * grad[1];
            if let Some(j) = jacobian.as_deref_mut() {
                let df = if distance < floor {
                    0.0
                } else {
                    modulus / fr.delta * (1.0 / fr.delta - fr.delta / (d * d)) * fr.length
                };
                let mut block = [[0.0; 2]; 2];
                for r in 0..2 {
                    for c in 0..2 {
                        block[r][c] = df * grad[r] * grad[c] + f * hessian[r][c];
                    }
                }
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
        let c = WallContact { geometry: g, range: ContactRange::ElementHeights(1.0), wall_rows: 13.0 };
        let h = 0.5e-3;
        let delta = 2.0 * h / 13.0;
        // A square whose top edge is half a range below the upper wall, away from the throat.
        let top = h - 0.5 * delta;
        let pts = vec![[0.2e-3, top - 0.2e-3], [0.4e-3, top - 0.2e-3], [0.4e-3, top], [0.2e-3, top]];
        let m = Membrane::with_law(pts, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
        let mut f = vec![[0.0; 2]; 4];
        let mut j = Vec::new();
        let frames = c.frames(&m);
        c.add(&m, &frames, &mut f, Some(&mut j));
        assert_eq!(f[0], [0.0, 0.0]);
        assert_eq!(f[1], [0.0, 0.0]);
        // f = E/delta (2 + 1/2 - 2) times the point's length share 0.2 mm: downwards, away from the wall.
        let expected = 0.01 / delta * 0.5 * 0.2e-3;
        assert!((f[2][1] + expected).abs() < 1e-12 * expected && f[2][0].abs() < 1e-18, "{:?}", f[2]);
        assert_eq!(j.len(), 2);
        // The Jacobian block is the derivative along the normal (central difference: error O(eps^2 / d^2)).
        let fd = central_difference(&c, &m, &frames, 2, 1);
        assert!((fd[1] - j[0].2[1][1]).abs() < 1e-8 * fd[1].abs(), "{fd:?} vs {:?}", j[0].2);
        // Through the wall the force is the floor's, and it no longer changes.
        let mut through = m.points().to_vec();
        through[2][1] = h + 0.1 * delta;
        let m3 = Membrane::with_law(through, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
        let (mut f3, mut j3) = (vec![[0.0; 2]; 4], Vec::new());
        c.add(&m3, &frames, &mut f3, Some(&mut j3));
        let floor = 0.01 / delta * (1.0 / 0.02 + 0.02 - 2.0) * 0.2e-3;
        assert!((f3[2][1] + floor).abs() < 1e-12 * floor, "{:?}", f3[2]);
        assert_eq!(j3.iter().find(|b| b.0 == 2).map(|b| b.2), Some([[0.0; 2]; 2]));
        // A range in metres is the same anywhere, whatever the elements: here a third of the one above.
        let c_m = WallContact { range: ContactRange::Metres(delta / 3.0), ..c };
        let frames_m = c_m.frames(&m);
        assert!(frames_m.iter().all(|f| (f.delta - delta / 3.0).abs() < 1e-18));
        let mut f_m = vec![[0.0; 2]; 4];
        // Point 2 is half the old range from the wall: beyond the new one, no force.
        assert_eq!(c_m.add(&m, &frames_m, &mut f_m, None), 0);
        assert_eq!(f_m[2], [0.0, 0.0]);
    }

    /// `d F_k / d X_k,c` of the points' forces by central differences, the frames held.
    fn central_difference(c: &WallContact, m: &Membrane, frames: &[ContactFrame], k: usize, col: usize) -> [f64; 2] {
        let eps = 1e-10;
        let force = |sign: f64| {
            let mut p = m.points().to_vec();
            p[k][col] += sign * eps;
            let moved = Membrane::with_law(p, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
            let mut f = vec![[0.0; 2]; m.len()];
            c.add(&moved, frames, &mut f, None);
            f[k]
        };
        let (plus, minus) = (force(1.0), force(-1.0));
        [(plus[0] - minus[0]) / (2.0 * eps), (plus[1] - minus[1]) / (2.0 * eps)]
    }

    #[test]
    fn in_the_throat_the_block_is_the_whole_derivative_of_the_force() {
        // A point in the converging part of the throat, where the wall slopes and curves, a third of a range
        // below the upper wall; a triangle of membrane around it.
        let g = paper();
        let c = WallContact { geometry: g, range: ContactRange::ElementHeights(0.5), wall_rows: 13.0 };
        let x = 1.37e-3;
        let (h, slope) = (g.half_height_m(x), g.half_height_slope(x));
        let delta = 0.5 * 2.0 * h / 13.0;
        let y = h - (delta / 3.0) * (1.0 + slope * slope).sqrt();
        let pts = vec![[x, y], [x - 0.1e-3, y - 0.2e-3], [x + 0.1e-3, y - 0.2e-3]];
        let m = Membrane::with_law(pts, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
        let frames = c.frames(&m);
        assert_eq!(frames[0].sigma, 1.0);
        // The distance is the gap times the cosine of the slope, wherever the point goes.
        let moved = [x + 0.25 * delta, y + 0.1 * delta];
        let (d, _, _) = distance(&g, 1.0, moved);
        let true_gap = (g.half_height_m(moved[0]) - moved[1]) / (1.0 + g.half_height_slope(moved[0]).powi(2)).sqrt();
        assert!((d - true_gap).abs() < 1e-15, "{d} {true_gap}");
        // Its gradient is the distance's (central differences).
        let (_, grad, _) = distance(&g, 1.0, moved);
        for col in 0..2 {
            let eps = 1e-9;
            let (mut a, mut b) = (moved, moved);
            a[col] += eps;
            b[col] -= eps;
            let fd = (distance(&g, 1.0, a).0 - distance(&g, 1.0, b).0) / (2.0 * eps);
            assert!((fd - grad[col]).abs() < 1e-7, "{col}: {fd} vs {}", grad[col]);
        }
        // At a displaced iterate (a quarter range down the channel, a tenth towards the wall), the block is
        // the derivative of the force in both directions, and symmetric.
        let mut p = m.points().to_vec();
        p[0] = [x + 0.25 * delta, y + 0.1 * delta];
        let m = Membrane::with_law(p, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0);
        let (mut f, mut j) = (vec![[0.0; 2]; 3], Vec::new());
        assert_eq!(c.add(&m, &frames, &mut f, Some(&mut j)), 1);
        let block = j[0].2;
        for col in 0..2 {
            let fd = central_difference(&c, &m, &frames, 0, col);
            for row in 0..2 {
                let scale = block[1][1].abs();
                assert!((fd[row] - block[row][col]).abs() < 1e-6 * scale, "[{row}][{col}]: {fd:?} vs {block:?}");
            }
        }
        assert!((block[0][1] - block[1][0]).abs() <= 1e-15 * block[1][1].abs(), "{block:?}");
    }
}
