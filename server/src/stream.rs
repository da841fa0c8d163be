//! The websocket stream's messages: the mesh (text JSON, sent once) and the frames (binary), built from a
//! [`Simulation`] on the solver thread and encoded once, whatever the number of clients.
//!
//! A frame is `u32 LE n`, then `n` bytes of UTF-8 JSON header padded with spaces so that `4 + n` is a multiple
//! of 4, then the little-endian `f32` arrays the header lists in `arrays`, back to back. Users read millimetres,
//! seconds and pascals, so positions and velocities are converted here (the solver works in SI).
//!
//! ```
//! use capflow_server::stream::{decode_frame, encode_frame, FrameHeader};
//! let header = FrameHeader { seq: 1, time_s: 0.5, ..FrameHeader::default() };
//! let bytes = encode_frame(header, &[("pressure_pa", &[1.0, 2.0])]);
//! let frame = decode_frame(&bytes).unwrap();
//! assert_eq!(frame.header.time_s, 0.5);
//! assert_eq!(frame.array("pressure_pa"), Some(&[1.0f32, 2.0][..]));
//! ```

use bytes::{BufMut, Bytes, BytesMut};
use capflow_solver::mesh::Mesh;
use capflow_solver::run::Simulation;
use serde::{Deserialize, Serialize};

/// Millimetres per metre.
const MM_PER_M: f64 = 1e3;

/// The first message of a stream: the fluid mesh and the walls, in mm.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MeshMessage {
    /// Always `"mesh"`.
    #[serde(rename = "type")]
    pub kind: String,
    /// The run's id.
    pub run: String,
    /// Channel length (mm).
    pub length_mm: f64,
    /// Channel height (mm).
    pub height_mm: f64,
    /// Nodes along the channel; node `(i, j)` has index `i + node_columns * j`.
    pub node_columns: usize,
    /// Nodes across the channel, from the bottom wall.
    pub node_rows: usize,
    /// Node positions `x0, y0, x1, y1, ...` (mm).
    pub nodes_mm: Vec<f32>,
    /// The 9 node indices of each element, local order `a + 3 b` (a along, b across).
    pub elements: Vec<[usize; 9]>,
    /// The wall polylines (mm), from inlet to outlet.
    pub walls: Walls,
}

/// The channel's walls as polylines through the boundary nodes (mm).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Walls {
    /// The upper wall, `[x, y]` per node column.
    pub top: Vec<[f32; 2]>,
    /// The lower wall.
    pub bottom: Vec<[f32; 2]>,
}

impl MeshMessage {
    /// The mesh message of run `run` on `mesh`.
    pub fn new(run: &str, mesh: &Mesh) -> Self {
        let mm = |p: [f64; 2]| [(p[0] * MM_PER_M) as f32, (p[1] * MM_PER_M) as f32];
        let (columns, rows) = (mesh.node_columns(), mesh.node_rows());
        let row = |j: usize| (0..columns).map(|i| mm(mesh.nodes[mesh.node_index(i, j)])).collect();
        MeshMessage {
            kind: "mesh".into(),
            run: run.into(),
            length_mm: mesh.geometry.length_m * MM_PER_M,
            height_mm: mesh.geometry.height_m * MM_PER_M,
            node_columns: columns,
            node_rows: rows,
            nodes_mm: mesh.nodes.iter().flat_map(|&p| mm(p)).collect(),
            elements: mesh.elements.clone(),
            walls: Walls { top: row(rows - 1), bottom: row(0) },
        }
    }
}

