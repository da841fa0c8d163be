//! The structured, mapped, biquadratic quadrilateral mesh of the channel.
//!
//! The channel is the image of the rectangle `[0, L] x [-1, 1]` under `(x, s) -> (x, s h(x))`, with `h` the wall
//! half-height of [`ChannelGeometry`]. We place a `(2 nx + 1) x (2 ny + 1)` grid of nodes on the rectangle and map
//! each node exactly; each element's nine nodes then define its isoparametric Q2 map. The walls are therefore
//! exact at every node and quadratic in between: the geometric error is of order `h^3`, below the velocity's.
//!
//! Node `(i, j)` (column `i` along the channel, row `j` across, from the lower wall) has the index
//! `i + (2 nx + 1) j`. Element `(ex, ey)` has the index `ex + nx ey` and owns nodes `i = 2 ex + a`,
//! `j = 2 ey + b`, `a, b` in `0..3`, numbered locally `a + 3 b` as in [`crate::fem::element`].
//!
//! The grid on the rectangle need not be uniform: [`grading`] packs the node columns towards the throat and the
//! rows towards the walls. Every node column is still a vertical line `x = x_i` and every node row a curve
//! `s = s_j`, so the map of an element is `(xi, eta) -> (X(xi), H(xi) S(eta))` with `X`, `H`, `S` the quadratic
//! interpolants of the element's node abscissae, wall half-heights and relative heights; point location keeps a
//! closed form ([`Mesh::column_of`], [`Mesh::row_of`]).

pub mod grading;

pub use grading::Grading;

use crate::fem::element::{map_point, Q2_NODES};
use crate::geometry::ChannelGeometry;

/// Which boundary a node or element edge lies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Boundary {
    /// `x = 0`.
    Inlet,
    /// `x = L`.
    Outlet,
    /// The lower wall `y = -h(x)`.
    BottomWall,
    /// The upper wall `y = +h(x)`.
    TopWall,
}

/// A structured mesh of Q2 elements on the channel.
#[derive(Clone, Debug)]
pub struct Mesh {
    /// The channel the mesh covers.
    pub geometry: ChannelGeometry,
    /// Elements along the channel.
    pub nx: usize,
    /// Elements across the channel.
    pub ny: usize,
    /// Node coordinates (m).
    pub nodes: Vec<[f64; 2]>,
    /// The nine nodes of each element, in local lexicographic order.
    pub elements: Vec<[usize; Q2_NODES]>,
    /// How the grid is graded ([`Grading::UNIFORM`] for the uniform mesh).
    pub grading: Grading,
    /// The abscissa of each node column (m), `2 nx + 1` of them.
    pub columns_x: Vec<f64>,
    /// The relative height `s = y / h(x)` of each node row, `2 ny + 1` of them, from -1 to 1.
    pub rows_s: Vec<f64>,
}

/// The reference coordinate `t` in `[-1, 1]` at which the quadratic through `(-1, v0), (0, v1), (1, v2)` takes
/// the value `v`, for values that increase along the element (the root near the affine one).
fn inverse_quadratic(v: [f64; 3], value: f64) -> f64 {
    let a = 0.5 * (v[0] + v[2]) - v[1];
    let b = 0.5 * (v[2] - v[0]);
    let d = value - v[1];
    if a.abs() <= 1e-12 * b.abs() {
        d / b
    } else {
        // The form without cancellation of `(-b + sqrt(b^2 + 4 a d)) / (2 a)`.
        2.0 * d / (b + (b * b + 4.0 * a * d).max(0.0).sqrt())
    }
}

