//! A sparse symmetric indefinite solver for saddle-point matrices: faer's supernodal `L D L^T`.
//!
//! The steady Stokes matrix, once its Dirichlet rows *and columns* are eliminated, is symmetric:
//!
//! ```text
//! [ A   B^T ]      A = c M + mu K   symmetric positive definite on the free velocities
//! [ B   0   ]      B = -(psi, div)  the discontinuous pressure against the velocity
//! ```
//!
//! An `L D L^T` factorisation costs half the flops and half the storage of an LU, but it does not pivot, so
//! the elimination order must make every pivot non-zero. The pressure-pressure block is zero: a pressure
//! eliminated before the velocities it couples to would meet a zero pivot. So the order here is the approximate
//! minimum degree order of the whole matrix with each pressure moved to just after the last of its velocity
//! neighbours. Then, by Sylvester's law of inertia on the leading blocks, the velocity pivots are positive and
//! the pressure pivots negative (`-B A^-1 B^T` restricted to what has been eliminated is negative definite
//! when `B` has full row rank, which the inf-sup stable Q2/P1disc pair and the open outlet give). No pivot is
//! regularised: a zero pivot would make the solution infinite, which the callers check.

use crate::fem::SparsityPattern;
use crate::linalg::LinalgError;
use crate::plan::WorkCounters;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::{LdltParams, LdltRegularization};
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par, Side};

/// A sparse `L D L^T` factorisation of a symmetric saddle-point matrix, given by its upper triangle.
#[derive(Default)]
pub struct SparseLdlt {
    symbolic: Option<SymbolicCholesky<usize>>,
    factor: Vec<f64>,
    factorised: bool,
    /// Work space of the factorisations and solves, and its size (bytes): kept across analyses, as the coupled
    /// step analyses a new pattern at most steps and a fresh buffer costs its pages again.
    scratch: Option<(MemBuffer, usize)>,
}

impl SparseLdlt {
    /// An empty solver; [`SparseLdlt::analyze`] comes first.
    pub fn new() -> Self {
        Self::default()
    }

    /// True until [`SparseLdlt::analyze`] has run (or after [`SparseLdlt::forget_analysis`]).
    pub fn needs_analysis(&self) -> bool {
        self.symbolic.is_none()
    }

    /// Analyses the pattern `upper` (the upper triangle, diagonal included) for elimination in `order`
    /// (`order[k]` is the dof eliminated `k`-th, see [`saddle_point_order`]), unless done.
    ///
    /// # Errors
    /// [`LinalgError::Symbolic`] when the analysis fails.
    pub fn analyze(
        &mut self,
        upper: &SparsityPattern,
        order: &[usize],
        counters: &mut WorkCounters,
    ) -> Result<(), LinalgError> {
        if self.symbolic.is_some() {
            return Ok(());
        }
        let mut inv = vec![0usize; order.len()];
        order.iter().enumerate().for_each(|(k, &i)| inv[i] = k);
        let perm = PermRef::new_checked(order, &inv, upper.dim());
        let s = factorize_symbolic_cholesky(
            view(upper),
            Side::Upper,
            SymmetricOrdering::Custom(perm),
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| LinalgError::Symbolic(format!("{e:?}")))?;
        counters.symbolic_factorisations += 1;
        // The numeric factorisation zeroes the values itself; a buffer of the right length is all it needs, and
        // the last analysis's (about the same length for the coupled step) saves a fresh 8 MB each step.
        self.factor.resize(s.len_val(), 0.0);
        self.symbolic = Some(s);
        Ok(())
    }

    /// Forgets the analysis, for a matrix whose pattern has changed.
    pub fn forget_analysis(&mut self) {
        self.symbolic = None;
        self.factorised = false;
    }

    /// Factorises the matrix whose upper triangle has `values` over `upper`, the pattern last analysed.
    ///
    /// # Errors
    /// [`LinalgError::NotFactorised`] before [`SparseLdlt::analyze`]; [`LinalgError::Numeric`] on failure.
    pub fn factorize(
        &mut self,
        upper: &SparsityPattern,
        values: &[f64],
        counters: &mut WorkCounters,
    ) -> Result<(), LinalgError> {
        let symbolic = self.symbolic.as_ref().ok_or(LinalgError::NotFactorised)?;
        let req = symbolic
            .factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let bytes = req.unaligned_bytes_required();
        if self.scratch.as_ref().is_none_or(|s| s.1 < bytes) {
            self.scratch = Some((MemBuffer::new(req), bytes));
        }
        let scratch = &mut self.scratch.as_mut().expect("just made").0;
        self.factorised = false;
        symbolic
            .factorize_numeric_ldlt(
                &mut self.factor,
                SparseColMatRef::new(view(upper), values),
                Side::Upper,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(scratch),
                <faer::Spec<LdltParams, f64>>::default(),
            )
            .map_err(|e| LinalgError::Numeric(format!("{e:?}")))?;
        self.factorised = true;
        counters.numeric_factorisations += 1;
        Ok(())
    }

    /// Number of stored entries of the factor `L` (diagonal included).
    pub fn factor_len(&self) -> usize {
        self.factor.len()
    }

    /// Overwrites `x` (the right-hand side) with the solution.
    ///
    /// # Errors
    /// [`LinalgError::NotFactorised`] before the first factorisation.
    pub fn solve_in_place(&mut self, x: &mut [f64], counters: &mut WorkCounters) -> Result<(), LinalgError> {
        let n = x.len();
        self.solve_columns(faer::MatMut::from_column_major_slice_mut(x, n, 1), counters)
    }

