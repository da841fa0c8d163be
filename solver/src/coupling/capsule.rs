//! One capsule in time: its membrane, the previous positions the BDF formula needs, refinement and diagnostics.
//!
//! The time scheme of the membrane is the fluid's: variable-step BDF2, `(a0 X_{n+1} + a1 X_n + a2 X_{n-1}) / dt
//! = U(X_{n+1})`, so a capsule keeps `X_{n-1}` beside `X_n`. Refinement inserts and removes points; it applies
//! the same operations to `X_{n-1}` ([`Membrane::refine_with`]) so that every point keeps its own history.

use super::location::{confine, Outside};
use super::{Stencil, WallContact};
use crate::fem::element::P1_MODES;
use crate::fluid::FluidProblem;
use crate::membrane::{Membrane, MembraneDiagnostics};
use crate::mesh::Mesh;
use crate::scene::CapsuleSpec;
use serde::{Deserialize, Serialize};
use std::sync::{Mutex, PoisonError};

/// One capsule and its time history (and, serialised, its part of a run's checkpoint).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Capsule {
    /// The membrane at `t_n` (points in m).
    pub membrane: Membrane,
    /// The positions at `t_{n-1}`, one per point; `None` before the first step.
    previous: Option<Vec<[f64; 2]>>,
    /// Enclosed area at `t = 0` (m^2).
    initial_area_m2: f64,
    /// Segments longer than this fraction of the local element size are split.
    max_segment_fraction: f64,
    /// Points whose segments are both shorter than this fraction are merged away.
    min_segment_fraction: f64,
    /// Whether the stretch is projected, element by element, onto what the element's velocity can shape after
    /// every step ([`Membrane::relax_within_elements`]).
    tangential_relaxation: bool,
    /// Velocity of the centroid over the last step (m/s).
    centroid_velocity_m_per_s: [f64; 2],
    /// Points moved back from a wall so far (see [`confine`]).
    wall_contacts: u64,
    /// Whether the end-of-step area is held at the initial one ([`crate::coupling::area`]).
    conserve_area: bool,
    /// Sum over the steps of the area the exact constraint made up against the plain one (m^2): what the time
    /// stepping would have lost (or gained).
    restored_area_m2: f64,
    /// When the capsule left through the outlet (s), if it has.
    left_at_s: Option<f64>,
    /// The stencils of the last points located.
    #[serde(skip)]
    located: Located,
}

/// The stencils of a capsule's points with the points (and the mesh's node count) they were made for: the
/// membrane Courant cap, the coupled step and the record's through-flow each ask for them at the same points, and
/// locating a point (a Newton walk on the isoparametric map) was 4% of C4's run.
#[derive(Default)]
struct Located(Mutex<Option<LocatedPoints>>);

/// The mesh's node count, the points, their stencils.
type LocatedPoints = (usize, Vec<[f64; 2]>, Vec<Stencil>);

impl Clone for Located {
    fn clone(&self) -> Self {
        Located(Mutex::new(self.0.lock().unwrap_or_else(PoisonError::into_inner).clone()))
    }
}

impl std::fmt::Debug for Located {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Located")
    }
}

/// The per-step diagnostics of one capsule, as logged. SI units.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CapsuleDiagnostics {
    /// The capsule's number in the scene, from 1.
    pub capsule: usize,
    /// Shape and tensions.
    #[serde(flatten)]
    pub membrane: MembraneDiagnostics,
    /// Area change since `t = 0`, in percent (negative when fluid has left the capsule).
    pub area_change_pct: f64,
    /// Velocity of the centroid over the last step (m/s).
    pub centroid_velocity_m_per_s: [f64; 2],
    /// Mean pressure inside the membrane (Pa).
    pub pressure_inside_pa: f64,
    /// Mean pressure in the fluid around it (Pa): outside the membrane, inside its bounding box grown by half its
    /// size on every side.
    pub pressure_outside_pa: f64,
    /// Points moved back from a wall so far.
    pub wall_contacts: u64,
    /// Area the exact end-of-step constraint made up so far against the plain one, summed in absolute value,
    /// in percent of the initial area: the leak the plain constraint would have had (0 when it is off).
    pub restored_area_pct: f64,
    /// The flow through the membrane (m^2/s per unit depth): half the integral along the polygon of
    /// `|(u - U_h) . n|`, `u` the fluid velocity, `U_h` the points' velocities interpolated linearly along each
    /// segment ([`through_flow`]). An impermeable membrane has none; NaN when a point is outside the mesh.
    pub through_flow_m2_per_s: f64,
}

