//! The triangles a picture is made of, in pixels (y down), each vertex either coloured or carrying a value that
//! the fragment shader looks up in a colour map: filled polygons, thick lines, arrows and text.

use crate::colormap::Map;
use bytemuck::{Pod, Zeroable};

/// One vertex as the shader reads it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position (pixels from the top left corner).
    pub position: [f32; 2],
    /// The value on the colour map's range, 0 at its first entry and 1 at its last (interpolated over the
    /// triangle, then rounded to an entry); ignored when `map < 0`.
    pub value: f32,
    /// The colour map (`Map as f32`), or -1: the vertex's own `color`.
    pub map: f32,
    /// Linear RGBA in 0..1, used when `map < 0`.
    pub color: [f32; 4],
}

/// An RGBA colour from a `#rrggbb` hex number and an opacity.
pub fn rgba(hex: u32, alpha: f32) -> [f32; 4] {
    let c = |s: u32| ((hex >> s) & 0xff) as f32 / 255.0;
    [c(16), c(8), c(0), alpha]
}

/// A list of triangles (three vertices each).
#[derive(Clone, Debug, Default)]
pub struct Shapes {
    /// The vertices, three per triangle.
    pub vertices: Vec<Vertex>,
}

impl Shapes {
    /// A triangle of one colour.
    pub fn triangle(&mut self, a: [f32; 2], b: [f32; 2], c: [f32; 2], color: [f32; 4]) {
        for position in [a, b, c] {
            self.vertices.push(Vertex { position, value: 0.0, map: -1.0, color });
        }
    }

    /// A triangle whose colour is `map`'s at values interpolated between its corners' (0..1 on the range).
    pub fn valued_triangle(&mut self, corners: [([f32; 2], f32); 3], map: Map) {
        for (position, value) in corners {
            self.vertices.push(Vertex { position, value, map: map as i32 as f32, color: [0.0; 4] });
        }
    }

    /// A quadrilateral of one colour, corners in order round it.
    pub fn quad(&mut self, q: [[f32; 2]; 4], color: [f32; 4]) {
        self.triangle(q[0], q[1], q[2], color);
        self.triangle(q[0], q[2], q[3], color);
    }

    /// An axis-aligned rectangle: top left corner, width and height (pixels).
    pub fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: [f32; 4]) {
        self.quad([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], color);
    }

    /// The corners of a line from `a` to `b` of `width` pixels, extended by `extend` times half its width at both
    /// ends (1: the segments of a polyline overlap at its joints); `None` for a segment shorter than a thousandth
    /// of a pixel.
    fn line_corners(a: [f32; 2], b: [f32; 2], width: f32, extend: f32) -> Option<[[f32; 2]; 4]> {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        if len < 1e-3 {
            return None;
        }
        let h = 0.5 * width;
        let (nx, ny) = (-dy / len * h, dx / len * h);
        let (tx, ty) = (dx / len * h * extend, dy / len * h * extend);
        Some([
            [a[0] - tx + nx, a[1] - ty + ny],
            [b[0] + tx + nx, b[1] + ty + ny],
            [b[0] + tx - nx, b[1] + ty - ny],
            [a[0] - tx - nx, a[1] - ty - ny],
        ])
    }

    /// A straight line of one colour.
    pub fn line(&mut self, a: [f32; 2], b: [f32; 2], width: f32, color: [f32; 4]) {
        if let Some(q) = Self::line_corners(a, b, width, 1.0) {
            self.quad(q, color);
        }
    }

    /// A straight line coloured by `map` at `value` (0..1), with butt ends: a membrane's segments are shorter
    /// than the line is wide, and ends overlapping the next segments would hide each segment's own colour; at the
    /// few degrees a membrane turns per segment the gap at a joint is a few hundredths of a pixel.
    pub fn valued_line(&mut self, a: [f32; 2], b: [f32; 2], width: f32, value: f32, map: Map) {
        if let Some(q) = Self::line_corners(a, b, width, 0.0) {
            self.valued_triangle([(q[0], value), (q[1], value), (q[2], value)], map);
            self.valued_triangle([(q[0], value), (q[2], value), (q[3], value)], map);
        }
    }

    /// A polyline through `points`, closed when `closed`.
    pub fn polyline(&mut self, points: &[[f32; 2]], closed: bool, width: f32, color: [f32; 4]) {
        for w in points.windows(2) {
            self.line(w[0], w[1], width, color);
        }
        if closed && points.len() > 2 {
            self.line(points[points.len() - 1], points[0], width, color);
        }
    }

    /// An arrow from `tail` to `tip`: a shaft and a two-stroke head of at most 5 pixels times `unit`.
    pub fn arrow(&mut self, tail: [f32; 2], tip: [f32; 2], width: f32, unit: f32, color: [f32; 4]) {
        let (dx, dy) = (tip[0] - tail[0], tip[1] - tail[1]);
        let len = dx.hypot(dy);
        if len < 1e-3 {
            return;
        }
        let head = (5.0 * unit).min(0.4 * len);
        let (ax, ay) = (dx / len, dy / len);
        self.line(tail, tip, width, color);
        self.line([tip[0] - head * (ax - 0.5 * ay), tip[1] - head * (ay + 0.5 * ax)], tip, width, color);
        self.line([tip[0] - head * (ax + 0.5 * ay), tip[1] - head * (ay - 0.5 * ax)], tip, width, color);
    }

    /// The triangles of a fan from `points[0]`: with the stencil's invert operation, they mark exactly the
    /// pixels inside the closed polygon `points` (even-odd rule), whatever its shape.
    pub fn fan(points: &[[f32; 2]]) -> Shapes {
        let mut s = Shapes::default();
        for k in 1..points.len().saturating_sub(1) {
            s.triangle(points[0], points[k], points[k + 1], [0.0; 4]);
        }
        s
    }

    /// Appends another list's triangles.
    pub fn extend(&mut self, other: Shapes) {
        self.vertices.extend(other.vertices);
    }
}
