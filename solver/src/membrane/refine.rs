//! Splitting and merging segments so that their lengths follow the local fluid element size.
//!
//! *Splitting.* A segment `i` longer than `max_len` at its midpoint gets a new point with the reference label
//! `(s0_i + s0_{i+1})/2` (for the last segment `(s0_{N-1} + s0_0 + P0)/2`) at the 4-point interpolatory
//! position `(-X_{i-1} + 9X_i + 9X_{i+1} - X_{i+2})/16`, which lies on a smooth curve through the points (it is
//! exact for cubics), so refining does not cut the enclosed area as a chord midpoint would. Passes repeat until
//! no segment is too long.
//!
//! *Merging.* A point both of whose segments are shorter than `min_len` at the point is removed when the
//! merged segment would not be longer than `max_len` at its midpoint, never below [`MIN_POINTS`] points; the
//! merged segment's reference length is the sum of the two. No two neighbours go in the same pass; passes
//! repeat until none goes.

use super::curve::{norm, scale, sub};
use super::Membrane;

/// The fewest points [`Membrane::refine`] leaves.
pub const MIN_POINTS: usize = 8;

/// Splitting stops once the membrane has this many points, whatever `max_len` asks for.
const MAX_POINTS: usize = 1_000_000;

/// Passes of splitting (each at most doubles the count), and of merging, at most.
const MAX_PASSES: usize = 64;

fn midpoint(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]
}

impl Membrane {
    /// Splits every segment longer than `max_len(midpoint)` (m) and merges points whose two segments are both
    /// shorter than `min_len(point)` (m), as described in the module docs; returns the numbers of points
    /// `(inserted, removed)`. Reference labels stay strictly increasing: a segment whose reference length can
    /// no longer be halved in floating point is left as it is.
    pub fn refine(&mut self, max_len: &dyn Fn([f64; 2]) -> f64, min_len: &dyn Fn([f64; 2]) -> f64) -> (usize, usize) {
        self.refine_with(max_len, min_len, &mut [])
    }

    /// As [`Membrane::refine`], and applies the same insertions and removals to each of `companions`: other
    /// positions of the same material points (the previous time step's, for the time scheme), one per point.
    /// An inserted companion point is placed by the same 4-point rule on the companion's own points.
    ///
    /// # Panics
    /// When a companion does not have one entry per point.
    pub fn refine_with(
        &mut self,
        max_len: &dyn Fn([f64; 2]) -> f64,
        min_len: &dyn Fn([f64; 2]) -> f64,
        companions: &mut [&mut Vec<[f64; 2]>],
    ) -> (usize, usize) {
        assert!(companions.iter().all(|c| c.len() == self.len()), "one companion position per point");
        let mut inserted = 0;
        for _ in 0..MAX_PASSES {
            let added = self.split_pass(max_len, companions);
            inserted += added;
            if added == 0 {
                break;
            }
        }
        let mut removed = 0;
        for _ in 0..MAX_PASSES {
            let gone = self.merge_pass(max_len, min_len, companions);
            removed += gone;
            if gone == 0 {
                break;
            }
        }
        (inserted, removed)
    }

    /// One pass of splitting; returns the number of points inserted.
    fn split_pass(&mut self, max_len: &dyn Fn([f64; 2]) -> f64, companions: &mut [&mut Vec<[f64; 2]>]) -> usize {
        let n = self.len();
        let p = &self.points;
        let mut others: Vec<Vec<[f64; 2]>> = companions.iter().map(|_| Vec::with_capacity(2 * n)).collect();
        let mut points = Vec::with_capacity(2 * n);
        let mut reference = Vec::with_capacity(2 * n);
        let mut added = 0;
        for i in 0..n {
            points.push(p[i]);
            reference.push(self.reference[i]);
            for (o, c) in others.iter_mut().zip(companions.iter()) {
                o.push(c[i]);
            }
            let j = (i + 1) % n;
            if n + added >= MAX_POINTS || norm(sub(p[j], p[i])) <= max_len(midpoint(p[i], p[j])) {
                continue;
            }
            let (s_i, s_j) = if j == 0 {
                (self.reference[i], self.reference[0] + self.reference_perimeter)
            } else {
                (self.reference[i], self.reference[j])
            };
            let s = 0.5 * (s_i + s_j);
            if !(s > s_i && s < s_j) {
                continue;
            }
            let (h, k) = ((i + n - 1) % n, (i + 2) % n);
            let rule = |q: &[[f64; 2]]| -> [f64; 2] {
                std::array::from_fn(|c| (9.0 * (q[i][c] + q[j][c]) - q[h][c] - q[k][c]) / 16.0)
            };
            points.push(rule(p));
            for (o, c) in others.iter_mut().zip(companions.iter()) {
                o.push(rule(c));
            }
            reference.push(s);
            added += 1;
        }
        self.points = points;
        self.reference = reference;
        for (o, c) in others.into_iter().zip(companions.iter_mut()) {
            **c = o;
        }
        added
    }

    /// One pass of merging; returns the number of points removed.
    fn merge_pass(
        &mut self,
        max_len: &dyn Fn([f64; 2]) -> f64,
        min_len: &dyn Fn([f64; 2]) -> f64,
        companions: &mut [&mut Vec<[f64; 2]>],
    ) -> usize {
        let n = self.len();
        let p = &self.points;
        let mut remove = vec![false; n];
        let mut count = 0;
        for i in 0..n {
            if n - count <= MIN_POINTS {
                break;
            }
            let (h, j) = ((i + n - 1) % n, (i + 1) % n);
            if remove[h] || remove[j] {
                continue;
            }
            let short = min_len(p[i]);
            let merged = norm(sub(p[j], p[h]));
            if norm(sub(p[i], p[h])) < short
                && norm(sub(p[j], p[i])) < short
                && merged <= max_len(scale(0.5, [p[h][0] + p[j][0], p[h][1] + p[j][1]]))
            {
                remove[i] = true;
                count += 1;
            }
        }
        if count > 0 {
            let mut k = 0;
            self.points.retain(|_| {
                k += 1;
                !remove[k - 1]
            });
            let mut k = 0;
            self.reference.retain(|_| {
                k += 1;
                !remove[k - 1]
            });
            for c in companions.iter_mut() {
                let mut k = 0;
                c.retain(|_| {
                    k += 1;
                    !remove[k - 1]
                });
            }
        }
        count
    }
}
