//! A frame laid out in pixels and cut into triangles, in the page's order (`web/view.js`): the field, each
//! capsule's jump inside it, the walls, the arrows, the membranes, then the colour bars and the text.
//!
//! The field is drawn per element where the frame has the elements' own linear pressures: each element's four
//! sub-quads (two triangles each) carry that element's pressure at their corners, so the picture is the solver's
//! discontinuous pressure, exact within each element. A capsule's pressure is added inside its membrane with
//! the stencil buffer (`gpu`): the capsule's polygon marks its pixels, and the elements under it are drawn again,
//! raised by its jump, there only, so the Laplace jump sits on the membrane, as in the page.

use crate::colormap::Map;
use crate::picture::{ChannelMesh, Field, Frame, Style};
use crate::scale;
use crate::shapes::{rgba, Shapes};
use crate::text;

/// Drawn thickness of the walls beyond the channel's extreme heights (mm), the page's.
pub const WALL_MM: f32 = 0.08;
/// Spacing of the velocity arrows (pixels per unit), the page's.
const ARROW_SPACING: f32 = 26.0;
/// The ink of text, wall edges and ticks.
const INK: u32 = 0x222222;
/// The walls' fill.
const WALL: u32 = 0x8d939a;
/// A plain membrane's colour.
const MEMBRANE: u32 = 0xc2185b;

/// Where the channel goes in the picture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    /// Picture width (pixels).
    pub width: u32,
    /// Picture height (pixels).
    pub height: u32,
    /// Pixels per font pixel and per "CSS pixel" of the page's line widths: about one per 640 pixels of width.
    pub unit: f32,
    /// Pixels per millimetre.
    pub scale: f32,
    /// The pixel of the channel's left end at the top of the upper wall.
    pub origin: [f32; 2],
    /// The channel's smallest x (mm).
    pub x_min: f32,
    /// The top of the upper wall (mm).
    pub y_top: f32,
    /// The top of the colour bar (pixels).
    pub bar_top: f32,
}

impl Layout {
    /// The layout of `mesh` in a picture `width` pixels wide and `height` high (`None`: the channel's aspect).
    pub fn new(mesh: &ChannelMesh, width: u32, height: Option<u32>) -> Layout {
        let unit = (width as f32 / 640.0).round().clamp(1.0, 8.0);
        let [x0, x1, y0, y1] = mesh.bounds_mm();
        let (w_mm, h_mm) = (x1 - x0, y1 - y0 + 2.0 * WALL_MM);
        let (side, top, bottom) = (8.0 * unit, 14.0 * unit, 28.0 * unit);
        let avail_w = (width as f32 - 2.0 * side).max(1.0);
        let natural = avail_w / w_mm;
        let (h, scale) = match height {
            None => ((top + bottom + natural * h_mm).ceil() as u32, natural),
            Some(h) => (h, natural.min(((h as f32 - top - bottom) / h_mm).max(1e-3))),
        };
        let ox = side + 0.5 * (avail_w - scale * w_mm);
        Layout {
            width,
            height: h,
            unit,
            scale,
            origin: [ox.round(), top],
            x_min: x0,
            y_top: y1 + WALL_MM,
            bar_top: top + scale * h_mm + 4.0 * unit,
        }
    }

    /// The pixel of a point (mm).
    pub fn px(&self, p: [f32; 2]) -> [f32; 2] {
        [self.origin[0] + (p[0] - self.x_min) * self.scale, self.origin[1] + (self.y_top - p[1]) * self.scale]
    }

    /// The point (mm) at the centre of pixel `(col, row)`.
    pub fn mm(&self, col: u32, row: u32) -> [f32; 2] {
        [
            self.x_min + (col as f32 + 0.5 - self.origin[0]) / self.scale,
            self.y_top - (row as f32 + 0.5 - self.origin[1]) / self.scale,
        ]
    }
}

