//! Point location: which element holds a membrane point, and where in it.
//!
//! The coupling evaluates the Q2 basis at every membrane point, so it needs, for a physical point `x`, the
//! element `K` and the reference coordinates `xi` with `F_K(xi) = x`. On our mesh the answer has a closed
//! form: the map of a column of elements is `(xi, eta) -> (x(xi), H(xi) S(eta))`, where `x(xi)` and `S(eta)`
//! are the quadratic interpolants of the column's node abscissae and the row's relative heights `s = y / h`
//! (affine on a uniform mesh), and `H(xi)` that of the wall half-height through the column's three node
//! columns. So `xi` follows from `x`, then `eta` from `y / H(xi)`. We use that as the first guess and then run the general algorithm, an inverse
//! isoparametric map by Newton's method with a walk to the neighbouring element whenever Newton leaves the
//! reference square. The closed form makes the walk rare; the walk keeps location exact even where the
//! closed form would be off by round-off at an element edge.
//!
//! *Points that reach a wall.* The fluid velocity is zero on the walls, so a membrane point can only reach one
//! through the error of a time step. [`confine`] moves such a point back inside, to `|s| = 1 - 2 WALL_MARGIN / n`
//! (a fixed fraction of the wall row's height, `n` = [`Mesh::wall_rows`]), and says so; the run counts these events per capsule and writes
//! them to the log. A point beyond the inlet or the outlet cannot be moved back: that is an error the run
//! reports (the capsule has left the channel).

use crate::fem::element::{q2_shape, Q2_NODES};
use crate::mesh::Mesh;

/// How close to a wall (in element heights) a confined point is put back.
pub const WALL_MARGIN: f64 = 0.01;

/// Tolerance of the reference square, `|xi| <= 1 + REFERENCE_TOLERANCE`.
const REFERENCE_TOLERANCE: f64 = 1e-12;

/// A point located in the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Location {
    /// The element.
    pub element: usize,
    /// Reference coordinates in `[-1, 1]^2`.
    pub xi: [f64; 2],
}

/// Why a point could not be located.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Outside {
    /// Upstream of the inlet.
    #[error("upstream of the inlet (x = {x_mm:.4} mm)")]
    Upstream {
        /// The point's x (mm).
        x_mm: f64,
    },
    /// Downstream of the outlet.
    #[error("downstream of the outlet (x = {x_mm:.4} mm)")]
    Downstream {
        /// The point's x (mm).
        x_mm: f64,
    },
    /// Beyond a wall: `s = y / H(x)` has `|s| > 1`.
    #[error("beyond a wall (x = {x_mm:.4} mm, y / h = {s:.6})")]
    BeyondWall {
        /// The point's x (mm).
        x_mm: f64,
        /// The relative height `y / H(x)` (dimensionless).
        s: f64,
    },
}

/// The interpolated wall half-height `H(xi)` of column `ex` (m).
fn column_half_height(mesh: &Mesh, ex: usize, xi: f64) -> f64 {
    let top = mesh.node_rows() - 1;
    let h = |a: usize| mesh.nodes[mesh.node_index(2 * ex + a, top)][1];
    let l = [0.5 * xi * (xi - 1.0), 1.0 - xi * xi, 0.5 * xi * (xi + 1.0)];
    l[0] * h(0) + l[1] * h(1) + l[2] * h(2)
}

/// The relative height `s = y / H(x)` of a point inside the channel's x-range: -1 on the lower wall, 1 on the
/// upper one, as the mesh's walls are drawn (quadratic between nodes).
pub fn relative_height(mesh: &Mesh, x: [f64; 2]) -> f64 {
    let (ex, xi) = mesh.column_of(x[0]);
    x[1] / column_half_height(mesh, ex, xi)
}

/// The closed-form location (see the module docs), without checks.
fn closed_form(mesh: &Mesh, x: [f64; 2]) -> Location {
    let (ex, xi) = mesh.column_of(x[0]);
    let s = x[1] / column_half_height(mesh, ex, xi);
    let (ey, eta) = mesh.row_of(s);
    Location { element: mesh.element_index(ex, ey), xi: [xi, eta] }
}

