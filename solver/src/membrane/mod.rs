//! The Lagrangian membrane of one capsule: a closed curve of points carrying their reference arc length, the
//! elastic forces they exert on the fluid, the forces' Jacobian, refinement, and shape diagnostics. No fluid
//! here: the coupling moves [`Membrane::points_mut`] and spreads [`Membrane::forces`].
//!
//! ## Discretisation
//!
//! The capsule is a counter-clockwise closed polygon of `N` points `X_i` (m). Point `i` carries its
//! Lagrangian label `s0_i` (m), the arc length of the reference (initial) outline at that point; the labels
//! increase strictly along the curve and span one reference perimeter `P0`. Segment `i` joins `X_i` and
//! `X_{i+1}` (cyclic) and has the reference length `ΔS_i = s0_{i+1} - s0_i`, the last one wrapping round:
//! `ΔS_{N-1} = P0 + s0_0 - s0_{N-1}`. Its stretch, tension and unit tangent are (paper, eq. 5)
//!
//! `λ_i = |X_{i+1} - X_i| / ΔS_i`,  `T_i = T(λ_i)`,  `t_i = (X_{i+1} - X_i)/|X_{i+1} - X_i|`,
//!
//! with `T(λ)` one of the laws of [`law`].
//!
//! ## Energy and forces
//!
//! The elastic energy per unit depth (J/m) is `E = Σ_i W(λ_i) ΔS_i + E_b`, `W` the strain-energy density
//! (`W' = T`) and `E_b` the bending energy of [`bending`]. The nodal forces (N/m, force per unit depth, each
//! the integral of the force density `f` over its point's share of the curve) are `F_i = -∂E/∂X_i`; the
//! stretching part is
//!
//! `F_i = T_i t_i - T_{i-1} t_{i-1}`,
//!
//! the discrete form of the paper's eq. (4), `f = ∂(T t)/∂s0`. Both parts are invariant under translation and
//! rotation, so the forces add up to zero and exert no torque.
//!
//! ## Jacobian
//!
//! [`Membrane::force_jacobian`] gives `∂F_i/∂X_j` as 2×2 blocks `m[r][c] = ∂F_i[r]/∂X_j[c]` (N/m²). A
//! segment's force `g = T(|d|/ΔS) d/|d|`, `d = X_{i+1} - X_i`, has
//! `∂g/∂d = (T'/ΔS) t tᵀ + (T/|d|)(I - t tᵀ)`, which enters the blocks `(i, i+1)` and `(i+1, i)` with `+` and
//! `(i, i)`, `(i+1, i+1)` with `-`; the bending blocks reach second neighbours.
//!
//! ## Tangential relaxation
//!
//! [`Membrane::relax_within_elements`] ([`relax`]) projects the stretch, element by element, onto what the
//! fluid element's velocity can shape, relabelling the reference without moving a point: below an element the
//! fluid cannot relax a tension pattern, a real membrane does so at once.
//!
//! ## Refinement
//!
//! [`Membrane::refine`] splits segments that have grown too long, inserting a point at the reference midpoint
//! `(s0_i + s0_{i+1})/2` positioned by the 4-point interpolatory rule
//! `(-X_{i-1} + 9X_i + 9X_{i+1} - X_{i+2})/16`, and merges points whose segments have become too short.
//! Because each segment's energy `W(λ) ΔS` depends on its reference length, splitting at the reference
//! midpoint keeps the discrete energy consistent (it changes by `O(1/N²)` on a smooth curve).

pub mod bending;
pub mod curve;
pub mod diagnostics;
pub mod law;
mod refine;
pub mod relax;

use std::collections::BTreeMap;

pub use diagnostics::MembraneDiagnostics;
pub use law::{StretchLaw, TensionLaw};
pub use refine::MIN_POINTS;

use crate::scene::{self, CapsuleSpec};
use curve::{add, mat_axpy, norm, outer, scale, sub, Mat2, IDENTITY};