/// One capsule in a frame header. Fields the solver does not compute yet are `None` (JSON `null`).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct CapsuleFrame {
    /// The capsule's number in the scene, from 1 (a capsule that has left through the outlet is no longer sent,
    /// so the list's order alone does not say which capsule an entry is).
    #[serde(default)]
    pub capsule: usize,
    /// Lagrangian points (the length of its array is twice this).
    pub points: usize,
    /// Enclosed area (mm²).
    pub area_mm2: f64,
    /// Area change since the start (%).
    pub area_change_pct: Option<f64>,
    /// Perimeter (mm).
    pub perimeter_mm: f64,
    /// Centroid `[x, y]` (mm).
    pub centroid_mm: [f64; 2],
    /// Taylor deformation `(L - B)/(L + B)`.
    pub taylor_deformation: f64,
    /// Largest segment tension (N/m).
    pub tension_max_n_per_m: f64,
    /// Smallest segment tension (N/m).
    pub tension_min_n_per_m: f64,
    /// Mean pressure inside the capsule (Pa).
    pub pressure_inside_pa: Option<f64>,
    /// Mean pressure just outside it (Pa).
    pub pressure_outside_pa: Option<f64>,
    /// The capsule's own pressure `p_c` (Pa): what the pressure jumps by across its membrane, added inside it to the
    /// element pressures of `element_pressure_pa` (`None` in frames of an earlier capflow).
    #[serde(default)]
    pub pressure_jump_pa: Option<f64>,
}

/// One array of a frame: its name and number of `f32` values.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ArrayInfo {
    /// Name, e.g. `pressure_pa`.
    pub name: String,
    /// Number of values.
    pub len: usize,
}

/// The JSON header of a binary frame.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrameHeader {
    /// Always `"frame"`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Frame number in this run, from 0.
    pub seq: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Accepted steps.
    pub step: u64,
    /// Pressure drop (Pa).
    pub pressure_drop_pa: f64,
    /// Mean inflow velocity (mm/s).
    pub inflow_velocity_mm_per_s: f64,
    /// The run's status when the frame was made (`running`, `paused`, `completed`, ...).
    pub status: String,
    /// The run's end time (s).
    pub end_time_s: f64,
    /// Wall time the solver has spent on the run so far (s), earlier sessions of a resumed run included: with
    /// `time_s`, the page's simulated seconds per wall second.
    #[serde(default)]
    pub wall_time_s: f64,
    /// The capsules, in the scene's order.
    pub capsules: Vec<CapsuleFrame>,
    /// The arrays after the header, in order; filled in by [`encode_frame`].
    pub arrays: Vec<ArrayInfo>,
}

impl Default for FrameHeader {
    fn default() -> Self {
        FrameHeader {
            kind: "frame".into(),
            seq: 0,
            time_s: 0.0,
            step: 0,
            pressure_drop_pa: 0.0,
            inflow_velocity_mm_per_s: 0.0,
            status: "running".into(),
            end_time_s: 0.0,
            wall_time_s: 0.0,
            capsules: Vec::new(),
            arrays: Vec::new(),
        }
    }
}

/// The capsules' frame entries, from the solver's per-capsule diagnostics.
fn capsule_frames(sim: &Simulation) -> Vec<CapsuleFrame> {
    sim.capsule_diagnostics()
        .iter()
        .map(|c| {
            let d = &c.membrane;
            CapsuleFrame {
                capsule: c.capsule,
                points: d.points,
                area_mm2: d.area_m2 * MM_PER_M * MM_PER_M,
                area_change_pct: Some(c.area_change_pct),
                perimeter_mm: d.perimeter_m * MM_PER_M,
                centroid_mm: d.centroid_m.map(|c| c * MM_PER_M),
                taylor_deformation: d.taylor_deformation,
                tension_max_n_per_m: d.max_tension_n_per_m,
                tension_min_n_per_m: d.min_tension_n_per_m,
                pressure_inside_pa: c.pressure_inside_pa.is_finite().then_some(c.pressure_inside_pa),
                pressure_outside_pa: c.pressure_outside_pa.is_finite().then_some(c.pressure_outside_pa),
                pressure_jump_pa: c
                    .capsule
                    .checked_sub(1)
                    .and_then(|k| sim.capsule_pressures().get(k))
                    .copied()
                    .filter(|p| p.is_finite()),
            }
        })
        .collect()
}

