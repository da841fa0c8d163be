//! Tangential relaxation below the fluid's resolution: the stretch projected, element by element, onto what the
//! element's velocity can shape, by relabelling the reference, the points left where the fluid put them.
//!
//! *Why.* The membrane points move with the velocity interpolated from the Q2 field, which is continuous but
//! has kinks at element edges, and the fluid feels the membrane's forces only through the element's basis
//! functions. A stretch pattern shorter than an element is therefore both made (a segment straddling an edge
//! is stretched by the jump of the velocity gradient there) and left alone: the forces of a stretch zig-zag
//! along a few points add up to nothing the element can feel, so no flow relaxes it. A real membrane in a
//! viscous fluid relaxes a tension gradient of wavelength `l` in about `mu l / E` (4 microseconds for
//! `l` = 0.04 mm and `E` = 0.01 N/m), far below any step, so under the element scale the tension is uniform
//! for all the flow can tell. Measured without this (`capflow run`, 5 ms steps, the paper mesh), an ellipse of
//! 0.8 x 0.4 mm with `E` = 0.01 N/m relaxing in still water comes to rest as a circle whose tension ranges
//! over 0.0052-0.0124 N/m point to point (it should be uniform, about 0.0092), and the spurious currents of
//! that pattern push it along the channel, at 0.14 mm/s after 0.6 s; with the stretch projected element by
//! element it ranges over 0.00910-0.00931 N/m at 1 s and has moved by 1e-6 mm (`tests/hard_cases.rs`). See
//! `docs/capsule.md` for its effect on Table 1.
//!
//! *What.* The membrane is cut into runs of consecutive segments whose midpoints lie in one element. In each
//! run the stretch `lambda_i = |X_{i+1} - X_i| / dS_i` is replaced by its least-squares line in the arc length
//! (weights the segment lengths), the most an element's Q2 velocity can shape, and the reference lengths become
//! `dS_i = |X_{i+1} - X_i| / lambda_i`, scaled so that the run keeps its reference length: no material moves
//! between elements, the points and so the area and the fluid's state are untouched, a stretch linear along the
//! run is left as it is, and the projection, done after every step, does not spread the stretch further the
//! more steps there are (averaging it over a width `w` instead, every step, would diffuse it along the
//! membrane by `w^2 / 6` per step, however small the step).
//!
//! *Where not.* A segment the caller labels `None` is left alone and ends its run. The capsule
//! (`crate::coupling::capsule`) leaves the segments within twice the wall repulsion's range of a wall: the
//! repulsion acts on each point by itself, and there the tension steps from segment to segment are what balance
//! its pull along the membrane, a real sub-element load, not a pattern to relax. Projected there too, the stiff
//! capsules C2 and C5 folded at 2.5 and 1.25 ms steps (at 0.44-0.66 s, where their fronts leave the throat
//! pressed on its walls), and C4's peak fell by 2.9%; left alone there, they run and C4's peak moves by 0.1%.

use super::Membrane;

impl Membrane {
    /// Projects the stretch, within each run of consecutive segments whose midpoints lie in one fluid element
    /// (`element_of(x)`, any label; `None` for a segment to leave alone, which ends a run), onto a linear function of the arc length (least squares weighted by the
    /// segment lengths), and relabels the reference to match, each run keeping its reference length: no
    /// material moves between elements, the points do not move, and a projection repeated leaves the labels as
    /// they are. Runs of one or two segments are left alone. Returns the largest change of a stretch
    /// (dimensionless).
    pub fn relax_within_elements(&mut self, element_of: &dyn Fn([f64; 2]) -> Option<usize>) -> f64 {
        let n = self.len();
        let lengths = self.segment_lengths();
        let stretch = self.stretches();
        let reference = self.segment_reference_lengths();
        let element: Vec<Option<usize>> = (0..n)
            .map(|k| {
                let (a, b) = (self.points[k], self.points[(k + 1) % n]);
                element_of([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
            })
            .collect();
        // Start at a run's first segment, so that no run wraps round the start.
        let start = (0..n).find(|&k| element[k] != element[(k + n - 1) % n]).unwrap_or(0);
        let mut new_reference = reference.clone();
        let mut k = 0;
        while k < n {
            let first = k;
            while k < n && element[(start + k) % n] == element[(start + first) % n] {
                k += 1;
            }
            let run: Vec<usize> = (first..k).map(|j| (start + j) % n).collect();
            if run.len() < 3 || element[run[0]].is_none() {
                continue;
            }
            // Arc-length coordinate of each midpoint along the run, and the weighted least-squares line.
            let mut s = Vec::with_capacity(run.len());
            let mut acc = 0.0;
            for &j in &run {
                s.push(acc + 0.5 * lengths[j]);
                acc += lengths[j];
            }
            let w: f64 = run.iter().map(|&j| lengths[j]).sum();
            let mean_s = run.iter().zip(&s).map(|(&j, s)| lengths[j] * s).sum::<f64>() / w;
            let mean_l = run.iter().map(|&j| lengths[j] * stretch[j]).sum::<f64>() / w;
            let (mut sxx, mut sxy) = (0.0, 0.0);
            for (&j, s) in run.iter().zip(&s) {
                sxx += lengths[j] * (s - mean_s) * (s - mean_s);
                sxy += lengths[j] * (s - mean_s) * (stretch[j] - mean_l);
            }
            let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            let fitted: Vec<f64> = s.iter().map(|s| mean_l + slope * (s - mean_s)).collect();
            if fitted.iter().any(|l| *l <= 0.0) {
                continue;
            }
            let old: f64 = run.iter().map(|&j| reference[j]).sum();
            let new: f64 = run.iter().zip(&fitted).map(|(&j, l)| lengths[j] / l).sum();
            for (&j, l) in run.iter().zip(&fitted) {
                new_reference[j] = lengths[j] / l * old / new;
            }
        }
        let mut label = self.reference[0];
        for (i, r) in new_reference.iter().enumerate() {
            self.reference[i] = label;
            label += r;
        }
        stretch.iter().zip(self.stretches()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
    }
}

#[cfg(test)]
mod tests {
    use crate::membrane::{Membrane, StretchLaw};

    fn circle(n: usize, r: f64, shift: impl Fn(usize) -> f64) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = 2.0 * std::f64::consts::PI * (i as f64 + shift(i)) / n as f64;
                [r * t.cos(), r * t.sin()]
            })
            .collect()
    }

