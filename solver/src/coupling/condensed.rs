//! The coupled step's linear system with the membrane positions eliminated: one symmetric system per step.
//!
//! When the fluid's part of the step matrix is symmetric (Stokes, or Navier-Stokes with the convection
//! explicit, [`crate::scene::NonlinearScheme::SemiImplicit`]), the bordered system of [`crate::coupling::bordered`] need not
//! be factorised as it stands. Its kinematic rows give the new positions in terms of the velocity,
//!
//! ```text
//! c dX - B^T du = -f_x      =>      dX = (B^T du - f_x) / c          (c = a0/dt, f_x the kinematic residual)
//! ```
//!
//! and putting that into the momentum rows leaves a system in the fluid's unknowns and the capsules' pressures
//! only:
//!
//! ```text
//! [ J_f - B K B^T / c   -G ] [ du   ]   [ -f_u - B K f_x / c ]
//! [ -G^T                 0 ] [ dp_c ] = [ -f_c               ]
//! ```
//!
//! `K = dF/dX` is symmetric negative semi-definite (minus the Hessian of the elastic energy; the wall repulsion
//! adds `n n^T` blocks), so `-B K B^T / c` adds a symmetric positive semi-definite stiffness to the fluid's
//! `c M + S`: the matrix stays a symmetric saddle-point matrix, factorised `L D L^T` at a third of an LU's cost
//! ([`crate::linalg::SparseLdlt`]), with two fewer unknowns per membrane point. This is the same linear system
//! as the bordered one, solved exactly by block elimination, not an approximation of it.
//!
//! Its pattern is the fluid's, plus couplings between the velocity dofs of the elements holding neighbouring
//! points (the band of `K`), plus one row per capsule over the dofs of the elements its points lie in. It
//! depends on which elements hold the points, not on how many points there are, so refining the membrane or
//! moving its points inside their elements keeps the analysis; and the elimination order is the fluid's, fixed
//! once (the extra couplings are between neighbouring elements, which that order already keeps together),
//! with the capsules' pressures last, so a change of pattern costs a symbolic factorisation but no new
//! ordering.
//!
//! *Only the window is factorised.* Away from the membranes this matrix is the fluid's `c M + S`, the same at
//! every step of the same size. At a fixed step or one of its halvings ([`MembraneStep::recurring`]) the fluid's
//! part is eliminated once for that size, slab by slab from both ends of the channel ([`crate::linalg::slabs`];
//! each size's slabs kept while they fit `SLAB_MEMORY_BYTES`), and each step factorises only
//! the window of element columns its membranes' points lie in, with the slabs' Schur complements on its two
//! end columns: on the paper's mesh a fifth to a quarter of the matrix. Such a step's pattern holds the window's
//! dofs alone (`window_part`), so building and filling it costs as little. The solution is the same to round-off
//! (`tests/capsule.rs`, `eliminating_the_membrane_positions_solves_the_same_system`); the other steps (the
//! first, one whose size differs from the last, an adaptive step) factorise the whole matrix, and so does
//! `numerics.whole_matrix`. Windows above [`MINIMUM_DEGREE_UNKNOWNS`] are ordered by minimum degree of their own
//! pattern instead of the band.

use super::step::{
    band, capsule_pressure_terms, grad_div_terms, spread_forces, CoupledSystem, Flux, Iterate, MembraneStep,
};
use crate::fem::element::Q2_NODES;
use crate::fem::{RowMatrix, SparsityPattern, SymmetricElimination};
use crate::fluid::{FluidProblem, FluidSolver, SolveError};
use crate::linalg::{saddle_point_order, ColumnDofs, SlabChain, SparseLdlt, Window, WindowOrder};
use crate::plan::add_elapsed;
use std::collections::BTreeMap;
use std::time::Instant;

/// The nodes of the element holding a point: what a stencil's dofs depend on.
type Element = [usize; Q2_NODES];