/// One 2×2 block of the force Jacobian: `(i, j, m)` with `m[r][c] = ∂F_i[r]/∂X_j[c]` (N/m²).
pub type JacobianBlock = (usize, usize, [[f64; 2]; 2]);

/// The Lagrangian membrane of one capsule.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Membrane {
    /// Current positions `X_i` (m), counter-clockwise.
    points: Vec<[f64; 2]>,
    /// Reference arc-length labels `s0_i` (m), strictly increasing, spanning less than one reference perimeter.
    reference: Vec<f64>,
    /// Reference perimeter `P0` (m).
    reference_perimeter: f64,
    /// Tension law, with its modulus.
    law: StretchLaw,
    /// Bending modulus `k_b` (N·m).
    bending_modulus_n_m: f64,
    /// Spontaneous curvature `c0` (1/m).
    spontaneous_curvature_per_m: f64,
}

impl Membrane {
    /// The membrane of a scene's capsule: `spec.points.initial` points on the rest outline (m), which is also
    /// the reference configuration (`s0` its cumulative arc length), with the scene's law, modulus, bending
    /// modulus and spontaneous curvature.
    ///
    /// # Panics
    /// As [`Membrane::new`], e.g. for fewer than 3 points; a validated scene has at least 8.
    pub fn from_spec(spec: &CapsuleSpec) -> Membrane {
        let points = spec.shape.outline_m(spec.centre_m(), spec.points.initial);
        let m = &spec.membrane;
        Membrane::with_law(points, StretchLaw::from_spec(m), m.bending_modulus_n_m, m.spontaneous_curvature_per_m())
    }

    /// A membrane whose reference configuration is `points` (m) itself, so that every stretch is 1:
    /// tension law `law` with modulus `modulus_n_per_m` (N/m), bending modulus `bending_modulus_n_m` (N·m),
    /// spontaneous curvature `spontaneous_curvature_per_m` (1/m).
    ///
    /// # Panics
    /// With fewer than 3 points, or two consecutive points at the same place.
    pub fn new(
        points: Vec<[f64; 2]>,
        law: scene::MembraneLawKind,
        modulus_n_per_m: f64,
        bending_modulus_n_m: f64,
        spontaneous_curvature_per_m: f64,
    ) -> Membrane {
        Membrane::with_law(
            points,
            StretchLaw::new(law, modulus_n_per_m),
            bending_modulus_n_m,
            spontaneous_curvature_per_m,
        )
    }

    /// As [`Membrane::new`], with the law given whole.
    ///
    /// # Panics
    /// With fewer than 3 points, or two consecutive points at the same place.
    pub fn with_law(
        points: Vec<[f64; 2]>,
        law: StretchLaw,
        bending_modulus_n_m: f64,
        spontaneous_curvature_per_m: f64,
    ) -> Membrane {
        let lengths = curve::segment_lengths(&points);
        let mut reference = Vec::with_capacity(points.len());
        let mut s = 0.0;
        for l in &lengths {
            reference.push(s);
            s += l;
        }
        Membrane::from_parts(points, reference, s, law, bending_modulus_n_m, spontaneous_curvature_per_m)
    }

    /// A membrane from its full state, e.g. a checkpoint: positions (m), reference labels `s0_i` (m) and
    /// reference perimeter `P0` (m).
    ///
    /// # Panics
    /// With fewer than 3 points, a reference of another length, labels not strictly increasing, or labels
    /// spanning one perimeter or more.
    pub fn from_parts(
        points: Vec<[f64; 2]>,
        reference: Vec<f64>,
        reference_perimeter: f64,
        law: StretchLaw,
        bending_modulus_n_m: f64,
        spontaneous_curvature_per_m: f64,
    ) -> Membrane {
        assert!(points.len() >= 3, "a membrane needs at least 3 points, got {}", points.len());
        assert_eq!(points.len(), reference.len(), "one reference label per point");
        assert!(
            reference.windows(2).all(|w| w[1] > w[0]),
            "reference labels must increase strictly (are two consecutive points at the same place?)"
        );
        let span = reference[reference.len() - 1] - reference[0];
        assert!(
            reference_perimeter > span,
            "the reference perimeter {reference_perimeter} m must exceed the labels' span {span} m"
        );
        Membrane { points, reference, reference_perimeter, law, bending_modulus_n_m, spontaneous_curvature_per_m }
    }

