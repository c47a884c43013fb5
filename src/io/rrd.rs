//! A rerun recording file (`.rrd`) that appears complete or not at all: the stream saves to a
//! temporary name beside the destination, and [`RrdFile::finish`] sends the blueprint, flushes,
//! closes and renames it. Dropped unfinished, it removes the temporary file.

use std::path::{Path, PathBuf};

use rerun::blueprint::{Blueprint, BlueprintActivation};
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::{Error, Result};

pub struct RrdFile {
    /// Taken (and dropped, which finalises the file) by `finish`.
    rec: Option<RecordingStream>,
    tmp: PathBuf,
    dest: PathBuf,
}

impl RrdFile {
    /// Starts a recording (application id `cf-scan`) for `dest`.
    pub fn create(dest: &Path) -> Result<Self> {
        let name = dest
            .file_name()
            .ok_or_else(|| Error::NotAFilePath {
                path: dest.to_path_buf(),
            })?
            .to_string_lossy()
            .to_string();
        // The temporary name keeps `.rrd` so that nothing is confused about the format.
        let tmp = dest.with_file_name(format!(".{name}.partial-{}.rrd", std::process::id()));
        let rec = RecordingStreamBuilder::new("cf-scan")
            .save(&tmp)
            .map_err(|e| Error::output(dest, e.to_string()))?;
        Ok(RrdFile {
            rec: Some(rec),
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// The stream to log to.
    pub fn rec(&self) -> &RecordingStream {
        self.rec.as_ref().expect("not finished")
    }

    /// An output error on the destination.
    pub fn err(&self, e: impl std::fmt::Display) -> Error {
        Error::output(&self.dest, e.to_string())
    }

    /// Sends `blueprint` (activated), finalises the file and moves it into place.
    pub fn finish(self, blueprint: Blueprint) -> Result<()> {
        self.finish_by(|rec| blueprint.send(rec, BlueprintActivation::default()))
    }

    /// Sends the blueprint of [`super::blueprint`]'s `root` and `time`, finalises the file and
    /// moves it into place.
    pub fn finish_with(
        self,
        root: &super::blueprint::Container,
        time: &super::blueprint::TimePanel,
    ) -> Result<()> {
        self.finish_by(|rec| super::blueprint::send(rec, root, time))
    }

    fn finish_by(
        mut self,
        send: impl FnOnce(&RecordingStream) -> rerun::RecordingStreamResult<()>,
    ) -> Result<()> {
        let rec = self.rec.take().expect("not finished");
        send(&rec).map_err(|e| self.err(e))?;
        rec.flush_blocking().map_err(|e| self.err(e))?;
        // Dropping the last handle finalises the file (footer and manifest).
        rec.disconnect();
        drop(rec);
        std::fs::rename(&self.tmp, &self.dest).map_err(|e| Error::io(&self.dest, e))
    }
}

impl Drop for RrdFile {
    fn drop(&mut self) {
        // Reached with the file still under its temporary name only when finish was not
        // called (an error elsewhere): leave nothing behind.
        if let Some(rec) = self.rec.take() {
            rec.disconnect();
            drop(rec);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