impl Capsule {
    /// The capsule of a scene's capsule spec, at rest, refined for `mesh`; its initial area is that of the
    /// refined outline.
    pub fn from_spec(spec: &CapsuleSpec, mesh: &Mesh) -> Self {
        let mut c =
            Capsule::new(Membrane::from_spec(spec), spec.points.max_segment_fraction, spec.points.min_segment_fraction);
        c.conserve_area = spec.points.conserve_area;
        c.tangential_relaxation = spec.points.tangential_relaxation;
        c.refine(mesh, None);
        // The refined outline is the reference configuration: points inserted on the smooth curve would
        // otherwise be stretched against the chords of the initial polygon (by 0.29% for 24 points, a 0.29%
        // error in the Laplace pressure).
        let m = &c.membrane;
        c.membrane =
            Membrane::with_law(m.points().to_vec(), m.law(), m.bending_modulus_n_m(), m.spontaneous_curvature_per_m());
        c.initial_area_m2 = c.membrane.enclosed_area();
        c
    }

    /// A capsule of `membrane`, refined so that segments stay between `min_fraction` and `max_fraction` of the
    /// local element size.
    pub fn new(membrane: Membrane, max_fraction: f64, min_fraction: f64) -> Self {
        Capsule {
            initial_area_m2: membrane.enclosed_area(),
            membrane,
            previous: None,
            max_segment_fraction: max_fraction,
            min_segment_fraction: min_fraction,
            tangential_relaxation: false,
            centroid_velocity_m_per_s: [0.0; 2],
            wall_contacts: 0,
            conserve_area: false,
            restored_area_m2: 0.0,
            left_at_s: None,
            located: Located::default(),
        }
    }

    /// The positions at `t_{n-1}`, if a step has been taken.
    pub fn previous(&self) -> Option<&[[f64; 2]]> {
        self.previous.as_deref()
    }

    /// Points moved back from a wall so far.
    pub fn wall_contacts(&self) -> u64 {
        self.wall_contacts
    }

    /// The area the capsule must have at the end of every step (m^2): its initial area when the scene asks
    /// for area conservation (`points.conserve_area`), otherwise `None` (the plain constraint, which drifts).
    pub fn target_area(&self) -> Option<f64> {
        self.conserve_area.then_some(self.initial_area_m2)
    }

    /// True until the capsule has left through the outlet.
    pub fn in_channel(&self) -> bool {
        self.left_at_s.is_none()
    }

    /// When the capsule left through the outlet (s), if it has.
    pub fn left_at_s(&self) -> Option<f64> {
        self.left_at_s
    }

    /// True when positions `new` (m) put the capsule's front into the last column of elements before the
    /// outlet. The do-nothing outlet cannot let a membrane through (points beyond it have no element, and the
    /// outlet's zero traction would not hold the membrane's force), so the capsule is taken out of the flow
    /// there, a whole element before any point could leave.
    pub fn reaches_outlet(mesh: &Mesh, new: &[[f64; 2]]) -> bool {
        let last_column = mesh.last_column_width();
        new.iter().any(|x| x[0] > mesh.geometry.length_m - last_column)
    }

    /// Takes the capsule out of the flow at `t_s` (s): it no longer moves, loads the fluid or shows in the
    /// diagnostics; its membrane keeps the last positions it had in the channel.
    pub fn leave(&mut self, t_s: f64) {
        self.left_at_s = Some(t_s);
    }

    /// Enclosed area at `t = 0` (m^2).
    pub fn initial_area_m2(&self) -> f64 {
        self.initial_area_m2
    }

    /// The BDF history term `-(a1 X_n + a2 X_{n-1}) / h` (m/s).
    pub fn history_term(&self, a1: f64, a2: f64, h: f64) -> Vec<[f64; 2]> {
        let x = self.membrane.points();
        let prev = self.previous.as_deref().unwrap_or(x);
        x.iter().zip(prev).map(|(x, p)| [-(a1 * x[0] + a2 * p[0]) / h, -(a1 * x[1] + a2 * p[1]) / h]).collect()
    }

