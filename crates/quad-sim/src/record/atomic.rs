//! Output that appears whole or not at all: a file, or a set of files, written
//! under a staging name in the destination's own directory (so on the same file
//! system) and renamed into place once complete. A write that fails, or a
//! writer dropped before it commits, leaves nothing at the destination: the
//! staging file or directory is removed (or, for [`AtomicFile::keep_unfinished`],
//! left under its staging name), and an earlier file at the destination stays as
//! it was until the new one replaces it.
//!
//! - [`AtomicFile`]: one file, written through `Write`/`Seek` (a streaming
//!   writer such as a CSV or MCAP writer can own it) and renamed by
//!   [`AtomicFile::commit`]; [`write_atomically`] for a file written at once.
//! - [`StagingDir`]: a set of files written into a staging directory inside the
//!   output directory and moved into it by [`StagingDir::commit`], the file that
//!   vouches for the set (a `metrics.json`, a `sweep.json`) removed first and
//!   moved last.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A step of an atomic write that failed, with the path it failed on.
#[derive(Debug, thiserror::Error)]
#[error("cannot {action} {}: {error}", .path.display())]
pub struct AtomicError {
    /// What was being done: `create`, `write`, `replace`, `move into place`, `use`.
    pub action: &'static str,
    /// The file or directory it was done to.
    pub path: PathBuf,
    /// The OS error.
    pub error: std::io::Error,
}

impl AtomicError {
    fn new<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Self + 'a {
        move |error| Self {
            action,
            path: path.to_owned(),
            error,
        }
    }
}

/// A file written under `.NAME.partial` beside its destination `NAME` and
/// renamed to it by [`AtomicFile::commit`]. Dropped uncommitted, the staging
/// file is removed.
#[derive(Debug)]
pub struct AtomicFile {
    /// `None` once committed.
    file: Option<File>,
    staging: PathBuf,
    destination: PathBuf,
    keep_unfinished: bool,
}

impl AtomicFile {
    /// Creates the staging file of `destination` (the destination itself is not
    /// touched until [`commit`](Self::commit)).
    ///
    /// # Errors
    /// A destination without a file name, or a directory that does not exist or
    /// is not writable: said now, before anything is written.
    pub fn create(destination: &Path) -> Result<Self, AtomicError> {
        let staging = staging_path(destination)?;
        let file = File::create(&staging).map_err(AtomicError::new("create", &staging))?;
        Ok(Self {
            file: Some(file),
            staging,
            destination: destination.to_owned(),
            keep_unfinished: false,
        })
    }

    /// Leaves an uncommitted file under its staging name when dropped instead of
    /// removing it: for a recording a streaming reader can still read after its
    /// writer failed. [`abandon`](Self::abandon) still removes it.
    #[must_use]
    pub fn keep_unfinished(mut self) -> Self {
        self.keep_unfinished = true;
        self
    }

    /// Where the bytes are until the commit.
    pub fn staging_path(&self) -> &Path {
        &self.staging
    }

