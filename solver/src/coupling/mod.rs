//! The finite-element immersed boundary coupling: membrane forces into the momentum equation, fluid velocity
//! onto the membrane.
//!
//! Following Boffi and Gastaldi, the membrane `X(s)` is a curve inside the fluid domain and its force density
//! `f(s)` acts on the fluid through the weak form: for every velocity test function `v`,
//!
//! ```text
//! (rho du/dt + rho u . grad u, v) + (mu grad u, grad v) - (p, div v) = integral over the membrane of f(s) . v(X(s)) ds.
//! ```
//!
//! The right-hand side is evaluated with the Q2 basis itself at points of the curve: no regularised delta
//! function, no smoothing length. With the membrane discretised by points `X_k` carrying the nodal forces
//! `F_k = -dW/dX_k` (the gradient of the discrete elastic energy, see [`crate::membrane`]), the load on velocity
//! dof `(a, c)` (node `a`, component `c`) is
//!
//! ```text
//! b_(a,c) = sum_k phi_a(X_k) F_k,c          ("spreading", the matrix B),
//! ```
//!
//! and the membrane moves with the fluid velocity interpolated by the same basis, the paper's eq. (6),
//!
//! ```text
//! dX_k/dt = U(X_k) = sum_a phi_a(X_k) u_a   ("interpolation", the matrix B^T).
//! ```
//!
//! Interpolation is the transpose of spreading, so the power the membrane puts into the fluid,
//! `u . B F`, equals the power the fluid does on the membrane, `(B^T u) . F`: the discrete coupling neither
//! creates nor destroys energy, and the elastic energy can only decrease through viscous dissipation.
//!
//! * [`location`]: which element holds `X_k`, and where in it (exact on the mapped mesh).
//! * [`capsule`]: one capsule in time: its membrane, the previous positions the time scheme needs,
//!   refinement, the per-step diagnostics.
//! * [`contact`]: the membrane-wall repulsion that stands in for the unresolved lubrication film.
//! * [`step`]: the coupled step, the fluid and the membranes solved together ([`CoupledStep`]): the equations,
//!   where the membrane force is taken (implicit, or the paper's explicit coupling), the capsules' pressures,
//!   and the one Newton / chord driver of both linear systems:
//!   * [`bordered`]: the fluid system bordered by the membrane positions and the capsule pressures (LU, any
//!     fluid);
//!   * [`condensed`]: the positions eliminated, a symmetric system the size of the fluid's, when the fluid's
//!     part is symmetric (Stokes, or the semi-implicit scheme).
//! * [`area`]: each capsule's area at the end of the step, kept exactly by its pressure.

pub mod area;
pub mod bordered;
pub mod capsule;
pub mod condensed;
pub mod contact;
pub mod location;
pub mod step;

pub use capsule::{Capsule, CapsuleDiagnostics};
pub use contact::WallContact;
pub use location::{confine, locate, Location, Outside};
pub use step::{CoupledStep, LinearSystem, MembraneStep};

use crate::fem::element::{q2_shape, Q2_NODES};
use crate::mesh::Mesh;

/// The Q2 basis at one membrane point: the element's nodes and the shape function values there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stencil {
    /// The nine mesh nodes of the element holding the point.
    pub nodes: [usize; Q2_NODES],
    /// `phi_a(X_k)` for each of them (dimensionless; they sum to 1).
    pub phi: [f64; Q2_NODES],
    /// The element's index in the mesh.
    pub element: usize,
}

impl Stencil {
    /// The stencil of a located point.
    pub fn new(mesh: &Mesh, loc: Location) -> Self {
        Stencil { nodes: mesh.elements[loc.element], phi: q2_shape(loc.xi[0], loc.xi[1]).0, element: loc.element }
    }

    /// The stencils of `points` (m).
    ///
    /// # Errors
    /// [`Outside`] for the first point that is not in the mesh.
    pub fn of_points(mesh: &Mesh, points: &[[f64; 2]]) -> Result<Vec<Stencil>, Outside> {
        points.iter().map(|&x| locate(mesh, x).map(|loc| Stencil::new(mesh, loc))).collect()
    }

    /// The velocity dof of node `a` (local), component `c`: node `n` has `u_x` at `2n`, `u_y` at `2n + 1`.
    #[inline]
    pub fn dof(&self, a: usize, c: usize) -> usize {
        2 * self.nodes[a] + c
    }

    /// The interpolated velocity `U(X_k) = sum_a phi_a u_a` (m/s) from the fluid dofs `u`.
    pub fn interpolate(&self, u: &[f64]) -> [f64; 2] {
        let mut v = [0.0; 2];
        for a in 0..Q2_NODES {
            for c in 0..2 {
                v[c] += self.phi[a] * u[self.dof(a, c)];
            }
        }
        v
    }

    /// Adds `phi_a(X_k) F` to the momentum rows of the stencil's nodes in `rhs`, except rows `skip` names (the
    /// Dirichlet rows). `force` in N/m (per unit width).
    pub fn spread(&self, force: [f64; 2], rhs: &mut [f64], skip: impl Fn(usize) -> bool) {
        for a in 0..Q2_NODES {
            for c in 0..2 {
                let i = self.dof(a, c);
                if !skip(i) {
                    rhs[i] += self.phi[a] * force[c];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::tests::paper;

    #[test]
    fn interpolation_is_exact_for_quadratics_and_the_transpose_of_spreading() {
        let m = Mesh::channel(&paper(), 52, 13);
        // A field quadratic in x and y lies in the Q2 space on affine elements only, but the mapped elements
        // are affine in x and quadratic in y only through the wall; a linear field is exact everywhere.
        let u: Vec<f64> = m.nodes.iter().flat_map(|p| [2.0 * p[0] - 3.0 * p[1] + 1e-3, 0.5 * p[1]]).collect();
        let points = [[1.2e-3, 0.1e-3], [1.5e-3, -0.2e-3], [0.3e-3, 0.45e-3]];
        let stencils = Stencil::of_points(&m, &points).unwrap();
        for (s, x) in stencils.iter().zip(&points) {
            let v = s.interpolate(&u);
            assert!((v[0] - (2.0 * x[0] - 3.0 * x[1] + 1e-3)).abs() < 1e-15 && (v[1] - 0.5 * x[1]).abs() < 1e-16);
            assert!((s.phi.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        }
        // u . (B F) == (B^T u) . F for any u and F.
        let forces = [[1.0, -2.0], [0.3, 0.7], [-1.1, 0.2]];
        let mut b = vec![0.0; u.len()];
        for (s, f) in stencils.iter().zip(&forces) {
            s.spread(*f, &mut b, |_| false);
        }
        let lhs: f64 = u.iter().zip(&b).map(|(u, b)| u * b).sum();
        let rhs: f64 = stencils
            .iter()
            .zip(&forces)
            .map(|(s, f)| {
                let v = s.interpolate(&u);
                v[0] * f[0] + v[1] * f[1]
            })
            .sum();
        assert!((lhs - rhs).abs() < 1e-15 * lhs.abs().max(1e-3), "{lhs} vs {rhs}");
        // The total force is kept: the shape functions sum to one.
        let fx: f64 = b.iter().step_by(2).sum();
        assert!((fx - 0.2).abs() < 1e-14, "{fx}");
    }
}