/// The element holding `x`, or the nearest one for a point outside the mesh (no checks: for sizes, not for
/// interpolation).
pub fn element_of(mesh: &Mesh, x: [f64; 2]) -> usize {
    closed_form(mesh, x).element
}

/// The map of element `e` at `xi` and its Jacobian `d x / d xi`.
fn map_with_jacobian(mesh: &Mesh, e: usize, xi: [f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
    let (phi, grad) = q2_shape(xi[0], xi[1]);
    let nodes = &mesh.elements[e];
    let mut x = [0.0; 2];
    let mut j = [[0.0; 2]; 2];
    for k in 0..Q2_NODES {
        let p = mesh.nodes[nodes[k]];
        for r in 0..2 {
            x[r] += phi[k] * p[r];
            for c in 0..2 {
                j[r][c] += p[r] * grad[k][c];
            }
        }
    }
    (x, j)
}

/// Locates `x` (m): element and reference coordinates, exact to round-off.
///
/// # Errors
/// [`Outside`] when `x` lies upstream of the inlet, downstream of the outlet, or beyond a wall.
pub fn locate(mesh: &Mesh, x: [f64; 2]) -> Result<Location, Outside> {
    let length = mesh.geometry.length_m;
    let slack = 1e-12 * length;
    if x[0] < -slack {
        return Err(Outside::Upstream { x_mm: x[0] * 1e3 });
    }
    if x[0] > length + slack {
        return Err(Outside::Downstream { x_mm: x[0] * 1e3 });
    }
    let s = relative_height(mesh, x);
    if s.abs() > 1.0 + 1e-12 {
        return Err(Outside::BeyondWall { x_mm: x[0] * 1e3, s });
    }
    Ok(newton_walk(mesh, x, closed_form(mesh, x)))
}

/// Inverse isoparametric map by Newton's method from `guess`, walking to the neighbour across the edge Newton
/// crossed. A point on the boundary of the mesh ends in the boundary element with `xi` clamped to the square.
pub fn newton_walk(mesh: &Mesh, x: [f64; 2], guess: Location) -> Location {
    let mut loc = guess;
    // A walk visits each element at most once in a straight line; the bound only stops a pathological cycle.
    for _ in 0..(mesh.nx + mesh.ny + 4) {
        let mut xi = loc.xi;
        for _ in 0..8 {
            let (y, j) = map_with_jacobian(mesh, loc.element, xi);
            let r = [x[0] - y[0], x[1] - y[1]];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let d = [(j[1][1] * r[0] - j[0][1] * r[1]) / det, (-j[1][0] * r[0] + j[0][0] * r[1]) / det];
            xi = [xi[0] + d[0], xi[1] + d[1]];
            if d[0].abs().max(d[1].abs()) < 1e-14 {
                break;
            }
        }
        let (ex, ey) = mesh.element_position(loc.element);
        let step = |v: f64, i: usize, n: usize| -> Option<usize> {
            if v > 1.0 + REFERENCE_TOLERANCE && i + 1 < n {
                Some(i + 1)
            } else if v < -1.0 - REFERENCE_TOLERANCE && i > 0 {
                Some(i - 1)
            } else {
                None
            }
        };
        match (step(xi[0], ex, mesh.nx), step(xi[1], ey, mesh.ny)) {
            (None, None) => {
                return Location { element: loc.element, xi: [xi[0].clamp(-1.0, 1.0), xi[1].clamp(-1.0, 1.0)] };
            }
            (nx, ny) => {
                let (ex, ey) = (nx.unwrap_or(ex), ny.unwrap_or(ey));
                let wrap = |v: f64, moved: bool| {
                    if !moved {
                        v.clamp(-1.0, 1.0)
                    } else if v > 0.0 {
                        -1.0
                    } else {
                        1.0
                    }
                };
                loc = Location {
                    element: mesh.element_index(ex, ey),
                    xi: [wrap(xi[0], nx.is_some()), wrap(xi[1], ny.is_some())],
                };
            }
        }
    }
    loc
}

/// Moves a point that lies beyond a wall, or closer to it than `WALL_MARGIN` element heights, back to that
/// distance along the same column; returns the point and whether it was moved.
///
/// # Errors
/// [`Outside::Upstream`] or [`Outside::Downstream`] when the point has left through the inlet or outlet.
pub fn confine(mesh: &Mesh, x: [f64; 2]) -> Result<([f64; 2], bool), Outside> {
    let length = mesh.geometry.length_m;
    if x[0] < 0.0 {
        return Err(Outside::Upstream { x_mm: x[0] * 1e3 });
    }
    if x[0] > length {
        return Err(Outside::Downstream { x_mm: x[0] * 1e3 });
    }
    let (ex, xi) = mesh.column_of(x[0]);
    let h = column_half_height(mesh, ex, xi);
    let s_max = 1.0 - 2.0 * WALL_MARGIN / mesh.wall_rows();
    let s = x[1] / h;
    if s.abs() <= s_max {
        Ok((x, false))
    } else {
        Ok(([x[0], s.signum() * s_max * h], true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::element::map_point;
    use crate::geometry::tests::paper;

    #[test]
    fn locates_mapped_points_exactly() {
        located_exactly(&Mesh::channel(&paper(), 52, 13));
    }

    #[test]
    fn locates_mapped_points_exactly_on_a_graded_mesh() {
        let m = Mesh::graded(&paper(), 52, 13, crate::mesh::Grading { wall_ratio: 4.0, throat_ratio: 3.0 });
        located_exactly(&m);
        // And the closed form alone is already exact there: no walk needed.
        let e = m.element_index(20, 12);
        let x = map_point(&m.element_nodes(e), [0.3, 0.8]).x;
        let guess = closed_form(&m, x);
        assert_eq!(guess.element, e);
        assert!((guess.xi[0] - 0.3).abs() < 1e-12 && (guess.xi[1] - 0.8).abs() < 1e-12, "{guess:?}");
    }

    fn located_exactly(m: &Mesh) {
        // Points given by their element and reference coordinates come back to the same element and xi.
        let mut worst: f64 = 0.0;
        for e in (0..m.elements.len()).step_by(7) {
            for xi in [[-0.9, 0.3], [0.0, 0.0], [0.77, -0.61], [0.999, 0.999]] {
                let x = map_point(&m.element_nodes(e), xi).x;
                let loc = locate(m, x).unwrap();
                assert_eq!(loc.element, e, "point {x:?}");
                worst = worst.max((loc.xi[0] - xi[0]).abs()).max((loc.xi[1] - xi[1]).abs());
            }
        }
        assert!(worst < 1e-12, "largest reference-coordinate error {worst:e}");
    }

    #[test]
    fn walks_from_a_wrong_guess() {
        let m = Mesh::channel(&paper(), 52, 13);
        let target = m.element_index(30, 9);
        let x = map_point(&m.element_nodes(target), [0.2, -0.4]).x;
        let loc = newton_walk(&m, x, Location { element: m.element_index(25, 2), xi: [0.0, 0.0] });
        assert_eq!(loc.element, target);
        assert!((loc.xi[0] - 0.2).abs() < 1e-12 && (loc.xi[1] + 0.4).abs() < 1e-12, "{loc:?}");
    }

    #[test]
    fn points_outside_are_named_and_confined() {
        let g = paper();
        let m = Mesh::channel(&g, 52, 13);
        let xc = g.throat_centre_m;
        let h = g.half_height_m(xc);
        assert!(matches!(locate(&m, [xc, 1.01 * h]), Err(Outside::BeyondWall { .. })));
        assert!(matches!(locate(&m, [-1e-6, 0.0]), Err(Outside::Upstream { .. })));
        assert!(matches!(locate(&m, [g.length_m + 1e-6, 0.0]), Err(Outside::Downstream { .. })));
        let (p, moved) = confine(&m, [xc, -1.2 * h]).unwrap();
        assert!(moved);
        let s = relative_height(&m, p);
        assert!((s + 1.0 - 2.0 * WALL_MARGIN / 13.0).abs() < 1e-12, "confined to s = {s}");
        assert!(locate(&m, p).is_ok());
        assert_eq!(confine(&m, [xc, 0.5 * h]).unwrap(), ([xc, 0.5 * h], false));
    }
}
