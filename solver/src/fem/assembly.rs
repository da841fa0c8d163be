//! Assembly into a fixed sparsity pattern.
//!
//! The pattern (compressed sparse columns, row indices sorted in each column) is built once from the degrees of
//! freedom of each element; every operator of the problem then lives as a value array over that one pattern, so
//! combining operators (`a0/dt M + S`) is a loop over values and the LU's symbolic analysis is done once.

/// A square sparsity pattern in compressed-column form.
#[derive(Clone, Debug)]
pub struct SparsityPattern {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
}

impl SparsityPattern {
    /// The pattern of an `n x n` matrix where the dofs of each element couple to each other, except pairs that
    /// `couples(row, col)` rejects (the zero pressure-pressure block). The diagonal is always kept.
    pub fn from_elements<'a>(
        n: usize,
        element_dofs: impl Iterator<Item = &'a [usize]>,
        couples: impl Fn(usize, usize) -> bool,
    ) -> Self {
        let mut columns: Vec<Vec<usize>> = (0..n).map(|c| vec![c]).collect();
        for dofs in element_dofs {
            for &c in dofs {
                columns[c].extend(dofs.iter().copied().filter(|&r| couples(r, c)));
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for mut rows in columns {
            rows.sort_unstable();
            rows.dedup();
            row_idx.extend_from_slice(&rows);
            col_ptr.push(row_idx.len());
        }
        SparsityPattern { n, col_ptr, row_idx }
    }

    /// The pattern of the entries `(row, col, _)` and a function that orders values given in the same order
    /// as `entries` into this pattern's value array (entries must be unique).
    pub fn from_triplets(n: usize, entries: &[(usize, usize, f64)]) -> (Self, impl Fn(&[f64]) -> Vec<f64>) {
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_unstable_by_key(|&k| (entries[k].1, entries[k].0));
        let mut col_ptr = vec![0; n + 1];
        let mut row_idx = Vec::with_capacity(entries.len());
        for &k in &order {
            col_ptr[entries[k].1 + 1] += 1;
            row_idx.push(entries[k].0);
        }
        for c in 0..n {
            col_ptr[c + 1] += col_ptr[c];
        }
        (SparsityPattern { n, col_ptr, row_idx }, move |v: &[f64]| order.iter().map(|&k| v[k]).collect())
    }

    /// The pattern with these compressed columns.
    ///
    /// # Panics
    /// If the arrays are inconsistent or the rows of a column are not strictly increasing.
    pub fn from_sorted_columns(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Self {
        assert!(col_ptr.len() == n + 1 && col_ptr[n] == row_idx.len(), "column pointers of an {n} x {n} pattern");
        for c in 0..n {
            let rows = &row_idx[col_ptr[c]..col_ptr[c + 1]];
            assert!(rows.windows(2).all(|w| w[0] < w[1]) && rows.iter().all(|&r| r < n), "rows of column {c}");
        }
        SparsityPattern { n, col_ptr, row_idx }
    }

    /// This `n x n` pattern bordered to `(n + m) x (n + m)`: column `c` of the result holds this pattern's rows
    /// of column `c` (none for `c >= n`) and the rows `extra[c]` (any order, duplicates allowed), which must be
    /// `>= n` for `c < n`. So the entries of an original column stay a prefix of the new column, and a value
    /// array over this pattern copies into the bordered one column by column (see [`Self::copy_into_bordered`]).
    ///
    /// # Panics
    /// If `extra.len() != n + m` or an extra row of an original column is below `n`.
    pub fn bordered(&self, m: usize, mut extra: Vec<Vec<usize>>) -> SparsityPattern {
        let n = self.n;
        assert_eq!(extra.len(), n + m, "one list of extra rows per column");
        let mut col_ptr = Vec::with_capacity(n + m + 1);
        let mut row_idx = Vec::with_capacity(self.row_idx.len() + extra.iter().map(Vec::len).sum::<usize>());
        col_ptr.push(0);
        for (c, rows) in extra.iter_mut().enumerate() {
            rows.sort_unstable();
            rows.dedup();
            if c < n {
                assert!(rows.first().is_none_or(|&r| r >= n), "extra rows of an original column must be >= n");
                row_idx.extend_from_slice(&self.row_idx[self.col_ptr[c]..self.col_ptr[c + 1]]);
            }
            row_idx.extend_from_slice(rows);
            col_ptr.push(row_idx.len());
        }
        SparsityPattern { n: n + m, col_ptr, row_idx }
    }

    /// Copies `values` (over this pattern) into `bordered_values` (over `bordered`, made by [`Self::bordered`]
    /// from this pattern), leaving the border's entries alone.
    pub fn copy_into_bordered(&self, values: &[f64], bordered: &SparsityPattern, bordered_values: &mut [f64]) {
        for c in 0..self.n {
            let (s, e) = (self.col_ptr[c], self.col_ptr[c + 1]);
            let t = bordered.col_ptr[c];
            bordered_values[t..t + (e - s)].copy_from_slice(&values[s..e]);
        }
    }

    /// True when both patterns have the same entries.
    pub fn same_as(&self, other: &SparsityPattern) -> bool {
        self.n == other.n && self.col_ptr == other.col_ptr && self.row_idx == other.row_idx
    }

    /// Matrix dimension.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Column pointers (length `n + 1`).
    pub fn col_ptr(&self) -> &[usize] {
        &self.col_ptr
    }

    /// Row indices, sorted within each column.
    pub fn row_idx(&self) -> &[usize] {
        &self.row_idx
    }

    /// A zero value array over this pattern.
    pub fn zeros(&self) -> Vec<f64> {
        vec![0.0; self.nnz()]
    }

    /// The position of entry `(row, col)` in the value array.
    ///
    /// # Panics
    /// If the entry is not in the pattern: assembling outside the pattern is a logic error.
    #[inline]
    pub fn position(&self, row: usize, col: usize) -> usize {
        let (start, end) = (self.col_ptr[col], self.col_ptr[col + 1]);
        match self.row_idx[start..end].binary_search(&row) {
            Ok(k) => start + k,
            Err(_) => panic!("entry ({row}, {col}) is not in the sparsity pattern"),
        }
    }

    /// Adds the dense element matrix `local` (row-major, `dofs.len()` square) into `values`, skipping the rows
    /// for which `skip_row` is true (Dirichlet rows, which hold the identity) and zero entries.
    pub fn add_local(&self, values: &mut [f64], dofs: &[usize], local: &[f64], skip_row: impl Fn(usize) -> bool) {
        let m = dofs.len();
        for (j, &c) in dofs.iter().enumerate() {
            for (i, &r) in dofs.iter().enumerate() {
                let v = local[i * m + j];
                if v != 0.0 && !skip_row(r) {
                    values[self.position(r, c)] += v;
                }
            }
        }
    }

    /// `y = A x` for the matrix with these values.
    pub fn mul_vec(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..self.n {
            let xc = x[c];
            if xc == 0.0 {
                continue;
            }
            for k in self.col_ptr[c]..self.col_ptr[c + 1] {
                y[self.row_idx[k]] += values[k] * xc;
            }
        }
    }

    /// Sets every row for which `is_identity_row` holds to the corresponding identity row.
    pub fn impose_identity_rows(&self, values: &mut [f64], is_identity_row: impl Fn(usize) -> bool) {
        for c in 0..self.n {
            for k in self.col_ptr[c]..self.col_ptr[c + 1] {
                let r = self.row_idx[k];
                if is_identity_row(r) {
                    values[k] = if r == c { 1.0 } else { 0.0 };
                }
            }
        }
    }
}

/// A matrix over a [`SparsityPattern`] stored again by rows with its zero entries dropped, for the products a
/// time step repeats with one matrix (the BDF right-hand side's mass, a step's `c M + S`): each row is one dot
/// product in column order, with no scatter, and the same sums to the bit as [`SparsityPattern::mul_vec`],
/// which adds the same products in the same order and only skips exact zeros.
#[derive(Clone, Debug, Default)]
pub struct RowMatrix {
    row_ptr: Vec<usize>,
    cols: Vec<u32>,
    values: Vec<f64>,
}

impl RowMatrix {
    /// The matrix with `values` over `pattern`.
    pub fn new(pattern: &SparsityPattern, values: &[f64]) -> Self {
        let n = pattern.n;
        let mut row_ptr = vec![0usize; n + 1];
        for (k, &r) in pattern.row_idx.iter().enumerate() {
            if values[k] != 0.0 {
                row_ptr[r + 1] += 1;
            }
        }
        for r in 0..n {
            row_ptr[r + 1] += row_ptr[r];
        }
        let mut next = row_ptr.clone();
        let (mut cols, mut kept) = (vec![0u32; row_ptr[n]], vec![0.0; row_ptr[n]]);
        for c in 0..n {
            for k in pattern.col_ptr[c]..pattern.col_ptr[c + 1] {
                if values[k] != 0.0 {
                    let r = pattern.row_idx[k];
                    cols[next[r]] = c as u32;
                    kept[next[r]] = values[k];
                    next[r] += 1;
                }
            }
        }
        RowMatrix { row_ptr, cols, values: kept }
    }

    /// `y = A x`.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        for (r, y) in y.iter_mut().enumerate().take(self.row_ptr.len() - 1) {
            let range = self.row_ptr[r]..self.row_ptr[r + 1];
            *y = self.cols[range.clone()]
                .iter()
                .zip(&self.values[range])
                .fold(0.0, |acc, (&c, v)| acc + v * x[c as usize]);
        }
    }
}

