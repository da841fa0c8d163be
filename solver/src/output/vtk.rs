//! VTK XML writers for the frame series of a run, so the results can be opened in ParaView.
//!
//! Each saved frame of a run produces
//!
//! * one `.vtu` file (UnstructuredGrid) with the finite-element mesh of the fluid domain and
//!   its nodal and per-element fields ([`write_vtu`]), and
//! * optionally one `.vtp` file (PolyData) with the capsule membranes as closed polylines
//!   ([`write_polylines_vtp`]).
//!
//! A `.pvd` index ([`PvdSeries`]) lists all frames with their simulation times, so ParaView
//! opens the whole run as one time-dependent data set: open the `.pvd` and press play. Mesh and
//! membranes go into the same index as different `part`s of one time step.
//!
//! # Format choices
//!
//! Arrays are written inline, base64-encoded, uncompressed (`format="binary"`,
//! `header_type="UInt64"`, little-endian). Compared with ASCII this keeps every bit of the
//! `f64` values and is about three times smaller; compared with appended raw data it keeps each
//! file plain, valid XML that can still be inspected with a text editor. Coordinates are stored
//! in metres (SI, like everything else in the solver) with `z = 0`, so values read off in
//! ParaView can be compared with the configuration without unit conversion.
//!
//! # Node ordering
//!
//! Cells are 9-node biquadratic quadrilaterals in VTK's `VTK_BIQUADRATIC_QUAD` (type 28)
//! order: the four corners counter-clockwise, then the mid-edge nodes of edges (0,1), (1,2),
//! (2,3), (3,0), then the centre node:
//!
//! ```text
//!   3 ----- 6 ----- 2
//!   |               |
//!   |               |
//!   7       8       5
//!   |               |
//!   |               |
//!   0 ----- 4 ----- 1
//! ```

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use base64::engine::general_purpose::STANDARD;
use base64::write::EncoderWriter;

/// VTK cell type id of the 9-node biquadratic quadrilateral.
const VTK_BIQUADRATIC_QUAD: u8 = 28;

/// Nodes per biquadratic quadrilateral.
const NODES_PER_CELL: usize = 9;

/// A mesh of 9-node biquadratic quadrilaterals, borrowed from the solver.
///
/// See the [module documentation](self) for the node ordering inside a cell.
#[derive(Debug, Clone, Copy)]
pub struct QuadMesh<'a> {
    /// Node coordinates `[x, y]` in metres. Written with `z = 0`.
    pub points_m: &'a [[f64; 2]],
    /// Node indices (into [`points_m`](Self::points_m)) of each cell, in `VTK_BIQUADRATIC_QUAD`
    /// order: corners counter-clockwise, mid-edge nodes of edges (0,1), (1,2), (2,3), (3,0),
    /// then the centre.
    pub cells: &'a [[usize; 9]],
}

/// A named data array attached to the points or cells of a written data set.
///
/// Values are interleaved per entity: for a field with `components = 2` on `n` points,
/// `values` is `[x0, y0, x1, y1, ...]` with `2 * n` entries. Values are written as given; the
/// field name should carry the unit (e.g. `"pressure_Pa"`), since VTK has no notion of units.
#[derive(Debug, Clone, Copy)]
pub struct Field<'a> {
    /// Array name shown in ParaView. Must be non-empty and unique among the point (or cell)
    /// fields of one file.
    pub name: &'a str,
    /// Number of components per entity (1 for scalars, 2 for in-plane vectors, ...).
    ///
    /// 2-component fields are written with a third component equal to zero, because ParaView
    /// only treats 3-component arrays as vectors (glyphs, stream tracers, "Warp By Vector").
    pub components: usize,
    /// Interleaved values, `components * count` of them, where `count` is the number of points
    /// or cells the field is attached to.
    pub values: &'a [f64],
}

impl<'a> Field<'a> {
    /// A scalar field: one value per entity.
    #[must_use]
    pub fn scalar(name: &'a str, values: &'a [f64]) -> Self {
        Self { name, components: 1, values }
    }

    /// An in-plane vector field with interleaved `[x0, y0, x1, y1, ...]` values.
    #[must_use]
    pub fn vector2(name: &'a str, values: &'a [f64]) -> Self {
        Self { name, components: 2, values }
    }

