//! Error norms of a discrete solution against an exact one, by a 5 x 5 Gauss rule on each element (more
//! accurate than the assembly's 3 x 3, so the quadrature does not pollute the observed orders).

use super::problem::FluidProblem;
use crate::fem::{map_point, SquareRule, Q2_NODES};

/// An exact solution: velocity (m/s), its gradient `[[du/dx, du/dy], [dv/dx, dv/dy]]` (1/s), pressure (Pa).
pub trait ExactSolution {
    /// Velocity at `x` (m).
    fn velocity(&self, x: [f64; 2]) -> [f64; 2];
    /// Velocity gradient at `x`.
    fn velocity_gradient(&self, x: [f64; 2]) -> [[f64; 2]; 2];
    /// Pressure at `x`.
    fn pressure(&self, x: [f64; 2]) -> f64;
}

/// The three error norms of the convergence study.
#[derive(Clone, Copy, Debug)]
pub struct ErrorNorms {
    /// `||u - u_h||_L2` (m^2/s in 2D).
    pub velocity_l2: f64,
    /// `|u - u_h|_H1`, the gradient seminorm (m/s).
    pub velocity_h1: f64,
    /// `||p - p_h||_L2` (Pa m).
    pub pressure_l2: f64,
}

/// The error norms of solution `x` of `problem` against `exact`.
pub fn error_norms(problem: &FluidProblem, x: &[f64], exact: &dyn ExactSolution) -> ErrorNorms {
    let rule = SquareRule::gauss(5);
    let (mut eu, mut eg, mut ep) = (0.0, 0.0, 0.0);
    for e in 0..problem.mesh.elements.len() {
        let nodes = problem.mesh.element_nodes(e);
        let dofs = problem.element_dofs(e);
        for (p, w) in rule.points.iter().zip(&rule.weights) {
            let m = map_point(&nodes, *p);
            let jxw = w * m.det_j;
            let mut u = [0.0; 2];
            let mut g = [[0.0; 2]; 2];
            for a in 0..Q2_NODES {
                for c in 0..2 {
                    let v = x[dofs[a + c * Q2_NODES]];
                    u[c] += m.phi[a] * v;
                    g[c][0] += m.grad_phi[a][0] * v;
                    g[c][1] += m.grad_phi[a][1] * v;
                }
            }
            let (ue, ge, pe) = (exact.velocity(m.x), exact.velocity_gradient(m.x), exact.pressure(m.x));
            eu += jxw * ((u[0] - ue[0]).powi(2) + (u[1] - ue[1]).powi(2));
            eg += jxw
                * (0..2)
                    .flat_map(|i| (0..2).map(move |j| (i, j)))
                    .map(|(i, j)| (g[i][j] - ge[i][j]).powi(2))
                    .sum::<f64>();
            ep += jxw * (problem.pressure_at(x, e, m.x) - pe).powi(2);
        }
    }
    ErrorNorms { velocity_l2: eu.sqrt(), velocity_h1: eg.sqrt(), pressure_l2: ep.sqrt() }
}