/// A matrix whose prescribed (Dirichlet) rows hold the identity, made symmetric by also eliminating those
/// dofs' columns: their entries in the free rows move to the right-hand side. What is left is the free-free
/// block, stored as its upper triangle beside a unit diagonal for the prescribed dofs, so the dof numbering is
/// unchanged and a symmetric factorisation sees no coupling to the prescribed dofs (no fill through them).
#[derive(Clone, Debug)]
pub struct SymmetricElimination {
    /// The upper triangle (diagonal included) of the eliminated matrix.
    pub upper: SparsityPattern,
    /// For each entry of `upper`, its position in the full pattern's value array.
    from: Vec<usize>,
    /// `(position in the full values, free row, prescribed column)` of each entry moved to the right-hand side.
    lifted: Vec<(usize, usize, usize)>,
}

impl SymmetricElimination {
    /// The elimination of the dofs for which `fixed` holds from a matrix over `full`, whose values must be
    /// symmetric on the free dofs (checked by [`Self::asymmetry`] in tests, not here).
    pub fn new(full: &SparsityPattern, fixed: impl Fn(usize) -> bool) -> Self {
        let n = full.dim();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let (mut row_idx, mut from, mut lifted) = (Vec::new(), Vec::new(), Vec::new());
        col_ptr.push(0);
        for c in 0..n {
            for k in full.col_ptr[c]..full.col_ptr[c + 1] {
                let r = full.row_idx[k];
                match (fixed(r), fixed(c)) {
                    (false, false) if r <= c => {
                        row_idx.push(r);
                        from.push(k);
                    }
                    (true, true) if r == c => {
                        row_idx.push(r);
                        from.push(k);
                    }
                    (false, true) => lifted.push((k, r, c)),
                    _ => {}
                }
            }
            col_ptr.push(row_idx.len());
        }
        SymmetricElimination { upper: SparsityPattern { n, col_ptr, row_idx }, from, lifted }
    }

