//! Gauss-Legendre quadrature on the reference interval `[-1, 1]` and the reference square `[-1, 1]^2`.
//!
//! An `n`-point Gauss rule integrates polynomials of degree `2n - 1` exactly. Three points per direction
//! integrate the Q2 mass matrix and the convective term exactly on affine elements; the error norms use more.

/// Points and weights of the `n`-point Gauss-Legendre rule on `[-1, 1]`, for `n` in `1..=5`.
///
/// # Panics
/// For `n` outside `1..=5`: the method never needs more.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let (p, w): (&[f64], &[f64]) = match n {
        1 => (&[0.0], &[2.0]),
        2 => {
            let a = 1.0 / 3f64.sqrt();
            return (vec![-a, a], vec![1.0, 1.0]);
        }
        3 => {
            let a = (3.0f64 / 5.0).sqrt();
            return (vec![-a, 0.0, a], vec![5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0]);
        }
        4 => {
            let s = (6.0f64 / 5.0).sqrt();
            let a = ((3.0 - 2.0 * s) / 7.0).sqrt();
            let b = ((3.0 + 2.0 * s) / 7.0).sqrt();
            let wa = (18.0 + 30f64.sqrt()) / 36.0;
            let wb = (18.0 - 30f64.sqrt()) / 36.0;
            return (vec![-b, -a, a, b], vec![wb, wa, wa, wb]);
        }
        5 => {
            let s = 2.0 * (10.0f64 / 7.0).sqrt();
            let a = (5.0 - s).sqrt() / 3.0;
            let b = (5.0 + s).sqrt() / 3.0;
            let w0 = 128.0 / 225.0;
            let wa = (322.0 + 13.0 * 70f64.sqrt()) / 900.0;
            let wb = (322.0 - 13.0 * 70f64.sqrt()) / 900.0;
            return (vec![-b, -a, 0.0, a, b], vec![wb, wa, w0, wa, wb]);
        }
        _ => panic!("Gauss-Legendre rule with {n} points is not tabulated (1..=5)"),
    };
    (p.to_vec(), w.to_vec())
}

/// A tensor-product rule on the reference square: points `(xi, eta)` and weights.
#[derive(Clone, Debug)]
pub struct SquareRule {
    /// Reference points `(xi, eta)` in `[-1, 1]^2`.
    pub points: Vec<[f64; 2]>,
    /// Weights; they sum to 4, the area of the reference square.
    pub weights: Vec<f64>,
}

impl SquareRule {
    /// The `n x n` Gauss rule, exact for polynomials of degree `2n - 1` in each variable.
    pub fn gauss(n: usize) -> Self {
        let (p, w) = gauss_legendre(n);
        let mut points = Vec::with_capacity(n * n);
        let mut weights = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                points.push([p[i], p[j]]);
                weights.push(w[i] * w[j]);
            }
        }
        SquareRule { points, weights }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_integrate_their_degree_exactly() {
        for n in 1..=5 {
            let (p, w) = gauss_legendre(n);
            for deg in 0..2 * n {
                let exact = if deg % 2 == 1 { 0.0 } else { 2.0 / (deg as f64 + 1.0) };
                let q: f64 = p.iter().zip(&w).map(|(x, w)| w * x.powi(deg as i32)).sum();
                assert!((q - exact).abs() < 1e-14, "n = {n}, degree {deg}: {q} vs {exact}");
            }
        }
    }
}