    fn written_components(&self) -> usize {
        if self.components == 2 {
            3
        } else {
            self.components
        }
    }

    /// Number of entities; only meaningful after [`check_fields`] has passed.
    fn count(&self) -> usize {
        self.values.len() / self.components
    }
}

/// Writes one frame of the finite-element solution as a VTK UnstructuredGrid (`.vtu`) file.
///
/// `point_fields` hold one tuple per mesh node, `cell_fields` one tuple per cell. The first
/// scalar and the first vector field of each kind are marked as ParaView's active scalars and
/// vectors. An existing file at `path` is overwritten.
///
/// # Errors
///
/// Returns [`io::ErrorKind::InvalidInput`] (before touching `path`) if a cell refers to a node
/// that does not exist, or a field has an empty or duplicate name, zero components, or a
/// number of values different from `components` times the number of points (or cells). Other
/// errors come from creating or writing the file.
pub fn write_vtu(path: &Path, mesh: &QuadMesh, point_fields: &[Field], cell_fields: &[Field]) -> io::Result<()> {
    let n_points = mesh.points_m.len();
    let n_cells = mesh.cells.len();
    for (c, cell) in mesh.cells.iter().enumerate() {
        if let Some(&node) = cell.iter().find(|&&node| node >= n_points) {
            return Err(invalid(format!("cell {c} refers to node {node}, but the mesh has only {n_points} points")));
        }
    }
    check_fields(point_fields, n_points, "point")?;
    check_fields(cell_fields, n_cells, "cell")?;

    let mut out = BufWriter::new(File::create(path)?);
    write_file_start(&mut out, "UnstructuredGrid")?;
    writeln!(out, "  <UnstructuredGrid>")?;
    writeln!(out, "    <Piece NumberOfPoints=\"{n_points}\" NumberOfCells=\"{n_cells}\">")?;
    write_field_section(&mut out, "PointData", point_fields)?;
    write_field_section(&mut out, "CellData", cell_fields)?;
    write_points(&mut out, mesh.points_m.iter().copied(), n_points)?;

    writeln!(out, "      <Cells>")?;
    // Node indices are below a slice length, hence below isize::MAX, so `as i64` is lossless.
    write_data_array(&mut out, "Int64", Some("connectivity"), 1, n_cells * NODES_PER_CELL * 8, |b64| {
        for &node in mesh.cells.iter().flatten() {
            b64.write_all(&(node as i64).to_le_bytes())?;
        }
        Ok(())
    })?;
    // VTK offsets are the end of each cell's connectivity, without a leading zero.
    write_data_array(&mut out, "Int64", Some("offsets"), 1, n_cells * 8, |b64| {
        for c in 1..=n_cells {
            b64.write_all(&((c * NODES_PER_CELL) as i64).to_le_bytes())?;
        }
        Ok(())
    })?;
    write_data_array(&mut out, "UInt8", Some("types"), 1, n_cells, |b64| {
        for _ in 0..n_cells {
            b64.write_all(&[VTK_BIQUADRATIC_QUAD])?;
        }
        Ok(())
    })?;
    writeln!(out, "      </Cells>")?;
    writeln!(out, "    </Piece>")?;
    writeln!(out, "  </UnstructuredGrid>")?;
    write_file_end(out)
}

