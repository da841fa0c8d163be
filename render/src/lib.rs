//! Pictures of capflow's frames without a browser: the channel drawn as the page draws it (the field's colour
//! map with a labelled colour bar, the walls, velocity arrows, the capsules, plain or coloured by tension, and
//! the time and pressure drop as text), by wgpu into an offscreen picture of any size, to PNG.
//!
//! The picture is built in three steps, one module each:
//! - [`scale`]: the colour and arrow scales, the page's robust ones unless given;
//! - [`compose`]: the frame laid out in pixels and cut into triangles ([`shapes`], [`text`]), the field per
//!   element, each capsule's jump inside its membrane;
//! - [`gpu`]: the triangles drawn by the adapter found (a GPU, or Mesa's software Vulkan or GL) and read back
//!   ([`image`]).
//!
//! ```no_run
//! use capflow_render::{Renderer, Style};
//! # fn demo(mesh: capflow_render::ChannelMesh, frame: capflow_render::Frame) -> Result<(), capflow_render::RenderError> {
//! let renderer = Renderer::new()?; // the first adapter: Vulkan, GL, then a software fallback
//! let picture = renderer.render(&mesh, &frame, &Style { width_px: 1920, ..Style::default() })?;
//! std::fs::write("frame.png", picture.image.png()?).unwrap();
//! # Ok(()) }
//! ```

pub mod colormap;
pub mod compose;
pub mod gpu;
pub mod image;
pub mod picture;
pub mod scale;
pub mod shapes;
pub mod text;

pub use compose::{Drawn, Layout};
pub use image::Image;
pub use picture::{Capsule, ChannelMesh, Field, Frame, Style};

/// What can go wrong when drawing.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No graphics adapter on any backend.
    #[error(
        "no graphics adapter found ({0}): install Mesa's software renderers (Debian: apt-get install \
         mesa-vulkan-drivers libvulkan1, or libegl1 libgl1-mesa-dri for GL) or a GPU driver"
    )]
    NoAdapter(String),
    /// The adapter refused a device.
    #[error("the graphics adapter refused a device: {0}")]
    Device(String),
    /// A picture too small or too large for the device.
    #[error("a picture of {width} x {height} pixels: width and height must be 1 to {max}")]
    Size {
        /// Asked width (pixels).
        width: u32,
        /// Asked height (pixels).
        height: u32,
        /// The device's largest texture side (pixels).
        max: u32,
    },
    /// The frame's arrays do not fit its mesh.
    #[error("the frame does not fit its mesh: {0}")]
    Frame(String),
    /// The pixels could not be read back.
    #[error("reading the picture back from the adapter: {0}")]
    Readback(String),
    /// PNG encoding failed.
    #[error("PNG encoding: {0}")]
    Png(String),
}

/// A drawn picture, with where things went and the scales used.
#[derive(Clone, Debug)]
pub struct Picture {
    /// The pixels.
    pub image: Image,
    /// Where the channel went (mm to pixels).
    pub layout: Layout,
    /// The scales it was drawn with.
    pub drawn: Drawn,
}

/// Draws frames: a device, opened once.
pub struct Renderer {
    gpu: gpu::Gpu,
}

impl Renderer {
    /// Opens the first adapter found (Vulkan, GL, then a software fallback).
    ///
    /// # Errors
    /// [`RenderError::NoAdapter`], naming the packages that provide one; [`RenderError::Device`].
    pub fn new() -> Result<Renderer, RenderError> {
        Ok(Renderer { gpu: gpu::Gpu::new()? })
    }

    /// The adapter's name, backend and type.
    pub fn adapter(&self) -> String {
        self.gpu.adapter()
    }

    /// Draws `frame` on `mesh` with `style`.
    ///
    /// # Errors
    /// [`RenderError::Frame`] when the frame's arrays do not match the mesh; [`RenderError::Size`] for a size
    /// the device cannot draw; [`RenderError::Readback`].
    pub fn render(&self, mesh: &ChannelMesh, frame: &Frame, style: &Style) -> Result<Picture, RenderError> {
        check(mesh, frame)?;
        let layout = Layout::new(mesh, style.width_px, style.height_px);
        let (layers, drawn) = compose::compose(mesh, frame, style, &layout);
        let rgba = self.gpu.draw(&layers, layout.width, layout.height)?;
        Ok(Picture { image: Image { width: layout.width, height: layout.height, rgba }, layout, drawn })
    }
}

/// Whether the frame's arrays have the mesh's sizes.
fn check(mesh: &ChannelMesh, frame: &Frame) -> Result<(), RenderError> {
    let (n, e) = (mesh.nodes_mm.len(), mesh.elements.len());
    if n == 0 || e == 0 || mesh.columns < 2 || !n.is_multiple_of(mesh.columns) {
        return Err(RenderError::Frame(format!("a mesh of {n} nodes in {} columns and {e} elements", mesh.columns)));
    }
    if mesh.elements.iter().flatten().any(|&k| k >= n) {
        return Err(RenderError::Frame("an element names a node beyond the mesh's".into()));
    }
    let fits = |name: &str, len: usize, want: &[usize]| {
        if want.contains(&len) {
            Ok(())
        } else {
            Err(RenderError::Frame(format!("{name} has {len} values, the mesh needs {want:?}")))
        }
    };
    fits("pressure_pa", frame.pressure_pa.len(), &[n])?;
    fits("velocity_mm_per_s", frame.velocity_mm_per_s.len(), &[0, 2 * n])?;
    fits("element_pressure_pa", frame.element_pressure_pa.len(), &[0, 3 * e])?;
    Ok(())
}