/// `B_i K_ij B_j^T` for the points of one element pair, by local nodes `a`, `b` and component pair `2 r + c`:
/// the four components of a node pair side by side, which the accumulation adds in one vector operation.
type PairBlock = [[[f64; 4]; Q2_NODES]; Q2_NODES];

/// What the pattern depends on: the element pairs coupled by the membranes' stiffness, and each capsule's
/// elements.
#[derive(Clone, Debug, PartialEq)]
struct Signature {
    pairs: Vec<(Element, Element)>,
    capsules: Vec<Vec<Element>>,
}

/// The condensed system, with the fluid's elimination and order (made once) and the pattern and factorisation
/// of the last step.
#[derive(Default)]
pub struct CondensedSystem {
    fluid: Option<(SymmetricElimination, Vec<usize>)>,
    signature: Option<Signature>,
    upper: Option<SparsityPattern>,
    /// Where each entry of the fluid's part of `upper` comes from: `(position in upper, position in the fluid's
    /// eliminated upper pattern)`.
    fluid_positions: Vec<(usize, usize)>,
    /// The window `upper` was made for (`None`: the whole matrix).
    pattern_window: Option<(usize, usize)>,
    /// The fluid's upper pattern over the last window's dofs, with each entry's position in the whole one.
    window_fluid: Option<((usize, usize), SparsityPattern, Vec<usize>)>,
    /// `c M + S` for the last `c`: by rows for the residual's product, and over the fluid's eliminated upper
    /// pattern.
    linear: Option<(f64, RowMatrix, Vec<f64>)>,
    /// Which fluid rows are Dirichlet rows.
    dirichlet: Vec<bool>,
    /// The matrix the last residual assembled, over `upper`.
    values: Vec<f64>,
    /// The sizes: fluid dofs, capsules.
    sizes: (usize, usize),
    ldlt: SparseLdlt,
    /// Where the fluid's dofs lie along the channel, for the slabs.
    layout: Option<ColumnDofs>,
    /// The slab elimination of the fluid's part ([`crate::linalg::slabs`]) and the window of the step.
    slabs: Slabs,
}

/// The fluid's matrix eliminated slab by slab for the step sizes that recur, and the window of the membranes'
/// element columns that each step factorises instead of the whole matrix.
#[derive(Default)]
struct Slabs {
    /// The chain of the recurring step size in use, by its `c`.
    chain: Option<(f64, SlabChain)>,
    /// The chains of the other recurring sizes met (the fixed step and its halvings), the least recently used
    /// first, all of them within [`SLAB_MEMORY_BYTES`] with `chain`.
    kept: Vec<(f64, SlabChain)>,
    /// The window of the current pattern, made for the chain.
    window: Option<Window>,
    /// The last window's `L D L^T`, whose buffers the next window fills.
    solver: Option<SparseLdlt>,
    /// The element columns of this step's window, when it uses one ([`MembraneStep::recurring`], membranes
    /// within `WINDOW_SHARE` of the channel); otherwise the whole matrix is factorised.
    active: Option<(usize, usize)>,
    /// Whether this step has had its first solve ([`Window::solve_many`]'s `round_off`).
    solved: bool,
    /// The elimination order of the last window's columns ([`Window::elimination_order`]).
    order: Option<((usize, usize), Vec<usize>)>,
}
/// The largest share of the channel's element columns a window may span; beyond it the whole matrix is cheaper
/// to factorise than the window with the slabs' states.
pub const WINDOW_SHARE: f64 = 0.6;
/// The window's unknowns above which it is ordered by minimum degree of its own pattern rather than as a band
/// ([`WindowOrder`]). The band's order is made once for the window's columns, the minimum degree's at every new
/// pattern; measured on C4's windows: on the paper mesh (about 1300 unknowns) the band's factor has 236k entries
/// against 200k, and factorises in 1.27 ms against 1.19 plus 0.7 ms of ordering; twice as fine (4900 unknowns),
/// 1.56M entries against 0.97M, 12.9 ms against 7.2 plus 2.0 ms, and each solve 1.36 ms against 0.64.
pub const MINIMUM_DEGREE_UNKNOWNS: usize = 3000;

