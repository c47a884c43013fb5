//! Output directories that appear complete or not at all.
//!
//! Everything is written into a staging directory beside the output, which takes the output's
//! place in one rename at commit: onto a path that does not exist or an empty directory a plain
//! rename(2), and, with `force`, over an earlier output of cf-scan an exchange of the two
//! directories (Linux `renameat2(RENAME_EXCHANGE)`) after which the old one is removed. At every
//! moment the output path holds the old directory or the complete new one, whatever kills the
//! process; a killed run leaves only its staging directory beside the output, which the next
//! run there removes once its process is gone.
//!
//! `force` replaces only directories that cf-scan wrote (they hold the marker file
//! [`MARKER`]): a directory with other files in it is refused, never deleted.

use std::path::{Path, PathBuf};

/// Why [`Staging::new`] refuses a directory that holds files, without `force`.
pub const NOT_EMPTY: &str = "directory is not empty";

/// Why [`Staging::new`] refuses, even with `force`, a directory that cf-scan did not write.
pub const NOT_OURS: &str = "directory holds files that cf-scan did not write (it has no \
                            .cf-scan-output marker), so it is not replaced: remove it or \
                            choose another output directory";

/// The file that marks a directory as a complete output of cf-scan (its contents: a sentence
/// for people with the version).
pub const MARKER: &str = ".cf-scan-output";

const STAGING_TAG: &str = ".cf-scan-staging-";

use crate::{Error, Result};

/// The output directory being written: outputs go into [`Staging::dir`] until
/// [`Staging::commit`] puts it in place. Dropped without commit, it removes everything it wrote.
pub struct Staging {
    out: PathBuf,
    /// Where to write the outputs until commit.
    pub dir: PathBuf,
    /// Replace an existing output directory of cf-scan.
    force: bool,
    committed: bool,
}

impl Staging {
    /// Starts writing `out`: refused if it exists and is not a directory, if it is a non-empty
    /// directory and not `force`, and if it holds files without cf-scan's [`MARKER`].
    pub fn new(out: &Path, force: bool) -> Result<Staging> {
        if out.exists() {
            Self::check_existing(out, force)?;
        }
        let name = out
            .file_name()
            .filter(|n| *n != "." && *n != "..")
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
        Self::sweep(parent.unwrap_or(Path::new(".")), &name);
        let dir = out.with_file_name(format!(".{name}{STAGING_TAG}{}", super::unique_suffix()));
        std::fs::create_dir(&dir).map_err(|e| Error::io(&dir, e))?;
        let s = Staging {
            out: out.to_path_buf(),
            dir,
            force,
            committed: false,
        };
        let marker = s.dir.join(MARKER);
        // The same bytes for every output of a version (merged and single scans compare equal).
        let text = format!(
            "This directory is an output of cf-scan {}: `--force` may replace it as a whole.\n",
            env!("CARGO_PKG_VERSION")
        );
        std::fs::write(&marker, text).map_err(|e| Error::io(&marker, e))?;
        Ok(s)
    }