    /// Accepts the positions `new` (m) at `t_n + h`, for which the area constraint made up `made_up_m2`:
    /// `X_n` becomes the previous positions, points too close to a wall are moved back (and counted), the
    /// stretch is projected element by element ([`Membrane::relax_within_elements`]) away from the walls (twice
    /// the range of the wall repulsion `contact`), and the membrane is refined for the mesh.
    ///
    /// # Errors
    /// [`Outside`] when a point has left through the inlet or the outlet; the capsule is then unchanged.
    pub fn accept(
        &mut self,
        mesh: &Mesh,
        new: Vec<[f64; 2]>,
        h: f64,
        made_up_m2: f64,
        contact: Option<&WallContact>,
    ) -> Result<(), Outside> {
        let mut confined = Vec::with_capacity(new.len());
        let mut contacts = 0;
        for x in new {
            let (x, moved) = confine(mesh, x)?;
            contacts += u64::from(moved);
            confined.push(x);
        }
        let before = self.membrane.diagnostics().centroid_m;
        let mut previous = self.membrane.replace_points(confined);
        self.wall_contacts += contacts;
        if self.tangential_relaxation {
            // Near a wall the repulsion acts on each point by itself, and the tension steps from segment to
            // segment are what balance its pull along the membrane: they are left as they are there.
            // In element heights, as the distance below.
            let reach = |x: [f64; 2]| contact.map_or(0.0, |c| 2.0 * c.range_in_element_heights(x[0]));
            let element = |x: [f64; 2]| {
                let from_wall = (1.0 - super::location::relative_height(mesh, x).abs()) * 0.5 * mesh.wall_rows();
                (from_wall >= reach(x)).then(|| super::location::element_of(mesh, x))
            };
            self.membrane.relax_within_elements(&element);
        }
        let after = self.membrane.diagnostics().centroid_m;
        self.centroid_velocity_m_per_s = [(after[0] - before[0]) / h, (after[1] - before[1]) / h];
        self.refine(mesh, Some(&mut previous));
        self.restored_area_m2 += made_up_m2;
        self.previous = Some(previous);
        Ok(())
    }

    /// Splits and merges segments for the local element size, carrying `previous` along.
    pub fn refine(&mut self, mesh: &Mesh, previous: Option<&mut Vec<[f64; 2]>>) -> (usize, usize) {
        let size = |x: [f64; 2]| mesh.element_size(super::location::element_of(mesh, x));
        let (hi, lo) = (self.max_segment_fraction, self.min_segment_fraction);
        match previous {
            Some(p) => self.membrane.refine_with(&|x| hi * size(x), &|x| lo * size(x), &mut [p]),
            None => self.membrane.refine(&|x| hi * size(x), &|x| lo * size(x)),
        }
    }

    /// The diagnostics now, with the pressures of the fluid solution `x` of `problem` and the capsule's own
    /// pressure `p_c` (Pa, the constant added inside the membrane, see [`crate::coupling::step`]).
    /// `number` is the capsule's number in the scene, from 1.
    pub fn diagnostics(&self, number: usize, problem: &FluidProblem, x: &[f64], p_c: f64) -> CapsuleDiagnostics {
        let membrane = self.membrane.diagnostics();
        let (inside, outside) = mean_pressures(problem, x, &self.membrane);
        let inside = inside + p_c;
        CapsuleDiagnostics {
            capsule: number,
            area_change_pct: 100.0 * (membrane.area_m2 / self.initial_area_m2 - 1.0),
            membrane,
            centroid_velocity_m_per_s: self.centroid_velocity_m_per_s,
            pressure_inside_pa: inside,
            pressure_outside_pa: outside,
            wall_contacts: self.wall_contacts,
            restored_area_pct: 100.0 * self.restored_area_m2 / self.initial_area_m2,
            through_flow_m2_per_s: self
                .stencils(&problem.mesh)
                .map_or(f64::NAN, |at_points| through_flow(problem, x, self.membrane.points(), &at_points)),
        }
    }

