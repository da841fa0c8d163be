//! Plane-vector helpers and the geometry of a closed polygon `X_0 … X_{N-1}` (m), segment `i` joining `X_i`
//! and `X_{i+1}` (indices cyclic).
//!
//! The enclosed region's moments come from Green's theorem, with `c_i = x_i y_{i+1} - x_{i+1} y_i`:
//! `A = ½ Σ c_i`, `∫x dA = ⅙ Σ (x_i + x_{i+1}) c_i`, `∫x² dA = 1/12 Σ (x_i² + x_i x_{i+1} + x_{i+1}²) c_i`,
//! `∫xy dA = 1/24 Σ (2x_i y_i + x_i y_{i+1} + x_{i+1} y_i + 2x_{i+1} y_{i+1}) c_i`. They are evaluated about the
//! first point to keep the round-off relative to the capsule's size, not to its distance from the origin.

/// A 2×2 matrix, row-major: `m[r][c]`.
pub type Mat2 = [[f64; 2]; 2];

/// `a - b`.
#[inline]
pub fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// `a + b`.
#[inline]
pub fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

/// `s a`.
#[inline]
pub fn scale(s: f64, a: [f64; 2]) -> [f64; 2] {
    [s * a[0], s * a[1]]
}

/// `a · b`.
#[inline]
pub fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// `a × b = a_x b_y - a_y b_x` (the z component).
#[inline]
pub fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// `|a|`.
#[inline]
pub fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// `a` turned a quarter counter-clockwise: `(-a_y, a_x)`.
#[inline]
pub fn perp(a: [f64; 2]) -> [f64; 2] {
    [-a[1], a[0]]
}

/// The outer product `a bᵀ`.
#[inline]
pub fn outer(a: [f64; 2], b: [f64; 2]) -> Mat2 {
    [[a[0] * b[0], a[0] * b[1]], [a[1] * b[0], a[1] * b[1]]]
}

/// `A + s B`.
#[inline]
pub fn mat_axpy(a: &mut Mat2, s: f64, b: &Mat2) {
    for r in 0..2 {
        for c in 0..2 {
            a[r][c] += s * b[r][c];
        }
    }
}

/// The 2×2 identity.
pub const IDENTITY: Mat2 = [[1.0, 0.0], [0.0, 1.0]];

/// Lengths of the segments `|X_{i+1} - X_i|` (m).
pub fn segment_lengths(points: &[[f64; 2]]) -> Vec<f64> {
    let n = points.len();
    (0..n).map(|i| norm(sub(points[(i + 1) % n], points[i]))).collect()
}

/// Perimeter of the closed polygon (m).
pub fn perimeter(points: &[[f64; 2]]) -> f64 {
    segment_lengths(points).iter().sum()
}

/// Area, first moments and second moments of the region enclosed by the polygon, about `origin`:
/// `[A, ∫x dA, ∫y dA, ∫x² dA, ∫xy dA, ∫y² dA]` with `x, y` measured from `origin` (m², m³, m⁴).
/// Signed: positive for a counter-clockwise polygon.
pub fn moments(points: &[[f64; 2]], origin: [f64; 2]) -> [f64; 6] {
    let n = points.len();
    let mut m = [0.0; 6];
    for i in 0..n {
        let [x0, y0] = sub(points[i], origin);
        let [x1, y1] = sub(points[(i + 1) % n], origin);
        let c = x0 * y1 - x1 * y0;
        m[0] += c;
        m[1] += (x0 + x1) * c;
        m[2] += (y0 + y1) * c;
        m[3] += (x0 * x0 + x0 * x1 + x1 * x1) * c;
        m[4] += (2.0 * x0 * y0 + x0 * y1 + x1 * y0 + 2.0 * x1 * y1) * c;
        m[5] += (y0 * y0 + y0 * y1 + y1 * y1) * c;
    }
    [m[0] / 2.0, m[1] / 6.0, m[2] / 6.0, m[3] / 12.0, m[4] / 24.0, m[5] / 12.0]
}