    /// Where the file will be.
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Flushes the file to disk and renames it to its destination (an earlier
    /// file there is replaced in one step). Returns the destination.
    ///
    /// # Errors
    /// The flush or the rename that fails; the staging file is then removed
    /// (or kept, after [`keep_unfinished`](Self::keep_unfinished)).
    pub fn commit(mut self) -> Result<PathBuf, AtomicError> {
        // The data on disk before the name: after a crash the destination holds
        // the old file or the whole new one.
        if let Some(file) = self.file.as_mut() {
            file.sync_all().map_err(AtomicError::new("write", &self.staging))?;
        }
        std::fs::rename(&self.staging, &self.destination)
            .map_err(AtomicError::new("move into place", &self.destination))?;
        self.file = None;
        Ok(self.destination.clone())
    }

    /// Ends without a file at the destination: the staging file is removed.
    pub fn abandon(mut self) {
        self.keep_unfinished = false;
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.open()?.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.open()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.open()?.seek(pos)
    }
}

impl AtomicFile {
    fn open(&mut self) -> std::io::Result<&mut File> {
        self.file
            .as_mut()
            .ok_or_else(|| std::io::Error::other("the file is already committed"))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() && !self.keep_unfinished {
            let _ = std::fs::remove_file(&self.staging);
        }
    }
}

/// Writes `bytes` to `destination` through an [`AtomicFile`]: the destination
/// holds the earlier file or all of `bytes`, never a part.
///
/// # Errors
/// As [`AtomicFile::create`], a write and [`AtomicFile::commit`].
pub fn write_atomically(destination: &Path, bytes: &[u8]) -> Result<(), AtomicError> {
    let mut file = AtomicFile::create(destination)?;
    file.write_all(bytes).map_err(AtomicError::new("write", destination))?;
    file.commit().map(drop)
}

fn staging_path(destination: &Path) -> Result<PathBuf, AtomicError> {
    let name = destination.file_name().ok_or_else(|| AtomicError {
        action: "create",
        path: destination.to_owned(),
        error: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
    })?;
    Ok(destination.with_file_name(format!(".{}.partial", name.to_string_lossy())))
}

/// A staging directory inside an output directory: files (or directories) are
/// written into it and moved into the output directory together by
/// [`StagingDir::commit`]. Dropped uncommitted, it is removed with everything in
/// it.
#[derive(Debug)]
pub struct StagingDir {
    out: PathBuf,
    dir: PathBuf,
    committed: bool,
}

impl StagingDir {
    /// Creates `out` if needed and a fresh staging directory in it,
    /// `.PREFIX-PID.partial` (a leftover of a killed run with the same process
    /// id is removed first).
    ///
    /// # Errors
    /// An `out` that exists and is not a directory, or that cannot be created or
    /// written.
    pub fn create(out: &Path, prefix: &str) -> Result<Self, AtomicError> {
        if out.exists() && !out.is_dir() {
            return Err(AtomicError {
                action: "use",
                path: out.to_owned(),
                error: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "exists and is not a directory"),
            });
        }
        std::fs::create_dir_all(out).map_err(AtomicError::new("create", out))?;
        let dir = out.join(format!(".{prefix}-{}.partial", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir).map_err(AtomicError::new("create", &dir))?;
        Ok(Self {
            out: out.to_owned(),
            dir,
            committed: false,
        })
    }

    /// The staging directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The output directory.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Where `name` is written before the commit.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Moves `names` (written in the staging directory) into the output
    /// directory in their order, except `seal`, the file that vouches for the
    /// set: the earlier `seal` is removed first and the new one (if among
    /// `names`) moved last, so that while the files move, and if a move fails,
    /// no `seal` vouches for a mix of two runs. A staged directory replaces a
    /// directory of its name. Returns the destinations in the order moved.
    ///
    /// # Errors
    /// The removal of the earlier `seal` or a move that fails; what was not yet
    /// moved is removed with the staging directory.
    pub fn commit<S: AsRef<str>>(mut self, names: &[S], seal: &str) -> Result<Vec<PathBuf>, AtomicError> {
        let stale = self.out.join(seal);
        match std::fs::remove_file(&stale) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(AtomicError::new("replace", &stale)(e)),
            _ => {}
        }
        let names: Vec<&str> = names.iter().map(AsRef::as_ref).collect();
        let ordered = names
            .iter()
            .filter(|n| **n != seal)
            .chain(names.iter().filter(|n| **n == seal));
        let mut moved = Vec::with_capacity(names.len());
        for name in ordered {
            let from = self.dir.join(name);
            let to = self.out.join(name);
            if from.is_dir() && to.is_dir() {
                std::fs::remove_dir_all(&to).map_err(AtomicError::new("replace", &to))?;
            }
            std::fs::rename(&from, &to).map_err(AtomicError::new("move into place", &to))?;
            moved.push(to);
        }
        self.committed = true;
        let _ = std::fs::remove_dir_all(&self.dir);
        Ok(moved)
    }
}

