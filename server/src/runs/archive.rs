//! A run folder as a zip archive, written to a temporary file beside the run folders and sent from there as a
//! stream: a download holds one read buffer ([`CHUNK`] bytes) in memory whatever the folder's size (a VTK
//! series may reach 1 GiB). The temporary file is removed when the stream ends or is dropped (a client that
//! goes away); one left by a crash is removed at the next start ([`TEMP_PREFIX`], see [`super::trash::sweep`]).

use bytes::Bytes;
use futures_util::Stream;
use std::io::{self, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use tokio::io::AsyncReadExt;

/// The names of the temporary zips in the data folder start with this.
pub const TEMP_PREFIX: &str = ".zip-";

/// Bytes read from the temporary file per piece of the stream (64 KiB).
pub const CHUNK: usize = 64 * 1024;

/// A zip written to a temporary file, removed when this is dropped.
#[derive(Debug)]
pub struct Archive {
    path: PathBuf,
    len: u64,
}

impl Archive {
    /// Zips the run folder `dir` (entries under `prefix/`) into a new temporary file in its parent folder.
    /// Blocking: call it on a blocking thread.
    ///
    /// # Errors
    /// When the folder cannot be read (`NotFound` when it is gone, e.g. deleted meanwhile) or the zip cannot
    /// be written.
    pub fn write(dir: &Path, prefix: &str) -> io::Result<Archive> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let parent = dir.parent().ok_or_else(|| io::Error::other("a run folder has a parent"))?;
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path = parent.join(format!("{TEMP_PREFIX}{prefix}-{}-{n}.tmp", std::process::id()));
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(&path)?;
        // From here on the file is removed, however the zip ends.
        let mut archive = Archive { path, len: 0 };
        let mut file = zip_folder(dir, prefix, io::BufWriter::new(file))?.into_inner().map_err(|e| e.into_error())?;
        file.flush()?;
        archive.len = file.stream_position()?;
        Ok(archive)
    }

    /// Its size (bytes).
    pub fn len(&self) -> u64 {
        self.len
    }

    /// True when it has no bytes (never, for a zip).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Its bytes as a stream of [`CHUNK`]-sized pieces; the file is removed when the stream ends or is dropped.
    ///
    /// # Errors
    /// When the file cannot be opened.
    pub async fn into_stream(self) -> io::Result<impl Stream<Item = io::Result<Bytes>> + Send + 'static> {
        let file = tokio::fs::File::open(&self.path).await?;
        Ok(futures_util::stream::unfold(Some((file, self)), |state| async move {
            let (mut file, archive) = state?;
            let mut buf = vec![0; CHUNK];
            match file.read(&mut buf).await {
                Ok(0) => None,
                Ok(n) => {
                    buf.truncate(n);
                    Some((Ok(Bytes::from(buf)), Some((file, archive))))
                }
                Err(e) => Some((Err(e), None)),
            }
        }))
    }
}

impl Drop for Archive {
    fn drop(&mut self) {
        if let Err(e) = std::fs::remove_file(&self.path) {
            tracing::warn!("cannot remove the temporary zip {}: {e}", self.path.display());
        }
    }
}

/// Writes the folder `dir` as a zip archive (deflate) into `out`, its entries under `prefix/`, and returns
/// `out`; temporary files (`.tmp`) are left out. Each file is copied through, never read whole.
///
/// # Errors
/// When the folder cannot be read or `out` written.
pub fn zip_folder<W: Write + Seek>(dir: &Path, prefix: &str, out: W) -> io::Result<W> {
    let mut zip = zip::ZipWriter::new(out);
    let options = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let mut pending = vec![(dir.to_path_buf(), prefix.to_string())];
    while let Some((folder, name)) = pending.pop() {
        let mut entries: Vec<_> = std::fs::read_dir(&folder)?.collect::<Result<_, _>>()?;
        entries.sort_by_key(|e| e.file_name());
        for entry in entries {
            let file_name = entry.file_name().to_string_lossy().to_string();
            let entry_name = format!("{name}/{file_name}");
            if entry.file_type()?.is_dir() {
                pending.push((entry.path(), entry_name));
            } else if !file_name.ends_with(".tmp") {
                zip.start_file(entry_name, options).map_err(io::Error::other)?;
                io::copy(&mut std::fs::File::open(entry.path())?, &mut zip)?;
            }
        }
    }
    zip.finish().map_err(io::Error::other)
}