/// The most memory the slabs may take (bytes), those of the step size in use and those kept for the others;
/// a mesh whose slabs for one size exceed it factorises the whole matrix.
pub const SLAB_MEMORY_BYTES: usize = 600 << 20;

/// Whether a channel's slabs for one step size fit in [`SLAB_MEMORY_BYTES`], so that its repeated steps factorise
/// only their membranes' window.
pub fn slabs_fit(problem: &FluidProblem) -> bool {
    SlabChain::estimated_bytes(&problem.column_dofs()) <= SLAB_MEMORY_BYTES
}

impl Slabs {
    /// Forgets the window, keeping its solver's buffers.
    fn drop_window(&mut self) {
        if let Some(window) = self.window.take() {
            self.solver = Some(window.into_solver());
        }
    }

    /// Makes the chain for `c` the one in use: the one kept for it if there is one (otherwise none, and
    /// `factorize` makes it), keeping the one in use for when its size comes back, as many as the memory allows.
    fn use_chain(&mut self, c: f64, bytes_each: usize) {
        if self.chain.as_ref().is_some_and(|(cc, _)| *cc == c) {
            return;
        }
        self.drop_window();
        self.kept.extend(self.chain.take());
        if let Some(k) = self.kept.iter().position(|(cc, _)| *cc == c) {
            self.chain = Some(self.kept.remove(k));
        }
        let room = (SLAB_MEMORY_BYTES / bytes_each.max(1)).saturating_sub(1);
        let excess = self.kept.len().saturating_sub(room);
        self.kept.drain(..excess);
    }
}

impl CoupledSystem for CondensedSystem {
    fn prepare(
        &mut self,
        fluid: &mut FluidSolver,
        c: f64,
        step: &MembraneStep,
        flux: &[Flux],
    ) -> Result<usize, SolveError> {
        let problem = &mut fluid.problem;
        let n_f = problem.n_dofs();
        let n_vel = problem.n_velocity_dofs();
        let (elimination, _) = match &mut self.fluid {
            Some(f) => f,
            none => {
                let elimination = SymmetricElimination::new(&problem.pattern, |i| problem.is_dirichlet(i));
                let signs: Vec<i8> = (0..n_f).map(|i| if i < n_vel { 1 } else { -1 }).collect();
                let order = saddle_point_order(&elimination.upper, &signs)?;
                none.insert((elimination, order))
            }
        };
        let slabs = &mut self.slabs;
        slabs.solved = false;
        let layout = self.layout.get_or_insert_with(|| problem.column_dofs());
        let slab_bytes = SlabChain::estimated_bytes(layout);
        let columns = window_columns(step, &problem.mesh);
        let fits = columns.is_some_and(|(a, b)| (b + 1 - a) as f64 <= WINDOW_SHARE * layout.nx() as f64);
        // Whether a step uses the window is decided by the step alone, never by what earlier steps made, so a run
        // resumed from a checkpoint takes the same path to the same bits.
        let windowed = fits && step.recurring && slab_bytes <= SLAB_MEMORY_BYTES;
        let active = columns.filter(|_| windowed);
        let signature = signature(step);
        if self.signature.as_ref() != Some(&signature) || self.pattern_window != active {
            // A windowed step assembles and factorises the window only, so its pattern holds the window's dofs
            // alone: building, filling and analysing it costs a fifth of the whole matrix's.
            let (fluid_upper, fluid_entries) = match active {
                Some(ab) => {
                    if self.window_fluid.as_ref().is_none_or(|(cols, ..)| *cols != ab) {
                        let (pattern, entries) = window_part(&elimination.upper, layout, ab);
                        self.window_fluid = Some((ab, pattern, entries));
                    }
                    let (_, pattern, entries) = self.window_fluid.as_ref().expect("just made");
                    (pattern, Some(entries))
                }
                None => (&elimination.upper, None),
            };
            let (upper, positions) = condensed_pattern(fluid_upper, &signature, n_f, |i| problem.is_dirichlet(i));
            self.fluid_positions = match fluid_entries {
                Some(entries) => positions.into_iter().zip(entries.iter().copied()).collect(),
                None => positions.into_iter().enumerate().map(|(k, p)| (p, k)).collect(),
            };
            self.upper = Some(upper);
            self.signature = Some(signature);
            self.pattern_window = active;
            self.ldlt.forget_analysis();
            slabs.drop_window();
        }
        if self.linear.as_ref().is_none_or(|l| l.0 != c) {
            let lin = problem.linear_operator(c);
            let upper = elimination.values(&lin);
            self.linear = Some((c, RowMatrix::new(&problem.pattern, &lin), upper));
        }
        if windowed {
            // A chain not kept is made in `factorize`, where it is timed as one.
            slabs.use_chain(c, slab_bytes);
        }
        slabs.active = active;
        if slabs.window.as_ref().is_some_and(|w| Some(w.columns()) != slabs.active) {
            slabs.drop_window();
        }
        self.dirichlet = (0..n_f).map(|i| problem.is_dirichlet(i)).collect();
        self.values = self.upper.as_ref().expect("just built").zeros();
        self.sizes = (n_f, flux.len());
        Ok(n_f + flux.len())
    }

