//! The channel's matrix eliminated slab by slab, so that a coupled step factorises only the window its membranes
//! cross.
//!
//! The coupled step's matrix ([`crate::coupling::condensed`]) is the fluid's `c M + S` plus the membranes' terms,
//! which live on the velocity dofs of the elements holding membrane points and on the capsules' pressures. Away
//! from the capsules the matrix is the fluid's, the same at every step of a given size. The channel is a strip of
//! element columns, and its matrix is block tridiagonal in them: element column `k` couples node columns `2k`,
//! `2k + 1`, `2k + 2` and its own pressures. So the fluid's part is eliminated once, from both ends:
//!
//! * *forward*, from the inlet: slab `k` is node columns `2k` and `2k + 1` with the pressures of element column
//!   `k`; its elimination leaves the Schur complement `U_(k+1)` on node column `2k + 2`, the state the next slab
//!   starts from. A region closed by the inlet, the walls and a fixed node column determines its pressure only
//!   up to a constant, so each slab keeps one pressure (the constant mode of one element) in the interface it
//!   hands on: without it the forward slabs would be singular;
//! * *backward*, from the outlet: slab `k` is node columns `2k + 2` and `2k + 1` with element column `k`'s
//!   pressures, leaving `V_k` on node column `2k` (the open outlet fixes the pressure, nothing is kept).
//!
//! Each slab is a dense LU with partial pivoting (a few hundred unknowns) with its coupling to the next
//! interface. A step whose membranes lie in element columns `a..=b` then factorises only the window: the
//! coupled matrix over node columns `2a..=2b + 2`, those element columns' pressures and the capsules', plus
//! `U_a` on its first column and `V_(b+1)` on its last (a sparse `L D L^T`). A solve runs the forward slabs
//! `0..a` and the backward slabs `b+1..nx` on the right-hand side, solves the window, and substitutes back
//! through both: the same solution as the whole matrix's factor, by block Gaussian elimination in another order.
//!
//! On the paper's mesh a capsule of C4's size spans 8-14 of 52 element columns, so a step factorises about a
//! quarter of the matrix; the slabs cost two sweeps of dense LUs, once per step size.

use crate::fem::SparsityPattern;
use crate::linalg::{LinalgError, SparseLdlt};
use crate::plan::WorkCounters;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::lu::partial_pivoting::{factor as lu_factor, solve as lu_solve};
use faer::linalg::matmul::matmul;
use faer::perm::PermRef;
use faer::{Accum, Mat, MatMut, Par};

/// Where each dof of a channel's matrix lies along the channel.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnDofs {
    /// The free (not prescribed) velocity dofs of each node column, inlet to outlet: `2 nx + 1` columns.
    pub nodes: Vec<Vec<usize>>,
    /// The pressure dofs of each element column (`nx` columns). The first of each is the constant mode of one
    /// of the column's elements: the pressure a forward slab hands on.
    pub pressures: Vec<Vec<usize>>,
}

impl ColumnDofs {
    /// Number of element columns.
    pub fn nx(&self) -> usize {
        self.pressures.len()
    }
}

/// One slab, eliminated: its dofs (the incoming interface first), the dense LU of its block (with the state the
/// slabs before it left on the incoming interface), and its coupling to the next interface.
struct Slab {
    dofs: Vec<usize>,
    next: Vec<usize>,
    lu: Mat<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    /// `C`, the block's coupling to the next interface (`dofs x next`), by its non-zero entries `(row, column,
    /// value)`: a tenth of the dense block, and a solve reads it every time.
    coupling: Vec<(u32, u32, f64)>,
    /// `D^-1 C`.
    w: Mat<f64>,
    /// `-C^T D^-1 C`, the Schur complement the slab leaves on the next interface.
    state: Mat<f64>,
}