/// Writes closed curves (capsule membranes) as a VTK PolyData (`.vtp`) file with one closed
/// polyline per curve.
///
/// Each curve lists its points `[x, y]` in metres (written with `z = 0`) in order along the
/// curve, without repeating the first point at the end: the closing segment from the last
/// point back to the first is added by the writer. `point_fields` hold one tuple per point of
/// all curves concatenated, in the order of `curves`. An existing file at `path` is
/// overwritten.
///
/// # Errors
///
/// Returns [`io::ErrorKind::InvalidInput`] (before touching `path`) if a curve has no points,
/// or a field has an empty or duplicate name, zero components, or a number of values
/// different from `components` times the total number of points. Other errors come from
/// creating or writing the file.
pub fn write_polylines_vtp(path: &Path, curves: &[&[[f64; 2]]], point_fields: &[Field]) -> io::Result<()> {
    if let Some(k) = curves.iter().position(|curve| curve.is_empty()) {
        return Err(invalid(format!("curve {k} has no points")));
    }
    let n_points: usize = curves.iter().map(|curve| curve.len()).sum();
    let n_lines = curves.len();
    check_fields(point_fields, n_points, "point")?;

    let mut out = BufWriter::new(File::create(path)?);
    write_file_start(&mut out, "PolyData")?;
    writeln!(out, "  <PolyData>")?;
    writeln!(
        out,
        "    <Piece NumberOfPoints=\"{n_points}\" NumberOfVerts=\"0\" \
         NumberOfLines=\"{n_lines}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
    )?;
    write_field_section(&mut out, "PointData", point_fields)?;
    write_points(&mut out, curves.iter().flat_map(|curve| curve.iter().copied()), n_points)?;

    writeln!(out, "      <Lines>")?;
    // Each line repeats its first point index at the end; that is what makes VTK draw the
    // closing segment (there is no "closed" flag on a polyline).
    write_data_array(&mut out, "Int64", Some("connectivity"), 1, (n_points + n_lines) * 8, |b64| {
        let mut start = 0;
        for curve in curves {
            for i in (start..start + curve.len()).chain([start]) {
                b64.write_all(&(i as i64).to_le_bytes())?;
            }
            start += curve.len();
        }
        Ok(())
    })?;
    write_data_array(&mut out, "Int64", Some("offsets"), 1, n_lines * 8, |b64| {
        let mut end = 0;
        for curve in curves {
            end += curve.len() + 1;
            b64.write_all(&(end as i64).to_le_bytes())?;
        }
        Ok(())
    })?;
    writeln!(out, "      </Lines>")?;
    writeln!(out, "    </Piece>")?;
    writeln!(out, "  </PolyData>")?;
    write_file_end(out)
}

/// The `.pvd` index of a run's frame series: a ParaView Collection listing each written frame
/// file with its simulation time.
///
/// Every [`push`](Self::push) rewrites the whole index, replacing the old one atomically, so the
/// file on disk is always a complete, valid index of the frames pushed so far, even if the run
/// is killed. Push a frame only after its data file has been written successfully, so the index
/// never points at a missing or half-written file. Nothing is written before the first push.
#[derive(Debug, Clone)]
pub struct PvdSeries {
    path: PathBuf,
    entries: Vec<PvdEntry>,
}

#[derive(Debug, Clone)]
struct PvdEntry {
    time_s: f64,
    file: String,
    part: u32,
}

impl PvdSeries {
    /// Starts an empty series whose index will be written to `path` (conventionally ending in
    /// `.pvd`). The folder of `path` must exist by the first push; an existing index at `path`
    /// is replaced on the first push, not extended.
    #[must_use]
    pub fn new(path: PathBuf) -> Self {
        Self { path, entries: Vec::new() }
    }

