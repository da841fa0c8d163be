//! Pictures of a run's kept frames (`frames.bin`): `capflow render`'s filmstrips and sequences,
//! `GET /api/runs/{id}/frame.png`, and the sweep reports' filmstrips. The stream's frames
//! ([`crate::stream`]) are turned into the renderer's ([`capflow_render`]); the mesh is rebuilt from the run's
//! `scene.json`, as the stream's mesh message is.

use crate::runs::history::{FrameEntry, FrameHistory, FRAMES_FILE};
use crate::stream::{decode_frame, DecodedFrame, MeshMessage};
use capflow_render::{Capsule, ChannelMesh, Frame, Image, Renderer, Style};
use capflow_solver::scene::Scene;
use std::path::{Path, PathBuf};

/// The renderer's mesh from the stream's mesh message.
pub fn channel_mesh(m: &MeshMessage) -> ChannelMesh {
    ChannelMesh {
        nodes_mm: m.nodes_mm.chunks_exact(2).map(|p| [p[0], p[1]]).collect(),
        columns: m.node_columns,
        elements: m.elements.clone(),
        top_wall_mm: m.walls.top.clone(),
        bottom_wall_mm: m.walls.bottom.clone(),
    }
}

/// The renderer's frame from a decoded stream frame.
pub fn frame(f: &DecodedFrame) -> Frame {
    let array = |name: &str| f.array(name).map(<[f32]>::to_vec).unwrap_or_default();
    let capsules = f
        .header
        .capsules
        .iter()
        .map(|c| Capsule {
            outline_mm: array(&format!("capsule{}_mm", c.capsule)).chunks_exact(2).map(|p| [p[0], p[1]]).collect(),
            tension_n_per_m: array(&format!("capsule{}_tension_n_per_m", c.capsule)),
            pressure_jump_pa: c.pressure_jump_pa.map(|p| p as f32),
        })
        .collect();
    Frame {
        time_s: f.header.time_s,
        pressure_drop_pa: f.header.pressure_drop_pa,
        pressure_pa: array("pressure_pa"),
        element_pressure_pa: array("element_pressure_pa"),
        velocity_mm_per_s: array("velocity_mm_per_s"),
        capsules,
    }
}

/// A run folder's kept frames and its mesh.
pub struct KeptFrames {
    /// The run folder.
    pub dir: PathBuf,
    /// The channel's mesh, from the folder's scene.
    pub mesh: ChannelMesh,
    history: FrameHistory,
}

impl KeptFrames {
    /// The frames kept in run folder `dir`.
    ///
    /// # Errors
    /// A message naming the file: no `scene.json` or no `frames.bin` (a run of `capflow run --no-frames`, or of a
    /// version that kept none), or one that cannot be read.
    pub fn open(dir: &Path) -> Result<KeptFrames, String> {
        let scene_path = dir.join("scene.json");
        let text = std::fs::read_to_string(&scene_path)
            .map_err(|e| format!("cannot read {} (is {} a run folder?): {e}", scene_path.display(), dir.display()))?;
        let scene = Scene::from_json_str(&text).map_err(|e| format!("{}: {e}", scene_path.display()))?;
        let mesh = scene.numerics.mesh.build(&scene.channel.geometry());
        let frames = dir.join(FRAMES_FILE);
        if !frames.exists() {
            return Err(format!(
                "{} has no kept frames ({FRAMES_FILE}): runs keep them unless run with --no-frames",
                dir.display()
            ));
        }
        let history = FrameHistory::read_only(dir).map_err(|e| format!("cannot read {}: {e}", frames.display()))?;
        Ok(KeptFrames { dir: dir.to_path_buf(), mesh: channel_mesh(&MeshMessage::new("", &mesh)), history })
    }

    /// The kept frames' times and sizes, in time order.
    pub fn entries(&self) -> Vec<FrameEntry> {
        self.history.entries()
    }

    /// The bytes of frames kept.
    pub fn bytes(&self) -> u64 {
        self.history.bytes()
    }

    /// The index of the kept frame nearest in time to `time_s` (the later one of two as near); `None` without
    /// frames.
    pub fn nearest(&self, time_s: f64) -> Option<usize> {
        self.history.nearest(Some(time_s))
    }

    /// The kept frame `index`.
    ///
    /// # Errors
    /// When it cannot be read or decoded.
    pub fn frame(&self, index: usize) -> Result<Frame, String> {
        let path = self.dir.join(FRAMES_FILE);
        let bytes = self
            .history
            .read(index)
            .map_err(|e| format!("cannot read frame {index} of {}: {e}", path.display()))?
            .ok_or_else(|| format!("{} has no frame {index}", path.display()))?;
        decode_frame(&bytes).map(|f| frame(&f)).map_err(|e| format!("frame {index} of {}: {e}", path.display()))
    }
}

