//! Writing result files atomically: a temporary file in the same folder, then a rename, so an
//! interrupted or failed run never leaves a partial file under the final name.
//!
//! [`write_atomic`] does it for one file; [`StagedFiles`] for a set of files that belong
//! together (a calibration's result files, a simulated recording and its truth): each is
//! written to a hidden temporary file first, and only [`StagedFiles::commit`] renames them all
//! into place. A set that fails or is dropped uncommitted leaves no file behind, and a rename
//! that fails half-way removes the files already renamed, since a set mixing two runs would be
//! worse than none.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The I/O error of a write refused after Ctrl-C (its source is [`crate::interrupt::Interrupted`]).
fn interrupted_io_error() -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::Interrupted, crate::interrupt::Interrupted)
}

/// A set of files written into one folder all-or-nothing.
#[derive(Debug)]
pub struct StagedFiles {
    folder: PathBuf,
    /// (temporary, final) paths.
    staged: Vec<(PathBuf, PathBuf)>,
}

impl StagedFiles {
    /// Stages files for `folder` (created if missing).
    pub fn new(folder: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(folder)?;
        Ok(Self { folder: folder.to_path_buf(), staged: Vec::new() })
    }

    /// The folder the files go to.
    pub fn folder(&self) -> &Path {
        &self.folder
    }

    /// Opens the temporary file for `name`; returns it and its temporary path.
    pub fn create(&mut self, name: &str) -> std::io::Result<(File, PathBuf)> {
        let target = self.folder.join(name);
        let tmp = self.folder.join(format!(".{name}.tmp-{}", std::process::id()));
        let file = File::create(&tmp)?;
        self.staged.push((tmp.clone(), target));
        Ok((file, tmp))
    }

    /// Stages `name` with `contents`.
    pub fn write(&mut self, name: &str, contents: &[u8]) -> std::io::Result<()> {
        let (mut f, _) = self.create(name)?;
        f.write_all(contents)?;
        f.sync_all()
    }

    /// Renames every staged file into place; on failure none of them is left. Returns the
    /// final paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, (PathBuf, std::io::Error)> {
        let staged = std::mem::take(&mut self.staged);
        if crate::interrupt::requested() {
            remove_all(&staged);
            return Err((self.folder.clone(), interrupted_io_error()));
        }
        for (tmp, _) in &staged {
            if let Err(e) = File::open(tmp).and_then(|f| f.sync_all()) {
                remove_all(&staged);
                return Err((tmp.clone(), e));
            }
        }
        let mut written: Vec<PathBuf> = Vec::new();
        for (i, (tmp, target)) in staged.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, target) {
                remove_all(&staged[i..]);
                for done in &written {
                    let _ = std::fs::remove_file(done);
                }
                return Err((target.clone(), e));
            }
            written.push(target.clone());
        }
        Ok(written)
    }
}

fn remove_all(staged: &[(PathBuf, PathBuf)]) {
    for (tmp, _) in staged {
        let _ = std::fs::remove_file(tmp);
    }
}

impl Drop for StagedFiles {
    /// An uncommitted set leaves nothing behind.
    fn drop(&mut self) {
        remove_all(&self.staged);
    }
}

/// Writes `contents` to `path` atomically.
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "output path has no file name"))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        if crate::interrupt::requested() {
            return Err(interrupted_io_error());
        }
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file left");
        let missing = dir.path().join("no/such/dir/out.txt");
        assert!(write_atomic(&missing, b"x").is_err());
    }

    #[test]
    fn staged_files_appear_together_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let mut set = StagedFiles::new(dir.path()).unwrap();
        set.write("a.txt", b"a").unwrap();
        set.write("b.txt", b"b").unwrap();
        assert!(!dir.path().join("a.txt").exists(), "nothing under a final name before commit");
        let written = set.commit().unwrap();
        assert_eq!(written.len(), 2);
        assert_eq!(std::fs::read_to_string(dir.path().join("b.txt")).unwrap(), "b");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no temporary file left");

        let other = tempfile::tempdir().unwrap();
        {
            let mut set = StagedFiles::new(other.path()).unwrap();
            set.write("c.txt", b"c").unwrap();
            // Dropped without commit (an error or an interrupt on the way).
        }
        assert_eq!(std::fs::read_dir(other.path()).unwrap().count(), 0, "an uncommitted set leaves nothing");

        // A rename that fails (the target is a non-empty folder) rolls the whole set back.
        let third = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(third.path().join("y.txt/inside")).unwrap();
        let mut set = StagedFiles::new(third.path()).unwrap();
        set.write("x.txt", b"x").unwrap();
        set.write("y.txt", b"y").unwrap();
        assert!(set.commit().is_err());
        assert!(!third.path().join("x.txt").exists(), "the file renamed before the failure is removed");
        assert_eq!(std::fs::read_dir(third.path()).unwrap().count(), 1, "only the blocking folder remains");
    }
}
