//! The reference elements: the biquadratic Lagrange quadrilateral (Q2, nine nodes) for the velocity and the
//! geometry, and the discontinuous linear pressure (P1disc, three modes per element).
//!
//! Local node numbering is lexicographic on the reference square `[-1, 1]^2`: node `a + 3 b` sits at
//! `(xi, eta) = (a - 1, b - 1)`, so
//!
//! ```text
//!   6 --- 7 --- 8      eta
//!   |           |       ^
//!   3     4     5       |
//!   |           |       +--> xi
//!   0 --- 1 --- 2
//! ```
//!
//! The pressure is linear in *physical* coordinates, `psi = {1, (x - x_K)/h_x, (y - y_K)/h_y}`, with `x_K` the
//! image of the element's centre and `h` its extent. On a curved (non-affine) element a P1 basis mapped from the
//! reference square would not contain the linear functions of `x`, and the pair would lose its pressure order
//! (Boffi and Gastaldi; Arnold, Boffi and Falk 2002); the physical P1 keeps Q2/P1disc inf-sup stable and of order
//! 2 in pressure, 3 in velocity.

use nalgebra::{Matrix2, SMatrix, SVector};

/// Number of velocity (and geometry) nodes per element.
pub const Q2_NODES: usize = 9;
/// Number of pressure modes per element.
pub const P1_MODES: usize = 3;

/// The three 1D quadratic Lagrange polynomials at nodes -1, 0, 1, and their derivatives.
#[inline]
fn lagrange_1d(t: f64) -> ([f64; 3], [f64; 3]) {
    ([0.5 * t * (t - 1.0), 1.0 - t * t, 0.5 * t * (t + 1.0)], [t - 0.5, -2.0 * t, t + 0.5])
}

/// The Q2 shape functions at reference point `(xi, eta)`: values and reference gradients `d/dxi, d/deta`.
#[inline]
pub fn q2_shape(xi: f64, eta: f64) -> ([f64; Q2_NODES], [[f64; 2]; Q2_NODES]) {
    let (lx, dx) = lagrange_1d(xi);
    let (ly, dy) = lagrange_1d(eta);
    let mut phi = [0.0; Q2_NODES];
    let mut grad = [[0.0; 2]; Q2_NODES];
    for b in 0..3 {
        for a in 0..3 {
            phi[a + 3 * b] = lx[a] * ly[b];
            grad[a + 3 * b] = [dx[a] * ly[b], lx[a] * dy[b]];
        }
    }
    (phi, grad)
}

/// The reference coordinates of local node `k`.
#[inline]
pub fn q2_node_reference(k: usize) -> [f64; 2] {
    [(k % 3) as f64 - 1.0, (k / 3) as f64 - 1.0]
}

/// The isoparametric map of one element at one reference point.
#[derive(Clone, Copy, Debug)]
pub struct MappedPoint {
    /// Physical position (m).
    pub x: [f64; 2],
    /// Jacobian determinant of the map (m^2 per unit reference area); positive for a valid element.
    pub det_j: f64,
    /// Shape function values.
    pub phi: [f64; Q2_NODES],
    /// Physical shape function gradients (1/m).
    pub grad_phi: [[f64; 2]; Q2_NODES],
}