    fn residual(&mut self, fluid: &mut FluidSolver, it: &Iterate, f: &mut [f64]) -> f64 {
        let upper = self.upper.as_ref().expect("prepared");
        let (_, lin, fluid_upper) = self.linear.as_ref().expect("prepared");
        let n_f = self.sizes.0;
        let problem = &fluid.problem;
        let step = it.step;
        let dirichlet = &self.dirichlet;
        let d = |i: usize| dirichlet[i];
        let values = &mut self.values;
        // Residuals: momentum f_u (free rows) and constraints f_c; the kinematic ones f_x are eliminated.
        lin.mul_vec(it.u, &mut f[..n_f]);
        f[..n_f].iter_mut().zip(it.b).for_each(|(f, b)| *f -= b);
        spread_forces(it, f, d);
        if it.assemble {
            values.iter_mut().for_each(|v| *v = 0.0);
            for &(p, k) in &self.fluid_positions {
                values[p] = fluid_upper[k];
            }
        }
        // The upper triangle only: momentum row `dof`, column `p_c`.
        capsule_pressure_terms(it, f, n_f, d, |dof, col, w| values[upper.position(dof, col)] -= w);
        grad_div_terms(it, problem, f, d, |row, col, w| {
            if row <= col {
                values[upper.position(row, col)] += w;
            }
        });
        let norm = problem.free_residual_norm(f);
        // The eliminated positions: f_u += B K f_x / c (f is negated before the solve), matrix -B K B^T / c.
        let mut pairs: BTreeMap<(Element, Element), Box<PairBlock>> = BTreeMap::new();
        for ((stencils, blocks), fx) in step.stencils.iter().zip(it.blocks).zip(it.kinematic) {
            let mut kf = vec![[0.0; 2]; stencils.len()];
            for &(i, j, kij) in blocks {
                for r in 0..2 {
                    kf[i][r] += kij[r][0] * fx[j][0] + kij[r][1] * fx[j][1];
                }
                if !it.assemble {
                    continue;
                }
                let (si, sj) = (&stencils[i], &stencils[j]);
                let block: &mut PairBlock =
                    pairs.entry((si.nodes, sj.nodes)).or_insert_with(|| Box::new([[[0.0; 4]; Q2_NODES]; Q2_NODES]));
                let k = [kij[0][0], kij[0][1], kij[1][0], kij[1][1]];
                for (row, &phi_a) in block.iter_mut().zip(&si.phi) {
                    for (entry, &phi_b) in row.iter_mut().zip(&sj.phi) {
                        let w = phi_a * phi_b;
                        entry.iter_mut().zip(&k).for_each(|(e, k)| *e += w * k);
                    }
                }
            }
            for (s, kfi) in stencils.iter().zip(&kf) {
                s.spread([kfi[0] / step.c, kfi[1] / step.c], f, d);
            }
        }
        for ((ei, ej), block) in &pairs {
            for a in 0..Q2_NODES {
                for r in 0..2 {
                    let row = 2 * ei[a] + r;
                    if d(row) {
                        continue;
                    }
                    for bb in 0..Q2_NODES {
                        for cc in 0..2 {
                            let col = 2 * ej[bb] + cc;
                            if row <= col && !d(col) {
                                values[upper.position(row, col)] -= block[a][bb][2 * r + cc] / step.c;
                            }
                        }
                    }
                }
            }
        }
        norm
    }