/// The nodal pressure (Pa), with the capsules' own pressures inside them.
fn nodal_pressure(sim: &Simulation) -> Vec<f32> {
    sim.nodal_pressure().into_iter().map(|p| p as f32).collect()
}

/// The element pressures as the solver has them, linear in each element and discontinuous across element edges:
/// for each element its value at the element's centre node (Pa) and its gradient (Pa/mm), three values per element.
/// With each capsule's `pressure_jump_pa` added inside its membrane, this is the pressure the solver computed,
/// where `pressure_pa`'s nodal means blur the Laplace jump over the elements the membrane cuts.
fn element_pressure(sim: &Simulation) -> Vec<f32> {
    let p = sim.problem();
    let x = sim.solution();
    let mut out = Vec::with_capacity(3 * p.mesh.elements.len());
    for (e, nodes) in p.mesh.elements.iter().enumerate() {
        let centre = p.mesh.nodes[nodes[4]];
        let at = |dx: f64, dy: f64| p.pressure_at(x, e, [centre[0] + dx, centre[1] + dy]);
        // The field is linear: one-sided differences over a micrometre are exact to round-off.
        let (h, c) = (1e-6, at(0.0, 0.0));
        out.extend([c, (at(h, 0.0) - c) / (h * MM_PER_M), (at(0.0, h) - c) / (h * MM_PER_M)].map(|v| v as f32));
    }
    out
}

/// The frame of the simulation's current state, encoded. `step` and `pressure_drop_pa` come from the last
/// accepted step (0 before the first).
pub fn simulation_frame(sim: &Simulation, seq: u64, step: u64, pressure_drop_pa: f64, status: &str) -> Bytes {
    let n = sim.problem().mesh.nodes.len();
    let velocity: Vec<f32> = sim.solution()[..2 * n].iter().map(|&u| (u * MM_PER_M) as f32).collect();
    let pressure = nodal_pressure(sim);
    let element = element_pressure(sim);
    let outlines: Vec<Vec<f32>> = sim
        .membranes()
        .iter()
        .map(|m| m.points().iter().flat_map(|p| [(p[0] * MM_PER_M) as f32, (p[1] * MM_PER_M) as f32]).collect())
        .collect();
    // Segment k joins point k to point k + 1 (the last closes the outline).
    let tensions: Vec<Vec<f32>> =
        sim.membranes().iter().map(|m| m.segment_tensions().into_iter().map(|t| t as f32).collect()).collect();
    let names: Vec<String> = (1..=outlines.len()).map(|i| format!("capsule{i}_mm")).collect();
    let tension_names: Vec<String> = (1..=outlines.len()).map(|i| format!("capsule{i}_tension_n_per_m")).collect();
    let mut arrays: Vec<(&str, &[f32])> =
        vec![("pressure_pa", &pressure), ("velocity_mm_per_s", &velocity), ("element_pressure_pa", &element)];
    for (k, (outline, tension)) in outlines.iter().zip(&tensions).enumerate() {
        arrays.push((&names[k], outline));
        arrays.push((&tension_names[k], tension));
    }
    let header = FrameHeader {
        seq,
        time_s: sim.time(),
        step,
        pressure_drop_pa,
        inflow_velocity_mm_per_s: sim.inflow_velocity(sim.time()) * MM_PER_M,
        status: status.into(),
        end_time_s: sim.end_time(),
        wall_time_s: sim.statistics().wall_time_s(),
        capsules: capsule_frames(sim),
        ..FrameHeader::default()
    };
    encode_frame(header, &arrays)
}

/// The status a run's last frame carries: `completed`, `stopped` or `failed`.
pub fn final_status(status: capflow_solver::run::RunStatus) -> &'static str {
    use capflow_solver::run::RunStatus;
    match status {
        RunStatus::Completed => "completed",
        RunStatus::Stopped => "stopped",
        RunStatus::Running | RunStatus::Failed => "failed",
    }
}