    /// The series an earlier run indexed at `path` (as [`PvdSeries::push`] writes it), kept up to the data
    /// sets of time `until_s` (s) and rewritten so: a run resumed at `until_s` pushes the later ones again,
    /// under the same file names. Without an index at `path`, an empty series.
    ///
    /// # Errors
    /// When the index cannot be read, a `DataSet` line lacks an attribute or has a time that is not a
    /// number, or the shortened index cannot be written.
    pub fn resumed(path: PathBuf, until_s: f64) -> io::Result<Self> {
        let text = match fs::read_to_string(&path) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Self::new(path)),
            read => read?,
        };
        let bad = |m: String| io::Error::new(io::ErrorKind::InvalidData, format!("{}: {m}", path.display()));
        let mut entries = Vec::new();
        let mut dropped = false;
        for line in text.lines().filter(|l| l.trim_start().starts_with("<DataSet ")) {
            let attribute = |name: &str| -> io::Result<&str> {
                let key = format!(" {name}=\"");
                let start = line.find(&key).ok_or_else(|| bad(format!("no {name} in {line:?}")))? + key.len();
                let len = line[start..].find('"').ok_or_else(|| bad(format!("{name} unterminated in {line:?}")))?;
                Ok(&line[start..start + len])
            };
            let time_s: f64 = attribute("timestep")?.parse().map_err(|e| bad(format!("timestep: {e}")))?;
            let part: u32 = attribute("part")?.parse().map_err(|e| bad(format!("part: {e}")))?;
            let file = unescape_xml(attribute("file")?);
            if time_s <= until_s {
                entries.push(PvdEntry { time_s, file, part });
            } else {
                dropped = true;
            }
        }
        let series = Self { path, entries };
        if dropped {
            series.rewrite()?;
        }
        Ok(series)
    }

    /// The time of the last data set pushed (s), if any.
    #[must_use]
    pub fn last_time_s(&self) -> Option<f64> {
        self.entries.last().map(|e| e.time_s)
    }

    /// Location of the index file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of data sets pushed so far.
    #[must_use]
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether nothing has been pushed yet.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Appends a data set to the series and rewrites the index file.
    ///
    /// * `time_s` — simulation time of the frame, in seconds.
    /// * `file_name` — the frame's data file, relative to the folder holding the `.pvd` (so the
    ///   whole output folder can be moved or copied), e.g. `"frame_000042.vtu"`.
    /// * `part` — distinguishes data sets of the same time step, e.g. 0 for the mesh `.vtu`
    ///   and 1 for the membranes `.vtp`; ParaView shows each part as a block.
    ///
    /// # Errors
    ///
    /// Returns [`io::ErrorKind::InvalidInput`] if `time_s` is not finite or `file_name` is empty
    /// or an absolute path. Other errors come from writing the temporary file next to the index
    /// or renaming it over the index. On any error the entry is not recorded and the previous
    /// index file is left as it was, so the call can be retried.
    pub fn push(&mut self, time_s: f64, file_name: &str, part: u32) -> io::Result<()> {
        if !time_s.is_finite() {
            return Err(invalid(format!("pvd entry time must be finite, got {time_s} for {file_name:?}")));
        }
        if file_name.is_empty() {
            return Err(invalid("pvd entry file name is empty".to_owned()));
        }
        let file_path = Path::new(file_name);
        if file_path.is_absolute() || file_path.has_root() {
            return Err(invalid(format!(
                "pvd entry file name {file_name:?} must be relative to the folder of the .pvd"
            )));
        }
        self.entries.push(PvdEntry { time_s, file: file_name.to_owned(), part });
        let result = self.rewrite();
        if result.is_err() {
            self.entries.pop();
        }
        result
    }

    fn rewrite(&self) -> io::Result<()> {
        let Some(file_name) = self.path.file_name() else {
            return Err(invalid(format!("pvd path {} does not name a file", self.path.display())));
        };
        let mut tmp_name = file_name.to_os_string();
        tmp_name.push(".tmp");
        let tmp_path = self.path.with_file_name(tmp_name);

        // Write-then-rename: a reader (or a killed run) sees either the old or the new index,
        // never a truncated one. No fsync: surviving a killed process only needs the rename,
        // and syncing every frame would stall runs on slow network file systems.
        let result = self.write_index(&tmp_path).and_then(|()| fs::rename(&tmp_path, &self.path));
        if result.is_err() {
            let _ = fs::remove_file(&tmp_path);
        }
        result
    }

    fn write_index(&self, path: &Path) -> io::Result<()> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "<?xml version=\"1.0\"?>")?;
        writeln!(out, "<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">")?;
        writeln!(out, "  <Collection>")?;
        for entry in &self.entries {
            // `{:?}` is the shortest text that parses back to the same f64, switching to
            // exponent notation for very small or large times.
            writeln!(
                out,
                "    <DataSet timestep=\"{:?}\" part=\"{}\" file=\"{}\"/>",
                entry.time_s,
                entry.part,
                escape_xml(&entry.file)
            )?;
        }
        writeln!(out, "  </Collection>")?;
        writeln!(out, "</VTKFile>")?;
        out.flush()
    }
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

