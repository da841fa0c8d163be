//! The wall profile of the constricted channel: a pore throat between two pore bodies.
//!
//! The channel runs from the inlet at `x = 0` to the outlet at `x = L`, symmetric about the axis `y = 0`. Away
//! from the throat its walls are at `y = ±H/2`; in the throat the gap narrows to `alpha H`. The paper does not give
//! the throat's shape (its Fig. 1 is missing), so we offer a smooth one whose slope is continuous everywhere:
//!
//! ```text
//! h(x) = H/2 [1 - (1 - alpha)/2 (1 + cos(2 pi (x - x_c) / l_t))]   for |x - x_c| <= l_t / 2,
//! h(x) = H/2                                                      elsewhere,
//! ```
//!
//! where `x_c` is the throat centre and `l_t` its length. All lengths here are in metres.

use serde::{Deserialize, Serialize};

/// The shape of the throat's walls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ThroatShape {
    /// A raised-cosine profile: continuous slope, the narrowest gap at the centre.
    Cosine,
}

/// The channel's walls, in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChannelGeometry {
    /// Inlet height `H` (m): the distance between the walls away from the throat.
    pub height_m: f64,
    /// Channel length `L` (m), inlet to outlet.
    pub length_m: f64,
    /// Constriction ratio `alpha` = throat gap / `H`, in (0, 1]; 1 is a straight channel.
    pub constriction_ratio: f64,
    /// Throat centre `x_c` (m).
    pub throat_centre_m: f64,
    /// Throat length `l_t` (m), over which the wall departs from `H/2`.
    pub throat_length_m: f64,
    /// Throat wall profile.
    pub throat_shape: ThroatShape,
}

impl ChannelGeometry {
    /// A straight channel of height `height_m` and length `length_m` (m).
    pub fn straight(height_m: f64, length_m: f64) -> Self {
        ChannelGeometry {
            height_m,
            length_m,
            constriction_ratio: 1.0,
            throat_centre_m: 0.5 * length_m,
            throat_length_m: 0.5 * length_m,
            throat_shape: ThroatShape::Cosine,
        }
    }

    /// True when the walls are straight (alpha = 1).
    pub fn is_straight(&self) -> bool {
        self.constriction_ratio >= 1.0
    }

    /// Phase of the cosine inside the throat, or `None` outside it.
    fn throat_phase(&self, x_m: f64) -> Option<f64> {
        let s = (x_m - self.throat_centre_m) / self.throat_length_m;
        (!self.is_straight() && s.abs() <= 0.5).then_some(2.0 * std::f64::consts::PI * s)
    }

    /// Half the gap between the walls at `x_m` (m): the upper wall is at `+h`, the lower at `-h`.
    pub fn half_height_m(&self, x_m: f64) -> f64 {
        let h = 0.5 * self.height_m;
        match (self.throat_shape, self.throat_phase(x_m)) {
            (ThroatShape::Cosine, Some(phase)) => {
                h * (1.0 - 0.5 * (1.0 - self.constriction_ratio) * (1.0 + phase.cos()))
            }
            (_, None) => h,
        }
    }

    /// Slope `dh/dx` of the upper wall at `x_m` (dimensionless).
    pub fn half_height_slope(&self, x_m: f64) -> f64 {
        match (self.throat_shape, self.throat_phase(x_m)) {
            (ThroatShape::Cosine, Some(phase)) => {
                let h = 0.5 * self.height_m;
                h * 0.5 * (1.0 - self.constriction_ratio) * phase.sin() * 2.0 * std::f64::consts::PI
                    / self.throat_length_m
            }
            (_, None) => 0.0,
        }
    }

    /// The upper wall's height and its first three derivatives at `x_m`: `[h (m), dh/dx (1), d2h/dx2 (1/m), d3h/dx3 (1/m^2)]`.
    pub fn half_height_derivatives(&self, x_m: f64) -> [f64; 4] {
        let h = 0.5 * self.height_m;
        match (self.throat_shape, self.throat_phase(x_m)) {
            (ThroatShape::Cosine, Some(phase)) => {
                let a = h * 0.5 * (1.0 - self.constriction_ratio);
                let k = 2.0 * std::f64::consts::PI / self.throat_length_m;
                let (sin, cos) = phase.sin_cos();
                [h - a * (1.0 + cos), a * k * sin, a * k * k * cos, -a * k * k * k * sin]
            }
            (_, None) => [h, 0.0, 0.0, 0.0],
        }
    }

    /// True when the point `(x_m, y_m)` lies inside the channel (walls included).
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        (0.0..=self.length_m).contains(&x_m) && y_m.abs() <= self.half_height_m(x_m)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The paper's channel with our throat, shared by the unit tests of the modules built on it.
    pub(crate) fn paper() -> ChannelGeometry {
        ChannelGeometry {
            height_m: 1e-3,
            length_m: 4.5e-3,
            constriction_ratio: 0.43,
            throat_centre_m: 1.5e-3,
            throat_length_m: 1e-3,
            throat_shape: ThroatShape::Cosine,
        }
    }

    #[test]
    fn throat_gap_and_far_field() {
        let g = paper();
        assert!((2.0 * g.half_height_m(1.5e-3) - 0.43e-3).abs() < 1e-15);
        assert_eq!(g.half_height_m(0.5e-3), 0.5e-3);
        assert_eq!(g.half_height_m(2.0e-3), 0.5e-3);
        assert!((g.half_height_m(1.0e-3) - 0.5e-3).abs() < 1e-18);
    }

    #[test]
    fn slope_matches_finite_difference() {
        let g = paper();
        for &x in &[1.1e-3, 1.3e-3, 1.6e-3, 1.9e-3] {
            let e = 1e-9;
            let fd = (g.half_height_m(x + e) - g.half_height_m(x - e)) / (2.0 * e);
            assert!((fd - g.half_height_slope(x)).abs() < 1e-6, "x = {x}");
        }
    }
}