/// Encodes a frame: the header (its `arrays` replaced by those given), padded, then the arrays.
pub fn encode_frame(mut header: FrameHeader, arrays: &[(&str, &[f32])]) -> Bytes {
    header.arrays = arrays.iter().map(|(name, a)| ArrayInfo { name: (*name).into(), len: a.len() }).collect();
    // Serialising plain numbers and strings cannot fail; an empty header would still decode as an error.
    let mut json = serde_json::to_vec(&header).unwrap_or_default();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let values: usize = arrays.iter().map(|(_, a)| a.len()).sum();
    let mut out = BytesMut::with_capacity(4 + json.len() + 4 * values);
    out.put_u32_le(json.len() as u32);
    out.put_slice(&json);
    for (_, a) in arrays {
        for &v in *a {
            out.put_f32_le(v);
        }
    }
    out.freeze()
}

/// The simulated time (s) and step of an encoded frame, from its header alone (`bytes` may stop after it).
pub fn frame_time(bytes: &[u8]) -> Option<(f64, u64)> {
    #[derive(Deserialize)]
    struct Time {
        time_s: f64,
        step: u64,
    }
    let n = u32::from_le_bytes(bytes.get(..4)?.try_into().ok()?) as usize;
    let t: Time = serde_json::from_slice(bytes.get(4..4 + n)?).ok()?;
    Some((t.time_s, t.step))
}

/// A decoded frame: the header and its arrays.
#[derive(Clone, Debug)]
pub struct DecodedFrame {
    /// The JSON header.
    pub header: FrameHeader,
    /// The arrays, in the header's order.
    pub arrays: Vec<(String, Vec<f32>)>,
}

impl DecodedFrame {
    /// The array called `name`.
    pub fn array(&self, name: &str) -> Option<&[f32]> {
        self.arrays.iter().find(|(n, _)| n == name).map(|(_, a)| a.as_slice())
    }
}

/// Decodes a binary frame, checking its layout: header length, padding, and array lengths against the bytes.
///
/// # Errors
/// A message saying what does not fit.
pub fn decode_frame(bytes: &[u8]) -> Result<DecodedFrame, String> {
    let n =
        u32::from_le_bytes(bytes.get(..4).ok_or("shorter than 4 bytes")?.try_into().map_err(|_| "length")?) as usize;
    if !(4 + n).is_multiple_of(4) {
        return Err(format!("header length {n}: 4 + n is not a multiple of 4"));
    }
    let json = bytes.get(4..4 + n).ok_or_else(|| format!("header of {n} bytes, message of {}", bytes.len()))?;
    let header: FrameHeader = serde_json::from_slice(json).map_err(|e| format!("header: {e}"))?;
    let mut at = 4 + n;
    let mut arrays = Vec::with_capacity(header.arrays.len());
    for a in &header.arrays {
        let end = at + 4 * a.len;
        let raw = bytes.get(at..end).ok_or_else(|| format!("array {} runs past the end", a.name))?;
        arrays.push((
            a.name.clone(),
            raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        ));
        at = end;
    }
    if at != bytes.len() {
        return Err(format!("{} bytes after the last array", bytes.len() - at));
    }
    Ok(DecodedFrame { header, arrays })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoded_frames_are_padded_and_decode_back() {
        for name_len in 0..8 {
            let header = FrameHeader { status: "x".repeat(name_len), time_s: 0.25, ..FrameHeader::default() };
            let bytes = encode_frame(header, &[("a", &[1.5, -2.0, 3.25]), ("b", &[])]);
            let n = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
            assert_eq!((4 + n) % 4, 0);
            assert_eq!(bytes.len(), 4 + n + 12);
            let f = decode_frame(&bytes).unwrap();
            assert_eq!(f.header.status.len(), name_len);
            assert_eq!(f.array("a"), Some(&[1.5f32, -2.0, 3.25][..]));
            assert_eq!(f.array("b"), Some(&[][..]));
            assert!(decode_frame(&bytes[..bytes.len() - 1]).is_err());
        }
    }
}