impl Drop for StagingDir {
    fn drop(&mut self) {
        if !self.committed {
            // Whatever was written is incomplete: none of it stays.
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("quad-sim-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_committed_file_replaces_the_earlier_one_and_leaves_no_staging_file() {
        let dir = temp_dir("commit");
        let path = dir.join("a.csv");
        std::fs::write(&path, "old").expect("write");
        let mut file = AtomicFile::create(&path).expect("create");
        file.write_all(b"new").expect("write");
        assert_eq!(
            std::fs::read_to_string(&path).expect("read"),
            "old",
            "untouched before the commit"
        );
        assert!(file.staging_path().exists());
        assert_eq!(file.commit().expect("commit"), path);
        assert_eq!(std::fs::read_to_string(&path).expect("read"), "new");
        assert_eq!(entries(&dir), ["a.csv"]);
        write_atomically(&path, b"newer").expect("write");
        assert_eq!(std::fs::read_to_string(&path).expect("read"), "newer");
        assert_eq!(entries(&dir), ["a.csv"]);
    }

    #[test]
    fn a_dropped_or_abandoned_file_leaves_nothing_unless_kept() {
        let dir = temp_dir("drop");
        let path = dir.join("b.mcap");
        let mut file = AtomicFile::create(&path).expect("create");
        file.write_all(b"half").expect("write");
        drop(file);
        assert!(entries(&dir).is_empty());

        let mut kept = AtomicFile::create(&path).expect("create").keep_unfinished();
        kept.write_all(b"half").expect("write");
        let staging = kept.staging_path().to_owned();
        drop(kept);
        assert_eq!(entries(&dir), [".b.mcap.partial"]);
        assert_eq!(std::fs::read(&staging).expect("kept"), b"half");

        AtomicFile::create(&path).expect("create").keep_unfinished().abandon();
        assert!(entries(&dir).is_empty());
    }

    #[test]
    fn errors_name_the_path() {
        let dir = temp_dir("errors");
        let missing = dir.join("no_such_dir").join("c.csv");
        let e = AtomicFile::create(&missing).expect_err("no directory");
        assert_eq!(e.path, dir.join("no_such_dir").join(".c.csv.partial"));
        assert!(e.to_string().starts_with("cannot create "), "{e}");
        let file = dir.join("a_file");
        std::fs::write(&file, "x").expect("write");
        let e = StagingDir::create(&file, "t").expect_err("not a directory");
        assert_eq!(e.path, file);
        assert!(e.to_string().contains("not a directory"), "{e}");
        assert!(AtomicFile::create(Path::new("/")).is_err());
    }

    #[test]
    fn a_staging_dir_moves_its_files_with_the_seal_last_and_a_dropped_one_leaves_nothing() {
        let dir = temp_dir("staging");
        let out = dir.join("out");
        let staging = StagingDir::create(&out, "t").expect("create");
        std::fs::write(staging.file("metrics.json"), "{}").expect("write");
        std::fs::write(staging.file("a.csv"), "a").expect("write");
        std::fs::create_dir(staging.file("series")).expect("dir");
        std::fs::write(staging.file("series").join("0.csv"), "0").expect("write");
        let moved = staging
            .commit(&["metrics.json", "a.csv", "series"], "metrics.json")
            .expect("commit");
        assert_eq!(moved, [out.join("a.csv"), out.join("series"), out.join("metrics.json")]);
        assert_eq!(entries(&out), ["a.csv", "metrics.json", "series"]);

        // A second set replaces the first; the series directory with it.
        let staging = StagingDir::create(&out, "t").expect("create");
        std::fs::create_dir(staging.file("series")).expect("dir");
        std::fs::write(staging.file("series").join("1.csv"), "1").expect("write");
        staging.commit(&["series"], "metrics.json").expect("commit");
        assert_eq!(entries(&out), ["a.csv", "series"], "the earlier seal is gone");
        assert_eq!(entries(&out.join("series")), ["1.csv"]);

        // Dropped before the commit: nothing new, the earlier files as they were.
        let staging = StagingDir::create(&out, "t").expect("create");
        std::fs::write(staging.file("a.csv"), "half").expect("write");
        drop(staging);
        assert_eq!(entries(&out), ["a.csv", "series"]);
        assert_eq!(std::fs::read_to_string(out.join("a.csv")).expect("read"), "a");

        // A name that was never written: the error names its destination.
        let staging = StagingDir::create(&out, "t").expect("create");
        let e = staging.commit(&["missing.csv"], "metrics.json").expect_err("missing");
        assert_eq!(e.path, out.join("missing.csv"));
        assert_eq!(entries(&out), ["a.csv", "series"]);
    }
}
