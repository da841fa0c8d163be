//! Tests of the membrane as a whole: forces against the energy, the Jacobian against the forces, invariances,
//! the discrete Laplace law, bending limits, refinement, diagnostics and construction from a scene.

use std::f64::consts::PI;

use super::curve::cross;
use super::*;
use crate::scene::MembraneLawKind as Kind;

const KINDS: [Kind; 3] = [Kind::Paper, Kind::Hookean, Kind::NeoHookean];
const R: f64 = 1.5e-4;
const E: f64 = 0.05;

fn circle(r: f64, n: usize) -> Vec<[f64; 2]> {
    ellipse(r, r, 0.0, n)
}

fn ellipse(a: f64, b: f64, angle: f64, n: usize) -> Vec<[f64; 2]> {
    let (s, c) = angle.sin_cos();
    (0..n)
        .map(|k| {
            let t = 2.0 * PI * k as f64 / n as f64;
            let (u, v) = (a * t.cos(), b * t.sin());
            [3e-4 + c * u - s * v, -1e-4 + s * u + c * v]
        })
        .collect()
}

/// A deterministic pseudo-random number in [-1, 1).
fn noise(k: usize) -> f64 {
    let mut x = (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// A membrane with an ellipse as reference, moved to a randomly perturbed, stretched and rotated ellipse.
fn perturbed(kind: Kind, kb: f64, c0: f64, n: usize) -> Membrane {
    let mut m = Membrane::new(ellipse(R, 0.7 * R, 0.3, n), kind, E, kb, c0);
    let deformed = ellipse(1.15 * R, 0.75 * R, 0.5, n);
    for (k, x) in m.points_mut().iter_mut().enumerate() {
        *x = [deformed[k][0] + 0.03 * R * noise(2 * k), deformed[k][1] + 0.03 * R * noise(2 * k + 1)];
    }
    m
}

fn max_abs(v: &[[f64; 2]]) -> f64 {
    v.iter().flatten().fold(0.0, |a, &b| a.max(b.abs()))
}

fn fd_forces(m: &Membrane) -> Vec<[f64; 2]> {
    let h = 1e-6 * R;
    let mut probe = m.clone();
    (0..m.len())
        .map(|i| {
            std::array::from_fn(|c| {
                let x0 = probe.points()[i][c];
                probe.points_mut()[i][c] = x0 + h;
                let ep = probe.elastic_energy();
                probe.points_mut()[i][c] = x0 - h;
                let em = probe.elastic_energy();
                probe.points_mut()[i][c] = x0;
                -(ep - em) / (2.0 * h)
            })
        })
        .collect()
}

#[test]
fn forces_are_minus_the_energy_gradient() {
    let kb = E * R * R;
    for kind in KINDS {
        for (kb, c0) in [(0.0, 0.0), (kb, 0.0), (kb, 0.8 / R)] {
            let m = perturbed(kind, kb, c0, 20);
            let f = m.forces();
            let fd = fd_forces(&m);
            let scale = max_abs(&f);
            for i in 0..m.len() {
                for c in 0..2 {
                    assert!(
                        (f[i][c] - fd[i][c]).abs() < 1e-6 * scale,
                        "{kind:?} kb {kb} c0 {c0} point {i}: {:?} vs {:?}",
                        f[i],
                        fd[i]
                    );
                }
            }
        }
    }
}

#[test]
fn bending_alone_matches_its_energy() {
    let m = Membrane::new(ellipse(R, 0.6 * R, 0.2, 16), Kind::Hookean, 0.0, 1e-12, 0.0);
    let f = m.forces();
    let fd = fd_forces(&m);
    let scale = max_abs(&f);
    assert!(scale > 0.0);
    for i in 0..m.len() {
        for c in 0..2 {
            assert!((f[i][c] - fd[i][c]).abs() < 1e-6 * scale, "{i}: {:?} vs {:?}", f[i], fd[i]);
        }
    }
}

#[test]
#[allow(clippy::needless_range_loop)] // dense (i, j, r, c) indexing reads best here
fn jacobian_is_the_derivative_of_the_forces() {
    for kind in KINDS {
        for (kb, c0) in [(0.0, 0.0), (E * R * R, 0.5 / R)] {
            let m = perturbed(kind, kb, c0, 12);
            let n = m.len();
            let blocks = m.force_jacobian();
            let mut dense = vec![[[0.0; 2]; 2]; n * n];
            for w in blocks.windows(2) {
                assert!((w[0].0, w[0].1) < (w[1].0, w[1].1), "sorted, unique");
            }
            for &(i, j, b) in &blocks {
                dense[i * n + j] = b;
            }
            let h = 1e-7 * R;
            let mut probe = m.clone();
            let mut fd = vec![[[0.0; 2]; 2]; n * n];
            for j in 0..n {
                for c in 0..2 {
                    let x0 = probe.points()[j][c];
                    probe.points_mut()[j][c] = x0 + h;
                    let fp = probe.forces();
                    probe.points_mut()[j][c] = x0 - h;
                    let fm = probe.forces();
                    probe.points_mut()[j][c] = x0;
                    for (i, (fp, fm)) in fp.iter().zip(&fm).enumerate() {
                        for r in 0..2 {
                            fd[i * n + j][r][c] = (fp[r] - fm[r]) / (2.0 * h);
                        }
                    }
                }
            }
            let scale = dense.iter().flatten().flatten().fold(0.0f64, |a, &b| a.max(b.abs()));
            for i in 0..n {
                for j in 0..n {
                    let (a, b) = (dense[i * n + j], fd[i * n + j]);
                    for r in 0..2 {
                        for c in 0..2 {
                            assert!(
                                (a[r][c] - b[r][c]).abs() < 1e-6 * scale,
                                "{kind:?} kb {kb} block ({i}, {j}): {a:?} vs {b:?}"
                            );
                            assert!((a[r][c] - dense[j * n + i][c][r]).abs() < 1e-9 * scale, "symmetric");
                        }
                    }
                }
            }
            // Neighbours only without bending; second neighbours with it.
            let reach = if kb == 0.0 { 1 } else { 2 };
            assert!(blocks.iter().all(|&(i, j, _)| {
                let d = (i + n - j) % n;
                d.min(n - d) <= reach
            }));
        }
    }
}

#[test]
fn forces_have_no_resultant_and_no_torque() {
    for kind in KINDS {
        for kb in [0.0, E * R * R] {
            let m = perturbed(kind, kb, 0.3 / R, 30);
            let f = m.forces();
            let scale = max_abs(&f) * m.len() as f64;
            let sum = f.iter().fold([0.0, 0.0], |a, b| [a[0] + b[0], a[1] + b[1]]);
            let torque: f64 = m.points().iter().zip(&f).map(|(x, f)| cross(*x, *f)).sum();
            assert!(sum[0].abs() < 1e-12 * scale && sum[1].abs() < 1e-12 * scale, "{kind:?}: {sum:?}");
            // Torque about the origin, 4e-4 m away: compare against |X| |F|.
            assert!(torque.abs() < 1e-12 * scale * 5e-4, "{kind:?}: {torque}");
        }
    }
}

#[test]
fn paper_circle_obeys_the_discrete_laplace_law() {
    let mut previous = f64::INFINITY;
    for n in [32, 64, 128] {
        let m = Membrane::new(circle(R, n), Kind::Paper, E, 0.0, 0.0);
        for t in m.segment_tensions() {
            assert!((t - E).abs() < 1e-12 * E, "T = E in the reference state");
        }
        let f = m.forces();
        let centre = m.diagnostics().centroid_m;
        let mut inward = 0.0;
        for (x, f) in m.points().iter().zip(&f) {
            let r = [x[0] - centre[0], x[1] - centre[1]];
            let radial = (r[0] * f[0] + r[1] * f[1]) / R;
            let magnitude = f[0].hypot(f[1]);
            assert!(radial < 0.0 && (radial.abs() / magnitude - 1.0).abs() < 1e-9, "inward");
            assert!((magnitude / (2.0 * E * (PI / n as f64).sin()) - 1.0).abs() < 1e-9);
            inward -= radial;
        }
        // Total inward force over the circumference: T/R, up to O(1/N²).
        let per_length = inward / (2.0 * PI * R);
        let error = (per_length / (E / R) - 1.0).abs();
        assert!(error < 2.0 * PI * PI / (6.0 * (n * n) as f64), "N = {n}: {error}");
        assert!(error < previous / 3.5, "second order");
        previous = error;
    }
}

#[test]
fn hookean_circle_at_rest_and_stretched() {
    let mut m = Membrane::new(circle(R, 48), Kind::Hookean, E, 0.0, 0.0);
    assert!(max_abs(&m.forces()) < 1e-12 * E);
    assert!(m.elastic_energy().abs() < 1e-30);
    let c = [3e-4, -1e-4];
    for x in m.points_mut() {
        *x = [c[0] + 1.1 * (x[0] - c[0]), c[1] + 1.1 * (x[1] - c[1])];
    }
    for t in m.segment_tensions() {
        assert!((t - 0.1 * E).abs() < 1e-12 * E, "{t}");
    }
    let d = m.diagnostics();
    assert!((d.max_tension_n_per_m - 0.1 * E).abs() < 1e-12 * E);
    assert!((d.min_tension_n_per_m - 0.1 * E).abs() < 1e-12 * E);
}

#[test]
fn neo_hookean_circle_at_rest_has_no_force() {
    let m = Membrane::new(circle(R, 48), Kind::NeoHookean, E, 0.0, 0.0);
    assert!(max_abs(&m.forces()) < 1e-12 * E);
}

#[test]
fn bending_of_a_circle() {
    let kb = 1e-12;
    // With c0 = 1/R the force vanishes up to the discretisation, O(1/N²) of the c0 = 0 force.
    let n = 200;
    let free = Membrane::new(circle(R, n), Kind::Hookean, 0.0, kb, 0.0);
    let spontaneous = Membrane::new(circle(R, n), Kind::Hookean, 0.0, kb, 1.0 / R);
    let ratio = max_abs(&spontaneous.forces()) / max_abs(&free.forces());
    assert!(ratio < PI * PI / (n * n) as f64, "{ratio}");
    // With c0 the discrete curvature θ/l it vanishes up to round-off (θ/l - c0 cancels to ~1e-13).
    let discrete = (2.0 * PI / n as f64) / (2.0 * R * (PI / n as f64).sin());
    let exact = Membrane::new(circle(R, n), Kind::Hookean, 0.0, kb, discrete);
    assert!(
        max_abs(&exact.forces()) < 1e-6 * max_abs(&free.forces()),
        "{} vs {}",
        max_abs(&exact.forces()),
        max_abs(&free.forces())
    );
    for c in bending::curvatures(exact.points()) {
        assert!((c / discrete - 1.0).abs() < 1e-9);
    }
    // Without spontaneous curvature the energy tends to π k_b / R, and bending pulls the circle outwards.
    for n in [64, 256] {
        let m = Membrane::new(circle(R, n), Kind::Hookean, 0.0, kb, 0.0);
        let e = m.elastic_energy();
        assert!((e / (PI * kb / R) - 1.0).abs() < 1e-2, "N = {n}: {e}");
        let x = m.points()[0];
        let f = m.forces()[0];
        assert!(f[0] * (x[0] - 3e-4) + f[1] * (x[1] + 1e-4) > 0.0, "outward");
    }
    // A convex counter-clockwise curve turns left.
    assert!(bending::turning_angles(free.points()).iter().all(|&t| t > 0.0));
}

#[test]
fn refining_a_circle() {
    let n0 = 24;
    let mut m = Membrane::new(circle(R, n0), Kind::Paper, E, 0.0, 0.0);
    let a0 = m.enclosed_area();
    let p = m.perimeter();
    let (inserted, removed) = m.refine(&|_| p / 100.0, &|_| 0.0);
    assert_eq!(removed, 0);
    assert_eq!(m.len(), n0 + inserted);
    assert!(m.len() >= 100, "{}", m.len());
    assert!(m.segment_lengths().iter().all(|&l| l <= p / 100.0));
    let a1 = m.enclosed_area();
    assert!(a1 >= a0, "the interpolant does not cut the area");
    // The 24-gon holds 1.14% less than the circle; points on the smooth interpolant recover the circle's area
    // (0.03% short at 192 points), where chord midpoints would keep the 24-gon's.
    assert!((a1 / (PI * R * R) - 1.0).abs() < 1e-3, "{a0} -> {a1}");
    assert!(m.reference().windows(2).all(|w| w[1] > w[0]));
    let total: f64 = m.segment_reference_lengths().iter().sum();
    assert!((total / m.reference_perimeter() - 1.0).abs() < 1e-12);
    // The new points lie close to the circle.
    let c = m.diagnostics().centroid_m;
    for x in m.points() {
        assert!(((x[0] - c[0]).hypot(x[1] - c[1]) / R - 1.0).abs() < 2e-3);
    }

    // Coarsening with a large min_len: fewer points, never below MIN_POINTS.
    let before = m.len();
    let (inserted, removed) = m.refine(&|_| 10.0 * p, &|_| p);
    assert_eq!(inserted, 0);
    assert!(removed > 0 && m.len() == before - removed);
    assert_eq!(m.len(), MIN_POINTS);
    assert!(m.reference().windows(2).all(|w| w[1] > w[0]));
    let total: f64 = m.segment_reference_lengths().iter().sum();
    assert!((total / m.reference_perimeter() - 1.0).abs() < 1e-12);

    // A moderate min_len removes some points, respecting max_len for the merged segments.
    let mut m = Membrane::new(circle(R, 200), Kind::Paper, E, 0.0, 0.0);
    let seg = m.segment_lengths()[0];
    let (_, removed) = m.refine(&|_| 2.5 * seg, &|_| 1.5 * seg);
    assert!(removed > 0 && m.len() < 200 && m.len() >= 80, "{}", m.len());
    assert!(m.segment_lengths().iter().all(|&l| l <= 2.5 * seg));
}

#[test]
fn refining_a_stretched_circle_keeps_its_energy() {
    for kind in [Kind::Paper, Kind::Hookean] {
        let mut previous = f64::INFINITY;
        for n in [16, 32, 64] {
            let mut m = Membrane::new(circle(R, n), kind, E, 0.0, 0.0);
            let c = [3e-4, -1e-4];
            for x in m.points_mut() {
                *x = [c[0] + 1.2 * (x[0] - c[0]), c[1] + 1.2 * (x[1] - c[1])];
            }
            let e0 = m.elastic_energy();
            let seg = m.segment_lengths()[0];
            let (inserted, _) = m.refine(&|_| 0.9 * seg, &|_| 0.0);
            assert_eq!(inserted, n);
            let change = (m.elastic_energy() / e0 - 1.0).abs();
            // Paper: 1/cos²(π/2N) - 1 ≈ π²/(4N²); Hookean: λ - 1 = 0.2 grows by 1.2 π²/(8N²), so ≈ 1.5π²/N².
            assert!(change < 16.0 / (n * n) as f64, "{kind:?} N = {n}: {change}");
            assert!(change < previous / 3.5, "{kind:?} N = {n}: {change} after {previous}");
            previous = change;
        }
    }
}

#[test]
fn refining_the_wrapping_segment_and_point_zero() {
    let mut m = Membrane::new(circle(R, 10), Kind::Hookean, E, 0.0, 0.0);
    let last = m.segment_lengths()[9];
    let p0 = m.points()[0];
    // Only segments near point 0 are too long.
    let (inserted, _) = m.refine(
        &|x| {
            if (x[0] - p0[0]).hypot(x[1] - p0[1]) < 0.7 * last {
                0.6 * last
            } else {
                1.0
            }
        },
        &|_| 0.0,
    );
    assert_eq!(inserted, 2);
    assert!(m.reference().windows(2).all(|w| w[1] > w[0]));
    let total: f64 = m.segment_reference_lengths().iter().sum();
    assert!((total / m.reference_perimeter() - 1.0).abs() < 1e-12);
    // Merging away point 0 keeps the labels consistent.
    let mut m = Membrane::new(circle(R, 12), Kind::Hookean, E, 0.0, 0.0);
    let seg = m.segment_lengths()[0];
    let (_, removed) = m.refine(&|_| 1.0, &|x| {
        if (x[0] - p0[0]).hypot(x[1] - p0[1]) < 0.1 * seg {
            2.0 * seg
        } else {
            0.0
        }
    });
    assert_eq!((removed, m.len()), (1, 11));
    assert!(m.reference()[0] > 0.0);
    let total: f64 = m.segment_reference_lengths().iter().sum();
    assert!((total / m.reference_perimeter() - 1.0).abs() < 1e-12);
    // The merged segment's reference length is the sum of the two.
    let ds = m.segment_reference_lengths();
    assert!((ds[10] / (2.0 * ds[0]) - 1.0).abs() < 1e-12, "{ds:?}");
    assert!(max_abs(&m.forces()) > 0.0, "the merged chord is shorter than its reference");
}

#[test]
fn diagnostics_of_circle_and_ellipse() {
    let n = 2000;
    let m = Membrane::new(circle(R, n), Kind::Paper, E, 0.0, 0.0);
    let d = m.diagnostics();
    assert!((d.area_m2 / (PI * R * R) - 1.0).abs() < 1e-5);
    assert!((d.perimeter_m / (2.0 * PI * R) - 1.0).abs() < 1e-5);
    assert_eq!(d.area_m2, m.enclosed_area());
    assert!(d.taylor_deformation.abs() < 1e-9);
    assert_eq!(d.points, n);
    let (a, b) = (R, 0.5 * R);
    let m = Membrane::new(ellipse(a, b, 0.7, n), Kind::Paper, E, 0.0, 0.0);
    let d = m.diagnostics();
    assert!((d.area_m2 / (PI * a * b) - 1.0).abs() < 1e-5);
    assert!((d.taylor_deformation - (a - b) / (a + b)).abs() < 1e-3);
    assert!((d.inclination_rad - 0.7).abs() < 1e-6);
    let c = [3e-4, -1e-4];
    assert!((d.centroid_m[0] - c[0]).abs() < 1e-12 && (d.centroid_m[1] - c[1]).abs() < 1e-12);
    assert!(m.contains(c));
    assert!(m.contains([c[0] + 0.9 * a * 0.7f64.cos(), c[1] + 0.9 * a * 0.7f64.sin()]));
    assert!(!m.contains([c[0] + 1.1 * a * 0.7f64.cos(), c[1] + 1.1 * a * 0.7f64.sin()]));
    assert!(!m.contains([c[0] - 1.1 * b * 0.7f64.sin(), c[1] + 1.1 * b * 0.7f64.cos()]));
    assert!(m.contains([c[0] - 0.9 * b * 0.7f64.sin(), c[1] + 0.9 * b * 0.7f64.cos()]));
    assert!(!m.contains([1.0, 1.0]));
}

#[test]
fn from_spec_builds_the_scene_capsule() {
    let json = r#"{
        "shape": { "kind": "circle", "diameter_mm": 0.3 },
        "centre_mm": [0.6, 0.05],
        "membrane": { "law": "hookean", "modulus_n_per_m": 0.02, "bending_modulus_n_m": 1e-12,
                      "spontaneous_curvature_per_mm": 2.0 },
        "points": { "initial": 64 }
    }"#;
    let spec: crate::scene::CapsuleSpec = serde_json::from_str(json).unwrap();
    let m = Membrane::from_spec(&spec);
    assert_eq!(m.len(), 64);
    let r = 0.15e-3;
    let n = 64.0;
    let polygon = 0.5 * n * r * r * (2.0 * PI / n).sin();
    assert!((m.enclosed_area() / polygon - 1.0).abs() < 1e-12);
    assert!((m.enclosed_area() / spec.shape.area_m2() - 1.0).abs() < 2e-3);
    assert!(m.stretches().iter().all(|&l| (l - 1.0).abs() < 1e-12));
    assert!(m.reference()[0] == 0.0);
    assert!((m.reference_perimeter() - m.perimeter()).abs() < 1e-18);
    assert_eq!(m.law(), StretchLaw::Hookean { modulus_n_per_m: 0.02 });
    assert_eq!(m.modulus_n_per_m(), 0.02);
    assert_eq!(m.bending_modulus_n_m(), 1e-12);
    assert!((m.spontaneous_curvature_per_m() - 2000.0).abs() < 1e-9);
    let c = m.diagnostics().centroid_m;
    assert!((c[0] - 0.6e-3).abs() < 1e-15 && (c[1] - 0.05e-3).abs() < 1e-15);
    assert!(m.contains(spec.centre_m()));
    // The default law is the paper's, tension E at rest.
    let spec: crate::scene::CapsuleSpec = serde_json::from_str(
        r#"{"shape": {"kind": "biconcave", "diameter_mm": 0.0078}, "centre_mm": [0.5, 0.0],
            "membrane": {"modulus_n_per_m": 5e-6}}"#,
    )
    .unwrap();
    let m = Membrane::from_spec(&spec);
    assert_eq!(m.len(), 24);
    assert!(m.segment_tensions().iter().all(|&t| (t - 5e-6).abs() < 1e-18));
    assert!(m.enclosed_area() > 0.0);
}

#[test]
#[should_panic(expected = "at least 3 points")]
fn too_few_points_panic() {
    let _ = Membrane::new(vec![[0.0, 0.0], [1.0, 0.0]], Kind::Paper, E, 0.0, 0.0);
}