impl Slab {
    /// Eliminates the block over `dofs` (whose first `incoming` carry `state`), coupled to `next`.
    fn eliminate(
        matrix: &Symmetric,
        dofs: Vec<usize>,
        incoming: usize,
        state: &Mat<f64>,
        next: Vec<usize>,
        local: &mut [usize],
    ) -> Result<Self, LinalgError> {
        let (nd, nn) = (dofs.len(), next.len());
        let all: Vec<usize> = dofs.iter().chain(&next).copied().collect();
        let m = matrix.dense(&all, local);
        let mut d = m.as_ref().submatrix(0, 0, nd, nd).to_owned();
        for j in 0..incoming {
            for i in 0..incoming {
                d[(i, j)] += state[(i, j)];
            }
        }
        let dense_coupling = m.as_ref().submatrix(0, nd, nd, nn).to_owned();
        let (mut perm, mut perm_inv) = (vec![0usize; nd], vec![0usize; nd]);
        {
            let req = lu_factor::lu_in_place_scratch::<usize, f64>(nd, nd, Par::Seq, Default::default());
            let mut mem = MemBuffer::new(req);
            lu_factor::lu_in_place(
                d.as_mut(),
                &mut perm,
                &mut perm_inv,
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            );
        }
        let pivots: Vec<f64> = (0..nd).map(|i| d[(i, i)].abs()).collect();
        let largest = pivots.iter().fold(0.0f64, |a, &b| a.max(b));
        let smallest = pivots.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        if !(largest.is_finite() && smallest > 1e-13 * largest) {
            return Err(LinalgError::Numeric(format!(
                "a slab of the channel is singular (pivots {smallest:.3e} to {largest:.3e})"
            )));
        }
        let coupling = (0..nn)
            .flat_map(|j| (0..nd).map(move |i| (i, j)))
            .filter(|&(i, j)| dense_coupling[(i, j)] != 0.0)
            .map(|(i, j)| (i as u32, j as u32, dense_coupling[(i, j)]))
            .collect();
        let mut slab =
            Slab { dofs, next, lu: d, perm, perm_inv, w: dense_coupling.clone(), state: Mat::zeros(nn, nn), coupling };
        let mut mem = MemBuffer::new(lu_solve::solve_in_place_scratch::<usize, f64>(nd, nn, Par::Seq));
        let mut w = std::mem::replace(&mut slab.w, Mat::zeros(0, 0));
        slab.solve(w.as_mut(), &mut mem);
        slab.w = w;
        matmul(slab.state.as_mut(), Accum::Replace, dense_coupling.transpose(), slab.w.as_ref(), -1.0, Par::Seq);
        Ok(slab)
    }

    /// `x <- D^-1 x`.
    fn solve(&self, x: MatMut<'_, f64>, mem: &mut MemBuffer) {
        let perm = PermRef::new_checked(&self.perm, &self.perm_inv, self.dofs.len());
        lu_solve::solve_in_place(self.lu.as_ref(), self.lu.as_ref(), perm, x, Par::Seq, MemStack::new(mem));
    }

    fn bytes(&self) -> usize {
        8 * (self.lu.nrows() * self.lu.ncols()
            + self.w.nrows() * self.w.ncols()
            + self.state.nrows() * self.state.ncols())
            + 16 * self.coupling.len()
    }
}

/// A symmetric matrix by its upper triangle (diagonal included).
struct Symmetric<'a> {
    upper: &'a SparsityPattern,
    values: &'a [f64],
}

impl Symmetric<'_> {
    /// The dense block over `dofs` x `dofs`. `local` is scratch of the matrix's dimension, all `usize::MAX`, and
    /// left so.
    fn dense(&self, dofs: &[usize], local: &mut [usize]) -> Mat<f64> {
        let n = dofs.len();
        dofs.iter().enumerate().for_each(|(k, &g)| local[g] = k);
        let mut m = Mat::zeros(n, n);
        let (col_ptr, row_idx) = (self.upper.col_ptr(), self.upper.row_idx());
        for (lj, &j) in dofs.iter().enumerate() {
            for p in col_ptr[j]..col_ptr[j + 1] {
                let li = local[row_idx[p]];
                if li != usize::MAX {
                    m[(li, lj)] = self.values[p];
                    m[(lj, li)] = self.values[p];
                }
            }
        }
        dofs.iter().for_each(|&g| local[g] = usize::MAX);
        m
    }
}

/// The fluid's matrix eliminated slab by slab from both ends, for one step size.
pub struct SlabChain {
    layout: ColumnDofs,
    /// `forward[k]`: element column `k`'s slab from the inlet, `k = 0..nx-1`.
    forward: Vec<Slab>,
    /// `backward[k - 1]`: element column `k`'s slab from the outlet, `k = 1..nx`.
    backward: Vec<Slab>,
    /// Work space of the slabs' solves, for `columns` right-hand sides.
    scratch: MemBuffer,
    columns: usize,
}