/// A frame's triangles, in drawing order.
#[derive(Clone, Debug, Default)]
pub struct Layers {
    /// The field.
    pub base: Shapes,
    /// For each capsule with a pressure of its own: its polygon (a fan, for the stencil) and the field under it
    /// raised by its jump.
    pub masked: Vec<(Shapes, Shapes)>,
    /// Walls, arrows, membranes, colour bars and text.
    pub overlay: Shapes,
}

/// The scales a frame was drawn with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drawn {
    /// The field's colour range (its unit).
    pub range: [f64; 2],
    /// The speed whose arrow spans the arrows' spacing (mm/s), when arrows were drawn.
    pub arrow_speed_mm_per_s: Option<f64>,
    /// The tension's colour range (N/m), when the membranes were coloured by it.
    pub tension_range: Option<[f64; 2]>,
}

/// The value of the drawn field at local node `k` of element `e`, without any capsule's jump.
fn element_value(mesh: &ChannelMesh, frame: &Frame, field: Field, speeds: &[f64], e: usize, k: usize) -> f64 {
    let nodes = &mesh.elements[e];
    match field {
        Field::Pressure if frame.element_pressure_pa.len() == 3 * mesh.elements.len() => {
            let c = mesh.nodes_mm[nodes[4]];
            let p = mesh.nodes_mm[nodes[k]];
            let f = &frame.element_pressure_pa[3 * e..3 * e + 3];
            f64::from(f[0]) + f64::from(f[1]) * f64::from(p[0] - c[0]) + f64::from(f[2]) * f64::from(p[1] - c[1])
        }
        Field::Pressure => f64::from(frame.pressure_pa[nodes[k]]),
        Field::Speed => speeds[nodes[k]],
    }
}

/// The field's triangles over the elements `keep` admits, raised by `jump` (its unit).
fn field_shapes(
    mesh: &ChannelMesh,
    frame: &Frame,
    style: &Style,
    layout: &Layout,
    range: [f64; 2],
    jump: f64,
    keep: impl Fn(usize) -> bool,
) -> Shapes {
    let speeds = scale::speeds(frame);
    let mut s = Shapes::default();
    let t = |v: f64| ((v + jump - range[0]) / (range[1] - range[0])) as f32;
    for e in (0..mesh.elements.len()).filter(|&e| keep(e)) {
        let corner = |k: usize| {
            let v = element_value(mesh, frame, style.field, &speeds, e, k);
            (layout.px(mesh.nodes_mm[mesh.elements[e][k]]), t(v))
        };
        for b in 0..2 {
            for a in 0..2 {
                let q = [corner(a + 3 * b), corner(a + 1 + 3 * b), corner(a + 4 + 3 * b), corner(a + 3 + 3 * b)];
                s.valued_triangle([q[0], q[1], q[2]], Map::Viridis);
                s.valued_triangle([q[0], q[2], q[3]], Map::Viridis);
            }
        }
    }
    s
}

/// Fills the strip between a wall and a far height (mm), and draws the wall's edge.
fn wall(s: &mut Shapes, layout: &Layout, points: &[[f32; 2]], y_far: f32) {
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        s.quad([layout.px(a), layout.px(b), layout.px([b[0], y_far]), layout.px([a[0], y_far])], rgba(WALL, 1.0));
    }
    let edge: Vec<[f32; 2]> = points.iter().map(|&p| layout.px(p)).collect();
    s.polyline(&edge, false, 1.5 * layout.unit, rgba(INK, 1.0));
}

