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
}

impl Mesh {
    /// Builds the `nx x ny` mesh of `geometry`.
    ///
    /// # Panics
    /// If `nx` or `ny` is zero (the scene's validation rules this out).
    pub fn channel(geometry: &ChannelGeometry, nx: usize, ny: usize) -> Self {
        assert!(nx > 0 && ny > 0, "a mesh needs at least one element each way");
        let (cols, rows) = (2 * nx + 1, 2 * ny + 1);
        let mut nodes = Vec::with_capacity(cols * rows);
        for j in 0..rows {
            let s = -1.0 + 2.0 * j as f64 / (rows - 1) as f64;
            for i in 0..cols {
                let x = geometry.length_m * i as f64 / (cols - 1) as f64;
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
        Mesh { geometry: *geometry, nx, ny, nodes, elements }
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
