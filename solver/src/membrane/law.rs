//! Tension laws: the membrane tension `T(λ)` (N/m) as a function of the stretch `λ = |∂X/∂s0|`
//! (dimensionless), with its derivative `dT/dλ` (N/m) and the strain-energy density `W(λ)` (J/m² per unit
//! reference length and unit depth) whose derivative is the tension, `W'(λ) = T(λ)`.
//!
//! | law | `T(λ)` | `W(λ)` | `dT/dλ` |
//! | --- | --- | --- | --- |
//! | [`StretchLaw::Paper`] (eq. 5 of the paper) | `E λ` | `E λ²/2` | `E` |
//! | [`StretchLaw::Hookean`] | `E (λ - 1)` | `E (λ - 1)²/2` | `E` |
//! | [`StretchLaw::NeoHookean`] | `(E/4)(λ - λ⁻³)` | `(E/8)(λ² + λ⁻² - 2)` | `(E/4)(1 + 3λ⁻⁴)` |
//!
//! The paper's law has zero rest length: the membrane is under tension `E` in its reference state, so a capsule
//! released in still fluid shrinks. The Hookean and neo-Hookean laws are stress-free at `λ = 1`; the neo-Hookean
//! one is scaled so that its small-strain modulus `dT/dλ(1)` is `E`, and softens to `E/4` at large stretch.

use crate::scene::{MembraneLawKind as LawKind, MembraneSpec};

/// A membrane tension law `T(λ)`.
pub trait TensionLaw {
    /// Tension `T` (N/m) at stretch `lambda` (dimensionless, > 0).
    fn tension(&self, lambda: f64) -> f64;
    /// Tangent modulus `dT/dλ` (N/m) at stretch `lambda`.
    fn stiffness(&self, lambda: f64) -> f64;
    /// Strain-energy density `W` (J/m² = N/m, per unit reference length and unit depth) at stretch `lambda`,
    /// with `dW/dλ = T`.
    fn energy_density(&self, lambda: f64) -> f64;
}

/// The tension laws the scene can select, each with its modulus `E` (N/m).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum StretchLaw {
    /// The paper's eq. (5), `T = E λ`.
    Paper {
        /// Elastic modulus `E` (N/m).
        modulus_n_per_m: f64,
    },
    /// `T = E (λ - 1)`.
    Hookean {
        /// Elastic modulus `E` (N/m).
        modulus_n_per_m: f64,
    },
    /// `T = (E/4)(λ - λ⁻³)`, small-strain modulus `E`.
    NeoHookean {
        /// Small-strain elastic modulus `E` (N/m).
        modulus_n_per_m: f64,
    },
}

impl StretchLaw {
    /// True when the nodal forces are linear in the positions: the paper's law, whose tension `E λ` makes each
    /// segment a zero-rest-length spring.
    pub fn is_linear(&self) -> bool {
        matches!(self, StretchLaw::Paper { .. })
    }

    /// The law of kind `kind` with modulus `modulus_n_per_m` (N/m).
    pub fn new(kind: LawKind, modulus_n_per_m: f64) -> StretchLaw {
        match kind {
            LawKind::Paper => StretchLaw::Paper { modulus_n_per_m },
            LawKind::Hookean => StretchLaw::Hookean { modulus_n_per_m },
            LawKind::NeoHookean => StretchLaw::NeoHookean { modulus_n_per_m },
        }
    }

    /// The law of a scene's membrane (`law` and `modulus_n_per_m`).
    pub fn from_spec(spec: &MembraneSpec) -> StretchLaw {
        StretchLaw::new(spec.law, spec.modulus_n_per_m)
    }

    /// Which of the scene's laws this is.
    pub fn kind(&self) -> LawKind {
        match self {
            StretchLaw::Paper { .. } => LawKind::Paper,
            StretchLaw::Hookean { .. } => LawKind::Hookean,
            StretchLaw::NeoHookean { .. } => LawKind::NeoHookean,
        }
    }

    /// The modulus `E` (N/m).
    pub fn modulus_n_per_m(&self) -> f64 {
        match *self {
            StretchLaw::Paper { modulus_n_per_m }
            | StretchLaw::Hookean { modulus_n_per_m }
            | StretchLaw::NeoHookean { modulus_n_per_m } => modulus_n_per_m,
        }
    }
}

impl TensionLaw for StretchLaw {
    fn tension(&self, lambda: f64) -> f64 {
        match *self {
            StretchLaw::Paper { modulus_n_per_m: e } => e * lambda,
            StretchLaw::Hookean { modulus_n_per_m: e } => e * (lambda - 1.0),
            StretchLaw::NeoHookean { modulus_n_per_m: e } => 0.25 * e * (lambda - lambda.powi(-3)),
        }
    }

    fn stiffness(&self, lambda: f64) -> f64 {
        match *self {
            StretchLaw::Paper { modulus_n_per_m: e } | StretchLaw::Hookean { modulus_n_per_m: e } => e,
            StretchLaw::NeoHookean { modulus_n_per_m: e } => 0.25 * e * (1.0 + 3.0 * lambda.powi(-4)),
        }
    }

    fn energy_density(&self, lambda: f64) -> f64 {
        match *self {
            StretchLaw::Paper { modulus_n_per_m: e } => 0.5 * e * lambda * lambda,
            StretchLaw::Hookean { modulus_n_per_m: e } => 0.5 * e * (lambda - 1.0) * (lambda - 1.0),
            StretchLaw::NeoHookean { modulus_n_per_m: e } => 0.125 * e * (lambda * lambda + lambda.powi(-2) - 2.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KINDS: [LawKind; 3] = [LawKind::Paper, LawKind::Hookean, LawKind::NeoHookean];

    #[test]
    fn tension_is_the_derivative_of_the_energy_and_stiffness_of_the_tension() {
        for kind in KINDS {
            let law = StretchLaw::new(kind, 0.05);
            assert_eq!(law.kind(), kind);
            assert_eq!(law.modulus_n_per_m(), 0.05);
            for lambda in [0.5, 0.9, 1.0, 1.3, 2.5] {
                let h = 1e-6;
                let dw = (law.energy_density(lambda + h) - law.energy_density(lambda - h)) / (2.0 * h);
                let dt = (law.tension(lambda + h) - law.tension(lambda - h)) / (2.0 * h);
                assert!((dw - law.tension(lambda)).abs() < 1e-9, "{kind:?} {lambda}");
                assert!((dt - law.stiffness(lambda)).abs() < 1e-9, "{kind:?} {lambda}");
            }
        }
    }

    #[test]
    fn reference_state_and_small_strain_modulus() {
        let e = 0.05;
        let paper = StretchLaw::new(LawKind::Paper, e);
        assert_eq!(paper.tension(1.0), e);
        for kind in [LawKind::Hookean, LawKind::NeoHookean] {
            let law = StretchLaw::new(kind, e);
            assert_eq!(law.tension(1.0), 0.0);
            assert_eq!(law.energy_density(1.0), 0.0);
            assert!((law.stiffness(1.0) - e).abs() < 1e-15);
        }
        assert!((StretchLaw::new(LawKind::Hookean, e).tension(1.1) - 0.1 * e).abs() < 1e-15);
    }
}