    /// The values of the eliminated upper triangle, from `values` over the full pattern.
    pub fn values(&self, values: &[f64]) -> Vec<f64> {
        self.from.iter().map(|&k| values[k]).collect()
    }

    /// Moves the prescribed columns to the right-hand side: `b_free -= A_(free, fixed) b_fixed`, where `b`
    /// already holds the prescribed values on the fixed rows (as the identity rows imply).
    pub fn lift(&self, values: &[f64], b: &mut [f64]) {
        for &(k, r, c) in &self.lifted {
            b[r] -= values[k] * b[c];
        }
    }

    /// The largest `|a_rc - a_cr|` over the free-free entries of `values` (zero for a symmetric matrix).
    pub fn asymmetry(&self, full: &SparsityPattern, values: &[f64]) -> f64 {
        let mut worst = 0.0f64;
        for c in 0..self.upper.n {
            for k in self.upper.col_ptr[c]..self.upper.col_ptr[c + 1] {
                let r = self.upper.row_idx[k];
                if r != c {
                    worst = worst.max((values[self.from[k]] - values[full.position(c, r)]).abs());
                }
            }
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_elimination_moves_the_prescribed_columns_to_the_right_hand_side() {
        // [[1, 0, 0], [2, 4, 1], [3, 1, 5]] with dof 0 prescribed (identity row) to 2: the free block is
        // [[4, 1], [1, 5]] and the right-hand side loses 2 * column 0.
        let entries = [(0, 0, 1.0), (1, 0, 2.0), (2, 0, 3.0), (1, 1, 4.0), (2, 1, 1.0), (1, 2, 1.0), (2, 2, 5.0)];
        let (p, order) = SparsityPattern::from_triplets(3, &entries);
        let values = order(&entries.iter().map(|e| e.2).collect::<Vec<_>>());
        let elim = SymmetricElimination::new(&p, |i| i == 0);
        let upper: Vec<(usize, usize, f64)> = (0..3)
            .flat_map(|c| (elim.upper.col_ptr()[c]..elim.upper.col_ptr()[c + 1]).map(move |k| (k, c)))
            .map(|(k, c)| (elim.upper.row_idx()[k], c, elim.values(&values)[k]))
            .collect();
        assert_eq!(upper, vec![(0, 0, 1.0), (1, 1, 4.0), (1, 2, 1.0), (2, 2, 5.0)]);
        let mut b = vec![2.0, 10.0, 20.0];
        elim.lift(&values, &mut b);
        assert_eq!(b, vec![2.0, 6.0, 14.0]);
        assert_eq!(elim.asymmetry(&p, &values), 0.0);
    }

    #[test]
    fn triplets_build_the_same_matrix() {
        let entries = [(2, 0, 3.0), (0, 0, 1.0), (1, 2, -2.0), (2, 2, 5.0)];
        let (p, order) = SparsityPattern::from_triplets(3, &entries);
        let v = order(&entries.map(|e| e.2));
        let mut y = vec![0.0; 3];
        p.mul_vec(&v, &[1.0, 10.0, 100.0], &mut y);
        assert_eq!(y, vec![1.0, -200.0, 503.0]);
        assert_eq!(p.position(2, 0), 1);
    }

    /// The row-wise copy gives the column-wise product to the bit: on a 40 x 40 matrix of mixed signs and
    /// magnitudes with exact zeros in its pattern, against a vector with zeros and both signs.
    #[test]
    fn the_row_matrix_multiplies_to_the_same_bits() {
        let n = 40;
        let mut entries = Vec::new();
        for r in 0..n {
            for c in 0..n {
                if (r * 7 + c * 3) % 5 < 2 || r == c {
                    let v = if (r + c) % 6 == 0 {
                        0.0
                    } else {
                        ((r * 31 + c * 17) as f64).sin() * 10f64.powi((r % 5) as i32 - 2)
                    };
                    entries.push((r, c, v));
                }
            }
        }
        let (p, order) = SparsityPattern::from_triplets(n, &entries);
        let v = order(&entries.iter().map(|e| e.2).collect::<Vec<_>>());
        let x: Vec<f64> = (0..n).map(|i| if i % 4 == 0 { 0.0 } else { (i as f64 * 1.3).cos() * 1e3 }).collect();
        let (mut by_columns, mut by_rows) = (vec![0.0; n], vec![1.0; n]);
        p.mul_vec(&v, &x, &mut by_columns);
        RowMatrix::new(&p, &v).mul_vec(&x, &mut by_rows);
        assert!(by_columns.iter().any(|&y| y != 0.0));
        for (a, b) in by_columns.iter().zip(&by_rows) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn bordered_pattern_keeps_the_original_entries_first() {
        let entries = [(0, 0, 1.0), (1, 0, 2.0), (1, 1, 3.0)];
        let (p, order) = SparsityPattern::from_triplets(2, &entries);
        let v = order(&entries.map(|e| e.2));
        let b = p.bordered(1, vec![vec![2], vec![], vec![2, 0, 0]]);
        assert_eq!(b.dim(), 3);
        assert_eq!(b.nnz(), 6);
        let mut bv = b.zeros();
        p.copy_into_bordered(&v, &b, &mut bv);
        bv[b.position(2, 0)] = 4.0;
        bv[b.position(0, 2)] = 5.0;
        bv[b.position(2, 2)] = 6.0;
        let mut y = vec![0.0; 3];
        b.mul_vec(&bv, &[1.0, 10.0, 100.0], &mut y);
        assert_eq!(y, vec![501.0, 32.0, 604.0]);
    }

    #[test]
    fn pattern_assembly_and_product() {
        // Two 1D linear elements on three nodes: the stiffness matrix of -u'' with h = 1.
        let elements = [vec![0usize, 1], vec![1, 2]];
        let p = SparsityPattern::from_elements(3, elements.iter().map(|e| e.as_slice()), |_, _| true);
        assert_eq!(p.nnz(), 7);
        let mut a = p.zeros();
        for e in &elements {
            p.add_local(&mut a, e, &[1.0, -1.0, -1.0, 1.0], |_| false);
        }
        let mut y = vec![0.0; 3];
        p.mul_vec(&a, &[1.0, 2.0, 4.0], &mut y);
        assert_eq!(y, vec![-1.0, -1.0, 2.0]);
        p.impose_identity_rows(&mut a, |r| r == 0);
        p.mul_vec(&a, &[1.0, 2.0, 4.0], &mut y);
        assert_eq!(y, vec![1.0, -1.0, 2.0]);
    }
}
