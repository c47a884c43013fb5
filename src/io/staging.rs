//! Output directories that appear complete or not at all.
//!
//! Everything is written into a staging directory beside the output, which takes the output's
//! place in one rename at commit: onto a path that does not exist or an empty directory a plain
//! rename(2), and, with `force`, over an earlier output of cf-scan an exchange of the two
//! directories (Linux `renameat2(RENAME_EXCHANGE)`) after which the old one is removed. At every
//! moment the output path holds the old directory or the complete new one, whatever kills the
//! process; a killed run leaves only its staging directory beside the output, which the next
//! run there removes once its process is gone (each run holds an `flock` on its staging
//! directory's marker, so a run of another PID namespace or host sharing the file system is
//! never taken for a dead one).
//!
//! `force` replaces only directories that cf-scan wrote (they hold the marker file
//! [`MARKER`], checked again at the exchange), and never one that holds a file the run reads.
//! Two cases are not atomic: an output directory that is a mount point (a container's volume)
//! cannot be renamed, so the run stages inside it and moves its entries in at the end; and a
//! file system without an exchanging rename (NFS, many FUSE ones) gets two renames, between
//! which the output path is briefly absent.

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
    /// `out` is a mount point: `dir` is inside it and its entries are moved in at commit.
    inside: bool,
    /// The marker of `dir`, held locked while this run lives (see [`Staging::sweep`]).
    _lock: std::fs::File,
    committed: bool,
}

