//! Pictures as RGBA bytes: PNG encoding, and the filmstrip of several pictures one above the other.

use crate::RenderError;

/// An RGBA picture, 8 bits a channel, rows from the top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// `4 * width * height` bytes.
    pub rgba: Vec<u8>,
}

impl Image {
    /// The pixel at column `x`, row `y` (from the top left).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let o = 4 * (y as usize * self.width as usize + x as usize);
        [self.rgba[o], self.rgba[o + 1], self.rgba[o + 2], self.rgba[o + 3]]
    }

    /// The picture as a PNG file.
    ///
    /// # Errors
    /// [`RenderError::Png`] if the encoder fails (it does not on a well-formed picture).
    pub fn png(&self) -> Result<Vec<u8>, RenderError> {
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, self.width, self.height);
            encoder.set_color(png::ColorType::Rgba);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(|e| RenderError::Png(e.to_string()))?;
            writer.write_image_data(&self.rgba).map_err(|e| RenderError::Png(e.to_string()))?;
        }
        Ok(out)
    }

    /// Pictures of one width stacked from top to bottom (the widest sets the width; narrower ones are padded
    /// with white on the right).
    pub fn stack(pictures: &[Image]) -> Image {
        let width = pictures.iter().map(|p| p.width).max().unwrap_or(0);
        let height = pictures.iter().map(|p| p.height).sum();
        let mut rgba = Vec::with_capacity(4 * width as usize * height as usize);
        for p in pictures {
            for row in p.rgba.chunks_exact(4 * p.width as usize) {
                rgba.extend_from_slice(row);
                rgba.resize(rgba.len() + 4 * (width - p.width) as usize, 255);
            }
        }
        Image { width, height, rgba }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stack_keeps_each_pictures_pixels_and_pads_with_white() {
        let a = Image { width: 2, height: 1, rgba: vec![1, 2, 3, 4, 5, 6, 7, 8] };
        let b = Image { width: 1, height: 2, rgba: vec![9, 9, 9, 9, 7, 7, 7, 7] };
        let s = Image::stack(&[a.clone(), b]);
        assert_eq!((s.width, s.height), (2, 3));
        assert_eq!(s.pixel(1, 0), a.pixel(1, 0));
        assert_eq!(s.pixel(0, 2), [7, 7, 7, 7]);
        assert_eq!(s.pixel(1, 2), [255; 4]);
        let png = s.png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
