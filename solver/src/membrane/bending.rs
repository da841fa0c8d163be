//! Discrete bending energy of a closed curve and its exact derivatives.
//!
//! At vertex `i`, with the incoming and outgoing segment vectors `a = X_i - X_{i-1}` and `b = X_{i+1} - X_i`,
//! the signed turning angle is `θ_i = atan2(a × b, a · b)` (positive where a counter-clockwise curve is
//! convex) and the vertex's share of the length is `l_i = (|a| + |b|)/2`. The energy (J/m, per unit depth) is
//!
//! `E_b = (k_b/2) Σ_i (θ_i/l_i - c0)² l_i = (k_b/2) Σ_i (θ_i²/l_i - 2 c0 θ_i + c0² l_i)`,
//!
//! `k_b` the bending modulus (N·m) and `c0` the spontaneous curvature (1/m). With `φ(v) = atan2(v_y, v_x)`,
//! `θ = φ(b) - φ(a)`, `∇φ(v) = v⊥/|v|²` (`v⊥ = (-v_y, v_x)`), `∇|v| = v/|v|`, so with
//! `e_θ = k_b (θ/l - c0)` and `e_l = (k_b/2)(c0² - θ²/l²)`:
//!
//! `∂e/∂a = -e_θ a⊥/|a|² + e_l a/(2|a|)`, `∂e/∂b = e_θ b⊥/|b|² + e_l b/(2|b|)`,
//!
//! and the nodal forces are `F_{i-1} += ∂e/∂a`, `F_i += ∂e/∂b - ∂e/∂a`, `F_{i+1} -= ∂e/∂b`. The Hessian adds
//! `e_θθ = k_b/l`, `e_θl = -k_b θ/l²`, `e_ll = k_b θ²/l³`, the Hessian of `φ`,
//! `∇²φ(v) = [[2xy, y² - x²], [y² - x², -2xy]]/|v|⁴`, and that of `|v|`, `(I - t tᵀ)/|v|`.
//!
//! A circle of radius `R` and `N` points has `θ = 2π/N`, `l = 2R sin(π/N)`, so with `c0 = 0` its energy
//! `(k_b/2) N θ²/l` tends to `π k_b / R`. A regular polygon is in bending equilibrium when `c0 = θ/l`, which
//! differs from `1/R` by a relative `π²/(6N²)`.

use std::collections::BTreeMap;

use super::curve::{add, cross, dot, mat_axpy, norm, outer, perp, scale, sub, Mat2, IDENTITY};

/// The quantities at one vertex: `a`, `b`, their lengths, `θ` and `l`.
struct Vertex {
    a: [f64; 2],
    b: [f64; 2],
    la: f64,
    lb: f64,
    theta: f64,
    l: f64,
}

fn vertex(points: &[[f64; 2]], i: usize) -> Vertex {
    let n = points.len();
    let prev = points[(i + n - 1) % n];
    let next = points[(i + 1) % n];
    let a = sub(points[i], prev);
    let b = sub(next, points[i]);
    let (la, lb) = (norm(a), norm(b));
    Vertex { a, b, la, lb, theta: cross(a, b).atan2(dot(a, b)), l: 0.5 * (la + lb) }
}

/// Signed turning angles `θ_i` (rad) at every vertex.
pub fn turning_angles(points: &[[f64; 2]]) -> Vec<f64> {
    (0..points.len()).map(|i| vertex(points, i).theta).collect()
}

/// Discrete curvatures `θ_i / l_i` (1/m) at every vertex.
pub fn curvatures(points: &[[f64; 2]]) -> Vec<f64> {
    (0..points.len())
        .map(|i| {
            let v = vertex(points, i);
            v.theta / v.l
        })
        .collect()
}

/// Bending energy `E_b` (J/m) for modulus `kb` (N·m) and spontaneous curvature `c0` (1/m).
pub fn energy(points: &[[f64; 2]], kb: f64, c0: f64) -> f64 {
    (0..points.len())
        .map(|i| {
            let v = vertex(points, i);
            let k = v.theta / v.l - c0;
            0.5 * kb * k * k * v.l
        })
        .sum()
}

/// `∂e_i/∂a` and `∂e_i/∂b` of vertex `i`'s energy.
fn gradients(v: &Vertex, kb: f64, c0: f64) -> ([f64; 2], [f64; 2]) {
    let e_theta = kb * (v.theta / v.l - c0);
    let e_l = 0.5 * kb * (c0 * c0 - v.theta * v.theta / (v.l * v.l));
    let ga = add(scale(-e_theta / (v.la * v.la), perp(v.a)), scale(0.5 * e_l / v.la, v.a));
    let gb = add(scale(e_theta / (v.lb * v.lb), perp(v.b)), scale(0.5 * e_l / v.lb, v.b));
    (ga, gb)
}