    /// An existing `out` must be a directory, and empty unless `force`; with `force`, one that
    /// cf-scan wrote.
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
        if non_empty && !out.join(MARKER).is_file() {
            return Err(Error::OutputDir {
                path: out.to_path_buf(),
                why: NOT_OURS,
            });
        }
        Ok(())
    }

    /// Removes the staging directories of `name` in `parent` left by processes that are gone
    /// (killed runs). Linux only (it asks /proc whether the process lives); best effort.
    fn sweep(parent: &Path, name: &str) {
        let proc = Path::new("/proc/self");
        if !proc.exists() {
            return;
        }
        let prefix = format!(".{name}{STAGING_TAG}");
        let Ok(rd) = std::fs::read_dir(parent) else {
            return;
        };
        for e in rd.flatten() {
            let file = e.file_name().to_string_lossy().to_string();
            let Some(rest) = file.strip_prefix(&prefix) else {
                continue;
            };
            let pid = rest.split('-').next().and_then(|p| p.parse::<u32>().ok());
            if let Some(pid) = pid
                && pid != std::process::id()
                && !Path::new(&format!("/proc/{pid}")).exists()
            {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }

    /// Puts the staged directory in place (see the module's doc).
    pub fn commit(mut self) -> Result<()> {
        match std::fs::rename(&self.dir, &self.out) {
            Ok(()) => {}
            // The output exists and is not empty (ENOTEMPTY, or EEXIST on some systems).
            Err(e) if self.force && self.out.is_dir() => {
                exchange(&self.dir, &self.out).map_err(|e2| Error::Output {
                    path: self.out.clone(),
                    msg: format!("could not be replaced ({e}; {e2})"),
                })?;
                // `dir` now holds the old output.
                let _ = std::fs::remove_dir_all(&self.dir);
            }
            Err(e) => {
                return Err(Error::Output {
                    path: self.out.clone(),
                    msg: if self.out.exists() {
                        format!(
                            "could not be written: it was created meanwhile, maybe by another \
                             process ({e})"
                        )
                    } else {
                        format!("could not be written ({e})")
                    },
                });
            }
        }
        self.committed = true;
        Ok(())
    }
}

/// Swaps two directories in one step.
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::other("path holds a NUL byte"))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both paths are NUL-terminated strings that live across the call; renameat2 only
    // reads them. The raw syscall avoids depending on the C library's wrapper (glibc >= 2.28).
    let r = unsafe {
        libc::syscall(
            libc::SYS_renameat2,
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Swaps two directories: two renames, with a moment in between where `b` does not exist
/// (systems without an exchanging rename).
#[cfg(not(target_os = "linux"))]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    let tmp = b.with_file_name(format!(
        ".{}{STAGING_TAG}{}",
        b.file_name().unwrap_or_default().to_string_lossy(),
        super::unique_suffix()
    ));
    std::fs::rename(b, &tmp)?;
    if let Err(e) = std::fs::rename(a, b) {
        let _ = std::fs::rename(&tmp, b);
        return Err(e);
    }
    std::fs::rename(&tmp, a)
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

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn outputs_are_swapped_in_whole() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("part");
        let write = |force: bool, text: &str| -> Result<()> {
            let s = Staging::new(&out, force)?;
            std::fs::write(s.dir.join("a.txt"), text).unwrap();
            s.commit()
        };
        write(false, "one").unwrap();
        assert_eq!(names(&out), [MARKER, "a.txt"]);
        let e = write(false, "two").unwrap_err();
        assert!(e.to_string().contains(NOT_EMPTY), "{e}");
        std::fs::write(out.join("stale.txt"), "old").unwrap();
        write(true, "three").unwrap();
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "three");
        // The old directory is gone as a whole, and nothing is left beside it.
        assert!(!out.join("stale.txt").exists());
        assert_eq!(names(tmp.path()), ["part"]);
        // Into an existing empty directory (a rename onto it), with or without force.
        for force in [false, true] {
            let empty = tmp.path().join(format!("empty-{force}"));
            std::fs::create_dir(&empty).unwrap();
            let s = Staging::new(&empty, force).unwrap();
            std::fs::write(s.dir.join("b.txt"), "b").unwrap();
            s.commit().unwrap();
            assert_eq!(names(&empty), [MARKER, "b.txt"]);
        }
        // Two writers started before either commits: without force the second fails, with
        // force the last one's whole directory stands.
        for force in [false, true] {
            let o2 = tmp.path().join(format!("race-{force}"));
            let a = Staging::new(&o2, force).unwrap();
            let b = Staging::new(&o2, force).unwrap();
            std::fs::write(a.dir.join("a.txt"), "a").unwrap();
            std::fs::write(b.dir.join("b.txt"), "b").unwrap();
            a.commit().unwrap();
            assert_eq!(b.commit().is_ok(), force);
            assert_eq!(names(&o2), [MARKER, if force { "b.txt" } else { "a.txt" }]);
            std::fs::remove_dir_all(&o2).unwrap();
        }
        // Dropped without commit: nothing changes.
        let s = Staging::new(&out, true).unwrap();
        std::fs::write(s.dir.join("a.txt"), "four").unwrap();
        drop(s);
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "three");
        assert_eq!(names(tmp.path()), ["empty-false", "empty-true", "part"]);
    }

    #[test]
    fn force_replaces_only_what_cf_scan_wrote() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("mine");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("notes.txt"), "a user's file").unwrap();
        let e = Staging::new(&out, true).err().expect("refused");
        assert!(e.to_string().contains(NOT_OURS), "{e}");
        assert_eq!(names(&out), ["notes.txt"]);
        assert_eq!(names(tmp.path()), ["mine"]);
        // A file where the directory should be.
        let f = tmp.path().join("file");
        std::fs::write(&f, "x").unwrap();
        assert!(Staging::new(&f, true).is_err());
    }

    #[test]
    fn staging_of_gone_processes_is_swept() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        // A killed run's staging directory (no process has pid 2^22 + 1 > pid_max's default)
        // and a live one's (this process).
        let dead = tmp.path().join(format!(".out{STAGING_TAG}4194305-1-0"));
        let live = tmp
            .path()
            .join(format!(".out{STAGING_TAG}{}-2-0", std::process::id()));
        for d in [&dead, &live] {
            std::fs::create_dir(d).unwrap();
            std::fs::write(d.join("frames.parquet"), "half").unwrap();
        }
        let s = Staging::new(&out, false).unwrap();
        s.commit().unwrap();
        assert!(!dead.exists());
        assert!(live.exists());
    }
}