/// The velocity arrows on the page's subsampled nodes, `speed` (mm/s) spanning 0.95 of their spacing.
fn arrows(s: &mut Shapes, mesh: &ChannelMesh, frame: &Frame, layout: &Layout, speed: f64) {
    let cols = mesh.columns.max(2);
    let rows = mesh.nodes_mm.len() / cols;
    let [x0, x1, y0, y1] = mesh.bounds_mm();
    let spacing = ARROW_SPACING * layout.unit;
    let dx = (x1 - x0) / (cols - 1) as f32 * layout.scale;
    let dy = (y1 - y0) / (rows.max(2) - 1) as f32 * layout.scale;
    let si = ((spacing / dx).round() as usize).max(1);
    let sj = ((spacing / dy).round() as usize).max(1);
    let px_per = 0.95 * spacing / speed as f32;
    let j_start = match ((rows - 1) % sj) / 2 {
        0 => sj,
        j => j,
    };
    for (color, width) in [(rgba(0xffffff, 0.5), 2.4), (rgba(0x111111, 1.0), 1.1)] {
        for j in (j_start..rows.saturating_sub(1)).step_by(sj) {
            for i in (si / 2..cols).step_by(si) {
                let k = i + cols * j;
                let (ux, uy) = (frame.velocity_mm_per_s[2 * k], frame.velocity_mm_per_s[2 * k + 1]);
                let (vx, vy) = (ux * px_per, -uy * px_per);
                if vx.hypot(vy) < 3.0 * layout.unit {
                    continue;
                }
                let c = layout.px(mesh.nodes_mm[k]);
                let tail = [c[0] - 0.5 * vx, c[1] - 0.5 * vy];
                s.arrow(tail, [tail[0] + vx, tail[1] + vy], width * layout.unit, layout.unit, color);
            }
        }
    }
}

/// A horizontal colour bar at `(x, y)`, `w` wide, with its ends' and middle's values and a caption beside it.
#[allow(clippy::too_many_arguments)]
fn colour_bar(s: &mut Shapes, layout: &Layout, x: f32, y: f32, w: f32, range: [f64; 2], map: Map, caption: &str) {
    let u = layout.unit;
    let h = 8.0 * u;
    s.rect(x - u, y - u, w + 2.0 * u, h + 2.0 * u, rgba(INK, 1.0));
    s.valued_triangle([([x, y], 0.0), ([x + w, y], 1.0), ([x + w, y + h], 1.0)], map);
    s.valued_triangle([([x, y], 0.0), ([x + w, y + h], 1.0), ([x, y + h], 0.0)], map);
    let ink = rgba(INK, 1.0);
    let label_y = y + h + 3.0 * u;
    // A value within a millionth of the span of zero is zero (a range from 1e-12 Pa reads as from 0).
    let tidy = |v: f64| if v.abs() < 1e-6 * (range[1] - range[0]).abs() { 0.0 } else { v };
    let range = [tidy(range[0]), tidy(range[1])];
    let mid = tidy(0.5 * (range[0] + range[1]));
    let labels = [(range[0], 0.0), (mid, 0.5), (range[1], 1.0)];
    // The middle value only where the three labels fit apart.
    let widest = labels.iter().map(|(v, _)| text::width(&text::number(*v), u)).fold(0.0, f32::max);
    let fits = 3.0 * widest + 4.0 * u <= w;
    for &(v, at) in labels.iter().filter(|(_, at)| fits || *at != 0.5) {
        let label = text::number(v);
        let lw = text::width(&label, u);
        let lx = (x + at * w - at * lw).clamp(0.0, layout.width as f32 - lw);
        s.rect(x + at * w - 0.5 * u, y + h + u, u, 1.5 * u, ink);
        text::draw(s, &label, lx, label_y, u, ink);
    }
    text::draw(s, caption, x + w + 4.0 * u, y, u, ink);
}

/// Where a colour bar's caption ends (pixels), for a bar at `x`, `w` wide.
fn caption_end(layout: &Layout, x: f32, w: f32, caption: &str) -> f32 {
    x + w + 4.0 * layout.unit + text::width(caption, layout.unit)
}