impl Staging {
    /// Starts writing `out`: refused if it exists and is not a directory, if it is a non-empty
    /// directory and not `force`, if it holds files without cf-scan's [`MARKER`], and, with
    /// `force`, if one of `reads` (the files and directories the run reads) lies inside it.
    pub fn new(out: &Path, force: bool, reads: &[&Path]) -> Result<Staging> {
        // An existing output is named by its real path: a symlink is followed (the link stays),
        // `.` and `dir/.` are the directory itself.
        let out = if out.exists() {
            std::fs::canonicalize(out).map_err(|e| Error::io(out, e))?
        } else {
            out.to_path_buf()
        };
        let out = out.as_path();
        let exists = out.exists();
        if exists {
            Self::check_existing(out, force)?;
            if force {
                Self::check_reads_outside(out, reads)?;
            }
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
        let parent = parent.unwrap_or(Path::new("."));
        let inside = exists && is_mount_point(out, parent);
        let (home, prefix) = if inside {
            (out, STAGING_TAG.to_string())
        } else {
            (parent, format!(".{name}{STAGING_TAG}"))
        };
        Self::sweep(home, &prefix);
        let dir = home.join(format!("{prefix}{}", super::unique_suffix()));
        std::fs::create_dir(&dir).map_err(|e| Error::io(&dir, e))?;
        let marker = dir.join(MARKER);
        // The same bytes for every output of a version (merged and single scans compare equal).
        let text = format!(
            "This directory is an output of cf-scan {}: `--force` may replace it as a whole.\n",
            env!("CARGO_PKG_VERSION")
        );
        let written = std::fs::write(&marker, text)
            .and_then(|()| std::fs::File::open(&marker))
            .and_then(|f| lock(&f, true).map(|_| f));
        let lock = match written {
            Ok(f) => f,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(Error::io(&marker, e));
            }
        };
        Ok(Staging {
            out: out.to_path_buf(),
            dir,
            force,
            inside,
            _lock: lock,
            committed: false,
        })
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

    /// With `force`: none of `reads` may lie inside `out`, which is replaced as a whole.
    fn check_reads_outside(out: &Path, reads: &[&Path]) -> Result<()> {
        for r in reads {
            if let Ok(real) = std::fs::canonicalize(r)
                && real.starts_with(out)
            {
                return Err(Error::Output {
                    path: r.to_path_buf(),
                    msg: format!(
                        "is read by this run and lies inside the output directory {}, which \
                         `force` replaces as a whole: write the output elsewhere",
                        out.display()
                    ),
                });
            }
        }
        Ok(())
    }

    /// Removes the staging directories in `home` whose names start with `prefix` and end in a
    /// staging suffix, and whose run is gone: nobody holds the lock on their marker. Best
    /// effort; a directory without a marker (another version's) is left alone.
    fn sweep(home: &Path, prefix: &str) {
        let Ok(rd) = std::fs::read_dir(home) else {
            return;
        };
        for e in rd.flatten() {
            let file = e.file_name().to_string_lossy().to_string();
            let Some(rest) = file.strip_prefix(prefix) else {
                continue;
            };
            // pid-nanos(hex)-counter, exactly (an output named `a.cf-scan-staging-7-x` is no
            // staging directory of `a`).
            let parts: Vec<&str> = rest.split('-').collect();
            let suffix = parts.len() == 3
                && parts[0].chars().all(|c| c.is_ascii_digit())
                && parts[1].chars().all(|c| c.is_ascii_hexdigit())
                && parts[2].chars().all(|c| c.is_ascii_digit())
                && parts.iter().all(|p| !p.is_empty());
            if !suffix {
                continue;
            }
            let Ok(f) = std::fs::File::open(e.path().join(MARKER)) else {
                continue;
            };
            if lock(&f, false).is_ok() {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }

    /// Puts the staged directory in place (see the module's doc).
    pub fn commit(mut self) -> Result<()> {
        if self.inside {
            self.move_entries_in()?;
            self.committed = true;
            return Ok(());
        }
        match std::fs::rename(&self.dir, &self.out) {
            Ok(()) => {}
            // The output exists and is not empty (ENOTEMPTY, or EEXIST on some systems).
            Err(e) if self.force && self.out.is_dir() => {
                // Still cf-scan's? (It may have been replaced while the run went on.)
                if !self.out.join(MARKER).is_file() {
                    return Err(Error::OutputDir {
                        path: self.out.clone(),
                        why: NOT_OURS,
                    });
                }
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

    /// A mount point's commit: every staged entry replaces the one of its name.
    fn move_entries_in(&self) -> Result<()> {
        for e in std::fs::read_dir(&self.dir).map_err(|e| Error::io(&self.dir, e))? {
            let e = e.map_err(|e| Error::io(&self.dir, e))?;
            let to = self.out.join(e.file_name());
            if to.is_dir() {
                std::fs::remove_dir_all(&to).map_err(|er| Error::io(&to, er))?;
            }
            std::fs::rename(e.path(), &to).map_err(|er| Error::io(&to, er))?;
        }
        std::fs::remove_dir(&self.dir).map_err(|e| Error::io(&self.dir, e))
    }
}

/// Whether `dir` is on another file system than `parent` (a mount point).
#[cfg(unix)]
fn is_mount_point(dir: &Path, parent: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(dir), std::fs::metadata(parent)) {
        (Ok(a), Ok(b)) => a.dev() != b.dev(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn is_mount_point(_dir: &Path, _parent: &Path) -> bool {
    false
}

/// An exclusive `flock` on `f`, waiting for it or not.
#[cfg(unix)]
fn lock(f: &std::fs::File, wait: bool) -> std::io::Result<()> {
    use std::os::unix::io::AsRawFd;
    let op = libc::LOCK_EX | if wait { 0 } else { libc::LOCK_NB };
    // SAFETY: the descriptor belongs to `f`, which outlives the call.
    if unsafe { libc::flock(f.as_raw_fd(), op) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(unix))]
fn lock(_f: &std::fs::File, wait: bool) -> std::io::Result<()> {
    // No lock: a staging directory is never taken for a dead run's.
    if wait {
        Ok(())
    } else {
        Err(std::io::Error::other("no flock"))
    }
}

/// Swaps two directories in one step where the file system can; else with two renames.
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
        return Ok(());
    }
    let e = std::io::Error::last_os_error();
    match e.raw_os_error() {
        // No exchanging rename on this file system or kernel.
        Some(libc::EINVAL | libc::ENOSYS | libc::EOPNOTSUPP) => two_renames(a, b),
        _ => Err(e),
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    two_renames(a, b)
}

/// Swaps two directories with two renames; `b` is absent for a moment in between.
fn two_renames(a: &Path, b: &Path) -> std::io::Result<()> {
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
            let s = Staging::new(&out, force, &[])?;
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
            let s = Staging::new(&empty, force, &[]).unwrap();
            std::fs::write(s.dir.join("b.txt"), "b").unwrap();
            s.commit().unwrap();
            assert_eq!(names(&empty), [MARKER, "b.txt"]);
        }
        // Two writers started before either commits: without force the second fails, with
        // force the last one's whole directory stands.
        for force in [false, true] {
            let o2 = tmp.path().join(format!("race-{force}"));
            let a = Staging::new(&o2, force, &[]).unwrap();
            let b = Staging::new(&o2, force, &[]).unwrap();
            std::fs::write(a.dir.join("a.txt"), "a").unwrap();
            std::fs::write(b.dir.join("b.txt"), "b").unwrap();
            a.commit().unwrap();
            assert_eq!(b.commit().is_ok(), force);
            assert_eq!(names(&o2), [MARKER, if force { "b.txt" } else { "a.txt" }]);
            std::fs::remove_dir_all(&o2).unwrap();
        }
        // Dropped without commit: nothing changes.
        let s = Staging::new(&out, true, &[]).unwrap();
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
        let e = Staging::new(&out, true, &[]).err().expect("refused");
        assert!(e.to_string().contains(NOT_OURS), "{e}");
        assert_eq!(names(&out), ["notes.txt"]);
        assert_eq!(names(tmp.path()), ["mine"]);
        // A file where the directory should be.
        let f = tmp.path().join("file");
        std::fs::write(&f, "x").unwrap();
        assert!(Staging::new(&f, true, &[]).is_err());
    }

    #[test]
    fn staging_of_gone_runs_is_swept() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        // A killed run's staging directory: its marker is locked by nobody.
        let dead = tmp.path().join(format!(".out{STAGING_TAG}4194305-1a-0"));
        std::fs::create_dir(&dead).unwrap();
        std::fs::write(dead.join(MARKER), "x").unwrap();
        // A live run's (whatever its pid says), and a directory that only looks like one.
        let live = Staging::new(&out, false, &[]).unwrap();
        let other = tmp.path().join(format!(".out{STAGING_TAG}7-x"));
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join(MARKER), "x").unwrap();
        let s = Staging::new(&out, false, &[]).unwrap();
        assert!(!dead.exists());
        assert!(live.dir.exists());
        assert!(other.exists());
        s.commit().unwrap();
        assert!(live.commit().is_err());
    }

    #[test]
    fn force_never_replaces_what_the_run_reads() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("logs");
        let s = Staging::new(&out, false, &[]).unwrap();
        std::fs::write(s.dir.join("a.mcap"), "log").unwrap();
        s.commit().unwrap();
        let input = out.join("a.mcap");
        let e = Staging::new(&out, true, &[&input]).err().expect("refused");
        assert!(
            e.to_string().contains("lies inside the output directory"),
            "{e}"
        );
        assert!(input.exists());
        // Through a symlink and `dir/.`: the same directory.
        let link = tmp.path().join("link");
        std::os::unix::fs::symlink(&out, &link).unwrap();
        assert!(Staging::new(&link, true, &[&input]).is_err());
        assert!(Staging::new(&out.join("."), true, &[&input]).is_err());
        // A forced replace through the link keeps the link and replaces its target.
        let s = Staging::new(&link, true, &[]).unwrap();
        std::fs::write(s.dir.join("b.mcap"), "new").unwrap();
        s.commit().unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(names(&out), [MARKER, "b.mcap"]);
    }
}
