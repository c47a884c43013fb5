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
    /// [`Staging::replacing`] with force: swap the staging directory for an existing output
    /// directory.
    swap: bool,
    committed: bool,
}

impl Staging {
    /// Starts writing `out` (refused if it is a non-empty directory and not `force`).
    pub fn new(out: &Path, force: bool) -> Result<Staging> {
        let pid = super::unique_suffix();
        if out.exists() {
            Self::check_existing(out, force)?;
            let dir = out.join(format!(".cf-scan-partial-{pid}"));
            std::fs::create_dir(&dir).map_err(|e| Error::io(&dir, e))?;
            Ok(Staging {
                out: out.to_path_buf(),
                dir,
                whole: false,
                swap: false,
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
                swap: false,
                committed: false,
            })
        }
    }

    /// Starts writing `out` as a whole: a staging directory beside it that replaces it on
    /// commit (with `force`, an existing `out` is moved aside and removed after the rename;
    /// without, a non-empty `out` is refused). Readers and concurrent writers see the old
    /// directory or one complete new one, never a mix: of two writers committing at once, one
    /// fails. For directories that hold only cf-scan's files (a shard's partial).
    pub fn replacing(out: &Path, force: bool) -> Result<Staging> {
        if out.exists() {
            Self::check_existing(out, force)?;
        }
        let mut s = Staging::new(&Self::absent(out), false)?;
        s.out = out.to_path_buf();
        // Without force, the plain rename of commit fails if another writer got there first.
        s.swap = force;
        Ok(s)
    }

    /// An existing `out` must be a directory, and empty unless `force`.
    fn check_existing(out: &Path, force: bool) -> Result<()> {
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
        Ok(())
    }

    /// A sibling path of `out` that does not exist (where [`Staging::new`] stages as a whole).
    fn absent(out: &Path) -> PathBuf {
        let name = out
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().to_string());
        out.with_file_name(format!(".{name}.cf-scan-new-{}", super::unique_suffix()))
    }

    /// Moves everything written into place.
    pub fn commit(mut self) -> Result<()> {
        if self.swap {
            let old = Self::absent(&self.out);
            let moved = match std::fs::rename(&self.out, &old) {
                Ok(()) => true,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
                Err(e) => return Err(Error::io(&self.out, e)),
            };
            if let Err(e) = std::fs::rename(&self.dir, &self.out) {
                // Put the old directory back unless another writer's took its place.
                if moved && std::fs::rename(&old, &self.out).is_err() {
                    let _ = std::fs::remove_dir_all(&old);
                }
                return Err(Error::Output {
                    path: self.out.clone(),
                    msg: format!(
                        "could not be replaced; another process may have written it at the same time ({e})"
                    ),
                });
            }
            if moved {
                let _ = std::fs::remove_dir_all(&old);
            }
        } else if self.whole {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replacing_swaps_whole_directories() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("part");
        let write = |force: bool, text: &str| -> Result<()> {
            let s = Staging::replacing(&out, force)?;
            std::fs::write(s.dir.join("a.txt"), text).unwrap();
            s.commit()
        };
        write(false, "one").unwrap();
        assert!(write(false, "two").is_err());
        std::fs::write(out.join("stale.txt"), "old").unwrap();
        write(true, "three").unwrap();
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "three");
        // The old directory is gone as a whole, and nothing is left beside it.
        assert!(!out.join("stale.txt").exists());
        let names: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("part")]);
        // Two writers started before either commits: without force the second fails, with
        // force the last one's whole directory stands.
        for force in [false, true] {
            let o2 = tmp.path().join(format!("race-{force}"));
            let a = Staging::replacing(&o2, force).unwrap();
            let b = Staging::replacing(&o2, force).unwrap();
            std::fs::write(a.dir.join("a.txt"), "a").unwrap();
            std::fs::write(b.dir.join("b.txt"), "b").unwrap();
            a.commit().unwrap();
            assert_eq!(b.commit().is_ok(), force);
            let names: Vec<_> = std::fs::read_dir(&o2)
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect();
            assert_eq!(
                names,
                vec![std::ffi::OsString::from(if force {
                    "b.txt"
                } else {
                    "a.txt"
                })]
            );
            std::fs::remove_dir_all(&o2).unwrap();
        }
        // Dropped without commit: nothing changes.
        let s = Staging::replacing(&out, true).unwrap();
        std::fs::write(s.dir.join("a.txt"), "four").unwrap();
        drop(s);
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "three");
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
    }
}