/// The frame's layers and the scales they were drawn with.
pub fn compose(mesh: &ChannelMesh, frame: &Frame, style: &Style, layout: &Layout) -> (Layers, Drawn) {
    let robust = scale::robust_range(mesh, frame, style.field);
    let range = scale::drawable(style.range.or(robust).unwrap_or([0.0, 1.0]));
    let mut layers =
        Layers { base: field_shapes(mesh, frame, style, layout, range, 0.0, |_| true), ..Layers::default() };
    if style.field == Field::Pressure && frame.element_pressure_pa.len() == 3 * mesh.elements.len() {
        for c in frame.capsules.iter().filter(|c| c.outline_mm.len() > 2) {
            let Some(jump) = c.pressure_jump_pa.filter(|p| p.is_finite() && *p != 0.0) else { continue };
            let [cx0, cx1, cy0, cy1] = scale::bounding_box(&c.outline_mm);
            let near = |e: usize| {
                let [ex0, ex1, ey0, ey1] = scale::bounding_box(&mesh.elements[e].map(|n| mesh.nodes_mm[n]));
                ex0 <= cx1 && ex1 >= cx0 && ey0 <= cy1 && ey1 >= cy0
            };
            let outline: Vec<[f32; 2]> = c.outline_mm.iter().map(|&p| layout.px(p)).collect();
            let fill = field_shapes(mesh, frame, style, layout, range, f64::from(jump), near);
            layers.masked.push((Shapes::fan(&outline), fill));
        }
    }

    let s = &mut layers.overlay;
    let [_, _, y_min, y_max] = mesh.bounds_mm();
    wall(s, layout, &mesh.top_wall_mm, y_max + WALL_MM);
    wall(s, layout, &mesh.bottom_wall_mm, y_min - WALL_MM);

    let arrow_speed = if style.arrows && frame.velocity_mm_per_s.len() == 2 * mesh.nodes_mm.len() {
        style.arrow_speed_mm_per_s.filter(|v| *v > 0.0).or_else(|| scale::arrow_speed(mesh, frame))
    } else {
        None
    };
    if let Some(speed) = arrow_speed {
        arrows(s, mesh, frame, layout, speed);
    }

    let tensions: Vec<f64> =
        frame.capsules.iter().flat_map(|c| c.tension_n_per_m.iter().map(|&t| f64::from(t))).collect();
    let tension_range = (style.tension && !tensions.is_empty()).then(|| {
        scale::drawable(style.tension_range.unwrap_or_else(|| {
            tensions.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |r, &t| [r[0].min(t), r[1].max(t)])
        }))
    });
    let u = layout.unit;
    for c in &frame.capsules {
        let pts: Vec<[f32; 2]> = c.outline_mm.iter().map(|&p| layout.px(p)).collect();
        s.polyline(&pts, true, 3.5 * u, rgba(0xffffff, 0.9));
        match tension_range {
            Some(r) if c.tension_n_per_m.len() == pts.len() => {
                for (k, &t) in c.tension_n_per_m.iter().enumerate() {
                    let v = ((f64::from(t) - r[0]) / (r[1] - r[0])) as f32;
                    s.valued_line(pts[k], pts[(k + 1) % pts.len()], 2.4 * u, v, Map::Plasma);
                }
            }
            _ => s.polyline(&pts, true, 1.6 * u, rgba(MEMBRANE, 1.0)),
        }
    }

    let ink = rgba(INK, 1.0);
    let header = format!("t = {:.4} s   dp = {} Pa", frame.time_s, text::number(frame.pressure_drop_pa));
    text::draw(s, &header, layout.origin[0], 3.0 * u, u, ink);
    let bar_w = (0.25 * layout.width as f32).max(60.0 * u);
    // What set the range, short: the tension's bar may share the line.
    let source = match (&style.range, &style.range_source) {
        (Some(_), Some(words)) => words.as_str(),
        (Some(_), None) => "typed",
        (None, _) => "2-98 %",
    };
    let mut caption = format!("{} ({source})", style.field.label());
    let tension_x = layout.width as f32 - layout.origin[0] - bar_w - text::width("tension (N/m)", u) - 4.0 * u;
    // The tension's bar shares the line: what set the range gives way before the caption runs into it.
    if tension_range.is_some() && caption_end(layout, layout.origin[0], bar_w, &caption) > tension_x - 4.0 * u {
        caption = style.field.label().to_string();
    }
    colour_bar(s, layout, layout.origin[0], layout.bar_top, bar_w, range, Map::Viridis, &caption);
    if let Some(r) = tension_range {
        colour_bar(s, layout, tension_x, layout.bar_top, bar_w, r, Map::Plasma, "tension (N/m)");
    }
    (layers, Drawn { range, arrow_speed_mm_per_s: arrow_speed, tension_range })
}
