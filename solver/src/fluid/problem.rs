//! The discrete incompressible flow problem: degrees of freedom, cached element geometry, and the operators
//! of the weak form.
//!
//! Find `u` in Q2 (with the Dirichlet data) and `p` in P1disc such that for all test functions `v`, `q`
//!
//! ```text
//! (rho du/dt, v) + (rho u . grad u, v) + (mu grad u, grad v) - (p, div v) = (f, v) + <F, v>_Gamma
//!                                                         - (q, div u) = 0
//! ```
//!
//! The matrix blocks are the velocity mass `M = (rho phi_a, phi_b)`, the viscous `K = (mu grad phi_a, grad
//! phi_b)` (gradient form, so the outlet is do-nothing, see [`super::boundary`]), and `B = -(psi_k, div phi)`,
//! forming the symmetric saddle point `S = [[K, B^T], [B, 0]]`. Each is assembled once into the value array of
//! one [`SparsityPattern`]; the convective term depends on the velocity and is assembled when asked.
//!
//! Degrees of freedom: node `n` carries `u_x` at `2n` and `u_y` at `2n + 1`; the pressure modes of element `e`
//! follow all velocity dofs, at `2 N + 3 e + k`. Dirichlet rows hold the identity, their right-hand side the
//! prescribed value, so the data can change in time without touching the matrix.

use super::boundary::BoundaryData;
use crate::fem::{map_point, MappedPoint, PressureBasis, RowMatrix, SparsityPattern, SquareRule, P1_MODES, Q2_NODES};
use crate::mesh::{Boundary, Mesh};
use crate::plan::{PhaseTimes, WorkCounters};

/// Degrees of freedom per element: 9 nodes x 2 velocity components + 3 pressure modes.
pub const ELEMENT_DOFS: usize = 2 * Q2_NODES + P1_MODES;

/// Physical parameters of the fluid, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FluidParameters {
    /// Density `rho` (kg/m^3).
    pub density: f64,
    /// Dynamic viscosity `mu` (Pa s).
    pub viscosity: f64,
    /// Whether the convective term is part of the model (Navier-Stokes) or not (Stokes).
    pub inertia: bool,
}

/// A body force per unit volume (N/m^3) as a function of position (m) and time (s).
pub type BodyForce = Box<dyn Fn([f64; 2], f64) -> [f64; 2] + Send + Sync>;

/// Geometric data of one quadrature point of one element, computed once.
#[derive(Clone, Copy, Debug)]
pub(crate) struct QuadraturePoint {
    /// Quadrature weight times Jacobian determinant (m^2).
    pub jxw: f64,
    /// Physical position (m).
    pub x: [f64; 2],
    /// Physical gradients of the nine shape functions (1/m).
    pub grad: [[f64; 2]; Q2_NODES],
    /// The three pressure modes.
    pub psi: [f64; P1_MODES],
}

