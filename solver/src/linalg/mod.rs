//! The sparse direct solvers behind a small interface: faer's LU with partial pivoting for the unsymmetric
//! matrices (Navier-Stokes Jacobians, the bordered fluid-membrane system), and [`SparseLdlt`], a symmetric
//! `L D L^T` for the symmetric saddle-point matrices (Stokes, `c M + S`), at a third of the LU's cost.
//! [`slabs`] eliminates the channel's fluid matrix slab by slab, so a coupled step factorises only the window
//! its membranes cross.
//!
//! The symbolic analysis (fill-reducing column ordering and elimination structure) depends only on the
//! sparsity pattern, which never changes during a run, so it is done once; each change of the matrix values
//! costs one numeric factorisation, and each right-hand side one pair of triangular solves. The counters in
//! [`WorkCounters`] record each of these so tests can check that no work is repeated.

mod ldlt;
pub mod slabs;

pub use ldlt::{saddle_point_order, SparseLdlt};
pub use slabs::{ColumnDofs, SlabChain, Window, WindowOrder};

use crate::fem::SparsityPattern;
use crate::plan::WorkCounters;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, LuSymbolicParams, NumericLu, SymbolicLu};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par};

/// Errors of the linear solver.
#[derive(Debug, thiserror::Error)]
pub enum LinalgError {
    /// The symbolic analysis failed (out of memory or an index overflow).
    #[error("symbolic LU analysis failed: {0}")]
    Symbolic(String),
    /// The numeric factorisation failed: the matrix is singular to working precision.
    #[error("numeric LU factorisation failed (singular matrix?): {0}")]
    Numeric(String),
    /// A solve was asked for before any factorisation.
    #[error("no factorisation to solve with")]
    NotFactorised,
}

/// Which variant of faer's LU to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LuKind {
    /// Let faer decide from the estimated flop count.
    #[default]
    Auto,
    /// Left-looking column-by-column LU (Gilbert-Peierls): stores only the true fill.
    Simplicial,
    /// Supernodal LU: dense kernels on column blocks, sized by the structural bound.
    Supernodal,
}

/// A sparse LU factorisation that reuses its symbolic analysis.
pub struct SparseLu {
    kind: LuKind,
    symbolic: Option<SymbolicLu<usize>>,
    numeric: NumericLu<usize, f64>,
    factorised: bool,
    scratch: Option<MemBuffer>,
}

impl Default for SparseLu {
    fn default() -> Self {
        Self::new()
    }
}

impl SparseLu {
    /// An empty solver; the first [`SparseLu::factorize`] runs the symbolic analysis.
    pub fn new() -> Self {
        Self::with_kind(LuKind::default())
    }

    /// An empty solver of the given variant.
    pub fn with_kind(kind: LuKind) -> Self {
        SparseLu { kind, symbolic: None, numeric: NumericLu::new(), factorised: false, scratch: None }
    }

    /// Runs the symbolic analysis of `pattern` (fill-reducing ordering, elimination structure) unless done.
    ///
    /// # Errors
    /// [`LinalgError::Symbolic`] when the analysis fails.
    pub fn analyze(&mut self, pattern: &SparsityPattern, counters: &mut WorkCounters) -> Result<(), LinalgError> {
        if self.symbolic.is_none() {
            let threshold = match self.kind {
                LuKind::Auto => SupernodalThreshold::AUTO,
                LuKind::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
                LuKind::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
            };
            let params = LuSymbolicParams { supernodal_flop_ratio_threshold: threshold, ..Default::default() };
            let s = factorize_symbolic_lu(symbolic_view(pattern), params)
                .map_err(|e| LinalgError::Symbolic(format!("{e:?}")))?;
            counters.symbolic_factorisations += 1;
            self.symbolic = Some(s);
        }
        Ok(())
    }

    /// Factorises the matrix with `values` over `pattern`, running the symbolic analysis on the first call.
    ///
    /// # Errors
    /// [`LinalgError`] when the analysis or the factorisation fails.
    pub fn factorize(
        &mut self,
        pattern: &SparsityPattern,
        values: &[f64],
        counters: &mut WorkCounters,
    ) -> Result<(), LinalgError> {
        self.analyze(pattern, counters)?;
        let symbolic = self.symbolic.as_ref().ok_or(LinalgError::NotFactorised)?;
        let a = SparseColMatRef::new(symbolic_view(pattern), values);
        let req = symbolic
            .factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let scratch = self.scratch.get_or_insert_with(|| MemBuffer::new(req));
        self.factorised = false;
        symbolic
            .factorize_numeric_lu(&mut self.numeric, a, Par::Seq, MemStack::new(scratch), Default::default())
            .map_err(|e| LinalgError::Numeric(format!("{e:?}")))?;
        self.factorised = true;
        counters.numeric_factorisations += 1;
        Ok(())
    }

    /// Forgets the symbolic analysis, for a matrix whose pattern has changed; the next
    /// [`SparseLu::factorize`] analyses the new pattern.
    pub fn forget_analysis(&mut self) {
        self.symbolic = None;
        self.factorised = false;
        self.scratch = None;
    }

    /// Overwrites `x` (the right-hand side) with the solution of `A x = b`.
    ///
    /// # Errors
    /// [`LinalgError::NotFactorised`] before the first factorisation.
    pub fn solve_in_place(&mut self, x: &mut [f64], counters: &mut WorkCounters) -> Result<(), LinalgError> {
        let symbolic = self.symbolic.as_ref().filter(|_| self.factorised).ok_or(LinalgError::NotFactorised)?;
        let scratch = self.scratch.as_mut().ok_or(LinalgError::NotFactorised)?;
        let n = x.len();
        let rhs = faer::MatMut::from_column_major_slice_mut(x, n, 1);
        let lu = LuRef::new_unchecked(symbolic, &self.numeric);
        lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(scratch));
        counters.solves += 1;
        Ok(())
    }
}

fn symbolic_view(pattern: &SparsityPattern) -> SymbolicSparseColMatRef<'_, usize> {
    let n = pattern.dim();
    SymbolicSparseColMatRef::new_checked(n, n, pattern.col_ptr(), None, pattern.row_idx())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_saddle_point_system_with_zero_diagonal_block() {
        // [[2, 1], [1, 0]] x = [3, 1] has x = [1, 1]: the zero pivot needs pivoting.
        for kind in [LuKind::Simplicial, LuKind::Supernodal] {
            let p = SparsityPattern::from_elements(2, [vec![0usize, 1]].iter().map(|e| e.as_slice()), |r, c| {
                !(r == 1 && c == 1)
            });
            let mut a = p.zeros();
            p.add_local(&mut a, &[0, 1], &[2.0, 1.0, 1.0, 0.0], |_| false);
            let mut lu = SparseLu::with_kind(kind);
            let mut counters = WorkCounters::default();
            lu.factorize(&p, &a, &mut counters).unwrap();
            let mut x = vec![3.0, 1.0];
            lu.solve_in_place(&mut x, &mut counters).unwrap();
            assert!((x[0] - 1.0).abs() < 1e-14 && (x[1] - 1.0).abs() < 1e-14, "{kind:?}: {x:?}");
            assert_eq!((counters.symbolic_factorisations, counters.numeric_factorisations, counters.solves), (1, 1, 1));
        }
    }
}