    /// Current positions `X_i` (m).
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Current positions `X_i` (m), to be moved by the fluid. The number of points can change only through
    /// [`Membrane::refine`].
    pub fn points_mut(&mut self) -> &mut [[f64; 2]] {
        &mut self.points
    }

    /// Replaces the positions by `points` (m), one per point, and returns the old ones.
    ///
    /// # Panics
    /// When `points` does not have one entry per point.
    pub fn replace_points(&mut self, points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
        assert_eq!(points.len(), self.points.len(), "one position per point");
        std::mem::replace(&mut self.points, points)
    }

    /// Number of points `N`.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a membrane has at least 3 points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Reference arc-length labels `s0_i` (m), strictly increasing.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// Reference perimeter `P0` (m).
    pub fn reference_perimeter(&self) -> f64 {
        self.reference_perimeter
    }

    /// The tension law.
    pub fn law(&self) -> StretchLaw {
        self.law
    }

    /// Elastic modulus `E` (N/m).
    pub fn modulus_n_per_m(&self) -> f64 {
        self.law.modulus_n_per_m()
    }

    /// Bending modulus `k_b` (N·m).
    pub fn bending_modulus_n_m(&self) -> f64 {
        self.bending_modulus_n_m
    }

    /// Spontaneous curvature `c0` (1/m).
    pub fn spontaneous_curvature_per_m(&self) -> f64 {
        self.spontaneous_curvature_per_m
    }

    /// Reference length `ΔS_i` of segment `i` (m).
    pub fn segment_reference_length(&self, i: usize) -> f64 {
        let n = self.len();
        if i + 1 < n {
            self.reference[i + 1] - self.reference[i]
        } else {
            self.reference_perimeter + self.reference[0] - self.reference[n - 1]
        }
    }