    fn factorize(&mut self, fluid: &mut FluidSolver) -> Result<(), SolveError> {
        let upper = self.upper.as_ref().expect("prepared");
        let counters = &mut fluid.problem.counters;
        let times = &mut fluid.problem.times;
        let slabs = &mut self.slabs;
        if let Some((a, b)) = slabs.active {
            if slabs.chain.is_none() {
                let start = Instant::now();
                let (c, _, fluid_upper) = self.linear.as_ref().expect("prepared");
                let (elimination, _) = self.fluid.as_ref().expect("prepared");
                let layout = self.layout.as_ref().expect("prepared");
                slabs.chain = Some((*c, SlabChain::new(&elimination.upper, fluid_upper, layout)?));
                counters.numeric_factorisations += 1;
                add_elapsed(&mut times.factorisation_s, start);
            }
            let chain = &slabs.chain.as_ref().expect("just made").1;
            if slabs.window.is_none() {
                let start = Instant::now();
                let (n_f, n_c) = self.sizes;
                let n_vel = fluid.problem.mesh.nodes.len() * 2;
                let is_velocity = |g: usize| g < n_vel;
                let order = if chain.window_len((a, b)) > MINIMUM_DEGREE_UNKNOWNS {
                    WindowOrder::MinimumDegree(&is_velocity)
                } else {
                    if slabs.order.as_ref().is_none_or(|(columns, _)| *columns != (a, b)) {
                        let fluid_upper = &self.fluid.as_ref().expect("prepared").0.upper;
                        slabs.order =
                            Some(((a, b), Window::elimination_order(chain, (a, b), fluid_upper, is_velocity)));
                    }
                    WindowOrder::Band(&slabs.order.as_ref().expect("just made").1)
                };
                let solver = slabs.solver.take().unwrap_or_default();
                let window = Window::new(chain, (a, b), upper, n_f..n_f + n_c, order, solver)?;
                counters.symbolic_factorisations += 1;
                slabs.window = Some(window);
                add_elapsed(&mut times.analysis_s, start);
            }
            let start = Instant::now();
            let window = slabs.window.as_mut().expect("just made");
            window.factorize(chain, &self.values, counters)?;
            add_elapsed(&mut times.factorisation_s, start);
            return Ok(());
        }
        if self.ldlt.needs_analysis() {
            let start = Instant::now();
            let (n_f, n_c) = self.sizes;
            let mut full = self.fluid.as_ref().expect("prepared").1.clone();
            full.extend(n_f..n_f + n_c);
            self.ldlt.analyze(upper, &full, counters)?;
            add_elapsed(&mut times.analysis_s, start);
        }
        let start = Instant::now();
        self.ldlt.factorize(upper, &self.values, counters)?;
        add_elapsed(&mut times.factorisation_s, start);
        Ok(())
    }

    fn solve_update(&mut self, fluid: &mut FluidSolver, f: &mut [f64]) -> Result<(), SolveError> {
        let n_f = self.sizes.0;
        let dirichlet = &self.dirichlet;
        f.iter_mut().enumerate().for_each(|(i, v)| *v = if i < n_f && dirichlet[i] { 0.0 } else { -*v });
        self.solve_in_place(fluid, f)
    }

