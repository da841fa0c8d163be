//! Text drawn with an 8 x 8 bitmap font (`font8x8`'s public-domain glyphs), each set pixel of a glyph a square
//! of `unit` pixels: no font file to find on the machine, and the same pixels everywhere.

use crate::shapes::Shapes;

/// Width and height of a glyph cell (font pixels).
pub const GLYPH: f32 = 8.0;

/// The width of `text` at `unit` pixels per font pixel.
pub fn width(text: &str, unit: f32) -> f32 {
    text.chars().count() as f32 * GLYPH * unit
}

/// Draws `text` with its top left corner at `(x, y)`; characters outside ASCII show as `?`.
pub fn draw(shapes: &mut Shapes, text: &str, x: f32, y: f32, unit: f32, color: [f32; 4]) {
    for (k, ch) in text.chars().enumerate() {
        let code = if ch.is_ascii() { ch as usize } else { '?' as usize };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        let left = x + k as f32 * GLYPH * unit;
        for (row, bits) in glyph.iter().enumerate() {
            // Bit 0 is the glyph's leftmost pixel; a run of set bits is one rectangle.
            let mut col = 0;
            while col < 8 {
                if bits & (1 << col) == 0 {
                    col += 1;
                    continue;
                }
                let start = col;
                while col < 8 && bits & (1 << col) != 0 {
                    col += 1;
                }
                let top = y + row as f32 * unit;
                shapes.rect(left + start as f32 * unit, top, (col - start) as f32 * unit, unit, color);
            }
        }
    }
}

/// A value as the page's scale labels show it: four significant digits, no trailing zeros, no "-0".
pub fn number(v: f64) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let exponent = v.abs().log10().floor() as i32;
    if !(-4..6).contains(&exponent) {
        // Scientific beyond, as JavaScript's String(Number(v.toPrecision(4))) writes very small and large values.
        let s = format!("{v:.3e}");
        let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let mantissa =
            if mantissa.contains('.') { mantissa.trim_end_matches('0').trim_end_matches('.') } else { mantissa };
        return format!("{mantissa}e{exp}");
    }
    let decimals = (3 - exponent).max(0) as usize;
    let rounded = if exponent > 3 {
        let unit = 10f64.powi(exponent - 3);
        format!("{}", (v / unit).round() * unit)
    } else {
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if rounded.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        "0".into()
    } else {
        rounded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_have_four_significant_digits() {
        assert_eq!(number(18.753_29), "18.75");
        assert_eq!(number(-0.000_123_456), "-0.0001235");
        assert_eq!(number(123_456.0), "123500");
        assert_eq!(number(0.5), "0.5");
        assert_eq!(number(-0.000_000_01), "-1e-8");
        assert_eq!(number(1.282_81e-12), "1.283e-12");
        assert_eq!(number(2.5e7), "2.5e7");
    }

    #[test]
    fn a_glyph_is_drawn_from_its_set_pixels() {
        let mut s = Shapes::default();
        draw(&mut s, "I", 0.0, 0.0, 2.0, [0.0; 4]);
        let set: u32 = font8x8::legacy::BASIC_LEGACY['I' as usize].iter().map(|b| b.count_ones()).sum();
        let area: f32 = s.vertices.chunks(6).map(|q| (q[1].position[0] - q[0].position[0]) * 2.0).sum();
        assert_eq!(area, set as f32 * 4.0);
    }
}
