//! Files written whole or not at all: under a temporary name that no reader
//! globs for, synced, then renamed.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::OutputError;

/// Suffix of files being written; they never match `*.parquet` or `*.mcap`.
pub const PARTIAL_SUFFIX: &str = ".partial";

/// A file written under `<name>.partial` and renamed to `<name>` by
/// [`AtomicFile::commit`]; dropped uncommitted, the temporary is removed.
#[derive(Debug)]
pub struct AtomicFile {
    writer: BufWriter<File>,
    pending: PendingRename,
}

/// The rename that makes a temporary file final; dropped unused, it removes
/// the temporary.
#[derive(Debug)]
pub struct PendingRename {
    path: PathBuf,
    partial: PathBuf,
    armed: bool,
}

impl AtomicFile {
    /// Creates `<path>.partial` (and the parent directories).
    pub fn create(path: &Path) -> Result<AtomicFile, OutputError> {
        let io = |source| OutputError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut partial = path.as_os_str().to_owned();
        partial.push(PARTIAL_SUFFIX);
        let partial = PathBuf::from(partial);
        let file = File::create(&partial).map_err(io)?;
        Ok(AtomicFile {
            writer: BufWriter::new(file),
            pending: PendingRename {
                path: path.to_path_buf(),
                partial,
                armed: true,
            },
        })
    }

    /// The writer of the temporary file.
    pub fn writer(&mut self) -> &mut BufWriter<File> {
        &mut self.writer
    }

    /// The writer, and the rename to do once it is done (for writers that
    /// take ownership of their output, like MCAP's).
    pub fn into_parts(self) -> (BufWriter<File>, PendingRename) {
        (self.writer, self.pending)
    }

    /// Flushes, syncs and renames the temporary to the final name.
    pub fn commit(self) -> Result<PathBuf, OutputError> {
        self.pending.commit(self.writer)
    }
}

impl PendingRename {
    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes and syncs `writer` (the temporary's), then renames the temporary.
    pub fn commit(mut self, mut writer: BufWriter<File>) -> Result<PathBuf, OutputError> {
        let io = |source| OutputError::Io {
            path: self.path.clone(),
            source,
        };
        writer.flush().map_err(io)?;
        let file = writer.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        drop(file);
        std::fs::rename(&self.partial, &self.path).map_err(io)?;
        self.armed = false;
        Ok(self.path.clone())
    }
}

impl Drop for PendingRename {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}

/// Removes leftover `*.partial` files under `dir` (from a killed process).
pub fn remove_partials(dir: &Path) -> std::io::Result<usize> {
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(0);
    };
    for entry in entries {
        let path = entry?.path();
        if path.is_dir() {
            removed += remove_partials(&path)?;
        } else if path.to_string_lossy().ends_with(PARTIAL_SUFFIX) {
            std::fs::remove_file(&path)?;
            removed += 1;
        }
    }
    Ok(removed)
}