impl SlabChain {
    /// Eliminates the symmetric matrix whose upper triangle has `values` over `upper` (the fluid's, Dirichlet
    /// rows holding the identity) slab by slab from both ends of the channel laid out by `layout`.
    ///
    /// # Errors
    /// [`LinalgError::Numeric`] when a slab is singular (a layout that does not describe the matrix).
    pub fn new(upper: &SparsityPattern, values: &[f64], layout: &ColumnDofs) -> Result<Self, LinalgError> {
        let nx = layout.nx();
        let matrix = Symmetric { upper, values };
        let mut local = vec![usize::MAX; upper.dim()];
        let mut forward = Vec::with_capacity(nx.saturating_sub(1));
        let mut incoming = layout.nodes[0].clone();
        let mut state = Mat::zeros(incoming.len(), incoming.len());
        for k in 0..nx.saturating_sub(1) {
            let carried = layout.pressures[k][0];
            let inc = incoming.len();
            let mut dofs = incoming;
            dofs.extend(&layout.nodes[2 * k + 1]);
            dofs.extend(&layout.pressures[k][1..]);
            let mut next = layout.nodes[2 * k + 2].clone();
            next.push(carried);
            let slab = Slab::eliminate(&matrix, dofs, inc, &state, next, &mut local)?;
            incoming = slab.next.clone();
            state = slab.state.clone();
            forward.push(slab);
        }
        let mut backward = Vec::with_capacity(nx.saturating_sub(1));
        let mut incoming = layout.nodes[2 * nx].clone();
        let mut state = Mat::zeros(incoming.len(), incoming.len());
        for k in (1..nx).rev() {
            let inc = incoming.len();
            let mut dofs = incoming;
            dofs.extend(&layout.nodes[2 * k + 1]);
            dofs.extend(&layout.pressures[k]);
            let next = layout.nodes[2 * k].clone();
            let slab = Slab::eliminate(&matrix, dofs, inc, &state, next, &mut local)?;
            incoming = slab.next.clone();
            state = slab.state.clone();
            backward.push(slab);
        }
        backward.reverse();
        let largest = forward.iter().chain(&backward).map(|s| s.dofs.len()).max().unwrap_or(0);
        let scratch =
            MemBuffer::new(StackReq::any_of(&[lu_solve::solve_in_place_scratch::<usize, f64>(largest, 1, Par::Seq)]));
        Ok(SlabChain { layout: layout.clone(), forward, backward, scratch, columns: 1 })
    }

    /// The bytes the slabs of `layout` would hold, before making them.
    pub fn estimated_bytes(layout: &ColumnDofs) -> usize {
        let nx = layout.nx();
        (0..nx.saturating_sub(1))
            .map(|k| {
                let nd = layout.nodes[2 * k].len() + layout.nodes[2 * k + 1].len() + layout.pressures[k].len();
                let nn = layout.nodes[2 * k + 2].len() + 1;
                2 * 8 * (nd * nd + nd * nn + nn * nn)
            })
            .sum()
    }

    /// The unknowns of a window over element columns `columns`, its capsules' pressures left out.
    pub fn window_len(&self, columns: (usize, usize)) -> usize {
        window_dofs(self, columns).0.len()
    }

    /// The bytes the slabs hold.
    pub fn bytes(&self) -> usize {
        self.forward.iter().chain(&self.backward).map(Slab::bytes).sum()
    }

    /// The element columns of the channel.
    pub fn nx(&self) -> usize {
        self.layout.nx()
    }

    fn backward_slab(&self, k: usize) -> &Slab {
        &self.backward[k - 1]
    }
}

/// Where a window's matrix entry comes from.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// An entry of the coupled matrix, by position in its values.
    Matrix(usize),
    /// An entry of the forward state on the window's first column, by row-major index.
    Left(usize),
    /// An entry of the backward state on the window's last column.
    Right(usize),
}

/// The coupled matrix over element columns `a..=b` and the extra dofs, with the slabs' states on its two end
/// columns: what a step factorises.
pub struct Window {
    a: usize,
    b: usize,
    dofs: Vec<usize>,
    left: usize,
    right: (usize, usize),
    upper: SparsityPattern,
    sources: Vec<(usize, Source)>,
    values: Vec<f64>,
    ldlt: SparseLdlt,
    /// Forward and backward intermediate vectors of the slabs outside the window.
    work: Vec<Mat<f64>>,
}