/// Checks that every field fits `count` entities, so writing can never fail half-way on bad
/// input and leave a truncated file behind.
fn check_fields(fields: &[Field], count: usize, kind: &str) -> io::Result<()> {
    for (i, field) in fields.iter().enumerate() {
        if field.name.is_empty() {
            return Err(invalid(format!("{kind} field #{i} has an empty name")));
        }
        // ParaView would silently show only one of two arrays with the same name.
        if fields[..i].iter().any(|other| other.name == field.name) {
            return Err(invalid(format!("{kind} field name {:?} is used more than once", field.name)));
        }
        if field.components == 0 {
            return Err(invalid(format!("{kind} field {:?} has zero components", field.name)));
        }
        let expected = field.components.checked_mul(count);
        if expected != Some(field.values.len()) {
            return Err(invalid(format!(
                "{kind} field {:?} has {} values, expected {} components x {count} {kind}s",
                field.name,
                field.values.len(),
                field.components
            )));
        }
    }
    Ok(())
}

fn write_file_start<W: Write>(out: &mut W, data_set_type: &str) -> io::Result<()> {
    writeln!(out, "<?xml version=\"1.0\"?>")?;
    // version 1.0 is the oldest file version that allows header_type="UInt64"; 64-bit
    // headers keep arrays above 4 GiB representable.
    writeln!(
        out,
        "<VTKFile type=\"{data_set_type}\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"UInt64\">"
    )
}

fn write_file_end<W: Write>(mut out: BufWriter<W>) -> io::Result<()> {
    writeln!(out, "</VTKFile>")?;
    // Flush explicitly: dropping a BufWriter swallows the error of the final write.
    out.flush()
}

/// Writes `<PointData>` or `<CellData>` with one array per field.
fn write_field_section<W: Write>(out: &mut W, tag: &str, fields: &[Field]) -> io::Result<()> {
    write!(out, "      <{tag}")?;
    // Marking active arrays lets ParaView colour by / glyph with them without extra clicks.
    if let Some(scalar) = fields.iter().find(|f| f.components == 1) {
        write!(out, " Scalars=\"{}\"", escape_xml(scalar.name))?;
    }
    if let Some(vector) = fields.iter().find(|f| f.written_components() == 3) {
        write!(out, " Vectors=\"{}\"", escape_xml(vector.name))?;
    }
    writeln!(out, ">")?;
    for field in fields {
        let components = field.written_components();
        write_data_array(out, "Float64", Some(field.name), components, field.count() * components * 8, |b64| {
            if field.components == 2 {
                for xy in field.values.chunks_exact(2) {
                    for v in [xy[0], xy[1], 0.0] {
                        b64.write_all(&v.to_le_bytes())?;
                    }
                }
            } else {
                for v in field.values {
                    b64.write_all(&v.to_le_bytes())?;
                }
            }
            Ok(())
        })?;
    }
    writeln!(out, "      </{tag}>")
}

fn write_points<W: Write>(out: &mut W, points: impl Iterator<Item = [f64; 2]>, n_points: usize) -> io::Result<()> {
    writeln!(out, "      <Points>")?;
    write_data_array(out, "Float64", None, 3, n_points * 3 * 8, |b64| {
        for [x, y] in points {
            for v in [x, y, 0.0] {
                b64.write_all(&v.to_le_bytes())?;
            }
        }
        Ok(())
    })?;
    writeln!(out, "      </Points>")
}

/// Writes one `<DataArray>` with inline binary data: base64 of a little-endian UInt64 byte
/// count followed by `payload_bytes` bytes produced by `body`.
fn write_data_array<W: Write>(
    out: &mut W,
    vtk_type: &str,
    name: Option<&str>,
    components: usize,
    payload_bytes: usize,
    body: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> io::Result<()> {
    const INDENT: &str = "        ";
    write!(out, "{INDENT}<DataArray type=\"{vtk_type}\"")?;
    if let Some(name) = name {
        write!(out, " Name=\"{}\"", escape_xml(name))?;
    }
    write!(out, " NumberOfComponents=\"{components}\" format=\"binary\">\n{INDENT}  ")?;
    // Uncompressed inline data is one base64 stream of header and payload together (as VTK
    // itself writes it); encoding them separately would put padding in the middle. The encoder
    // streams into `out`, so the raw bytes are never held in memory.
    {
        let mut b64 = EncoderWriter::new(&mut *out, &STANDARD);
        b64.write_all(&(payload_bytes as u64).to_le_bytes())?;
        body(&mut b64)?;
        b64.finish()?;
    }
    write!(out, "\n{INDENT}</DataArray>\n")
}

/// Escapes text for use inside a double-quoted XML attribute.
fn escape_xml(text: &str) -> String {
    let mut escaped = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&apos;"),
            _ => escaped.push(c),
        }
    }
    escaped
}

