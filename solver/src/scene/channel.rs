//! The `channel` part of a scene file: the walls, with one smooth throat (mm), and their checks.

use serde::{Deserialize, Serialize};

use super::check::{num, Checker};
use super::MM_PER_M;
use crate::geometry::{ChannelGeometry, ThroatShape};

/// The channel's walls: a straight channel with one smooth throat (mm).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelSpec {
    /// Inlet height `H` (mm): the gap between the walls away from the throat.
    pub height_mm: f64,
    /// Channel length `L` (mm), inlet to outlet.
    pub length_mm: f64,
    /// Throat gap / inlet height, in (0, 1]; 1 is a straight channel (dimensionless).
    pub constriction_ratio: f64,
    /// Where the throat is and how its walls look.
    pub throat: ThroatSpec,
}

impl ChannelSpec {
    /// Inlet height `H` (m).
    pub fn height_m(&self) -> f64 {
        self.height_mm / MM_PER_M
    }

    /// Channel length `L` (m).
    pub fn length_m(&self) -> f64 {
        self.length_mm / MM_PER_M
    }

    /// The wall profile in SI metres.
    pub fn geometry(&self) -> ChannelGeometry {
        ChannelGeometry {
            height_m: self.height_m(),
            length_m: self.length_m(),
            constriction_ratio: self.constriction_ratio,
            throat_centre_m: self.throat.centre_m(),
            throat_length_m: self.throat.length_m(),
            throat_shape: self.throat.shape,
        }
    }

    /// Checks the channel; returns its geometry when all of it is valid, for the checks that depend on it.
    pub(super) fn check(&self, c: &mut Checker) -> Option<ChannelGeometry> {
        let height = c.num("channel.height_mm", self.height_mm, |v| v > 0.0, "must be > 0 (inlet height, mm)");
        let length = c.num("channel.length_mm", self.length_mm, |v| v > 0.0, "must be > 0 (inlet to outlet, mm)");
        let ratio = c.num(
            "channel.constriction_ratio",
            self.constriction_ratio,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1] (throat gap / inlet height)",
        );
        let t = &self.throat;
        let centre = c.finite("channel.throat.centre_mm", t.centre_mm);
        let throat_length =
            c.num("channel.throat.length_mm", t.length_mm, |v| v > 0.0, "must be > 0 (throat length, mm)");
        let mut fits = true;
        if centre && throat_length && length {
            let (start, end) = (t.centre_mm - 0.5 * t.length_mm, t.centre_mm + 0.5 * t.length_mm);
            let value = format!("centre_mm {}, length_mm {}", num(t.centre_mm), num(t.length_mm));
            if start < 0.0 {
                fits = false;
                c.push(
                    "channel.throat",
                    &value,
                    format!(
                        "the throat starts at centre_mm - length_mm/2 = {} mm, must be >= 0 (the inlet)",
                        num(start)
                    ),
                );
            }
            if end > self.length_mm {
                fits = false;
                c.push(
                    "channel.throat",
                    &value,
                    format!(
                        "the throat ends at centre_mm + length_mm/2 = {} mm, must be <= channel.length_mm = {} mm \
                         (the outlet)",
                        num(end),
                        num(self.length_mm)
                    ),
                );
            }
        }
        (height && length && ratio && centre && throat_length && fits).then(|| self.geometry())
    }
}

fn default_throat_shape() -> ThroatShape {
    ThroatShape::Cosine
}

/// The throat: where the channel narrows to `constriction_ratio × height_mm` (mm).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThroatSpec {
    /// Wall profile in the throat; `"cosine"` by default.
    #[serde(default = "default_throat_shape")]
    pub shape: ThroatShape,
    /// Distance of the narrowest point from the inlet (mm).
    pub centre_mm: f64,
    /// Length over which the walls depart from the inlet height (mm).
    pub length_mm: f64,
}

impl ThroatSpec {
    /// Distance of the narrowest point from the inlet (m).
    pub fn centre_m(&self) -> f64 {
        self.centre_mm / MM_PER_M
    }

    /// Throat length (m).
    pub fn length_m(&self) -> f64 {
        self.length_mm / MM_PER_M
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::NO_CAPSULE;
    use super::super::Scene;

    #[test]
    fn geometry_is_in_metres() {
        let scene = Scene::from_json_str(NO_CAPSULE).unwrap();
        let g = scene.channel.geometry();
        assert_eq!(g.height_m, 1e-3);
        assert_eq!(g.length_m, 4.5e-3);
        assert_eq!(g.throat_centre_m, 1.5e-3);
        assert_eq!(g.throat_length_m, 1e-3);
        assert!((2.0 * g.half_height_m(1.5e-3) - 0.43e-3).abs() < 1e-15);
    }
}