/// A filmstrip: the kept frames nearest to `times_s`, one above the other, drawn on one colour range and one
/// arrow scale when `shared` (the widest of the frames' own, unless `style` gives them) so that the panels
/// compare, or each on its own. Returns the picture and the times of the frames drawn.
///
/// # Errors
/// No kept frames, a frame that cannot be read, or the renderer's error.
pub fn filmstrip(
    renderer: &Renderer,
    kept: &KeptFrames,
    times_s: &[f64],
    style: &Style,
    shared: bool,
) -> Result<(Image, Vec<f64>), String> {
    let mut frames = Vec::with_capacity(times_s.len());
    for &t in times_s {
        let index = kept.nearest(t).ok_or_else(|| format!("{} keeps no frames", kept.dir.display()))?;
        frames.push(kept.frame(index)?);
    }
    let style = if shared { shared_scales(&kept.mesh, &frames, style) } else { style.clone() };
    let mut panels = Vec::with_capacity(frames.len());
    for f in &frames {
        panels.push(renderer.render(&kept.mesh, f, &style).map_err(|e| e.to_string())?.image);
    }
    Ok((Image::stack(&panels), frames.iter().map(|f| f.time_s).collect()))
}

/// `style` with the colour range, the arrow speed and the tension range that cover all `frames` where it leaves
/// them to each frame.
pub fn shared_scales(mesh: &ChannelMesh, frames: &[Frame], style: &Style) -> Style {
    use capflow_render::scale;
    let mut s = style.clone();
    if s.range.is_none() {
        s.range = scale::widest(frames.iter().filter_map(|f| scale::robust_range(mesh, f, style.field)));
        let n = frames.len();
        s.range_source = Some(format!("widest 2-98 % of {n} frame{}", if n == 1 { "" } else { "s" }));
    }
    if s.arrow_speed_mm_per_s.is_none() {
        s.arrow_speed_mm_per_s = frames.iter().filter_map(|f| scale::arrow_speed(mesh, f)).reduce(f64::max);
    }
    if s.tension && s.tension_range.is_none() {
        let all = frames.iter().flat_map(|f| f.capsules.iter().flat_map(|c| c.tension_n_per_m.iter()));
        s.tension_range = all.fold(None, |r: Option<[f64; 2]>, &t| {
            let t = f64::from(t);
            Some(r.map_or([t, t], |r| [r[0].min(t), r[1].max(t)]))
        });
    }
    s
}

/// The widest picture the API draws (pixels): 4K.
pub const MAX_API_WIDTH_PX: u32 = 3840;

/// The server's pictures: one renderer, opened at the first request, and one picture drawn at a time (a
/// software adapter takes a core, and the solver's runs need theirs).
pub struct Pictures {
    renderer: std::sync::OnceLock<Result<Renderer, String>>,
    gate: tokio::sync::Semaphore,
}

impl std::fmt::Debug for Pictures {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pictures").field("opened", &self.renderer.get().map(|r| r.is_ok())).finish()
    }
}

impl Default for Pictures {
    fn default() -> Self {
        Pictures { renderer: std::sync::OnceLock::new(), gate: tokio::sync::Semaphore::new(1) }
    }
}

/// Why a picture could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    /// No adapter (the message names the packages to install).
    #[error("{0}")]
    Unavailable(String),
    /// The run keeps no frames yet.
    #[error("the run keeps no frames yet")]
    NoFrames,
    /// Reading or drawing failed.
    #[error("{0}")]
    Failed(String),
}

impl Pictures {
    /// The renderer, opened on first use (blocking: call it off the async threads).
    pub fn renderer(&self) -> Result<&Renderer, PictureError> {
        self.renderer
            .get_or_init(|| Renderer::new().map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| PictureError::Unavailable(e.clone()))
    }

    /// Waits for the turn to draw.
    pub async fn turn(&self) -> tokio::sync::SemaphorePermit<'_> {
        // The semaphore is never closed.
        self.gate.acquire().await.expect("the picture gate is never closed")
    }
}

/// A PNG of one stream frame on the mesh of the stream's mesh message (both as the stream sends them), and
/// the frame's time (s).
///
/// # Errors
/// When the mesh or the frame cannot be decoded, or the renderer fails.
pub fn png_of(
    renderer: &Renderer,
    mesh_json: &[u8],
    frame_bytes: &[u8],
    style: &Style,
) -> Result<(Vec<u8>, f64), String> {
    let mesh: MeshMessage = serde_json::from_slice(mesh_json).map_err(|e| format!("the run's mesh: {e}"))?;
    let decoded = decode_frame(frame_bytes).map_err(|e| format!("the kept frame: {e}"))?;
    let f = frame(&decoded);
    let picture = renderer.render(&channel_mesh(&mesh), &f, style).map_err(|e| e.to_string())?;
    Ok((picture.image.png().map_err(|e| e.to_string())?, f.time_s))
}