/// Adds the bending forces `-∂E_b/∂X_i` (N/m) to `forces`.
pub fn add_forces(points: &[[f64; 2]], kb: f64, c0: f64, forces: &mut [[f64; 2]]) {
    let n = points.len();
    for i in 0..n {
        let v = vertex(points, i);
        let (ga, gb) = gradients(&v, kb, c0);
        let (p, q) = ((i + n - 1) % n, (i + 1) % n);
        forces[p] = add(forces[p], ga);
        forces[i] = add(forces[i], sub(gb, ga));
        forces[q] = sub(forces[q], gb);
    }
}

/// Hessian of `atan2(v_y, v_x)`.
fn angle_hessian(v: [f64; 2]) -> Mat2 {
    let [x, y] = v;
    let r4 = (x * x + y * y).powi(2);
    [[2.0 * x * y / r4, (y * y - x * x) / r4], [(y * y - x * x) / r4, -2.0 * x * y / r4]]
}

/// Hessian of `|v|`.
fn length_hessian(v: [f64; 2], len: f64) -> Mat2 {
    let t = scale(1.0 / len, v);
    let mut h = IDENTITY;
    mat_axpy(&mut h, -1.0, &outer(t, t));
    h.map(|row| row.map(|x| x / len))
}

/// Adds the bending part of the force Jacobian `∂F_i/∂X_j = -∂²E_b/∂X_i∂X_j` to `blocks`, keyed `(i, j)`
/// (N/m²).
pub fn add_jacobian(points: &[[f64; 2]], kb: f64, c0: f64, blocks: &mut BTreeMap<(usize, usize), Mat2>) {
    let n = points.len();
    for i in 0..n {
        let v = vertex(points, i);
        let e_theta = kb * (v.theta / v.l - c0);
        let e_l = 0.5 * kb * (c0 * c0 - v.theta * v.theta / (v.l * v.l));
        let e_tt = kb / v.l;
        let e_tl = -kb * v.theta / (v.l * v.l);
        let e_ll = kb * v.theta * v.theta / (v.l * v.l * v.l);
        // Gradients of θ and l with respect to a and b.
        let ta = scale(-1.0 / (v.la * v.la), perp(v.a));
        let tb = scale(1.0 / (v.lb * v.lb), perp(v.b));
        let la = scale(0.5 / v.la, v.a);
        let lb = scale(0.5 / v.lb, v.b);
        let chain = |g1: [f64; 2], l1: [f64; 2], g2: [f64; 2], l2: [f64; 2]| {
            let mut h = [[0.0; 2]; 2];
            mat_axpy(&mut h, e_tt, &outer(g1, g2));
            mat_axpy(&mut h, e_tl, &outer(g1, l2));
            mat_axpy(&mut h, e_tl, &outer(l1, g2));
            mat_axpy(&mut h, e_ll, &outer(l1, l2));
            h
        };
        let mut haa = chain(ta, la, ta, la);
        mat_axpy(&mut haa, -e_theta, &angle_hessian(v.a));
        mat_axpy(&mut haa, 0.5 * e_l, &length_hessian(v.a, v.la));
        let mut hbb = chain(tb, lb, tb, lb);
        mat_axpy(&mut hbb, e_theta, &angle_hessian(v.b));
        mat_axpy(&mut hbb, 0.5 * e_l, &length_hessian(v.b, v.lb));
        let hab = chain(ta, la, tb, lb);
        let hba = chain(tb, lb, ta, la);
        // a = X_i - X_{i-1}, b = X_{i+1} - X_i over the nodes (i-1, i, i+1).
        let nodes = [(i + n - 1) % n, i, (i + 1) % n];
        let ca = [-1.0, 1.0, 0.0];
        let cb = [0.0, -1.0, 1.0];
        for p in 0..3 {
            for q in 0..3 {
                let mut h = [[0.0; 2]; 2];
                mat_axpy(&mut h, ca[p] * ca[q], &haa);
                mat_axpy(&mut h, ca[p] * cb[q], &hab);
                mat_axpy(&mut h, cb[p] * ca[q], &hba);
                mat_axpy(&mut h, cb[p] * cb[q], &hbb);
                if h.iter().flatten().all(|&x| x == 0.0) {
                    continue;
                }
                let block = blocks.entry((nodes[p], nodes[q])).or_insert([[0.0; 2]; 2]);
                mat_axpy(block, -1.0, &h);
            }
        }
    }
}
