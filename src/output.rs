//! Outputs are written under a temporary name beside their destination and renamed into place
//! when complete, so an interrupted run never leaves a half-written file under the real name.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The folder `destination` will be written in, which must exist.
pub fn existing_parent(destination: &Path) -> Result<PathBuf> {
    let parent = match destination.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(Error::Output {
            path: destination.to_path_buf(),
            message: format!("output folder {} does not exist", parent.display()),
        });
    }
    Ok(parent)
}

/// A file being written; [`AtomicFile::commit`] puts it in place, dropping it removes it.
#[derive(Debug)]
pub struct AtomicFile {
    temp: tempfile::NamedTempFile,
    destination: PathBuf,
}

impl AtomicFile {
    /// Starts writing `destination`. Fails if its folder does not exist, or it is a folder.
    pub fn create(destination: &Path) -> Result<AtomicFile> {
        let parent = existing_parent(destination)?;
        if destination.is_dir() {
            return Err(Error::Output {
                path: destination.to_path_buf(),
                message: "is a folder; a file cannot replace it".into(),
            });
        }
        let name = destination
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".partial");
        #[cfg(unix)]
        builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o644));
        let temp = builder
            .tempfile_in(&parent)
            .map_err(|e| Error::io(&parent, e))?;
        Ok(AtomicFile {
            temp,
            destination: destination.to_path_buf(),
        })
    }

    /// A buffered writer over the temporary file.
    pub fn writer(&self) -> Result<BufWriter<Writeback>> {
        let file = self
            .temp
            .as_file()
            .try_clone()
            .map_err(|e| Error::io(self.temp.path(), e))?;
        Ok(BufWriter::with_capacity(
            1 << 20,
            Writeback {
                file,
                written: 0,
                started: 0,
            },
        ))
    }

    /// Where the file is while it is written (for writers that open it by name).
    pub fn path(&self) -> &Path {
        self.temp.path()
    }

    /// Where the file will be once committed.
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Flushes the file to disk and renames it to its destination.
    pub fn commit(self) -> Result<()> {
        self.temp
            .as_file()
            .sync_all()
            .map_err(|e| Error::io(self.temp.path(), e))?;
        self.temp
            .persist(&self.destination)
            .map_err(|e| Error::io(&self.destination, e.error))?;
        Ok(())
    }
}

/// A file that asks the kernel to start writing its bytes to disk every [`WRITEBACK_BYTES`],
/// without waiting for it, so that the flush when it is committed has little left to wait for.
#[derive(Debug)]
pub struct Writeback {
    file: File,
    written: u64,
    started: u64,
}

/// How many written bytes [`Writeback`] lets accumulate before it starts their write-back.
pub const WRITEBACK_BYTES: u64 = 8 << 20;

impl Write for Writeback {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        if self.written - self.started >= WRITEBACK_BYTES {
            self.start_writeback();
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl Writeback {
    /// Starts writing what was written since the last call to disk. Only a hint: where the
    /// system cannot, the flush on commit does it all.
    #[cfg(target_os = "linux")]
    fn start_writeback(&mut self) {
        use std::os::fd::AsRawFd;
        let (start, len) = (self.started as i64, (self.written - self.started) as i64);
        // SAFETY: a plain system call on a file descriptor this struct owns; it reads no memory.
        unsafe {
            libc::sync_file_range(
                self.file.as_raw_fd(),
                start,
                len,
                libc::SYNC_FILE_RANGE_WRITE,
            );
        }
        self.started = self.written;
    }

    #[cfg(not(target_os = "linux"))]
    fn start_writeback(&mut self) {
        self.started = self.written;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_appears_under_the_name_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.mcap");
        let file = AtomicFile::create(&out).unwrap();
        file.writer().unwrap().write_all(b"hello").unwrap();
        assert!(!out.exists());
        file.commit().unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"hello");
    }

    #[test]
    fn a_dropped_file_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        drop(AtomicFile::create(&dir.path().join("x.mcap")).unwrap());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_missing_output_folder_is_named() {
        let err = AtomicFile::create(Path::new("/no/such/dir/x.mcap")).unwrap_err();
        assert!(
            err.to_string()
                .contains("output folder /no/such/dir does not exist"),
            "{err}"
        );
    }
}