/// The interval `k` of `0..n` (clamped) of the even-indexed breakpoints `nodes[2 k] <= value <= nodes[2 k + 2]`.
fn interval_of(nodes: &[f64], n: usize, value: f64) -> usize {
    // The first breakpoint above `value`, less one.
    let (mut lo, mut hi) = (0, n);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if nodes[2 * mid + 2] <= value {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo.min(n - 1)
}

impl Mesh {
    /// Builds the uniform `nx x ny` mesh of `geometry`.
    ///
    /// # Panics
    /// If `nx` or `ny` is zero (the scene's validation rules this out).
    pub fn channel(geometry: &ChannelGeometry, nx: usize, ny: usize) -> Self {
        Mesh::graded(geometry, nx, ny, Grading::UNIFORM)
    }

    /// Builds the `nx x ny` mesh of `geometry` graded by `grading`.
    ///
    /// # Panics
    /// If `nx` or `ny` is zero (the scene's validation rules this out).
    pub fn graded(geometry: &ChannelGeometry, nx: usize, ny: usize, grading: Grading) -> Self {
        assert!(nx > 0 && ny > 0, "a mesh needs at least one element each way");
        let (cols, rows) = (2 * nx + 1, 2 * ny + 1);
        let columns_x = grading.node_columns(geometry, cols);
        let rows_s = grading.node_rows(rows);
        let mut nodes = Vec::with_capacity(cols * rows);
        for &s in &rows_s {
            for &x in &columns_x {
                nodes.push([x, s * geometry.half_height_m(x)]);
            }
        }
        let mut elements = Vec::with_capacity(nx * ny);
        for ey in 0..ny {
            for ex in 0..nx {
                let mut e = [0; Q2_NODES];
                for b in 0..3 {
                    for a in 0..3 {
                        e[a + 3 * b] = (2 * ex + a) + cols * (2 * ey + b);
                    }
                }
                elements.push(e);
            }
        }
        Mesh { geometry: *geometry, nx, ny, nodes, elements, grading, columns_x, rows_s }
    }

    /// The column of elements holding abscissa `x` (m; clamped to the mesh) and the reference `xi` there.
    pub fn column_of(&self, x: f64) -> (usize, f64) {
        if self.grading.throat_ratio == 1.0 {
            // The uniform grid's closed form, as the runs before grading measured it.
            let t = x / self.geometry.length_m * self.nx as f64;
            let ex = (t.floor().max(0.0) as usize).min(self.nx - 1);
            return (ex, 2.0 * (t - ex as f64) - 1.0);
        }
        let ex = interval_of(&self.columns_x, self.nx, x);
        let c = &self.columns_x[2 * ex..2 * ex + 3];
        (ex, inverse_quadratic([c[0], c[1], c[2]], x))
    }

    /// The row of elements holding relative height `s = y / H` (clamped to the mesh) and the reference `eta`.
    pub fn row_of(&self, s: f64) -> (usize, f64) {
        if self.grading.wall_ratio == 1.0 {
            let t = 0.5 * (s + 1.0) * self.ny as f64;
            let ey = (t.floor().max(0.0) as usize).min(self.ny - 1);
            return (ey, 2.0 * (t - ey as f64) - 1.0);
        }
        let ey = interval_of(&self.rows_s, self.ny, s);
        let r = &self.rows_s[2 * ey..2 * ey + 3];
        (ey, inverse_quadratic([r[0], r[1], r[2]], s))
    }

    /// The number of rows of the wall row's height that would fill the channel's height: `ny` on the uniform
    /// mesh. Lengths "in element heights" next to a wall (the wall repulsion's range, the margin of a confined
    /// point) are in heights of the row at the wall.
    pub fn wall_rows(&self) -> f64 {
        if self.grading.wall_ratio == 1.0 {
            self.ny as f64
        } else {
            2.0 / (self.rows_s[2] - self.rows_s[0])
        }
    }

    /// The width of the last column of elements, at the outlet (m).
    pub fn last_column_width(&self) -> f64 {
        if self.grading.throat_ratio == 1.0 {
            self.geometry.length_m / self.nx as f64
        } else {
            self.geometry.length_m - self.columns_x[2 * self.nx - 2]
        }
    }

    /// The width of column `ex` of elements (m).
    pub fn column_width(&self, ex: usize) -> f64 {
        self.columns_x[2 * ex + 2] - self.columns_x[2 * ex]
    }

    /// The width (m) of the column of elements that holds `x` (m along the channel).
    pub fn column_width_at(&self, x: f64) -> f64 {
        self.column_width(self.column_of(x).0)
    }

    /// Number of nodes in a row along the channel, `2 nx + 1`.
    pub fn node_columns(&self) -> usize {
        2 * self.nx + 1
    }

    /// Number of node rows across the channel, `2 ny + 1`.
    pub fn node_rows(&self) -> usize {
        2 * self.ny + 1
    }

    /// The index of node `(i, j)`.
    pub fn node_index(&self, i: usize, j: usize) -> usize {
        i + self.node_columns() * j
    }

    /// The index of element `(ex, ey)`.
    pub fn element_index(&self, ex: usize, ey: usize) -> usize {
        ex + self.nx * ey
    }

    /// The `(ex, ey)` position of element `e`.
    pub fn element_position(&self, e: usize) -> (usize, usize) {
        (e % self.nx, e / self.nx)
    }

    /// The nine node coordinates of element `e` (m).
    pub fn element_nodes(&self, e: usize) -> [[f64; 2]; Q2_NODES] {
        self.elements[e].map(|n| self.nodes[n])
    }

    /// The boundaries node `n` lies on (corners lie on two).
    pub fn node_boundaries(&self, n: usize) -> impl Iterator<Item = Boundary> {
        let (i, j) = (n % self.node_columns(), n / self.node_columns());
        let (last_i, last_j) = (self.node_columns() - 1, self.node_rows() - 1);
        [
            (i == 0).then_some(Boundary::Inlet),
            (i == last_i).then_some(Boundary::Outlet),
            (j == 0).then_some(Boundary::BottomWall),
            (j == last_j).then_some(Boundary::TopWall),
        ]
        .into_iter()
        .flatten()
    }

    /// The elements with an edge on `boundary`, each with the local nodes of that edge (three, in the
    /// direction of increasing reference coordinate) and the fixed reference coordinate of the edge:
    /// `(element, local_nodes, axis, value)` where `axis` 0 means `xi = value`, 1 means `eta = value`.
    pub fn boundary_edges(&self, boundary: Boundary) -> Vec<(usize, [usize; 3], usize, f64)> {
        match boundary {
            Boundary::Inlet => (0..self.ny).map(|ey| (self.element_index(0, ey), [0, 3, 6], 0, -1.0)).collect(),
            Boundary::Outlet => {
                (0..self.ny).map(|ey| (self.element_index(self.nx - 1, ey), [2, 5, 8], 0, 1.0)).collect()
            }
            Boundary::BottomWall => (0..self.nx).map(|ex| (self.element_index(ex, 0), [0, 1, 2], 1, -1.0)).collect(),
            Boundary::TopWall => {
                (0..self.nx).map(|ex| (self.element_index(ex, self.ny - 1), [6, 7, 8], 1, 1.0)).collect()
            }
        }
    }

    /// The smallest Jacobian determinant over the element nodes: positive when every element is valid.
    pub fn min_jacobian(&self) -> f64 {
        (0..self.elements.len())
            .flat_map(|e| {
                let nodes = self.element_nodes(e);
                (0..Q2_NODES).map(move |k| map_point(&nodes, crate::fem::element::q2_node_reference(k)).det_j)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A characteristic size of element `e` (m): the square root of its area.
    pub fn element_size(&self, e: usize) -> f64 {
        let n = self.element_nodes(e);
        let (dx, dy) = (n[2][0] - n[0][0], 0.5 * ((n[6][1] - n[0][1]) + (n[8][1] - n[2][1])));
        (dx * dy).abs().sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::quadrature::SquareRule;
    use crate::geometry::tests::paper;

    #[test]
    fn mesh_counts_and_walls_at_nodes() {
        let g = paper();
        let m = Mesh::channel(&g, 52, 13);
        assert_eq!(m.nodes.len(), 105 * 27);
        assert_eq!(m.elements.len(), 52 * 13);
        for i in 0..m.node_columns() {
            let top = m.nodes[m.node_index(i, m.node_rows() - 1)];
            assert!((top[1] - g.half_height_m(top[0])).abs() < 1e-18);
        }
        assert!(m.min_jacobian() > 0.0);
    }

    #[test]
    fn area_converges_at_third_order_or_better() {
        // The exact area of the cosine throat channel: L H - (1 - alpha) H l_t / 2.
        let g = paper();
        let exact = g.length_m * g.height_m - (1.0 - g.constriction_ratio) * g.height_m * g.throat_length_m / 2.0;
        let rule = SquareRule::gauss(4);
        let area = |n: usize| {
            let m = Mesh::channel(&g, 13 * n, 4 * n);
            (0..m.elements.len())
                .map(|e| {
                    let nodes = m.element_nodes(e);
                    rule.points.iter().zip(&rule.weights).map(|(p, w)| w * map_point(&nodes, *p).det_j).sum::<f64>()
                })
                .sum::<f64>()
        };
        let (e1, e2) = ((area(1) - exact).abs(), (area(2) - exact).abs());
        assert!(e1 / exact < 1e-3, "area error {e1}");
        assert!(e1 / e2 > 7.0, "area error ratio {} under refinement", e1 / e2);
    }
}