    fn membrane(points: Vec<[f64; 2]>) -> Membrane {
        Membrane::with_law(points, StretchLaw::Paper { modulus_n_per_m: 0.01 }, 0.0, 0.0)
    }

    /// Elements of a square grid of side `h` (m), labelled by their indices.
    fn grid(h: f64) -> impl Fn([f64; 2]) -> Option<usize> {
        move |x| Some(((x[0] / h).floor() as i64 * 1000 + (x[1] / h).floor() as i64 + 500_000) as usize)
    }

    #[test]
    fn a_uniform_stretch_is_left_as_it_is() {
        let mut m = membrane(circle(64, 1e-3, |_| 0.0));
        m.replace_points(circle(64, 1.1e-3, |_| 0.0));
        let change = m.relax_within_elements(&grid(0.4e-3));
        assert!(change < 1e-12, "{change}");
        assert!(m.stretches().iter().all(|l| (l - 1.1).abs() < 1e-12));
    }

    #[test]
    fn a_zig_zag_within_the_elements_goes_and_each_element_keeps_its_material() {
        // Alternate points slid along the circle: stretches 1.2, 0.8, 1.2, ... around a mean of 1, about 10
        // segments per element of 0.4 mm on a circle of radius 1 mm.
        let n = 128;
        let mut m = membrane(circle(n, 1e-3, |_| 0.0));
        let moved = circle(n, 1e-3, |i| if i % 2 == 1 { 0.2 } else { 0.0 });
        m.replace_points(moved.clone());
        assert!(m.stretches().iter().cloned().fold(0.0, f64::max) > 1.19);
        let (p0, before) = (m.reference_perimeter(), m.segment_reference_lengths());
        let elements = grid(0.4e-3);
        m.relax_within_elements(&elements);
        assert_eq!(m.points(), &moved[..], "the points do not move");
        let after = m.segment_reference_lengths();
        let sum: f64 = after.iter().sum();
        assert!((sum - p0).abs() < 1e-12 * p0, "the reference perimeter is kept: {sum} vs {p0}");
        // Inside the runs of three segments or more the zig-zag is gone: neighbours differ by the slope of a
        // line over a segment at most, far below the 0.4 they differed by.
        let element: Vec<Option<usize>> = (0..n)
            .map(|k| {
                let (a, b) = (moved[k], moved[(k + 1) % n]);
                elements([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
            })
            .collect();
        let stretch = m.stretches();
        let mut inside = 0;
        for k in 0..n {
            let (prev, next) = ((k + n - 1) % n, (k + 1) % n);
            if element[prev] == element[k] && element[next] == element[k] {
                inside += 1;
                assert!(
                    (stretch[k] - stretch[next]).abs() < 0.05,
                    "segment {k}: {} then {}",
                    stretch[k],
                    stretch[next]
                );
            }
        }
        assert!(inside > n / 2, "{inside} segments inside runs");
        // And each element's run kept its reference length.
        let mut k = 0;
        while k < n {
            let e = element[k];
            let (mut old, mut new) = (0.0, 0.0);
            while k < n && element[k] == e {
                old += before[k];
                new += after[k];
                k += 1;
            }
            if k < n {
                assert!((old - new).abs() < 1e-12 * old, "a run's reference length {old} became {new}");
            }
        }
    }

    #[test]
    fn the_projection_done_twice_is_the_projection_done_once() {
        let n = 96;
        let mut m = membrane(circle(n, 1e-3, |_| 0.0));
        m.replace_points(circle(n, 1.05e-3, |i| 0.3 * ((i * 7 % 5) as f64 / 5.0)));
        let elements = grid(0.3e-3);
        m.relax_within_elements(&elements);
        let once = m.segment_reference_lengths();
        let change = m.relax_within_elements(&elements);
        assert!(change < 1e-12, "{change}");
        for (a, b) in once.iter().zip(m.segment_reference_lengths()) {
            assert!((a - b).abs() < 1e-12 * a, "{a} then {b}");
        }
    }
}