/// How a window's unknowns are ordered for elimination ([`Window::new`]).
#[derive(Clone, Copy)]
pub enum WindowOrder<'a> {
    /// [`Window::elimination_order`] of the window's columns: a band, the same for every window over them.
    Band(&'a [usize]),
    /// The minimum-degree order of the window's own pattern, the membranes' couplings in it, with each pressure
    /// after its velocities ([`crate::linalg::saddle_point_order`]); the function names the velocities among the
    /// coupled matrix's dofs.
    MinimumDegree(&'a dyn Fn(usize) -> bool),
}

/// The window's unknowns over element columns `a..=b` (its first column with the carried pressure first, its
/// last column last), how many of them carry the forward state, and where the backward state's are.
fn window_dofs(chain: &SlabChain, (a, b): (usize, usize)) -> (Vec<usize>, usize, (usize, usize)) {
    let layout = &chain.layout;
    let mut dofs = if a > 0 { chain.forward[a - 1].next.clone() } else { layout.nodes[0].clone() };
    let left = dofs.len();
    for col in 2 * a + 1..2 * b + 2 {
        dofs.extend(&layout.nodes[col]);
    }
    for k in a..=b {
        dofs.extend(&layout.pressures[k]);
    }
    let right_start = dofs.len();
    dofs.extend(&layout.nodes[2 * b + 2]);
    (dofs.clone(), left, (right_start, dofs.len() - right_start))
}

/// The upper pattern over `dofs` of the matrix with pattern `upper`, with the dense states on the first `left`
/// unknowns (when `a > 0`) and on `right` (when the window stops short of the outlet), and where each entry's
/// value comes from.
fn window_pattern(
    chain: &SlabChain,
    (a, b): (usize, usize),
    dofs: &[usize],
    left: usize,
    right: (usize, usize),
    upper: &SparsityPattern,
) -> (SparsityPattern, Vec<(usize, Source)>) {
    let nw = dofs.len();
    let mut local = vec![usize::MAX; upper.dim()];
    dofs.iter().enumerate().for_each(|(k, &g)| local[g] = k);
    let (col_ptr, row_idx) = (upper.col_ptr(), upper.row_idx());
    // Every entry as its column, its row and its source: visited once to count the columns and once to place
    // the entries, so that a window (made at almost every step) allocates three arrays, not one per column.
    let each = |visit: &mut dyn FnMut(usize, usize, Source)| {
        for (lj, &j) in dofs.iter().enumerate() {
            for p in col_ptr[j]..col_ptr[j + 1] {
                let li = local[row_idx[p]];
                if li != usize::MAX {
                    visit(li.max(lj), li.min(lj), Source::Matrix(p));
                }
            }
        }
        if a > 0 {
            for q in 0..left {
                for p in 0..=q {
                    visit(q, p, Source::Left(p * left + q));
                }
            }
        }
        if b + 1 < chain.nx() {
            let (s, len) = right;
            for q in 0..len {
                for p in 0..=q {
                    visit(s + q, s + p, Source::Right(p * len + q));
                }
            }
        }
    };
    let mut start = vec![0usize; nw + 1];
    each(&mut |c, _, _| start[c + 1] += 1);
    for c in 0..nw {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut placed = vec![(0usize, Source::Matrix(0)); start[nw]];
    each(&mut |c, r, src| {
        placed[next[c]] = (r, src);
        next[c] += 1;
    });
    let mut col_ptr = Vec::with_capacity(nw + 1);
    let mut row_idx = Vec::with_capacity(start[nw]);
    let mut sources = Vec::with_capacity(start[nw]);
    col_ptr.push(0);
    for c in 0..nw {
        let column = &mut placed[start[c]..start[c + 1]];
        column.sort_unstable_by_key(|e| e.0);
        for &(r, src) in column.iter() {
            if row_idx.len() == *col_ptr.last().expect("pushed") || row_idx.last() != Some(&r) {
                row_idx.push(r);
            }
            sources.push((row_idx.len() - 1, src));
        }
        col_ptr.push(row_idx.len());
    }
    (SparsityPattern::from_sorted_columns(nw, col_ptr, row_idx), sources)
}

impl Window {
    /// The elimination order of the window over element columns `a..=b`: a band, the velocities node column after
    /// node column, each pressure right after the last velocity it couples to in the fluid's pattern `fluid_upper`
    /// (`is_velocity` names the velocities), so that no pivot is the zero of the pressure block (see
    /// [`crate::linalg::saddle_point_order`]). A minimum-degree order of the fluid's pattern fills more once the
    /// membranes' couplings are in: C4's windows averaged factors of 420k entries with it against 248k with the
    /// band (9.5 columns, 1376 unknowns), on paper-x2 2.32M against 1.58M (4961 unknowns, the first 0.12 s),
    /// 1.5 times the run's time. The order depends on the columns alone, not on where the membranes' couplings are
    /// this step, so a run takes the same order, and so the same round-off, whatever came before: a run resumed
    /// from a checkpoint continues bit for bit.
    pub fn elimination_order(
        chain: &SlabChain,
        columns: (usize, usize),
        fluid_upper: &SparsityPattern,
        is_velocity: impl Fn(usize) -> bool,
    ) -> Vec<usize> {
        let (dofs, left, right) = window_dofs(chain, columns);
        let (pattern, _) = window_pattern(chain, columns, &dofs, left, right, fluid_upper);
        let n = dofs.len();
        let mut key: Vec<usize> = (0..n).map(|k| 2 * k).collect();
        for c in 0..n {
            for &r in &pattern.row_idx()[pattern.col_ptr()[c]..pattern.col_ptr()[c + 1]] {
                for (p, v) in [(r, c), (c, r)] {
                    if !is_velocity(dofs[p]) && is_velocity(dofs[v]) {
                        key[p] = if key[p].is_multiple_of(2) { 2 * v + 1 } else { key[p].max(2 * v + 1) };
                    }
                }
            }
        }
        let mut band: Vec<usize> = (0..n).collect();
        band.sort_by_key(|&k| (key[k], k));
        band
    }

    /// The window over element columns `a..=b` of `chain`'s channel, of the coupled matrix with pattern `upper`
    /// (the fluid's dofs then `extra`, the capsules' pressures, which lie in the window), analysed for
    /// elimination in `order`. A band order puts the extra dofs last: their neighbours are the membranes'
    /// elements, and they must come after every velocity they couple to.
    ///
    /// `solver` is the `L D L^T` of an earlier window (or a new one): its buffers, the factor's 12 MB on the paper
    /// mesh twice as fine, are filled again rather than allocated and paged in anew at each step.
    ///
    /// # Errors
    /// [`LinalgError::Symbolic`] when the analysis fails or `order` is not the columns'.
    pub fn new(
        chain: &SlabChain,
        (a, b): (usize, usize),
        upper: &SparsityPattern,
        extra: std::ops::Range<usize>,
        order: WindowOrder,
        solver: SparseLdlt,
    ) -> Result<Self, LinalgError> {
        let (mut dofs, left, right) = window_dofs(chain, (a, b));
        let first_extra = dofs.len();
        if let WindowOrder::Band(band) = order {
            if band.len() != first_extra {
                return Err(LinalgError::Symbolic(format!(
                    "an order of {} unknowns for a window of {first_extra}",
                    band.len()
                )));
            }
        }
        dofs.extend(extra);
        let nw = dofs.len();
        let (upper, sources) = window_pattern(chain, (a, b), &dofs, left, right, upper);
        let order: Vec<usize> = match order {
            WindowOrder::Band(band) => band.iter().copied().chain(first_extra..nw).collect(),
            WindowOrder::MinimumDegree(is_velocity) => {
                let signs: Vec<i8> = dofs.iter().map(|&g| if is_velocity(g) { 1 } else { -1 }).collect();
                crate::linalg::saddle_point_order(&upper, &signs)?
            }
        };
        let mut ldlt = solver;
        ldlt.forget_analysis();
        ldlt.analyze(&upper, &order, &mut WorkCounters::default())?;
        let values = upper.zeros();
        Ok(Window { a, b, dofs, left, right, upper, sources, values, ldlt, work: Vec::new() })
    }

    /// The window's `L D L^T`, for the next window ([`Window::new`]).
    pub fn into_solver(self) -> SparseLdlt {
        self.ldlt
    }

    /// The element columns the window spans.
    pub fn columns(&self) -> (usize, usize) {
        (self.a, self.b)
    }

    /// Unknowns of the window's system.
    pub fn len(&self) -> usize {
        self.dofs.len()
    }

    /// Whether the window has no unknowns.
    pub fn is_empty(&self) -> bool {
        self.dofs.is_empty()
    }

    /// Factorises the window of the coupled matrix with `values` over the pattern it was made for.
    ///
    /// # Errors
    /// [`LinalgError::Numeric`] when the factorisation fails.
    pub fn factorize(
        &mut self,
        chain: &SlabChain,
        values: &[f64],
        counters: &mut WorkCounters,
    ) -> Result<(), LinalgError> {
        self.values.iter_mut().for_each(|v| *v = 0.0);
        let left = (self.a > 0).then(|| &chain.forward[self.a - 1].state);
        let right = (self.b + 1 < chain.nx()).then(|| &chain.backward_slab(self.b + 1).state);
        for &(dst, src) in &self.sources {
            self.values[dst] += match src {
                Source::Matrix(p) => values[p],
                Source::Left(i) => left.map_or(0.0, |s| s[(i / self.left, i % self.left)]),
                Source::Right(i) => right.map_or(0.0, |s| s[(i / self.right.1, i % self.right.1)]),
            };
        }
        self.ldlt.factorize(&self.upper, &self.values, counters)
    }

    /// Overwrites `x` (a right-hand side over the coupled matrix's dofs) with the solution. The prescribed dofs,
    /// in no slab and not in the window, keep their values (identity rows).
    ///
    /// # Errors
    /// [`LinalgError::NotFactorised`] before [`Window::factorize`].
    pub fn solve_in_place(
        &mut self,
        chain: &mut SlabChain,
        x: &mut [f64],
        counters: &mut WorkCounters,
    ) -> Result<(), LinalgError> {
        self.solve_many(chain, &mut [x], false, counters)
    }

    /// [`Window::solve_in_place`] for several right-hand sides at once: each slab's factor is read once for all
    /// of them, which is most of a solve's time. A slab whose part of every right-hand side is zero (and which is
    /// carried nothing) is skipped on the way in; with `round_off`, so is one whose part is below
    /// [`NEGLIGIBLE`] of its right-hand side's largest entry, for a caller that knows the rows outside the window
    /// hold only the round-off of an earlier solve (the iterations of a step after its first solve).
    ///
    /// # Errors
    /// [`LinalgError::NotFactorised`] before [`Window::factorize`].
    pub fn solve_many(
        &mut self,
        chain: &mut SlabChain,
        xs: &mut [&mut [f64]],
        round_off: bool,
        counters: &mut WorkCounters,
    ) -> Result<(), LinalgError> {
        let (nx, m) = (chain.nx(), xs.len());
        let (a, b) = (self.a, self.b);
        self.work.resize_with(nx, || Mat::zeros(0, 0));
        if chain.columns < m {
            let largest = chain.forward.iter().chain(&chain.backward).map(|s| s.dofs.len()).max().unwrap_or(0);
            chain.scratch = MemBuffer::new(lu_solve::solve_in_place_scratch::<usize, f64>(largest, m, Par::Seq));
            chain.columns = m;
        }
        let mem = &mut chain.scratch;
        let negligible: Vec<f64> = xs
            .iter()
            .map(|x| if round_off { NEGLIGIBLE * x.iter().fold(0.0f64, |m, v| m.max(v.abs())) } else { 0.0 })
            .collect();
        // Forward through the inlet's slabs, backward through the outlet's: each leaves its part of the
        // right-hand side on the next interface. A slab with nothing (to round-off) on its right-hand side and
        // nothing carried in has nothing to carry on: the chord iterations' residuals, and the capsules' unit
        // pressures, lie in the window.
        let sweep = |slab: &Slab, y: &mut Mat<f64>, carry: &Mat<f64>, xs: &[&mut [f64]], mem: &mut MemBuffer| {
            *y = gather(&slab.dofs, xs);
            for j in 0..carry.ncols() {
                for i in 0..carry.nrows() {
                    y[(i, j)] += carry[(i, j)];
                }
            }
            let nothing = (0..y.ncols()).all(|j| y.col(j).iter().all(|v| v.abs() <= negligible[j]));
            if nothing {
                y.fill(0.0);
                return Mat::zeros(slab.next.len(), xs.len());
            }
            slab.solve(y.as_mut(), mem);
            let mut next = Mat::zeros(slab.next.len(), xs.len());
            for col in 0..xs.len() {
                for &(i, j, v) in &slab.coupling {
                    next[(j as usize, col)] -= v * y[(i as usize, col)];
                }
            }
            next
        };
        let mut left = Mat::zeros(0, m);
        for k in 0..a {
            left = sweep(&chain.forward[k], &mut self.work[k], &left, xs, mem);
        }
        let mut right = Mat::zeros(0, m);
        for k in (b + 1..nx).rev() {
            right = sweep(&chain.backward[k - 1], &mut self.work[k], &right, xs, mem);
        }
        let (s, _) = self.right;
        let mut xw = Mat::from_fn(self.dofs.len(), m, |i, j| xs[j][self.dofs[i]]);
        for j in 0..m {
            (0..left.nrows()).for_each(|i| xw[(i, j)] += left[(i, j)]);
            (0..right.nrows()).for_each(|i| xw[(s + i, j)] += right[(i, j)]);
        }
        self.ldlt.solve_columns(xw.as_mut(), counters)?;
        for (j, x) in xs.iter_mut().enumerate() {
            self.dofs.iter().enumerate().for_each(|(i, &g)| x[g] = xw[(i, j)]);
        }
        // Back through the slabs: x = D^-1 (rhs - C x_next) = y - W x_next.
        for k in (0..a).rev() {
            back_substitute(&chain.forward[k], &mut self.work[k], xs);
        }
        for k in b + 1..nx {
            back_substitute(&chain.backward[k - 1], &mut self.work[k], xs);
        }
        Ok(())
    }
}

/// The share of a right-hand side's largest entry below which a slab's part of it counts as zero, when the
/// caller says the rows outside the window hold round-off only ([`Window::solve_many`]). After a step's first
/// solve the fluid's residual outside the window is the round-off of that solve (some 1e-16 of the terms that
/// make it), while the window's residual, the membranes' and the contact's, is at least the iterations'
/// tolerance (1e-4 of the velocity scale) times the matrix; dropping the rest changes an update by far less than
/// that tolerance.
pub const NEGLIGIBLE: f64 = 1e-10;

/// The rows `dofs` of the right-hand sides `xs`, as columns.
fn gather(dofs: &[usize], xs: &[&mut [f64]]) -> Mat<f64> {
    Mat::from_fn(dofs.len(), xs.len(), |i, j| xs[j][dofs[i]])
}

/// The slab's unknowns from its forward vectors `y` and the solved next interface in `xs`, written into `xs`.
fn back_substitute(slab: &Slab, y: &mut Mat<f64>, xs: &mut [&mut [f64]]) {
    let next = gather(&slab.next, xs);
    matmul(y.as_mut(), Accum::Add, slab.w.as_ref(), next.as_ref(), -1.0, Par::Seq);
    for (j, x) in xs.iter_mut().enumerate() {
        slab.dofs.iter().enumerate().for_each(|(i, &g)| x[g] = y[(i, j)]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::SymmetricElimination;
    use crate::fluid::{BoundaryData, FluidParameters, FluidProblem};
    use crate::geometry::tests::paper;
    use crate::linalg::saddle_point_order;
    use crate::mesh::Mesh;

    /// The window solve against the whole matrix's `L D L^T`, on the paper's channel with `c M + S` of a 5 ms
    /// BDF2 step and a stiff symmetric positive term added on the velocities of a few element columns, as a
    /// membrane's stiffness adds it (and a capsule-like extra dof coupled to them): the same solution to
    /// round-off, wherever the window lies (at the inlet, inside, at the outlet).
    #[test]
    fn the_window_and_the_slabs_solve_the_whole_matrix() {
        let mesh = Mesh::channel(&paper(), 20, 5);
        let params = FluidParameters { density: 1000.0, viscosity: 1e-3, inertia: false };
        let problem = FluidProblem::new(mesh, params, BoundaryData::Exact(Box::new(|_, _| [0.0, 0.0])));
        let n_f = problem.n_dofs();
        let elimination = SymmetricElimination::new(&problem.pattern, |i| problem.is_dirichlet(i));
        let fluid = elimination.values(&problem.linear_operator(1.5 / 5e-3));
        let layout = problem.column_dofs();
        let mut chain = SlabChain::new(&elimination.upper, &fluid, &layout).unwrap();
        for (a, b) in [(0, 3), (7, 12), (16, 19), (0, 19)] {
            // The window's velocities (element columns a..=b) all coupled to one extra dof, and each to itself more.
            let in_window: Vec<usize> = (2 * a..=2 * b + 2).flat_map(|c| layout.nodes[c].clone()).collect();
            let n = n_f + 1;
            let mut entries: Vec<(usize, usize, f64)> = Vec::new();
            let up = &elimination.upper;
            let mut stiffened = fluid.clone();
            for (k, &d) in in_window.iter().enumerate() {
                stiffened[up.position(d, d)] += 0.37 * (1.0 + (k % 7) as f64);
                entries.push((d, n_f, 1e-4 * ((k % 5) as f64 - 2.0)));
            }
            for c in 0..n_f {
                for p in up.col_ptr()[c]..up.col_ptr()[c + 1] {
                    entries.push((up.row_idx()[p], c, stiffened[p]));
                }
            }
            entries.push((n_f, n_f, 0.0));
            let (upper, order_values) = SparsityPattern::from_triplets(n, &entries);
            let values = order_values(&entries.iter().map(|e| e.2).collect::<Vec<_>>());
            let is_velocity = |g: usize| g < problem.n_velocity_dofs();
            let rhs: Vec<f64> = (0..n)
                .map(|i| if i < n_f && problem.is_dirichlet(i) { 0.0 } else { (i as f64 * 0.37).sin() })
                .collect();
            let mut whole = rhs.clone();
            let signs: Vec<i8> = (0..n).map(|g| if is_velocity(g) { 1 } else { -1 }).collect();
            let mut ldlt = SparseLdlt::new();
            let mut counters = WorkCounters::default();
            ldlt.analyze(&upper, &saddle_point_order(&upper, &signs).unwrap(), &mut counters).unwrap();
            ldlt.factorize(&upper, &values, &mut counters).unwrap();
            ldlt.solve_in_place(&mut whole, &mut counters).unwrap();
            let order = Window::elimination_order(&chain, (a, b), &elimination.upper, is_velocity);
            let mut window =
                Window::new(&chain, (a, b), &upper, n_f..n, WindowOrder::Band(&order), SparseLdlt::new()).unwrap();
            window.factorize(&chain, &values, &mut counters).unwrap();
            let mut x = rhs.clone();
            window.solve_in_place(&mut chain, &mut x, &mut counters).unwrap();
            let scale = whole.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = x.iter().zip(&whole).fold(0.0f64, |m, (x, w)| m.max((x - w).abs()));
            assert!(worst < 1e-10 * scale, "window {a}..={b}: {worst:.3e} of {scale:.3e}");
            // Ordered by minimum degree of its own pattern instead: the same solution.
            let order_md = WindowOrder::MinimumDegree(&is_velocity);
            let mut by_degree = Window::new(&chain, (a, b), &upper, n_f..n, order_md, SparseLdlt::new()).unwrap();
            by_degree.factorize(&chain, &values, &mut counters).unwrap();
            let mut y = rhs.clone();
            by_degree.solve_in_place(&mut chain, &mut y, &mut counters).unwrap();
            let worst = y.iter().zip(&whole).fold(0.0f64, |m, (y, w)| m.max((y - w).abs()));
            assert!(worst < 1e-10 * scale, "window {a}..={b} by minimum degree: {worst:.3e} of {scale:.3e}");
            // Two right-hand sides at once: each the solution it has alone.
            let (mut first, mut second) = (rhs.clone(), rhs.iter().map(|v| 2.0 * v + 1e-3).collect::<Vec<_>>());
            let mut alone = second.clone();
            window.solve_in_place(&mut chain, &mut alone, &mut counters).unwrap();
            window.solve_many(&mut chain, &mut [&mut first, &mut second], false, &mut counters).unwrap();
            let differs = |p: &[f64], q: &[f64]| p.iter().zip(q).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
            assert!(
                differs(&first, &x) < 1e-13 * scale && differs(&second, &alone) < 1e-13 * scale,
                "window {a}..={b}"
            );
            // A right-hand side in the window only (a chord iteration's, a capsule's unit pressure): the slabs
            // outside carry nothing forward, and the solution is still the whole matrix's, everywhere.
            let mut local: Vec<f64> = vec![0.0; n];
            in_window.iter().for_each(|&d| local[d] = rhs[d]);
            local[n_f] = 1.0;
            let mut whole = local.clone();
            ldlt.solve_in_place(&mut whole, &mut counters).unwrap();
            window.solve_in_place(&mut chain, &mut local, &mut counters).unwrap();
            let scale = whole.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(differs(&local, &whole) < 1e-10 * scale, "window {a}..={b}, a right-hand side in the window");
            if a > 0 {
                // At the inlet the response is a millionth of the window's or less, and still resolved: the
                // difference is the round-off of the largest values (1e-11 of them), not a missing part.
                let upstream = &layout.nodes[1];
                let size = upstream.iter().fold(0.0f64, |m, &d| m.max(whole[d].abs()));
                let error = upstream.iter().fold(0.0f64, |m, &d| m.max((whole[d] - local[d]).abs()));
                assert!(error < 1e-4 * size, "window {a}..={b}: upstream {error:e} of {size:e}");
            }
        }
    }
}