/// Signed area enclosed by the polygon, by the shoelace formula (m²), positive counter-clockwise.
pub fn signed_area(points: &[[f64; 2]]) -> f64 {
    let Some(&origin) = points.first() else {
        return 0.0;
    };
    let n = points.len();
    (0..n).map(|i| cross(sub(points[i], origin), sub(points[(i + 1) % n], origin))).sum::<f64>() / 2.0
}

/// The segments `(X_i, X_{i+1})` of the closed polygon, the last one closing it.
pub fn edges(points: &[[f64; 2]]) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
    points.iter().zip(points.iter().cycle().skip(1)).map(|(&p, &q)| (p, q))
}

/// The smallest axis-aligned box holding the points: its lower-left and upper-right corners (m).
pub fn bounding_box(points: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    points.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| {
        ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
    })
}

/// Whether `x` lies inside the closed polygon (even-odd crossing rule; either orientation). Points exactly on
/// the outline may go either way.
pub fn polygon_contains(points: &[[f64; 2]], x: [f64; 2]) -> bool {
    let mut inside = false;
    for (a, b) in edges(points) {
        if (a[1] > x[1]) != (b[1] > x[1]) {
            let x_cross = a[0] + (x[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if x[0] < x_cross {
                inside = !inside;
            }
        }
    }
    inside
}

/// Whether the segments `a0 a1` and `b0 b1` cross at a point inside both; segments that only touch (an end on
/// the other segment, or collinear overlap) do not count.
pub fn segments_cross(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| cross(sub(q, p), sub(r, p));
    let (d1, d2) = (orient(b0, b1, a0), orient(b0, b1, a1));
    let (d3, d4) = (orient(a0, a1, b0), orient(a0, a1, b1));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// A point where the regions of two closed polygons overlap (a vertex of one inside the other, or the midpoint
/// of an edge that crosses the other's outline), or `None` when they are disjoint (m).
pub fn polygons_overlap(a: &[[f64; 2]], b: &[[f64; 2]]) -> Option<[f64; 2]> {
    let (amin, amax) = bounding_box(a);
    let (bmin, bmax) = bounding_box(b);
    if amax[0] < bmin[0] || bmax[0] < amin[0] || amax[1] < bmin[1] || bmax[1] < amin[1] {
        return None;
    }
    if let Some(&p) =
        a.iter().find(|&&p| polygon_contains(b, p)).or_else(|| b.iter().find(|&&p| polygon_contains(a, p)))
    {
        return Some(p);
    }
    // Two thin shapes can cross with no vertex of either inside the other.
    for (a0, a1) in edges(a) {
        if edges(b).any(|(b0, b1)| segments_cross(a0, a1, b0, b1)) {
            return Some(scale(0.5, add(a0, a1)));
        }
    }
    None
}

/// A point where the closed polygon crosses itself (the midpoint of one of two crossing edges), or `None`
/// when it is simple (m). Edges that share a vertex are not compared; the test is over all other pairs, with
/// the pairs whose extents along x do not overlap skipped, in `O(n log n + n k)` for `k` edges per x interval.
pub fn self_crossing(points: &[[f64; 2]]) -> Option<[f64; 2]> {
    let n = points.len();
    if n < 4 {
        return None;
    }
    // Edges by their smallest x, so each is compared only with those that start before it ends.
    let mut order: Vec<usize> = (0..n).collect();
    let lo = |i: usize| points[i][0].min(points[(i + 1) % n][0]);
    let hi = |i: usize| points[i][0].max(points[(i + 1) % n][0]);
    order.sort_by(|&a, &b| lo(a).total_cmp(&lo(b)));
    for (k, &i) in order.iter().enumerate() {
        let (a0, a1) = (points[i], points[(i + 1) % n]);
        for &j in &order[k + 1..] {
            if lo(j) > hi(i) {
                break;
            }
            let adjacent = j == (i + 1) % n || i == (j + 1) % n;
            if !adjacent && segments_cross(a0, a1, points[j], points[(j + 1) % n]) {
                return Some(scale(0.5, add(a0, a1)));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_eight_crosses_itself_and_a_circle_does_not() {
        let circle: Vec<[f64; 2]> = (0..64)
            .map(|k| {
                let t = 2.0 * std::f64::consts::PI * k as f64 / 64.0;
                [t.cos(), t.sin()]
            })
            .collect();
        assert_eq!(self_crossing(&circle), None);
        // The lemniscate x = sin t, y = sin t cos t crosses itself at the origin.
        let eight: Vec<[f64; 2]> = (0..64)
            .map(|k| {
                let t = 2.0 * std::f64::consts::PI * (k as f64 + 0.5) / 64.0;
                [t.sin(), t.sin() * t.cos()]
            })
            .collect();
        let at = self_crossing(&eight).expect("the figure eight crosses itself");
        assert!(at[0].abs() < 0.1 && at[1].abs() < 0.1, "{at:?}");
        // A fold: one point of the circle pushed through the opposite side.
        let mut folded = circle.clone();
        folded[0] = [-1.5, 0.0];
        assert!(self_crossing(&folded).is_some());
    }

    #[test]
    fn unit_square() {
        let sq = [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]];
        assert_eq!(signed_area(&sq), 1.0);
        let m = moments(&sq, [1.0, 1.0]);
        let expect = [1.0, 0.5, 0.5, 1.0 / 3.0, 0.25, 1.0 / 3.0];
        for (a, b) in m.iter().zip(expect) {
            assert!((a - b).abs() < 1e-15, "{m:?}");
        }
        assert_eq!(perimeter(&sq), 4.0);
        assert!(polygon_contains(&sq, [1.5, 1.5]));
        assert!(!polygon_contains(&sq, [2.5, 1.5]));
        assert!(!polygon_contains(&sq, [1.5, 0.5]));
        let mut cw = sq;
        cw.reverse();
        assert_eq!(signed_area(&cw), -1.0);
        assert!(polygon_contains(&cw, [1.5, 1.5]));
    }

    #[test]
    fn bounding_box_and_crossings() {
        let tri = [[0.0, 0.0], [2.0, 1.0], [0.5, 3.0]];
        assert_eq!(bounding_box(&tri), ([0.0, 0.0], [2.0, 3.0]));
        let closing: Vec<_> = edges(&tri).collect();
        assert_eq!(closing.len(), 3);
        assert_eq!(closing[2], ([0.5, 3.0], [0.0, 0.0]));
        assert!(segments_cross([0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]));
        assert!(!segments_cross([0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.0]));
        // Touching at an end is not crossing.
        assert!(!segments_cross([0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]));
    }

    #[test]
    fn overlap_by_a_vertex_by_crossing_edges_or_not_at_all() {
        let sq = |x: f64, y: f64| [[x, y], [x + 1.0, y], [x + 1.0, y + 1.0], [x, y + 1.0]];
        assert_eq!(polygons_overlap(&sq(0.0, 0.0), &sq(0.5, 0.5)), Some([1.0, 1.0]));
        assert_eq!(polygons_overlap(&sq(0.0, 0.0), &sq(2.0, 0.0)), None);
        // The boxes overlap but the triangles do not.
        let lower = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let upper = [[1.0, 1.0], [0.1, 1.0], [1.0, 0.1]];
        assert_eq!(polygons_overlap(&lower, &upper), None);
        // A thin cross: no vertex of either inside the other, only the edges cross, at (0, 0).
        let along = [[-1.0, -0.01], [1.0, -0.01], [1.0, 0.01], [-1.0, 0.01]];
        let across = [[-0.01, -1.0], [0.01, -1.0], [0.01, 1.0], [-0.01, 1.0]];
        // The first edge of `along` that crosses `across` is its lower one; its midpoint is reported.
        assert_eq!(polygons_overlap(&along, &across), Some([0.0, -0.01]));
    }
}
