//! Write-to-temporary-then-rename, so that an interrupted or failed run leaves no half-written
//! output behind. Small enough that a crate (tempfile's `persist`) would add nothing but a
//! dependency of the library.

use std::fs::File;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// A file being written under a temporary name beside its final path.
///
/// [`AtomicFile::commit`] renames it into place; dropping it without committing removes the
/// temporary file.
#[derive(Debug)]
pub struct AtomicFile {
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

impl AtomicFile {
    /// Creates the temporary file for `dest` and returns it with its handle.
    pub fn create(dest: impl AsRef<Path>) -> Result<(AtomicFile, File)> {
        let dest = dest.as_ref().to_path_buf();
        let name = dest.file_name().ok_or_else(|| Error::NotAFilePath {
            path: dest.to_path_buf(),
        })?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp-{}", super::unique_suffix()));
        let tmp = dest.with_file_name(tmp_name);
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        Ok((
            AtomicFile {
                tmp,
                dest,
                committed: false,
            },
            file,
        ))
    }

    /// The final path.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Moves the finished file into place.
    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.tmp, &self.dest).map_err(|e| Error::io(&self.dest, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn nothing_left_without_commit() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("out.txt");
        {
            let (_a, mut f) = AtomicFile::create(&dest).unwrap();
            f.write_all(b"half").unwrap();
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let (a, mut f) = AtomicFile::create(&dest).unwrap();
        f.write_all(b"whole").unwrap();
        drop(f);
        a.commit().unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