    /// Overwrites each column of `x` (right-hand sides) with its solution: the factor is read once for all of
    /// them, which is most of a solve's time.
    ///
    /// # Errors
    /// [`LinalgError::NotFactorised`] before the first factorisation.
    pub fn solve_columns(&mut self, x: faer::MatMut<'_, f64>, counters: &mut WorkCounters) -> Result<(), LinalgError> {
        let symbolic = self.symbolic.as_ref().filter(|_| self.factorised).ok_or(LinalgError::NotFactorised)?;
        let scratch = self.scratch.as_mut().ok_or(LinalgError::NotFactorised)?;
        let req = symbolic.solve_in_place_scratch::<f64>(x.ncols(), Par::Seq);
        if scratch.1 < req.unaligned_bytes_required() {
            *scratch = (MemBuffer::new(req), req.unaligned_bytes_required());
        }
        let columns = x.ncols();
        LdltRef::new(symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            x,
            Par::Seq,
            MemStack::new(&mut scratch.0),
        );
        counters.solves += columns as u64;
        Ok(())
    }
}

/// The elimination order of a saddle-point matrix given by its upper pattern: minimum degree, with each dof of
/// negative sign (`signs[i] < 0`, the pressures) moved behind its last neighbour of positive sign (the
/// velocities), so that it is never eliminated while its pivot is still the zero of the diagonal block.
/// `order[k]` is the dof eliminated `k`-th.
///
/// # Errors
/// [`LinalgError::Symbolic`] when the minimum-degree ordering fails.
pub fn saddle_point_order(upper: &SparsityPattern, signs: &[i8]) -> Result<Vec<usize>, LinalgError> {
    let n = upper.dim();
    let (mut fwd, mut inv) = (vec![0usize; n], vec![0usize; n]);
    let nnz = upper.nnz();
    let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, nnz));
    amd::order(&mut fwd, &mut inv, view(upper), amd::Control::default(), MemStack::new(&mut mem))
        .map_err(|e| LinalgError::Symbolic(format!("{e:?}")))?;
    // key = 2 * position for the positive dofs, 2 * (last positive neighbour) + 1 for the negative ones.
    let mut key: Vec<usize> = (0..n).map(|i| 2 * inv[i]).collect();
    let mut last = vec![None::<usize>; n];
    for c in 0..n {
        for &r in &upper.row_idx()[upper.col_ptr()[c]..upper.col_ptr()[c + 1]] {
            for (a, b) in [(r, c), (c, r)] {
                if signs[a] < 0 && signs[b] > 0 {
                    last[a] = Some(last[a].map_or(inv[b], |l: usize| l.max(inv[b])));
                }
            }
        }
    }
    for i in 0..n {
        if let (true, Some(l)) = (signs[i] < 0, last[i]) {
            key[i] = 2 * l + 1;
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| (key[i], i));
    Ok(order)
}

fn view(pattern: &SparsityPattern) -> SymbolicSparseColMatRef<'_, usize> {
    let n = pattern.dim();
    SymbolicSparseColMatRef::new_checked(n, n, pattern.col_ptr(), None, pattern.row_idx())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A saddle-point matrix whose pressures have the smallest degree, so a plain minimum-degree order would
    /// eliminate them first and meet their zero pivots: dense SPD velocity block `7 I + 1 1^T` on dofs 2..8,
    /// pressures 0 and 1 coupled to two velocities each.
    fn saddle() -> (usize, Vec<(usize, usize, f64)>) {
        let mut e = Vec::new();
        for c in 2..8 {
            for r in 2..=c {
                e.push((r, c, if r == c { 8.0 } else { 1.0 }));
            }
        }
        e.extend([(0, 2, 1.0), (0, 3, -1.0), (1, 5, 1.0), (1, 6, -2.0), (0, 0, 0.0), (1, 1, 0.0)]);
        (8, e)
    }

    #[test]
    fn solves_a_saddle_point_system_whose_pressures_would_be_eliminated_first() {
        let (n, entries) = saddle();
        let (upper, order) = SparsityPattern::from_triplets(n, &entries);
        let values = order(&entries.iter().map(|e| e.2).collect::<Vec<_>>());
        let signs = vec![-1, -1, 1, 1, 1, 1, 1, 1];
        // A minimum-degree order alone puts a pressure first; the saddle-point order puts each after its
        // velocities.
        let order = saddle_point_order(&upper, &signs).unwrap();
        let mut inv = vec![0; n];
        order.iter().enumerate().for_each(|(k, &i)| inv[i] = k);
        assert!(inv[0] > inv[2].max(inv[3]) && inv[1] > inv[5].max(inv[6]), "{inv:?}");
        let x: Vec<f64> = (0..n).map(|i| 1.0 + i as f64 * 0.5).collect();
        let mut b = vec![0.0; n];
        for (r, c, v) in &entries {
            b[*r] += v * x[*c];
            if r != c {
                b[*c] += v * x[*r];
            }
        }
        let mut ldlt = SparseLdlt::new();
        let mut counters = WorkCounters::default();
        ldlt.analyze(&upper, &order, &mut counters).unwrap();
        ldlt.factorize(&upper, &values, &mut counters).unwrap();
        ldlt.solve_in_place(&mut b, &mut counters).unwrap();
        for (got, want) in b.iter().zip(&x) {
            assert!((got - want).abs() < 1e-13, "{b:?} vs {x:?}");
        }
        assert_eq!((counters.symbolic_factorisations, counters.numeric_factorisations, counters.solves), (1, 1, 1));
    }
}