    /// The stencils of the current points, located once for each new set of points.
    ///
    /// # Errors
    /// [`Outside`] for a point outside the mesh.
    pub fn stencils(&self, mesh: &Mesh) -> Result<Vec<Stencil>, Outside> {
        let points = self.membrane.points();
        let mut located = self.located.0.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((nodes, at, stencils)) = located.as_ref() {
            if *nodes == mesh.nodes.len() && at.as_slice() == points {
                return Ok(stencils.clone());
            }
        }
        let stencils = Stencil::of_points(mesh, points)?;
        *located = Some((mesh.nodes.len(), points.to_vec(), stencils.clone()));
        Ok(stencils)
    }
}

/// The flow through a membrane of `points` (m^2/s per unit depth) in the fluid solution `x` of `problem`:
/// `(1/2) sum over segments of integral |(u - U_h) . n| ds` by the 2-point Gauss rule, `U_h` the linear
/// interpolant of the points' own velocities `U(X_k)`. The points move with the fluid, but between them the Q2
/// field may cross the polygon: fluid going in on one side and out on the other while the enclosed area stays
/// what it was. Measured at 5 ms on the paper mesh: at most 0.5% of the flow rate for C4 (segments of an eighth
/// of an element); 40% for a capsule with E = 1 N/m and segments of half an element stopped at the throat's
/// entrance without the grad-div term, the flow passing through it. There the net flux across the polygon is
/// small and this reads the velocity's oscillation along the membrane, a symptom: the flow crosses through the
/// divergence inside the elements the membrane cuts (`crate::coupling::step::grad_div_terms`).
/// `at_points` are the points' stencils.
pub fn through_flow(problem: &FluidProblem, x: &[f64], points: &[[f64; 2]], at_points: &[Stencil]) -> f64 {
    let n = points.len();
    let gauss = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
    let mut samples = Vec::with_capacity(2 * n);
    for k in 0..n {
        let (a, b) = (points[k], points[(k + 1) % n]);
        for g in gauss {
            samples.push([a[0] + g * (b[0] - a[0]), a[1] + g * (b[1] - a[1])]);
        }
    }
    let Ok(at_samples) = Stencil::of_points(&problem.mesh, &samples) else {
        return f64::NAN;
    };
    let own: Vec<[f64; 2]> = at_points.iter().map(|s| s.interpolate(x)).collect();
    let mut flux = 0.0;
    for k in 0..n {
        let (a, b) = (points[k], points[(k + 1) % n]);
        // The segment's normal scaled by its length: the Gauss weights are 1/2 each.
        let normal = [b[1] - a[1], a[0] - b[0]];
        for (q, g) in gauss.iter().enumerate() {
            let u = at_samples[2 * k + q].interpolate(x);
            let (ua, ub) = (own[k], own[(k + 1) % n]);
            let relative = [u[0] - (1.0 - g) * ua[0] - g * ub[0], u[1] - (1.0 - g) * ua[1] - g * ub[1]];
            flux += 0.5 * (relative[0] * normal[0] + relative[1] * normal[1]).abs();
        }
    }
    0.5 * flux
}