/// Evaluates the isoparametric map of the element with node coordinates `nodes` at reference point `xi`.
///
/// With the node coordinates as the columns of `X` (2 x 9) and the reference gradients as the rows of `G`
/// (9 x 2), the Jacobian is `J = X G` (`J_rc = d x_r / d xi_c`) and the physical gradients are the rows of
/// `G J^-1`, i.e. `grad phi_k = J^-T grad_ref phi_k`. A degenerate element (`det J = 0`) gets NaN gradients,
/// which the mesh's positive-Jacobian check rules out.
#[inline]
pub fn map_point(nodes: &[[f64; 2]; Q2_NODES], xi: [f64; 2]) -> MappedPoint {
    let (phi, gref) = q2_shape(xi[0], xi[1]);
    let x_nodes = SMatrix::<f64, 2, Q2_NODES>::from_fn(|r, k| nodes[k][r]);
    let g_ref = SMatrix::<f64, Q2_NODES, 2>::from_fn(|k, c| gref[k][c]);
    let x = x_nodes * SVector::<f64, Q2_NODES>::from(phi);
    let j: Matrix2<f64> = x_nodes * g_ref;
    let det_j = j.determinant();
    let j_inv = j.try_inverse().unwrap_or_else(|| Matrix2::from_element(f64::NAN));
    let grad = g_ref * j_inv;
    MappedPoint { x: [x[0], x[1]], det_j, phi, grad_phi: std::array::from_fn(|k| [grad[(k, 0)], grad[(k, 1)]]) }
}

/// The physical P1 pressure basis of one element: origin `x_K` and scales `h` (m).
#[derive(Clone, Copy, Debug)]
pub struct PressureBasis {
    /// The image of the reference centre (m).
    pub origin: [f64; 2],
    /// Extents of the element along x and y (m), to keep the three modes of equal size.
    pub scale: [f64; 2],
}

impl PressureBasis {
    /// The basis of the element with these node coordinates.
    pub fn new(nodes: &[[f64; 2]; Q2_NODES]) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for n in nodes {
            for r in 0..2 {
                lo[r] = lo[r].min(n[r]);
                hi[r] = hi[r].max(n[r]);
            }
        }
        PressureBasis { origin: nodes[4], scale: [0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])] }
    }

    /// The three modes at physical point `x`.
    #[inline]
    pub fn eval(&self, x: [f64; 2]) -> [f64; P1_MODES] {
        [1.0, (x[0] - self.origin[0]) / self.scale[0], (x[1] - self.origin[1]) / self.scale[1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_functions_are_nodal_and_sum_to_one() {
        for k in 0..Q2_NODES {
            let r = q2_node_reference(k);
            let (phi, grad) = q2_shape(r[0], r[1]);
            for (m, p) in phi.iter().enumerate() {
                assert_eq!(*p, if m == k { 1.0 } else { 0.0 });
            }
            let gs: [f64; 2] = grad.iter().fold([0.0, 0.0], |s, g| [s[0] + g[0], s[1] + g[1]]);
            assert!(gs[0].abs() < 1e-14 && gs[1].abs() < 1e-14);
        }
    }

    #[test]
    fn map_reproduces_quadratic_geometry_and_gradients() {
        // A curved element: x = xi, y = eta (1 + 0.2 xi^2); the map is exact because it is biquadratic.
        let mut nodes = [[0.0; 2]; Q2_NODES];
        for (k, n) in nodes.iter_mut().enumerate() {
            let r = q2_node_reference(k);
            *n = [r[0], r[1] * (1.0 + 0.2 * r[0] * r[0])];
        }
        let m = map_point(&nodes, [0.3, -0.7]);
        assert!((m.x[0] - 0.3).abs() < 1e-15);
        assert!((m.x[1] + 0.7 * (1.0 + 0.2 * 0.09)).abs() < 1e-15);
        // J = [[1, 0], [0.4 xi eta, 1 + 0.2 xi^2]], so det J = 1 + 0.2 xi^2.
        assert!((m.det_j - (1.0 + 0.2 * 0.09)).abs() < 1e-15, "{}", m.det_j);
        // The gradient of the physical function f = x + 2 y, interpolated exactly by the nodes.
        let f: Vec<f64> = nodes.iter().map(|n| n[0] + 2.0 * n[1]).collect();
        let g = (0..Q2_NODES).fold([0.0, 0.0], |s, k| [s[0] + f[k] * m.grad_phi[k][0], s[1] + f[k] * m.grad_phi[k][1]]);
        assert!((g[0] - 1.0).abs() < 1e-13 && (g[1] - 2.0).abs() < 1e-13, "{g:?}");
    }
}
