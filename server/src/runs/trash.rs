//! Deleting run folders so that no crash can bring a deleted run back.
//!
//! A delete is made durable before anything is removed: [`mark`] writes a [`MARKER`] file into the run folder
//! and syncs it (a run that is still on its thread goes on writing into its folder until it has stopped), then
//! [`remove`] renames the folder to `.deleted-<id>`, which is not a run folder's name, and only then removes it.
//! `remove_dir_all` alone is not atomic: a crash halfway could leave `run.json` and `summary.json` behind, and
//! the run would be listed again. At start-up [`sweep`] finishes what a crash cut short: it removes every
//! `.deleted-*` folder and every marked run folder, and the temporary zips of [`super::archive`].

use std::fs::File;
use std::io;
use std::path::Path;

/// The file that marks a run folder as deleted.
pub const MARKER: &str = "deleted";
/// The name of a folder being removed: this prefix, then the run's id.
const PREFIX: &str = ".deleted-";

/// Marks `dir` as deleted, durably (the marker and the folder's entry synced to disk); nothing to do when the
/// folder is already gone.
///
/// # Errors
/// When the marker cannot be written.
pub fn mark(dir: &Path) -> io::Result<()> {
    match File::create(dir.join(MARKER)) {
        Ok(f) => f.sync_all()?,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    }
    sync_dir(dir)
}

/// True when `dir` is marked as deleted.
pub fn is_marked(dir: &Path) -> bool {
    dir.join(MARKER).exists()
}

/// Removes a run folder: renamed out of the run folders' names first (synced), then removed; nothing to do when
/// it is already gone.
///
/// # Errors
/// When it can be neither renamed nor removed.
pub fn remove(dir: &Path) -> io::Result<()> {
    let (Some(parent), Some(name)) = (dir.parent(), dir.file_name()) else {
        return Err(io::Error::other(format!("{} is not a run folder", dir.display())));
    };
    let doomed = parent.join(format!("{PREFIX}{}", name.to_string_lossy()));
    // One left by a crash during an earlier removal of a folder of the same name.
    remove_all(&doomed)?;
    match std::fs::rename(dir, &doomed) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        renamed => renamed?,
    }
    sync_dir(parent)?;
    remove_all(&doomed)
}

/// Finishes the removals a crash cut short in `data_dir`: `.deleted-*` folders, marked run folders (`is_run`
/// says which names are run folders), and the temporary files whose names start with `temp_prefix`.
///
/// # Errors
/// When `data_dir` cannot be listed.
pub fn sweep(data_dir: &Path, is_run: impl Fn(&str) -> bool, temp_prefix: &str) -> io::Result<()> {
    for entry in std::fs::read_dir(data_dir)? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        let done = if name.starts_with(PREFIX) {
            remove_all(&path)
        } else if name.starts_with(temp_prefix) {
            std::fs::remove_file(&path)
        } else if is_run(&name) && is_marked(&path) {
            remove(&path)
        } else {
            continue;
        };
        match done {
            Ok(()) => tracing::info!("removed {}, left by a delete or a download the server did not finish", name),
            Err(e) => tracing::warn!("cannot remove {}: {e}", path.display()),
        }
    }
    Ok(())
}

fn remove_all(path: &Path) -> io::Result<()> {
    match std::fs::remove_dir_all(path) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Syncs a folder's entries (a new or renamed file in it) to disk; where folders cannot be opened as files
/// (Windows), renames are durable by themselves or not at all, and this does nothing.
fn sync_dir(dir: &Path) -> io::Result<()> {
    if cfg!(unix) {
        File::open(dir)?.sync_all()
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marked_and_half_removed_folders_are_swept() {
        let data = std::env::temp_dir().join(format!("capflow-trash-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&data);
        for name in ["r-000001", "r-000002", ".deleted-r-000003/vtk", "other"] {
            std::fs::create_dir_all(data.join(name)).unwrap();
            std::fs::write(data.join(name).join("run.json"), "{}").unwrap();
        }
        std::fs::write(data.join(".zip-r-000001-1.tmp"), "PK").unwrap();
        mark(&data.join("r-000002")).unwrap();
        mark(&data.join("other")).unwrap();
        sweep(&data, |n| n.starts_with("r-"), ".zip-").unwrap();
        let mut left: Vec<String> =
            std::fs::read_dir(&data).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
        left.sort();
        assert_eq!(left, ["other", "r-000001"], "a folder that is not a run's is left alone, marked or not");
        remove(&data.join("r-000001")).unwrap();
        remove(&data.join("r-000001")).unwrap();
        let left = std::fs::read_dir(&data).unwrap().count();
        std::fs::remove_dir_all(&data).unwrap();
        assert_eq!(left, 1);
    }
}
