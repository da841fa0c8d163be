//! The colour maps, the page's own (`web/view.js`): the same stops, tabulated to 256 entries the same way, so a
//! value has the same colour in a picture and in the browser.

/// A colour map: 256 RGB entries.
pub type Colormap = [[u8; 3]; 256];

/// Which colour map a drawn value goes through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Map {
    /// Viridis (matplotlib): pressure and speed.
    Viridis = 0,
    /// Plasma (matplotlib): the membrane's tension, so that it reads against the field under it.
    Plasma = 1,
}

/// Viridis at 17 evenly spaced stops (RGB in 0..1).
const VIRIDIS_STOPS: [[f64; 3]; 17] = [
    [0.267004, 0.004874, 0.329415],
    [0.282327, 0.094955, 0.417331],
    [0.278826, 0.17549, 0.483397],
    [0.258965, 0.251537, 0.524736],
    [0.229739, 0.322361, 0.545706],
    [0.19943, 0.387607, 0.554642],
    [0.172719, 0.448791, 0.557885],
    [0.149039, 0.508051, 0.55725],
    [0.127568, 0.566949, 0.550556],
    [0.120638, 0.625828, 0.533488],
    [0.157851, 0.683765, 0.501686],
    [0.24607, 0.73891, 0.452024],
    [0.369214, 0.788888, 0.382914],
    [0.515992, 0.831158, 0.294279],
    [0.678489, 0.863742, 0.189503],
    [0.845561, 0.887322, 0.099702],
    [0.993248, 0.906157, 0.143936],
];

/// Plasma at 9 evenly spaced stops (RGB in 0..255).
const PLASMA_STOPS: [[f64; 3]; 9] = [
    [13.0, 8.0, 135.0],
    [75.0, 3.0, 161.0],
    [125.0, 3.0, 168.0],
    [168.0, 34.0, 150.0],
    [203.0, 70.0, 121.0],
    [229.0, 107.0, 93.0],
    [248.0, 148.0, 65.0],
    [253.0, 195.0, 40.0],
    [240.0, 249.0, 33.0],
];

/// 256 entries interpolated linearly between evenly spaced stops given in `0..unit`.
fn tabulate(stops: &[[f64; 3]], unit: f64) -> Colormap {
    let last = (stops.len() - 1) as f64;
    let mut lut = [[0u8; 3]; 256];
    for (k, entry) in lut.iter_mut().enumerate() {
        let f = k as f64 / 255.0 * last;
        let i = (f.floor() as usize).min(stops.len() - 2);
        let w = f - i as f64;
        for c in 0..3 {
            // JavaScript's Math.round rounds halves up; f64::round rounds them away from zero: the same here.
            entry[c] = (255.0 * ((1.0 - w) * stops[i][c] + w * stops[i + 1][c]) / unit).round() as u8;
        }
    }
    lut
}

/// The colour map `map`'s 256 entries.
pub fn table(map: Map) -> Colormap {
    match map {
        Map::Viridis => tabulate(&VIRIDIS_STOPS, 1.0),
        Map::Plasma => tabulate(&PLASMA_STOPS, 255.0),
    }
}

/// The entry (0..=255) of value `v` on the range `[lo, hi]`, the page's `colorIndex`: values beyond the range take
/// the end colours.
pub fn index(v: f64, lo: f64, hi: f64) -> usize {
    (((v - lo) * 255.0) / (hi - lo)).round().clamp(0.0, 255.0) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_run_from_the_first_stop_to_the_last() {
        let v = table(Map::Viridis);
        assert_eq!(v[0], [68, 1, 84]);
        assert_eq!(v[255], [253, 231, 37]);
        let p = table(Map::Plasma);
        assert_eq!(p[0], [13, 8, 135]);
        assert_eq!(p[255], [240, 249, 33]);
        assert_eq!((index(-1.0, 0.0, 1.0), index(0.5, 0.0, 1.0), index(2.0, 0.0, 1.0)), (0, 128, 255));
    }
}