    fn solve_update_with(
        &mut self,
        fluid: &mut FluidSolver,
        f: &mut [f64],
        more: &mut [Vec<f64>],
    ) -> Result<(), SolveError> {
        let slabs = &mut self.slabs;
        let (Some(_), Some(window), Some((_, chain))) = (slabs.active, slabs.window.as_mut(), slabs.chain.as_mut())
        else {
            self.solve_update(fluid, f)?;
            return more.iter_mut().try_for_each(|x| self.solve_in_place(fluid, x));
        };
        let n_f = self.sizes.0;
        let dirichlet = &self.dirichlet;
        f.iter_mut().enumerate().for_each(|(i, v)| *v = if i < n_f && dirichlet[i] { 0.0 } else { -*v });
        let mut all: Vec<&mut [f64]> = std::iter::once(f).chain(more.iter_mut().map(Vec::as_mut_slice)).collect();
        // After the step's first solve the fluid's rows outside the window hold its round-off only.
        window.solve_many(chain, &mut all, slabs.solved, &mut fluid.problem.counters)?;
        slabs.solved = true;
        Ok(())
    }

    fn solve_in_place(&mut self, fluid: &mut FluidSolver, x: &mut [f64]) -> Result<(), SolveError> {
        let counters = &mut fluid.problem.counters;
        let slabs = &mut self.slabs;
        match (slabs.active, slabs.window.as_mut(), slabs.chain.as_mut()) {
            (Some(_), Some(window), Some((_, chain))) => window.solve_in_place(chain, x, counters)?,
            _ => self.ldlt.solve_in_place(x, counters)?,
        }
        Ok(())
    }

    fn displacements(&self, step: &MembraneStep, x: &[f64], kinematic: Option<&[Vec<[f64; 2]>]>) -> Vec<Vec<[f64; 2]>> {
        // The eliminated kinematic rows: dX = (B^T du - f_x) / c, or B^T z / c for a direction.
        let n_f = self.sizes.0;
        step.stencils
            .iter()
            .enumerate()
            .map(|(mi, stencils)| {
                stencils
                    .iter()
                    .enumerate()
                    .map(|(k, s)| {
                        let v = s.interpolate(&x[..n_f]);
                        match kinematic {
                            Some(fx) => [(v[0] - fx[mi][k][0]) / step.c, (v[1] - fx[mi][k][1]) / step.c],
                            None => [v[0] / step.c, v[1] / step.c],
                        }
                    })
                    .collect()
            })
            .collect()
    }

    fn pressure_offset(&self) -> usize {
        self.sizes.0
    }
}

/// The first and last element columns holding membrane points, `None` without points.
fn window_columns(step: &MembraneStep, mesh: &crate::mesh::Mesh) -> Option<(usize, usize)> {
    let columns = step.stencils.iter().flatten().map(|s| mesh.element_position(s.element).0);
    columns.fold(None, |acc, k| Some(acc.map_or((k, k), |(a, b): (usize, usize)| (a.min(k), b.max(k)))))
}

/// The element pairs the membranes' stiffness couples and each capsule's elements.
fn signature(step: &MembraneStep) -> Signature {
    let mut pairs = Vec::new();
    let mut capsules = Vec::new();
    for (membrane, stencils) in step.membranes.iter().zip(step.stencils) {
        let m = stencils.len();
        if !step.is_explicit() {
            let w = band(membrane).min(m / 2);
            for i in 0..m {
                for k in 0..=2 * w {
                    let j = (i + m + k - w) % m;
                    pairs.push((stencils[i].nodes, stencils[j].nodes));
                }
            }
        }
        if step.grad_div_pa_s > 0.0 {
            // The grad-div blocks couple both components within each element holding a point.
            pairs.extend(stencils.iter().map(|s| (s.nodes, s.nodes)));
        }
        let mut elements: Vec<Element> = stencils.iter().map(|s| s.nodes).collect();
        elements.sort_unstable();
        elements.dedup();
        capsules.push(elements);
    }
    pairs.sort_unstable();
    pairs.dedup();
    Signature { pairs, capsules }
}

