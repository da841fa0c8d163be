//! The colour and arrow scales, the page's default ones (`web/scale.js`): the 2nd and 98th percentiles of the
//! nodal values outside every capsule, so that the few nodes next to a membrane, whose nodal means mix the
//! capsule's pressure with the fluid's, do not paint the fluid one flat colour.

use crate::picture::{ChannelMesh, Field, Frame};

/// The low percentile of the robust range.
pub const LOW_QUANTILE: f64 = 0.02;
/// The high percentile of the robust range, and of the speed that scales the arrows.
pub const HIGH_QUANTILE: f64 = 0.98;

/// The `q`-quantile (0..1) of ascending values, interpolated linearly between order statistics.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let pos = q.clamp(0.0, 1.0) * (n - 1) as f64;
    let i = pos.floor() as usize;
    let w = pos - i as f64;
    Some(if i + 1 < n { (1.0 - w) * sorted[i] + w * sorted[i + 1] } else { sorted[i] })
}

/// Whether `p` lies inside the closed polygon `outline` (even-odd rule).
pub fn inside(p: [f32; 2], outline: &[[f32; 2]]) -> bool {
    let mut inside = false;
    let n = outline.len();
    let mut m = n.wrapping_sub(1);
    for k in 0..n {
        let (a, b) = (outline[k], outline[m]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        m = k;
    }
    inside
}

/// For each node, whether it lies outside every capsule.
pub fn outside_capsules(mesh: &ChannelMesh, frame: &Frame) -> Vec<bool> {
    let mut outside = vec![true; mesh.nodes_mm.len()];
    for c in &frame.capsules {
        let [x0, x1, y0, y1] = bounding_box(&c.outline_mm);
        for (k, p) in mesh.nodes_mm.iter().enumerate() {
            if p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1 && inside(*p, &c.outline_mm) {
                outside[k] = false;
            }
        }
    }
    outside
}

/// `[x_min, x_max, y_min, y_max]` of some points (mm).
pub fn bounding_box(points: &[[f32; 2]]) -> [f32; 4] {
    points.iter().fold([f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY], |b, p| {
        [b[0].min(p[0]), b[1].max(p[0]), b[2].min(p[1]), b[3].max(p[1])]
    })
}

/// The nodal speed |u| (mm/s).
pub fn speeds(frame: &Frame) -> Vec<f64> {
    frame.velocity_mm_per_s.chunks_exact(2).map(|u| f64::from(u[0]).hypot(f64::from(u[1]))).collect()
}

/// The nodal values of `field` (its unit).
pub fn nodal_values(frame: &Frame, field: Field) -> Vec<f64> {
    match field {
        Field::Pressure => frame.pressure_pa.iter().map(|&p| f64::from(p)).collect(),
        Field::Speed => speeds(frame),
    }
}

/// The `lo`- and `hi`-quantiles of the finite values that `keep` marks.
fn quantiles(values: &[f64], keep: &[bool], lo: f64, hi: f64) -> Option<[f64; 2]> {
    let mut kept: Vec<f64> = values.iter().zip(keep).filter(|(v, k)| **k && v.is_finite()).map(|(v, _)| *v).collect();
    kept.sort_by(f64::total_cmp);
    Some([quantile(&kept, lo)?, quantile(&kept, hi)?])
}

/// The frame's robust range of `field`: its 2nd and 98th percentiles over the nodes outside the capsules; `None`
/// without values there.
pub fn robust_range(mesh: &ChannelMesh, frame: &Frame, field: Field) -> Option<[f64; 2]> {
    quantiles(&nodal_values(frame, field), &outside_capsules(mesh, frame), LOW_QUANTILE, HIGH_QUANTILE)
}

/// The frame's arrow speed: the 98th percentile of |u| outside the capsules (mm/s); `None` without flow.
pub fn arrow_speed(mesh: &ChannelMesh, frame: &Frame) -> Option<f64> {
    let s = quantiles(&speeds(frame), &outside_capsules(mesh, frame), HIGH_QUANTILE, HIGH_QUANTILE)?[0];
    (s > 0.0).then_some(s)
}

/// A range that can be drawn: a uniform field gets a small span around its value (it shows mid-map).
pub fn drawable(range: [f64; 2]) -> [f64; 2] {
    let [lo, hi] = range;
    if hi - lo > 1e-12 * 1f64.max(lo.abs()).max(hi.abs()) {
        return range;
    }
    let mid = 0.5 * (lo + hi);
    let half = 1e-3f64.max(1e-3 * mid.abs());
    [mid - half, mid + half]
}

/// The widest of some ranges.
pub fn widest(ranges: impl IntoIterator<Item = [f64; 2]>) -> Option<[f64; 2]> {
    ranges.into_iter().reduce(|a, b| [a[0].min(b[0]), a[1].max(b[1])])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_and_the_polygon_test_is_even_odd() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.02), Some(2.0));
        assert_eq!(quantile(&[1.0, 3.0], 0.5), Some(2.0));
        assert_eq!(quantile(&[], 0.5), None);
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(inside([0.5, 0.5], &square));
        assert!(!inside([1.5, 0.5], &square));
        assert_eq!(drawable([2.0, 2.0]), [1.998, 2.002]);
    }
}
