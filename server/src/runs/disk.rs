//! The limit on the data folder's size: a new run is refused (507 Insufficient Storage) while the folder holds
//! more than the limit, counting the VTK output the run would write ([`super::limits::vtk_bytes`]) and the frames it
//! would keep ([`super::limits::kept_frame_bytes`]), so that runs cannot fill the server's disk. Its use is measured when a run is submitted, by walking the folder: the
//! sizes of its files (bytes as listed, not disk blocks; symbolic links not followed), a few ms for hundreds of
//! run folders. What a run writes besides VTK (its log: about 50 kB per simulated second of C4) is not counted
//! ahead.

use std::io;
use std::path::Path;

/// The default limit of `capflow serve --max-data-gb` (GB, 10^9 bytes).
pub const DEFAULT_MAX_DATA_GB: f64 = 20.0;

/// The bytes in the files under `dir` (0 when it does not exist). Files that go while it is walked (a summary
/// replaced, a run folder deleted) are skipped.
///
/// # Errors
/// When a folder that is there cannot be listed.
pub fn usage(dir: &Path) -> io::Result<u64> {
    let mut total = 0;
    let mut pending = vec![dir.to_path_buf()];
    while let Some(folder) = pending.pop() {
        let entries = match std::fs::read_dir(&folder) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
            entries => entries?,
        };
        for entry in entries {
            let Ok(meta) = entry.and_then(|e| Ok((e.path(), e.path().symlink_metadata()?))) else { continue };
            if meta.1.is_dir() {
                pending.push(meta.0);
            } else {
                total += meta.1.len();
            }
        }
    }
    Ok(total)
}

/// Why a run was refused: the data folder is full.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{}", self.message())]
pub struct DataFull {
    /// What the data folder holds (bytes).
    pub used_bytes: u64,
    /// The VTK output the run would write (bytes, estimated).
    pub vtk_bytes: u64,
    /// The frames the run would keep (bytes, estimated).
    pub frame_bytes: u64,
    /// The limit (GB), as given to `--max-data-gb`.
    pub limit_gb: f64,
}

impl DataFull {
    /// The limit (bytes).
    pub fn limit_bytes(&self) -> u64 {
        limit_bytes(self.limit_gb)
    }

    fn message(&self) -> String {
        let limit = format!("this server's limit of {} (--max-data-gb {})", size(self.limit_bytes()), self.limit_gb);
        if self.used_bytes > self.limit_bytes() {
            format!("the data folder holds {}, more than {limit}; delete runs to make room", size(self.used_bytes))
        } else if self.vtk_bytes > 0 {
            format!(
                "the data folder holds {} of {limit}, and this run's VTK output would add about {} and its kept \
                 frames about {}; delete runs to make room, or ask for fewer VTK frames",
                size(self.used_bytes),
                size(self.vtk_bytes),
                size(self.frame_bytes)
            )
        } else {
            format!(
                "the data folder holds {} of {limit}, and this run's kept frames would add about {}; delete runs to \
                 make room",
                size(self.used_bytes),
                size(self.frame_bytes)
            )
        }
    }
}

/// `gb` (10^9 bytes) in bytes.
pub fn limit_bytes(gb: f64) -> u64 {
    (gb * 1e9).round() as u64
}

/// Refuses a run that would take the data folder beyond `limit_gb`: `used_bytes` now, plus its `vtk_bytes` and
/// its kept `frame_bytes`.
///
/// # Errors
/// [`DataFull`] as said.
pub fn check(used_bytes: u64, vtk_bytes: f64, frame_bytes: f64, limit_gb: f64) -> Result<(), DataFull> {
    let (vtk_bytes, frame_bytes) = (vtk_bytes.max(0.0).ceil() as u64, frame_bytes.max(0.0).ceil() as u64);
    if used_bytes.saturating_add(vtk_bytes).saturating_add(frame_bytes) > limit_bytes(limit_gb) {
        return Err(DataFull { used_bytes, vtk_bytes, frame_bytes, limit_gb });
    }
    Ok(())
}

/// A size for people: bytes, kB, MB or GB (powers of 1000), three significant digits at least.
fn size(bytes: u64) -> String {
    let b = bytes as f64;
    match bytes {
        0..1_000 => format!("{bytes} bytes"),
        1_000..1_000_000 => format!("{:.1} kB", b / 1e3),
        1_000_000..1_000_000_000 => format!("{:.1} MB", b / 1e6),
        _ => format!("{:.2} GB", b / 1e9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limit_counts_what_is_there_and_the_vtk_to_come() {
        assert_eq!(check(999, 0.0, 0.0, 1e-6), Ok(()));
        assert_eq!(check(900, 0.0, 100.0, 1e-6), Ok(()));
        assert!(check(900, 0.0, 101.0, 1e-6).is_err());
        let full = check(1001, 0.0, 0.0, 1e-6).unwrap_err();
        assert_eq!(
            full.to_string(),
            "the data folder holds 1.0 kB, more than this server's limit of 1.0 kB (--max-data-gb 0.000001); \
             delete runs to make room"
        );
        let vtk = check(5_000_000_000, 15.7e9, 3.9e6, 20.0).unwrap_err();
        assert_eq!(
            vtk.to_string(),
            "the data folder holds 5.00 GB of this server's limit of 20.00 GB (--max-data-gb 20), and this run's \
             VTK output would add about 15.70 GB and its kept frames about 3.9 MB; delete runs to make room, or \
             ask for fewer VTK frames"
        );
        let frames = check(19_999_000_000, 0.0, 3.9e6, 20.0).unwrap_err();
        assert_eq!(
            frames.to_string(),
            "the data folder holds 20.00 GB of this server's limit of 20.00 GB (--max-data-gb 20), and this run's \
             kept frames would add about 3.9 MB; delete runs to make room"
        );
    }

    #[test]
    fn usage_adds_the_files_of_every_folder() {
        let dir = std::env::temp_dir().join(format!("capflow-disk-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("r-000001/vtk")).unwrap();
        std::fs::write(dir.join("last-id"), "1").unwrap();
        std::fs::write(dir.join("r-000001/log.csv"), vec![b'x'; 1234]).unwrap();
        std::fs::write(dir.join("r-000001/vtk/frame-00000.vtu"), vec![b'y'; 100_000]).unwrap();
        assert_eq!(usage(&dir).unwrap(), 1 + 1234 + 100_000);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(usage(&dir).unwrap(), 0);
    }
}
