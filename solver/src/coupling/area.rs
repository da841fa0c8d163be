//! The capsule's area at the end of a step: the plain constraint and the exact one.
//!
//! The capsule's pressure `p_c` imposes `G . u = 0`: the membrane points, moving with the interpolated velocity,
//! do not change the polygon's area *at the rate of the step's start*. The area is quadratic in the points, so
//! over a step of displacement `D` it still changes, by `grad A(X_n) . D_history + A(D)` (`A(D)` the area of the
//! displacement polygon, zero for a translation, not small for a capsule squeezed through a throat), and these
//! changes pile up: 1.6-2.2% of C4's area in one second at 5 ms steps, almost all of it while the capsule is
//! in the throat.
//!
//! Instead each capsule can be given the area it must have at the end of the step, its initial one. The step's
//! linear system is factorised anyway; solving it once more per capsule, with a unit right-hand side in that
//! capsule's constraint row, gives the direction `z_j` in which the capsule pressure `p_c,j` moves the whole
//! solution, and the end-of-step points `X(s) = X_base + sum_j s_j dX(z_j)` are affine in the multipliers
//! `s`. The areas are then quadratic in `s`, and a few Newton steps on the `n_c x n_c` system
//! `A_i(X_i(s)) = A_i,0` make them exact to round-off. The fluid stays discretely divergence-free; what
//! changes is how much fluid the capsule pressure lets through the membrane in that step (exactly what the
//! time-stepping error would otherwise have lost), and that amount is reported.

use nalgebra::{DMatrix, DVector};

/// `grad A(X) . D`: the first-order change of the polygon's area when its points `x` move by `d` (m^2).
fn area_derivative(x: &[[f64; 2]], d: &[[f64; 2]]) -> f64 {
    let n = x.len();
    (0..n)
        .map(|k| {
            let (p, q) = (x[(k + n - 1) % n], x[(k + 1) % n]);
            0.5 * ((q[1] - p[1]) * d[k][0] + (p[0] - q[0]) * d[k][1])
        })
        .sum()
}

/// The multipliers `s` such that every capsule `i` with a target area ends the step with it: its points are
/// `base[i] + sum_j s_j directions[j][i]` (m; `directions[j][i]` is capsule `i`'s displacement per unit of the
/// right-hand side of capsule `j`'s constraint row). Capsules without a target keep `s_i = 0`.
pub fn area_multipliers(
    targets: &[Option<f64>],
    base: &[Vec<[f64; 2]>],
    directions: &[Vec<Vec<[f64; 2]>>],
) -> Vec<f64> {
    let n = targets.len();
    let mut s = vec![0.0; n];
    if targets.iter().all(Option::is_none) {
        return s;
    }
    let points = |s: &[f64], i: usize| -> Vec<[f64; 2]> {
        base[i]
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let mut x = *b;
                for (j, sj) in s.iter().enumerate() {
                    x[0] += sj * directions[j][i][k][0];
                    x[1] += sj * directions[j][i][k][1];
                }
                x
            })
            .collect()
    };
    // The areas are quadratic in s and the corrections are small: Newton converges in two or three steps.
    for _ in 0..6 {
        let mut f = DVector::zeros(n);
        let mut jac = DMatrix::zeros(n, n);
        for i in 0..n {
            match targets[i] {
                Some(target) => {
                    let x = points(&s, i);
                    f[i] = crate::membrane::curve::signed_area(&x) - target;
                    for j in 0..n {
                        jac[(i, j)] = area_derivative(&x, &directions[j][i]);
                    }
                }
                None => {
                    f[i] = s[i];
                    jac[(i, i)] = 1.0;
                }
            }
        }
        let scale = targets.iter().flatten().fold(0.0f64, |m, a| m.max(a.abs()));
        if f.amax() <= 1e-14 * scale {
            break;
        }
        let Some(delta) = jac.lu().solve(&(-f)) else {
            break;
        };
        s.iter_mut().zip(delta.iter()).for_each(|(s, d)| *s += d);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_coupled_capsules_reach_their_areas() {
        // Unit squares (area 1) pushed outwards by directions that also move the other: the multipliers solve
        // the coupled quadratic system exactly.
        let square = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let outward = vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        let zero = vec![[0.0, 0.0]; 4];
        let half: Vec<[f64; 2]> = outward.iter().map(|d| [0.5 * d[0], 0.5 * d[1]]).collect();
        let base = vec![square.clone(), square];
        let directions = vec![vec![outward.clone(), half], vec![zero, outward]];
        let s = area_multipliers(&[Some(1.21), Some(0.81)], &base, &directions);
        for (i, target) in [1.21, 0.81].iter().enumerate() {
            let x: Vec<[f64; 2]> = (0..4)
                .map(|k| {
                    let mut p = base[i][k];
                    for j in 0..2 {
                        p[0] += s[j] * directions[j][i][k][0];
                        p[1] += s[j] * directions[j][i][k][1];
                    }
                    p
                })
                .collect();
            let area = crate::membrane::curve::signed_area(&x);
            assert!((area - target).abs() < 1e-13, "capsule {i}: area {area} for {target}, s = {s:?}");
        }
        // Without targets nothing moves.
        assert_eq!(area_multipliers(&[None, None], &base, &directions), vec![0.0, 0.0]);
    }
}