/// Area-weighted mean pressures (Pa) at the quadrature points inside `membrane` and outside it, each counting
/// only points at least one local element size away from the membrane (the discontinuous pressure smears the
/// jump over the elements the membrane cuts), and outside only within the membrane's bounding box grown by half
/// its size on every side. NaN when a region has no such point.
fn mean_pressures(problem: &FluidProblem, x: &[f64], membrane: &Membrane) -> (f64, f64) {
    let pts = membrane.points();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in pts {
        for c in 0..2 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    let grow = [0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])];
    let (glo, ghi) = ([lo[0] - grow[0], lo[1] - grow[1]], [hi[0] + grow[0], hi[1] + grow[1]]);
    let first_p = problem.n_velocity_dofs();
    let segments = Segments::new(pts);
    let mut near = Vec::new();
    let (mut pin, mut ain, mut pout, mut aout) = (0.0, 0.0, 0.0, 0.0);
    for e in 0..problem.mesh.elements.len() {
        let qps = problem.element_qp(e);
        let centre = qps[qps.len() / 2].x;
        if centre[0] < glo[0] || centre[0] > ghi[0] || centre[1] < glo[1] || centre[1] > ghi[1] {
            continue;
        }
        let size = problem.mesh.element_size(e);
        // Whole elements first: every quadrature point lies within `reach` of the centre, so an element whose
        // centre is far from the membrane is entirely on one side of it and farther than `size` (one distance
        // and one containment test instead of nine), and one whose centre is near is entirely within `size`.
        let reach = problem.mesh.element_nodes(e).iter().map(|n| dist(*n, centre)).fold(0.0, f64::max);
        // Only the runs within `size + reach` of the centre can come within `size - reach` of it, or within `size`
        // of a quadrature point.
        near.clear();
        near.extend((0..segments.runs.len()).filter(|&k| segments.run_passes(k, centre, |d| d - reach < size)));
        if segments.reaches(centre, |d| d + reach < size, near.iter().copied()) {
            continue;
        }
        let whole =
            (!segments.reaches(centre, |d| d - reach < size, near.iter().copied())).then(|| segments.contains(centre));
        for q in qps {
            let y = q.x;
            if whole.is_none() && segments.reaches(y, |d| d < size, near.iter().copied()) {
                continue;
            }
            let p: f64 = (0..P1_MODES).map(|k| q.psi[k] * x[first_p + P1_MODES * e + k]).sum();
            if whole.unwrap_or_else(|| segments.contains(y)) {
                pin += p * q.jxw;
                ain += q.jxw;
            } else {
                pout += p * q.jxw;
                aout += q.jxw;
            }
        }
    }
    (if ain > 0.0 { pin / ain } else { f64::NAN }, if aout > 0.0 { pout / aout } else { f64::NAN })
}

