//! Output directories that appear complete or not at all.

use std::path::{Path, PathBuf};

/// Why [`Staging::new`] refuses a directory that holds files, without `force`.
pub const NOT_EMPTY: &str = "directory is not empty";

use crate::{Error, Result};

/// The output directory being written: a sibling staging directory renamed into place when the
/// directory did not exist, or a staging directory inside it whose entries are moved in at the
/// end. Dropped without commit, it removes everything it wrote.
pub struct Staging {
    out: PathBuf,
    /// Where to write the outputs until commit.
    pub dir: PathBuf,
    /// The output directory did not exist: rename the staging directory itself.
    whole: bool,
    committed: bool,
}

impl Staging {
    /// Starts writing `out` (refused if it is a non-empty directory and not `force`).
    pub fn new(out: &Path, force: bool) -> Result<Staging> {
        let pid = super::unique_suffix();
        if out.exists() {
            if !out.is_dir() {
                return Err(Error::OutputDir {
                    path: out.to_path_buf(),
                    why: "exists and is not a directory",
                });
            }
            let non_empty = std::fs::read_dir(out)
                .map_err(|e| Error::io(out, e))?
                .next()
                .is_some();
            if non_empty && !force {
                return Err(Error::OutputDir {
                    path: out.to_path_buf(),
                    why: NOT_EMPTY,
                });
            }
            let dir = out.join(format!(".cf-scan-partial-{pid}"));
            std::fs::create_dir(&dir).map_err(|e| Error::io(&dir, e))?;
            Ok(Staging {
                out: out.to_path_buf(),
                dir,
                whole: false,
                committed: false,
            })
        } else {
            let name = out
                .file_name()
                .ok_or_else(|| Error::OutputDir {
                    path: out.to_path_buf(),
                    why: "not a directory path",
                })?
                .to_string_lossy()
                .to_string();
            let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
            if let Some(parent) = parent {
                std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
            }
            let dir = out.with_file_name(format!(".{name}.cf-scan-partial-{pid}"));
            std::fs::create_dir(&dir).map_err(|e| Error::io(&dir, e))?;
            Ok(Staging {
                out: out.to_path_buf(),
                dir,
                whole: true,
                committed: false,
            })
        }
    }

    /// Moves everything written into place.
    pub fn commit(mut self) -> Result<()> {
        if self.whole {
            std::fs::rename(&self.dir, &self.out).map_err(|e| Error::io(&self.out, e))?;
        } else {
            for e in std::fs::read_dir(&self.dir).map_err(|e| Error::io(&self.dir, e))? {
                let e = e.map_err(|e| Error::io(&self.dir, e))?;
                let to = self.out.join(e.file_name());
                // A folder of an earlier run (e.g. subsets with other fractions) is replaced
                // as a whole.
                if to.is_dir() {
                    std::fs::remove_dir_all(&to).map_err(|er| Error::io(&to, er))?;
                }
                std::fs::rename(e.path(), &to).map_err(|er| Error::io(&to, er))?;
            }
            std::fs::remove_dir(&self.dir).map_err(|e| Error::io(&self.dir, e))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}
