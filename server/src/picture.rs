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
        // Reading only: the interval, the end time and the budget matter to a writer.
        let history = FrameHistory::open(dir, 0.0, 0.0, u64::MAX)
            .map_err(|e| format!("cannot read {}: {e}", frames.display()))?;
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
        let entries = self.history.entries();
        entries
            .iter()
            .min_by(|a, b| (a.time_s - time_s).abs().total_cmp(&(b.time_s - time_s).abs()).then(b.index.cmp(&a.index)))
            .map(|e| e.index)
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
/// arrow scale (the widest of the frames' own, unless `style` gives them) so that the panels compare. Returns
/// the picture and the times of the frames drawn.
///
/// # Errors
/// No kept frames, a frame that cannot be read, or the renderer's error.
pub fn filmstrip(
    renderer: &Renderer,
    kept: &KeptFrames,
    times_s: &[f64],
    style: &Style,
) -> Result<(Image, Vec<f64>), String> {
    let mut frames = Vec::with_capacity(times_s.len());
    for &t in times_s {
        let index = kept.nearest(t).ok_or_else(|| format!("{} keeps no frames", kept.dir.display()))?;
        frames.push(kept.frame(index)?);
    }
    let style = shared_scales(&kept.mesh, &frames, style);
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
        s.range_source = Some(format!("widest 2-98 % of {} frames", frames.len()));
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