/// The squared distance (m^2) from `x` to the segment from `a` along `d`, `inv` its inverse squared length.
fn segment_distance2(x: [f64; 2], a: [f64; 2], d: [f64; 2], inv: f64) -> f64 {
    let w = [x[0] - a[0], x[1] - a[1]];
    let t = ((w[0] * d[0] + w[1] * d[1]) * inv).clamp(0.0, 1.0);
    let (ex, ey) = (w[0] - t * d[0], w[1] - t * d[1]);
    ex * ex + ey * ey
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// A closed polygon's segments, each as its start, direction and inverse squared length, grouped in runs of
/// [`SEGMENT_RUN`] with their bounding boxes, for the nearness and containment tests the mean pressures ask for
/// at every step. A run whose box is too far is skipped, and so is a run whose box lies wholly above or below a
/// containment test's ray. Brute force over every segment, the diagnostics took 13% of C4's run.
struct Segments {
    points: Vec<[f64; 2]>,
    segments: Vec<([f64; 2], [f64; 2], f64)>,
    /// Each run's first and last segment (exclusive) and the box of its end points.
    runs: Vec<(usize, usize, [f64; 2], [f64; 2])>,
}

/// Segments per run of [`Segments`].
const SEGMENT_RUN: usize = 8;

impl Segments {
    fn new(pts: &[[f64; 2]]) -> Self {
        let n = pts.len();
        let segments = (0..n)
            .map(|k| {
                let (a, b) = (pts[k], pts[(k + 1) % n]);
                let d = [b[0] - a[0], b[1] - a[1]];
                let len2 = d[0] * d[0] + d[1] * d[1];
                (a, d, if len2 > 0.0 { 1.0 / len2 } else { 0.0 })
            })
            .collect();
        let runs = (0..n)
            .step_by(SEGMENT_RUN)
            .map(|start| {
                let end = (start + SEGMENT_RUN).min(n);
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                for k in start..=end {
                    let p = pts[k % n];
                    for c in 0..2 {
                        lo[c] = lo[c].min(p[c]);
                        hi[c] = hi[c].max(p[c]);
                    }
                }
                (start, end, lo, hi)
            })
            .collect();
        Segments { points: pts.to_vec(), segments, runs }
    }

    /// Whether `near(d)` holds for the distance `d` (m) from `x` to some segment of the runs `among`, for a
    /// `near` that holds for every distance below some bound: the same answer as `near` of the distance to those
    /// runs, since that is the smallest and `near` is monotone, but a run whose box fails `near` is skipped and
    /// the search stops at the first segment that passes.
    fn reaches(&self, x: [f64; 2], near: impl Fn(f64) -> bool, mut among: impl Iterator<Item = usize>) -> bool {
        among.any(|k| {
            let (start, end, ..) = self.runs[k];
            self.run_passes(k, x, &near)
                && self.segments[start..end].iter().any(|&(a, d, inv)| near(segment_distance2(x, a, d, inv).sqrt()))
        })
    }

    /// Whether `near` holds for the distance (m) from `x` to run `k`'s box, a lower bound of its segments'.
    fn run_passes(&self, k: usize, x: [f64; 2], near: impl Fn(f64) -> bool) -> bool {
        let (_, _, lo, hi) = self.runs[k];
        let dx = (lo[0] - x[0]).max(x[0] - hi[0]).max(0.0);
        let dy = (lo[1] - x[1]).max(x[1] - hi[1]).max(0.0);
        near((dx * dx + dy * dy).sqrt())
    }

    /// Whether `x` is inside the polygon: [`crate::membrane::curve::polygon_contains`]'s crossings, counted
    /// over the runs that reach the ray's height only.
    fn contains(&self, x: [f64; 2]) -> bool {
        let n = self.points.len();
        let mut inside = false;
        for &(start, end, lo, hi) in &self.runs {
            // An edge crosses the ray's height only if one end is above it and the other not.
            if lo[1] > x[1] || hi[1] <= x[1] {
                continue;
            }
            for k in start..end {
                let (a, b) = (self.points[k], self.points[(k + 1) % n]);
                if (a[1] > x[1]) != (b[1] > x[1]) {
                    let x_cross = a[0] + (x[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
                    if x[0] < x_cross {
                        inside = !inside;
                    }
                }
            }
        }
        inside
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::curve::polygon_contains;

    /// The runs' boxes only skip work: on a wobbly closed curve of 203 points (not a multiple of the run), the
    /// nearness test turns exactly at the smallest distance over every segment, and the containment test is the
    /// plain crossing count, bit for bit, at points inside, outside, near and on the curve's vertices' heights.
    #[test]
    fn the_segments_runs_give_the_brute_force_nearness_and_containment() {
        let n = 203;
        let pts: Vec<[f64; 2]> = (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                let r = 1e-3 * (1.0 + 0.3 * (5.0 * t).sin());
                [r * t.cos(), 0.6 * r * t.sin()]
            })
            .collect();
        let segments = Segments::new(&pts);
        let brute = |x: [f64; 2]| {
            (0..n)
                .map(|k| {
                    let (a, b) = (pts[k], pts[(k + 1) % n]);
                    let d = [b[0] - a[0], b[1] - a[1]];
                    let len2 = d[0] * d[0] + d[1] * d[1];
                    let inv = if len2 > 0.0 { 1.0 / len2 } else { 0.0 };
                    let w = [x[0] - a[0], x[1] - a[1]];
                    let t = ((w[0] * d[0] + w[1] * d[1]) * inv).clamp(0.0, 1.0);
                    let (ex, ey) = (w[0] - t * d[0], w[1] - t * d[1]);
                    ex * ex + ey * ey
                })
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        };
        let mut inside = 0;
        for i in 0..41 {
            for j in 0..41 {
                let x = [-1.6e-3 + 8e-5 * i as f64, -1.1e-3 + 5.5e-5 * j as f64];
                // The distance to the outline is the bound where the answer turns, to the bit.
                let d = brute(x);
                let all = || 0..segments.runs.len();
                assert!(segments.reaches(x, |s| s <= d, all()) && !segments.reaches(x, |s| s < d, all()), "{x:?}");
                for r in [2e-5, 1e-4, 3e-4] {
                    assert_eq!(segments.reaches(x, |s| s < r, all()), d < r, "{x:?} within {r}");
                }
                assert_eq!(segments.contains(x), polygon_contains(&pts, x), "{x:?}");
                inside += usize::from(segments.contains(x));
            }
        }
        for p in &pts {
            let x = [p[0] - 1e-5, p[1]];
            assert_eq!(segments.contains(x), polygon_contains(&pts, x), "{x:?}");
        }
        assert!(inside > 300 && inside < 1300, "{inside} of 1681 inside");
    }
}