/// The text [`escape_xml`] escaped.
fn unescape_xml(text: &str) -> String {
    // `&amp;` last, so that an escaped entity (`&amp;lt;`) is not unescaped twice.
    [("&lt;", "<"), ("&gt;", ">"), ("&quot;", "\""), ("&apos;", "'"), ("&amp;", "&")]
        .iter()
        .fold(text.to_string(), |t, (from, to)| t.replace(from, to))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A fresh folder under the system temp dir, removed when dropped.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new(tag: &str) -> Self {
            static COUNTER: AtomicUsize = AtomicUsize::new(0);
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let dir = std::env::temp_dir().join(format!("capflow-vtk-test-{}-{tag}-{n}", std::process::id()));
            let _ = fs::remove_dir_all(&dir);
            fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    /// The bytes of base64 `text`, decoded by the base64 crate (whitespace around it ignored).
    fn decode(text: &str) -> Vec<u8> {
        use base64::Engine as _;
        STANDARD.decode(text.trim()).expect("valid base64")
    }

    /// Decoded payload of the first DataArray whose opening tag ends after `marker` (an
    /// attribute of that tag, or the enclosing element), after checking its size header.
    fn array_payload(xml: &str, marker: &str) -> Vec<u8> {
        let at = xml.find(marker).unwrap_or_else(|| panic!("{marker} not found"));
        let after = at + marker.len();
        let start = after + xml[after..].find('>').unwrap() + 1;
        let end = start + xml[start..].find("</DataArray>").unwrap();
        let raw = decode(&xml[start..end]);
        let header = u64::from_le_bytes(raw[..8].try_into().unwrap());
        assert_eq!(header as usize, raw.len() - 8, "size header of {marker}");
        raw[8..].to_vec()
    }

    fn as_i64(bytes: &[u8]) -> Vec<i64> {
        bytes.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().unwrap())).collect()
    }

    fn as_f64(bytes: &[u8]) -> Vec<f64> {
        bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
    }

    /// Minimal well-formedness check: every tag is closed in order and there is one root.
    fn assert_tags_balanced(xml: &str) {
        assert!(xml.starts_with("<?xml"), "missing XML declaration");
        assert!(xml.trim_end().ends_with("</VTKFile>"));
        let mut open: Vec<&str> = Vec::new();
        let mut roots = 0;
        let mut rest = xml;
        while let Some(lt) = rest.find('<') {
            let gt = lt + rest[lt..].find('>').expect("unterminated tag");
            let tag = &rest[lt + 1..gt];
            rest = &rest[gt + 1..];
            if tag.starts_with('?') {
                continue;
            }
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(open.pop(), Some(name.trim()), "mismatched </{name}>");
            } else {
                if open.is_empty() {
                    roots += 1;
                }
                let name = tag.split_whitespace().next().unwrap().trim_end_matches('/');
                if !tag.ends_with('/') {
                    open.push(name);
                }
            }
        }
        assert!(open.is_empty(), "unclosed tags {open:?}");
        assert_eq!(roots, 1);
    }

    /// Two biquadratic cells side by side on a 5 x 3 node grid with spacing 0.5 m.
    fn two_cell_mesh() -> (Vec<[f64; 2]>, Vec<[usize; 9]>) {
        let points: Vec<[f64; 2]> =
            (0..3).flat_map(|j| (0..5).map(move |i| [0.5 * i as f64, 0.5 * j as f64])).collect();
        let id = |i: usize, j: usize| j * 5 + i;
        let cells = (0..2)
            .map(|e| {
                let i = 2 * e;
                [
                    id(i, 0),
                    id(i + 2, 0),
                    id(i + 2, 2),
                    id(i, 2),
                    id(i + 1, 0),
                    id(i + 2, 1),
                    id(i + 1, 2),
                    id(i, 1),
                    id(i + 1, 1),
                ]
            })
            .collect();
        (points, cells)
    }

    #[test]
    fn vtu_two_cells_reads_back() {
        let dir = TempDir::new("vtu");
        let (points, cells) = two_cell_mesh();
        let mesh = QuadMesh { points_m: &points, cells: &cells };
        let pressure: Vec<f64> = (0..points.len()).map(|i| i as f64 * 0.1).collect();
        let velocity: Vec<f64> = points.iter().flat_map(|p| [p[1], -p[0]]).collect();
        let area = [0.25, 0.25];
        let path = dir.0.join("frame.vtu");
        write_vtu(
            &path,
            &mesh,
            &[Field::scalar("pressure_Pa", &pressure), Field::vector2("velocity_m_per_s", &velocity)],
            &[Field::scalar("area_m2", &area)],
        )
        .unwrap();

        let xml = fs::read_to_string(&path).unwrap();
        assert_tags_balanced(&xml);
        assert!(xml.contains("type=\"UnstructuredGrid\""));
        assert!(xml.contains("NumberOfPoints=\"15\" NumberOfCells=\"2\""));
        assert!(xml.contains("Scalars=\"pressure_Pa\" Vectors=\"velocity_m_per_s\""));
        assert!(xml.contains("Name=\"velocity_m_per_s\" NumberOfComponents=\"3\" format=\"binary\""));

        let types = array_payload(&xml, "Name=\"types\"");
        assert_eq!(types, [28, 28]);
        let connectivity = array_payload(&xml, "Name=\"connectivity\"");
        let expected: Vec<i64> = cells.iter().flatten().map(|&n| n as i64).collect();
        assert_eq!(as_i64(&connectivity), expected);
        assert_eq!(as_i64(&array_payload(&xml, "Name=\"offsets\"")), [9, 18]);

        let coords = as_f64(&array_payload(&xml, "<Points>"));
        let expected: Vec<f64> = points.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
        assert_eq!(coords, expected);
        let vel = as_f64(&array_payload(&xml, "Name=\"velocity_m_per_s\""));
        assert_eq!(vel.len(), 3 * points.len());
        assert_eq!(&vel[3..6], &[velocity[2], velocity[3], 0.0]);
        assert_eq!(as_f64(&array_payload(&xml, "Name=\"pressure_Pa\"")), pressure);
        assert_eq!(as_f64(&array_payload(&xml, "Name=\"area_m2\"")), area);
    }

    #[test]
    fn vtp_closes_each_curve() {
        let dir = TempDir::new("vtp");
        let a = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let b = [[2.0, 2.0], [3.0, 2.0], [3.0, 3.0], [2.0, 3.0]];
        let tension: Vec<f64> = (0..7).map(f64::from).collect();
        let path = dir.0.join("membranes.vtp");
        write_polylines_vtp(&path, &[&a, &b], &[Field::scalar("tension_N_per_m", &tension)]).unwrap();

        let xml = fs::read_to_string(&path).unwrap();
        assert_tags_balanced(&xml);
        assert!(xml.contains("NumberOfPoints=\"7\""));
        assert!(xml.contains("NumberOfLines=\"2\""));
        let connectivity = as_i64(&array_payload(&xml, "Name=\"connectivity\""));
        assert_eq!(connectivity, [0, 1, 2, 0, 3, 4, 5, 6, 3]);
        assert_eq!(as_i64(&array_payload(&xml, "Name=\"offsets\"")), [4, 9]);
        let coords = as_f64(&array_payload(&xml, "<Points>"));
        assert_eq!(&coords[9..12], &[2.0, 2.0, 0.0]);
    }

    #[test]
    fn pvd_lists_pushes_in_order() {
        let dir = TempDir::new("pvd");
        let mut series = PvdSeries::new(dir.0.join("run.pvd"));
        assert!(series.is_empty());
        series.push(0.0, "frame_000000.vtu", 0).unwrap();
        series.push(1.5e-3, "frame_000001.vtu", 0).unwrap();
        series.push(0.1, "membranes_000001.vtp", 1).unwrap();
        assert_eq!(series.len(), 3);

        let xml = fs::read_to_string(series.path()).unwrap();
        assert_tags_balanced(&xml);
        assert!(xml.contains("type=\"Collection\""));
        let data_sets: Vec<&str> = xml.lines().filter(|l| l.contains("<DataSet")).collect();
        assert_eq!(data_sets.len(), 3);
        assert!(data_sets[0].contains("timestep=\"0.0\"") && data_sets[0].contains("000000.vtu"));
        assert!(data_sets[1].contains("timestep=\"0.0015\""));
        assert!(data_sets[1].contains("file=\"frame_000001.vtu\""));
        assert!(data_sets[2].contains("timestep=\"0.1\" part=\"1\""));
        assert!(!dir.0.join("run.pvd.tmp").exists());
    }

    #[test]
    fn a_resumed_series_keeps_its_data_sets_up_to_the_resume_and_goes_on() {
        let dir = TempDir::new("pvd-resumed");
        let path = dir.0.join("run.pvd");
        assert!(PvdSeries::resumed(path.clone(), 1.0).unwrap().is_empty());
        let mut series = PvdSeries::new(path.clone());
        let times = [0.005, 0.1 + 0.2, 0.31, 0.4];
        for (k, t) in times.iter().enumerate() {
            series.push(*t, &format!("frame-{k}&<'\">.vtu"), 0).unwrap();
            series.push(*t, &format!("membranes-{k}.vtp"), 1).unwrap();
        }
        let whole = fs::read_to_string(&path).unwrap();
        let mut resumed = PvdSeries::resumed(path.clone(), times[1]).unwrap();
        assert_eq!((resumed.len(), resumed.last_time_s()), (4, Some(times[1])));
        // The index on disk is cut at once, so it never lists frames the resumed run has not written again.
        assert_eq!(fs::read_to_string(&path).unwrap().matches("<DataSet").count(), 4);
        for (k, t) in times.iter().enumerate().skip(2) {
            resumed.push(*t, &format!("frame-{k}&<'\">.vtu"), 0).unwrap();
            resumed.push(*t, &format!("membranes-{k}.vtp"), 1).unwrap();
        }
        assert_eq!(fs::read_to_string(&path).unwrap(), whole);
    }

    #[test]
    fn pvd_rejects_bad_entries_without_recording_them() {
        let dir = TempDir::new("pvd-bad");
        let mut series = PvdSeries::new(dir.0.join("run.pvd"));
        let kind = |r: io::Result<()>| r.unwrap_err().kind();
        assert_eq!(kind(series.push(f64::NAN, "a.vtu", 0)), io::ErrorKind::InvalidInput);
        assert_eq!(kind(series.push(0.0, "", 0)), io::ErrorKind::InvalidInput);
        assert_eq!(kind(series.push(0.0, "/abs/a.vtu", 0)), io::ErrorKind::InvalidInput);
        let mut orphan = PvdSeries::new(dir.0.join("missing-folder").join("run.pvd"));
        assert!(orphan.push(0.0, "a.vtu", 0).is_err());
        assert!(series.is_empty() && orphan.is_empty());
    }

    #[test]
    fn length_mismatch_is_invalid_input() {
        let dir = TempDir::new("mismatch");
        let (points, cells) = two_cell_mesh();
        let mesh = QuadMesh { points_m: &points, cells: &cells };
        let short = vec![0.0; points.len() - 1];
        let path = dir.0.join("bad.vtu");
        let err = write_vtu(&path, &mesh, &[Field::scalar("p", &short)], &[]).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert!(err.to_string().contains("\"p\""), "{err}");
        assert!(!path.exists(), "no file may be created for invalid input");

        let odd = vec![0.0; 3];
        let err = write_vtu(&path, &mesh, &[], &[Field::vector2("u", &odd)]).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);

        let mut broken = cells.clone();
        broken[1][8] = points.len();
        let bad_mesh = QuadMesh { points_m: &points, cells: &broken };
        let err = write_vtu(&path, &bad_mesh, &[], &[]).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);

        let p = vec![0.0; points.len()];
        let dup = [Field::scalar("p", &p), Field::scalar("p", &p)];
        let err = write_vtu(&path, &mesh, &dup, &[]).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);

        let empty: &[[f64; 2]] = &[];
        let err = write_polylines_vtp(&dir.0.join("bad.vtp"), &[empty], &[]).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
    }

    #[test]
    fn names_are_xml_escaped() {
        assert_eq!(escape_xml("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&apos;");
    }
}