/// How the convective term enters an assembly.
#[derive(Clone, Copy, Debug)]
pub enum Convection<'a> {
    /// Newton's linearisation about `u`: `(rho (w . grad du + du . grad w), v)`.
    Newton(&'a [f64]),
    /// Oseen's (Picard's) with a given convecting field `w`: `(rho w . grad du, v)`.
    Oseen(&'a [f64]),
}

/// The discrete flow problem on a mesh.
pub struct FluidProblem {
    /// The mesh.
    pub mesh: Mesh,
    /// Fluid parameters.
    pub params: FluidParameters,
    /// The Dirichlet data.
    pub boundary: BoundaryData,
    /// An optional body force (verification problems).
    pub body_force: Option<BodyForce>,
    /// An optional traction on the outlet (N/m^2, verification problems); `None` is do-nothing.
    pub outlet_traction: Option<BodyForce>,
    /// The common sparsity pattern of every operator.
    pub pattern: SparsityPattern,
    /// Work counters.
    pub counters: WorkCounters,
    /// Wall time by phase of the steps.
    pub times: PhaseTimes,
    pub(crate) rule: SquareRule,
    pub(crate) phi: Vec<[f64; Q2_NODES]>,
    pub(crate) qp: Vec<QuadraturePoint>,
    pub(crate) pressure_bases: Vec<PressureBasis>,
    /// The velocity mass matrix `M`, zero on Dirichlet rows.
    pub(crate) mass: Vec<f64>,
    /// `M` by rows over its nonzero entries, 40% of the pattern's, for [`Self::add_mass_times`] (two in every
    /// time step).
    mass_rows: RowMatrix,
    /// The Stokes operator `S`, identity on Dirichlet rows.
    pub(crate) stokes: Vec<f64>,
    pub(crate) is_dirichlet: Vec<bool>,
    /// Dirichlet dofs with their node and the boundaries the node lies on.
    dirichlet_nodes: Vec<(usize, Vec<Boundary>)>,
}

impl FluidProblem {
    /// Sets up the problem: dof layout, sparsity pattern, element geometry, and the linear operators.
    pub fn new(mesh: Mesh, params: FluidParameters, boundary: BoundaryData) -> Self {
        let n_nodes = mesh.nodes.len();
        let n_dofs = 2 * n_nodes + P1_MODES * mesh.elements.len();
        let element_dofs: Vec<[usize; ELEMENT_DOFS]> =
            (0..mesh.elements.len()).map(|e| element_dofs(&mesh, e)).collect();
        let first_pressure = 2 * n_nodes;
        // The pressure-pressure block is zero. Without inertia the two velocity components do not couple either
        // (gradient-form viscosity and mass are block diagonal); only Newton's `du . grad w` term couples them.
        let inertia = params.inertia;
        let pattern = SparsityPattern::from_elements(n_dofs, element_dofs.iter().map(|d| d.as_slice()), |r, c| {
            let (rv, cv) = (r < first_pressure, c < first_pressure);
            (rv || cv) && (inertia || !(rv && cv) || r % 2 == c % 2)
        });

        let rule = SquareRule::gauss(3);
        let phi: Vec<[f64; Q2_NODES]> =
            rule.points.iter().map(|p| crate::fem::element::q2_shape(p[0], p[1]).0).collect();
        let mut qp = Vec::with_capacity(mesh.elements.len() * rule.points.len());
        let mut pressure_bases = Vec::with_capacity(mesh.elements.len());
        for e in 0..mesh.elements.len() {
            let nodes = mesh.element_nodes(e);
            let basis = PressureBasis::new(&nodes);
            for (p, w) in rule.points.iter().zip(&rule.weights) {
                let m = map_point(&nodes, *p);
                qp.push(QuadraturePoint { jxw: w * m.det_j, x: m.x, grad: m.grad_phi, psi: basis.eval(m.x) });
            }
            pressure_bases.push(basis);
        }

        let mut is_dirichlet = vec![false; n_dofs];
        let mut dirichlet_nodes = Vec::new();
        for n in 0..n_nodes {
            let on: Vec<Boundary> = mesh.node_boundaries(n).collect();
            if on.iter().any(|b| *b != Boundary::Outlet) {
                is_dirichlet[2 * n] = true;
                is_dirichlet[2 * n + 1] = true;
                dirichlet_nodes.push((n, on));
            }
        }

        let mut problem = FluidProblem {
            mesh,
            params,
            boundary,
            body_force: None,
            outlet_traction: None,
            mass: pattern.zeros(),
            mass_rows: RowMatrix::default(),
            stokes: pattern.zeros(),
            pattern,
            counters: WorkCounters::default(),
            times: PhaseTimes::default(),
            rule,
            phi,
            qp,
            pressure_bases,
            is_dirichlet,
            dirichlet_nodes,
        };
        problem.assemble_linear_operators(&element_dofs);
        problem
    }

    /// Total number of unknowns (velocity and pressure).
    pub fn n_dofs(&self) -> usize {
        self.pattern.dim()
    }

    /// Number of velocity unknowns; the pressure unknowns follow them.
    pub fn n_velocity_dofs(&self) -> usize {
        2 * self.mesh.nodes.len()
    }

    /// The free velocity dofs of each node column and the pressure dofs of each element column, inlet to outlet,
    /// for the slab elimination of [`crate::linalg::slabs`]. Each element column's pressures start with the
    /// constant mode of its middle element.
    pub fn column_dofs(&self) -> crate::linalg::ColumnDofs {
        let mesh = &self.mesh;
        let nodes = (0..mesh.node_columns())
            .map(|i| {
                (0..mesh.node_rows())
                    .map(|j| mesh.node_index(i, j))
                    .flat_map(|n| [2 * n, 2 * n + 1])
                    .filter(|&d| !self.is_dirichlet[d])
                    .collect()
            })
            .collect();
        let first_pressure = self.n_velocity_dofs();
        let pressures = (0..mesh.nx)
            .map(|ex| {
                let middle = mesh.ny / 2;
                let rows = std::iter::once(middle).chain((0..mesh.ny).filter(|&ey| ey != middle));
                rows.flat_map(|ey| {
                    let e = mesh.element_index(ex, ey);
                    (0..P1_MODES).map(move |k| first_pressure + P1_MODES * e + k)
                })
                .collect()
            })
            .collect();
        crate::linalg::ColumnDofs { nodes, pressures }
    }

    /// The global dofs of element `e` in local order `[u_x(9), u_y(9), p(3)]`.
    pub fn element_dofs(&self, e: usize) -> [usize; ELEMENT_DOFS] {
        element_dofs(&self.mesh, e)
    }

    /// True when dof `i` has a prescribed value.
    pub fn is_dirichlet(&self, i: usize) -> bool {
        self.is_dirichlet[i]
    }

    /// The Euclidean norm of the free (non-Dirichlet) entries of the residual `f` over the fluid dofs (N/m per
    /// unit width); entries beyond the fluid dofs are ignored.
    pub fn free_residual_norm(&self, f: &[f64]) -> f64 {
        f.iter().zip(&self.is_dirichlet).filter(|(_, d)| !**d).map(|(v, _)| v * v).sum::<f64>().sqrt()
    }

    pub(crate) fn n_qp(&self) -> usize {
        self.rule.points.len()
    }

    pub(crate) fn element_qp(&self, e: usize) -> &[QuadraturePoint] {
        let n = self.n_qp();
        &self.qp[e * n..(e + 1) * n]
    }

    fn assemble_linear_operators(&mut self, element_dofs: &[[usize; ELEMENT_DOFS]]) {
        let (rho, mu) = (self.params.density, self.params.viscosity);
        let mut m_loc = [0.0; ELEMENT_DOFS * ELEMENT_DOFS];
        let mut s_loc = [0.0; ELEMENT_DOFS * ELEMENT_DOFS];
        const N: usize = ELEMENT_DOFS;
        for (e, dofs) in element_dofs.iter().enumerate() {
            m_loc.fill(0.0);
            s_loc.fill(0.0);
            for (q, p) in self.element_qp(e).iter().enumerate() {
                let phi = &self.phi[q];
                for a in 0..Q2_NODES {
                    for b in 0..Q2_NODES {
                        let m = rho * phi[a] * phi[b] * p.jxw;
                        let k = mu * (p.grad[a][0] * p.grad[b][0] + p.grad[a][1] * p.grad[b][1]) * p.jxw;
                        for c in 0..2 {
                            let (i, j) = (a + c * Q2_NODES, b + c * Q2_NODES);
                            m_loc[i * N + j] += m;
                            s_loc[i * N + j] += k;
                        }
                    }
                    for k in 0..P1_MODES {
                        let pk = 2 * Q2_NODES + k;
                        for c in 0..2 {
                            let b = -p.psi[k] * p.grad[a][c] * p.jxw;
                            let i = a + c * Q2_NODES;
                            s_loc[pk * N + i] += b;
                            s_loc[i * N + pk] += b;
                        }
                    }
                }
            }
            let d = &self.is_dirichlet;
            self.pattern.add_local(&mut self.mass, dofs, &m_loc, |r| d[r]);
            self.pattern.add_local(&mut self.stokes, dofs, &s_loc, |r| d[r]);
        }
        let d = &self.is_dirichlet;
        self.pattern.impose_identity_rows(&mut self.stokes, |r| d[r]);
        self.mass_rows = RowMatrix::new(&self.pattern, &self.mass);
        self.counters.matrix_assemblies += 2;
    }

    /// The values of `c M + S`: the linear part of the system at a time step with BDF coefficient `c = a0/dt`
    /// (1/s), or of the steady problem with `c = 0`.
    pub fn linear_operator(&self, c: f64) -> Vec<f64> {
        self.mass.iter().zip(&self.stokes).map(|(m, s)| c * m + s).collect()
    }

    /// `y += M x`, the velocity mass matrix applied to `x` (zero on Dirichlet rows).
    pub fn add_mass_times(&self, x: &[f64], scale: f64, y: &mut [f64]) {
        let mut t = vec![0.0; y.len()];
        self.mass_rows.mul_vec(x, &mut t);
        y.iter_mut().zip(&t).for_each(|(y, t)| *y += scale * t);
    }

    /// Adds the convective term to a Jacobian (`jacobian`, values over the pattern) and, for Newton, its value
    /// `(rho u . grad u, v)` to `residual`. Dirichlet rows are left alone.
    pub fn add_convection(
        &mut self,
        mode: Convection,
        mut jacobian: Option<&mut [f64]>,
        mut residual: Option<&mut [f64]>,
    ) {
        if !self.params.inertia {
            return;
        }
        let rho = self.params.density;
        const N: usize = ELEMENT_DOFS;
        let mut j_loc = [0.0; N * N];
        let mut r_loc = [0.0; N];
        let w_field = match mode {
            Convection::Newton(u) | Convection::Oseen(u) => u,
        };
        let newton = matches!(mode, Convection::Newton(_));
        let with_jacobian = jacobian.is_some();
        for e in 0..self.mesh.elements.len() {
            let dofs = self.element_dofs(e);
            let mut wn = [[0.0; 2]; Q2_NODES];
            for a in 0..Q2_NODES {
                wn[a] = [w_field[dofs[a]], w_field[dofs[a + Q2_NODES]]];
            }
            if with_jacobian {
                j_loc.fill(0.0);
            }
            r_loc.fill(0.0);
            for (q, p) in self.element_qp(e).iter().enumerate() {
                let phi = &self.phi[q];
                let mut w = [0.0; 2];
                let mut gw = [[0.0; 2]; 2]; // gw[i][j] = d w_i / d x_j
                for a in 0..Q2_NODES {
                    for i in 0..2 {
                        w[i] += phi[a] * wn[a][i];
                        for j in 0..2 {
                            gw[i][j] += wn[a][i] * p.grad[a][j];
                        }
                    }
                }
                let s = rho * p.jxw;
                // w . grad phi_b at this point
                let mut adv = [0.0; Q2_NODES];
                for b in (0..Q2_NODES).filter(|_| with_jacobian) {
                    adv[b] = w[0] * p.grad[b][0] + w[1] * p.grad[b][1];
                }
                for a in 0..Q2_NODES {
                    let sa = s * phi[a];
                    // A residual alone (the semi-implicit scheme's right-hand side at every step) needs no matrix.
                    for b in (0..Q2_NODES).filter(|_| with_jacobian) {
                        for i in 0..2 {
                            j_loc[(a + i * Q2_NODES) * N + b + i * Q2_NODES] += sa * adv[b];
                            if newton {
                                for jc in 0..2 {
                                    j_loc[(a + i * Q2_NODES) * N + b + jc * Q2_NODES] += sa * phi[b] * gw[i][jc];
                                }
                            }
                        }
                    }
                    if newton {
                        for i in 0..2 {
                            r_loc[a + i * Q2_NODES] += sa * (w[0] * gw[i][0] + w[1] * gw[i][1]);
                        }
                    }
                }
            }
            let d = &self.is_dirichlet;
            if let Some(jac) = jacobian.as_deref_mut() {
                self.pattern.add_local(jac, &dofs, &j_loc, |r| d[r]);
            }
            if let (true, Some(res)) = (newton, residual.as_deref_mut()) {
                for (i, &g) in dofs.iter().enumerate() {
                    if !d[g] {
                        res[g] += r_loc[i];
                    }
                }
            }
        }
        if jacobian.is_some() {
            self.counters.matrix_assemblies += 1;
        }
    }

    /// `b -= (rho w . grad w, v)`: the convective term at a known field `w`, moved to the right-hand side (the
    /// semi-implicit scheme). Dirichlet rows are left alone.
    pub fn subtract_convection(&mut self, w: &[f64], b: &mut [f64]) {
        let mut n = vec![0.0; b.len()];
        self.add_convection(Convection::Newton(w), None, Some(&mut n));
        b.iter_mut().zip(&n).for_each(|(b, n)| *b -= n);
    }

    /// Adds the external loads at time `t_s` to `rhs`: the body force and the outlet traction, if any.
    pub fn add_external_loads(&self, t_s: f64, rhs: &mut [f64]) {
        if let Some(f) = &self.body_force {
            for e in 0..self.mesh.elements.len() {
                let dofs = self.element_dofs(e);
                for (q, p) in self.element_qp(e).iter().enumerate() {
                    let fv = f(p.x, t_s);
                    for a in 0..Q2_NODES {
                        for c in 0..2 {
                            let g = dofs[a + c * Q2_NODES];
                            if !self.is_dirichlet[g] {
                                rhs[g] += fv[c] * self.phi[q][a] * p.jxw;
                            }
                        }
                    }
                }
            }
        }
        if let Some(traction) = &self.outlet_traction {
            self.for_each_boundary_point(Boundary::Outlet, 4, |e, m, ds| {
                let dofs = self.element_dofs(e);
                let g = traction(m.x, t_s);
                for a in 0..Q2_NODES {
                    for c in 0..2 {
                        let i = dofs[a + c * Q2_NODES];
                        if !self.is_dirichlet[i] {
                            rhs[i] += g[c] * m.phi[a] * ds;
                        }
                    }
                }
            });
        }
    }

    /// Calls `f(element, point, weight)` at the points of an `n`-point Gauss rule on each edge of `boundary`,
    /// with `weight` the quadrature weight times the edge's length element (m), so sums of `f` are integrals.
    pub fn for_each_boundary_point(&self, boundary: Boundary, n: usize, mut f: impl FnMut(usize, &MappedPoint, f64)) {
        let (pts, wts) = crate::fem::quadrature::gauss_legendre(n);
        for (e, _, axis, value) in self.mesh.boundary_edges(boundary) {
            let nodes = self.mesh.element_nodes(e);
            for (t, w) in pts.iter().zip(&wts) {
                let xi = if axis == 0 { [value, *t] } else { [*t, value] };
                f(e, &map_point(&nodes, xi), w * edge_length_element(&nodes, xi, axis));
            }
        }
    }

    /// Writes the Dirichlet values at time `t_s` into the Dirichlet entries of `x`.
    pub fn set_dirichlet_values(&self, t_s: f64, x: &mut [f64]) {
        for (n, on) in &self.dirichlet_nodes {
            let v = self.boundary.velocity(&self.mesh.geometry, self.mesh.nodes[*n], on, t_s);
            x[2 * n] = v[0];
            x[2 * n + 1] = v[1];
        }
    }

    /// The pressure of solution `x` at reference point `xi` of element `e` (Pa).
    pub fn pressure_at(&self, x: &[f64], e: usize, point: [f64; 2]) -> f64 {
        let psi = self.pressure_bases[e].eval(point);
        let base = self.n_velocity_dofs() + P1_MODES * e;
        (0..P1_MODES).map(|k| psi[k] * x[base + k]).sum()
    }

    /// The mean pressure over a boundary (Pa): `int p ds / int ds`.
    pub fn mean_boundary_pressure(&self, x: &[f64], boundary: Boundary) -> f64 {
        let (mut int_p, mut length) = (0.0, 0.0);
        self.for_each_boundary_point(boundary, 3, |e, m, ds| {
            int_p += self.pressure_at(x, e, m.x) * ds;
            length += ds;
        });
        int_p / length
    }

    /// The pressure drop `dp = mean inlet pressure - mean outlet pressure` (Pa), the headline output.
    pub fn pressure_drop(&self, x: &[f64]) -> f64 {
        self.mean_boundary_pressure(x, Boundary::Inlet) - self.mean_boundary_pressure(x, Boundary::Outlet)
    }

    /// The flow rate per unit width through the outlet (m^2/s): `int u . n ds`.
    pub fn outlet_flow_rate(&self, x: &[f64]) -> f64 {
        self.flow_rate_along_x(x, Boundary::Outlet)
    }

    /// The flow rate per unit width into the inlet (m^2/s): `int u_x ds`. It is the nodal interpolant's of the
    /// inflow profile, which is the profile's own flow rate only where the interpolant is exact (a parabola on
    /// a uniform column of nodes; on rows graded towards the walls it differs by some 1e-5).
    pub fn inlet_flow_rate(&self, x: &[f64]) -> f64 {
        self.flow_rate_along_x(x, Boundary::Inlet)
    }

    /// `int u_x ds` over the inlet or the outlet, both vertical (m^2/s).
    fn flow_rate_along_x(&self, x: &[f64], boundary: Boundary) -> f64 {
        let mut q = 0.0;
        self.for_each_boundary_point(boundary, 3, |e, m, ds| {
            let dofs = self.element_dofs(e);
            q += (0..Q2_NODES).map(|a| m.phi[a] * x[dofs[a]]).sum::<f64>() * ds;
        });
        q
    }

    /// The element-wise divergence residuals `(psi_k, div u_h)_K` for every element and mode (m^2/s): zero to
    /// round-off for a solution of the discrete problem, since these are exactly its continuity equations.
    pub fn divergence_moments(&self, x: &[f64]) -> Vec<[f64; P1_MODES]> {
        (0..self.mesh.elements.len())
            .map(|e| {
                let dofs = self.element_dofs(e);
                let mut r = [0.0; P1_MODES];
                for p in self.element_qp(e) {
                    let mut div = 0.0;
                    for a in 0..Q2_NODES {
                        div += x[dofs[a]] * p.grad[a][0] + x[dofs[a + Q2_NODES]] * p.grad[a][1];
                    }
                    for k in 0..P1_MODES {
                        r[k] += p.psi[k] * div * p.jxw;
                    }
                }
                r
            })
            .collect()
    }

    /// The largest velocity magnitude at the nodes (m/s).
    pub fn max_speed(&self, x: &[f64]) -> f64 {
        // The fastest node by its squared speed, and only its speed by `hypot`: called at every iteration of every
        // step, `hypot` at every node was 1.3% of C4's run. A node whose speed is NaN (a NaN component and no
        // infinite one: `hypot` of an infinite and a NaN is infinite) is passed over, as `f64::max` does.
        let squared = |n: usize| x[2 * n] * x[2 * n] + x[2 * n + 1] * x[2 * n + 1];
        let infinite = |n: usize| x[2 * n].is_infinite() || x[2 * n + 1].is_infinite();
        let nodes = (0..self.mesh.nodes.len()).filter(|&n| !squared(n).is_nan() || infinite(n));
        let fastest = nodes.max_by(|&a, &b| squared(a).total_cmp(&squared(b)));
        fastest.map_or(0.0, |n| x[2 * n].hypot(x[2 * n + 1]))
    }
}

/// The global dofs of element `e`: `[u_x(9), u_y(9), p(3)]`.
fn element_dofs(mesh: &Mesh, e: usize) -> [usize; ELEMENT_DOFS] {
    let nodes = &mesh.elements[e];
    let mut d = [0; ELEMENT_DOFS];
    for a in 0..Q2_NODES {
        d[a] = 2 * nodes[a];
        d[a + Q2_NODES] = 2 * nodes[a] + 1;
    }
    for k in 0..P1_MODES {
        d[2 * Q2_NODES + k] = 2 * mesh.nodes.len() + P1_MODES * e + k;
    }
    d
}

/// `|dx/dt|` along the edge where reference coordinate `axis` is fixed, at reference point `xi`.
fn edge_length_element(nodes: &[[f64; 2]; Q2_NODES], xi: [f64; 2], axis: usize) -> f64 {
    let (_, g) = crate::fem::element::q2_shape(xi[0], xi[1]);
    let along = 1 - axis;
    let (mut dx, mut dy) = (0.0, 0.0);
    for k in 0..Q2_NODES {
        dx += nodes[k][0] * g[k][along];
        dy += nodes[k][1] * g[k][along];
    }
    dx.hypot(dy)
}
