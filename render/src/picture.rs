//! What a picture shows: the channel's mesh and walls, one frame's fields and capsules, and how to draw them.
//! Millimetres, seconds and pascals, as the stream and the page have them.

/// The fluid mesh: Q2 elements on a structured grid of nodes, and the walls.
#[derive(Clone, Debug, Default)]
pub struct ChannelMesh {
    /// Node positions (mm), node `(i, j)` at `i + node_columns * j`.
    pub nodes_mm: Vec<[f32; 2]>,
    /// Node columns: node `(i, j)` is `nodes_mm[i + columns * j]`.
    pub columns: usize,
    /// The nine nodes of each element, local node `a + 3 b` at column `a` and row `b` of the element.
    pub elements: Vec<[usize; 9]>,
    /// The upper wall, inlet to outlet (mm).
    pub top_wall_mm: Vec<[f32; 2]>,
    /// The lower wall, inlet to outlet (mm).
    pub bottom_wall_mm: Vec<[f32; 2]>,
}

impl ChannelMesh {
    /// The smallest and largest x and y of the nodes (mm): `[x_min, x_max, y_min, y_max]`.
    pub fn bounds_mm(&self) -> [f32; 4] {
        let mut b = [f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY];
        for p in &self.nodes_mm {
            b = [b[0].min(p[0]), b[1].max(p[0]), b[2].min(p[1]), b[3].max(p[1])];
        }
        b
    }
}

/// One capsule at one time.
#[derive(Clone, Debug, Default)]
pub struct Capsule {
    /// The membrane's points, in order round it (mm); the last joins the first.
    pub outline_mm: Vec<[f32; 2]>,
    /// The tension of each segment (N/m), segment `k` from point `k` to point `k + 1`; empty when unknown.
    pub tension_n_per_m: Vec<f32>,
    /// The capsule's own pressure, added inside the membrane (Pa): the Laplace jump. `None` when there is none.
    pub pressure_jump_pa: Option<f32>,
}

/// The fields and capsules at one time.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    /// Simulated time (s).
    pub time_s: f64,
    /// Mean inlet minus mean outlet pressure (Pa).
    pub pressure_drop_pa: f64,
    /// Nodal pressure (Pa), one per node; the robust colour range is taken over it.
    pub pressure_pa: Vec<f32>,
    /// Each element's own linear pressure: its value at the element's centre node (Pa) and its gradient
    /// (Pa/mm), three values per element. Empty: the nodal pressure is drawn instead.
    pub element_pressure_pa: Vec<f32>,
    /// Nodal velocity (mm/s), two per node.
    pub velocity_mm_per_s: Vec<f32>,
    /// The capsules.
    pub capsules: Vec<Capsule>,
}

/// The field under the colour map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Field {
    /// Pressure (Pa), per element with each capsule's jump inside it.
    #[default]
    Pressure,
    /// Speed |u| (mm/s), from the nodal velocity.
    Speed,
}

impl Field {
    /// The field's symbol and unit, as the colour bar names it.
    pub fn label(self) -> &'static str {
        match self {
            Field::Pressure => "p (Pa)",
            Field::Speed => "|u| (mm/s)",
        }
    }
}

/// How a frame is drawn.
#[derive(Clone, Debug)]
pub struct Style {
    /// Width of the picture (pixels).
    pub width_px: u32,
    /// Height of the picture (pixels); `None`: the channel's own aspect ratio decides it.
    pub height_px: Option<u32>,
    /// The field under the colour map.
    pub field: Field,
    /// The colour range `[min, max]` in the field's unit; `None`: the 2nd to 98th percentile of the frame's
    /// nodal values outside the capsules, as the page's default.
    pub range: Option<[f64; 2]>,
    /// What set `range`, as the colour bar says it (`"typed"` when `None` and a range is given).
    pub range_source: Option<String>,
    /// The speed (mm/s) whose arrow spans the arrows' spacing; `None`: the 98th percentile of the frame's |u|.
    /// No arrows when `arrows` is false.
    pub arrow_speed_mm_per_s: Option<f64>,
    /// Whether velocity arrows are drawn.
    pub arrows: bool,
    /// Whether the membranes are coloured by their segments' tension (plasma map) rather than drawn in ink.
    pub tension: bool,
    /// The tension range `[min, max]` (N/m); `None`: the frame's own extremes.
    pub tension_range: Option<[f64; 2]>,
}

impl Default for Style {
    fn default() -> Self {
        Style {
            width_px: 1280,
            height_px: None,
            field: Field::Pressure,
            range: None,
            range_source: None,
            arrow_speed_mm_per_s: None,
            arrows: true,
            tension: false,
            tension_range: None,
        }
    }
}