    /// Reference lengths `ΔS_i` of all segments (m); they add up to `P0`.
    pub fn segment_reference_lengths(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.segment_reference_length(i)).collect()
    }

    /// Current lengths `|X_{i+1} - X_i|` of all segments (m).
    pub fn segment_lengths(&self) -> Vec<f64> {
        curve::segment_lengths(&self.points)
    }

    /// Stretches `λ_i` of all segments (dimensionless).
    pub fn stretches(&self) -> Vec<f64> {
        self.segment_lengths().iter().enumerate().map(|(i, l)| l / self.segment_reference_length(i)).collect()
    }

    /// Tensions `T_i = T(λ_i)` of all segments (N/m).
    pub fn segment_tensions(&self) -> Vec<f64> {
        self.stretches().into_iter().map(|lambda| self.law.tension(lambda)).collect()
    }

    /// Whether bending terms are present (`k_b ≠ 0`).
    fn bends(&self) -> bool {
        self.bending_modulus_n_m != 0.0
    }

    /// Stretching energy `Σ W(λ_i) ΔS_i` (J/m, per unit depth).
    pub fn stretching_energy(&self) -> f64 {
        self.stretches()
            .iter()
            .enumerate()
            .map(|(i, &lambda)| self.law.energy_density(lambda) * self.segment_reference_length(i))
            .sum()
    }

    /// Bending energy `E_b` (J/m, per unit depth); 0 without bending stiffness.
    pub fn bending_energy(&self) -> f64 {
        if self.bends() {
            bending::energy(&self.points, self.bending_modulus_n_m, self.spontaneous_curvature_per_m)
        } else {
            0.0
        }
    }

    /// Total elastic energy `E = Σ W(λ_i) ΔS_i + E_b` (J/m, per unit depth).
    pub fn elastic_energy(&self) -> f64 {
        self.stretching_energy() + self.bending_energy()
    }

    /// Nodal forces `F_i = -∂E/∂X_i` (N/m, force per unit depth) that the membrane exerts on the fluid.
    pub fn forces(&self) -> Vec<[f64; 2]> {
        let mut f = vec![[0.0; 2]; self.len()];
        self.add_forces(&mut f);
        f
    }

    /// Adds the nodal forces (N/m) to `out`, which must have one entry per point.
    ///
    /// # Panics
    /// When `out.len() != self.len()`.
    pub fn add_forces(&self, out: &mut [[f64; 2]]) {
        let n = self.len();
        assert_eq!(out.len(), n, "one force per point");
        for i in 0..n {
            let j = (i + 1) % n;
            let d = sub(self.points[j], self.points[i]);
            let l = norm(d);
            let tension = self.law.tension(l / self.segment_reference_length(i));
            let g = scale(tension / l, d);
            out[i] = add(out[i], g);
            out[j] = sub(out[j], g);
        }
        if self.bends() {
            bending::add_forces(&self.points, self.bending_modulus_n_m, self.spontaneous_curvature_per_m, out);
        }
    }

    /// The force Jacobian `∂F_i/∂X_j` (N/m²) as 2×2 blocks `(i, j, m)`, `m[r][c] = ∂F_i[r]/∂X_j[c]`, each pair
    /// `(i, j)` at most once, sorted by `i` then `j`. It is symmetric (`m(j, i) = m(i, j)ᵀ`), being minus the
    /// Hessian of the energy.
    pub fn force_jacobian(&self) -> Vec<JacobianBlock> {
        let n = self.len();
        let mut blocks: BTreeMap<(usize, usize), Mat2> = BTreeMap::new();
        for i in 0..n {
            let j = (i + 1) % n;
            let d = sub(self.points[j], self.points[i]);
            let l = norm(d);
            let ds = self.segment_reference_length(i);
            let lambda = l / ds;
            let t = scale(1.0 / l, d);
            let tt = outer(t, t);
            // ∂g/∂d = (T'/ΔS) t tᵀ + (T/l)(I - t tᵀ).
            let (k_axial, k_lateral) = (self.law.stiffness(lambda) / ds, self.law.tension(lambda) / l);
            let mut k = scale_mat(k_lateral, &IDENTITY);
            mat_axpy(&mut k, k_axial - k_lateral, &tt);
            for (a, b, s) in [(i, j, 1.0), (j, i, 1.0), (i, i, -1.0), (j, j, -1.0)] {
                mat_axpy(blocks.entry((a, b)).or_insert([[0.0; 2]; 2]), s, &k);
            }
        }
        if self.bends() {
            bending::add_jacobian(
                &self.points,
                self.bending_modulus_n_m,
                self.spontaneous_curvature_per_m,
                &mut blocks,
            );
        }
        blocks.into_iter().map(|((i, j), m)| (i, j, m)).collect()
    }

    /// Signed enclosed area (m², positive counter-clockwise), by the shoelace formula.
    pub fn enclosed_area(&self) -> f64 {
        curve::signed_area(&self.points)
    }

    /// Current perimeter (m).
    pub fn perimeter(&self) -> f64 {
        curve::perimeter(&self.points)
    }

    /// Whether the point `x` (m) lies inside the membrane (crossing rule).
    pub fn contains(&self, x: [f64; 2]) -> bool {
        curve::polygon_contains(&self.points, x)
    }

    /// Area, perimeter, centroid, Taylor deformation and tension range of the membrane now.
    pub fn diagnostics(&self) -> MembraneDiagnostics {
        diagnostics::diagnose(&self.points, &self.segment_tensions())
    }
}

fn scale_mat(s: f64, m: &Mat2) -> Mat2 {
    m.map(|row| row.map(|x| s * x))
}

#[cfg(test)]
mod tests;