/// The fluid's upper pattern `upper` over the dofs of element columns `a..=b` (their node columns `2a..=2b + 2`
/// and pressures, and the pressures of column `a - 1`, one of which the forward slabs carry into the window),
/// with each entry's position in `upper`: all of the matrix a window ([`Window::new`]) reads.
fn window_part(upper: &SparsityPattern, layout: &ColumnDofs, (a, b): (usize, usize)) -> (SparsityPattern, Vec<usize>) {
    let n = upper.dim();
    let mut inside = vec![false; n];
    let nodes = layout.nodes[2 * a..=2 * b + 2].iter().flatten();
    let pressures = layout.pressures[a.saturating_sub(1)..=b].iter().flatten();
    nodes.chain(pressures).for_each(|&g| inside[g] = true);
    let (mut col_ptr, mut row_idx, mut entries) = (Vec::with_capacity(n + 1), Vec::new(), Vec::new());
    col_ptr.push(0);
    for c in 0..n {
        if inside[c] {
            for k in upper.col_ptr()[c]..upper.col_ptr()[c + 1] {
                if inside[upper.row_idx()[k]] {
                    row_idx.push(upper.row_idx()[k]);
                    entries.push(k);
                }
            }
        }
        col_ptr.push(row_idx.len());
    }
    (SparsityPattern::from_sorted_columns(n, col_ptr, row_idx), entries)
}

/// The upper pattern of the condensed matrix and, for each entry of the fluid's upper pattern, its position in
/// it.
fn condensed_pattern(
    fluid: &SparsityPattern,
    signature: &Signature,
    n_f: usize,
    d: impl Fn(usize) -> bool,
) -> (SparsityPattern, Vec<usize>) {
    let n = n_f + signature.capsules.len();
    let mut extra: Vec<Vec<usize>> = vec![Vec::new(); n];
    let dofs = |e: &Element| e.iter().flat_map(|&node| [2 * node, 2 * node + 1]).collect::<Vec<_>>();
    // The membranes' couplings node by node, each node's lower neighbours gathered under it once: neighbouring
    // elements share nodes, so there are far fewer node pairs than an element pair's 324 dof pairs times the pairs.
    let mut lower: Vec<Vec<usize>> = vec![Vec::new(); n_f / 2];
    for (ei, ej) in &signature.pairs {
        for &a in ei {
            for &b in ej {
                lower[a.max(b)].push(a.min(b));
            }
        }
    }
    for (b, mut nodes) in lower.into_iter().enumerate() {
        nodes.sort_unstable();
        nodes.dedup();
        for a in nodes {
            for c in [2 * b, 2 * b + 1] {
                for r in [2 * a, 2 * a + 1] {
                    if r <= c && !d(r) && !d(c) {
                        extra[c].push(r);
                    }
                }
            }
        }
    }
    for (ci, elements) in signature.capsules.iter().enumerate() {
        let col = n_f + ci;
        for e in elements {
            extra[col].extend(dofs(e).into_iter().filter(|&r| !d(r)));
        }
        extra[col].push(col);
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(fluid.nnz() + extra.iter().map(Vec::len).sum::<usize>());
    let mut positions = Vec::with_capacity(fluid.nnz());
    col_ptr.push(0);
    for (c, mut more) in extra.into_iter().enumerate() {
        more.sort_unstable();
        more.dedup();
        let own: &[usize] = if c < n_f { &fluid.row_idx()[fluid.col_ptr()[c]..fluid.col_ptr()[c + 1]] } else { &[] };
        let (mut i, mut j) = (0, 0);
        while i < own.len() || j < more.len() {
            let take_own = j >= more.len() || (i < own.len() && own[i] <= more[j]);
            let r = if take_own { own[i] } else { more[j] };
            if take_own {
                positions.push(row_idx.len());
                i += 1;
                if j < more.len() && more[j] == r {
                    j += 1;
                }
            } else {
                j += 1;
            }
            row_idx.push(r);
        }
        col_ptr.push(row_idx.len());
    }
    (SparsityPattern::from_sorted_columns(n, col_ptr, row_idx), positions)
}
