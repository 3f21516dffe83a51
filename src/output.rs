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
///
/// A destination that is a symlink is its target: the file replaces the target, in the
/// target's folder, and the link stays. A destination that is not a regular file (a device,
/// a FIFO, a socket) cannot be replaced by one: it is written directly, in order
/// ([`is_special`] tells callers whose writes could not be taken back there).
#[derive(Debug)]
pub struct AtomicFile {
    kind: Kind,
    destination: PathBuf,
}

#[derive(Debug)]
enum Kind {
    /// A temporary file beside the destination, renamed over it on commit.
    Temp(tempfile::NamedTempFile),
    /// The destination itself, a device, a FIFO or a socket; `block` for a block device,
    /// which is flushed to its medium on commit.
    Direct { file: File, block: bool },
}

impl AtomicFile {
    /// Starts writing `destination`. Fails if its folder does not exist, or it is a folder.
    pub fn create(destination: &Path) -> Result<AtomicFile> {
        let destination = resolved(destination)?;
        if let Some(kind) = direct(&destination)? {
            return Ok(AtomicFile { kind, destination });
        }
        let parent = existing_parent(&destination)?;
        if destination.is_dir() {
            return Err(Error::Output {
                path: destination,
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
            kind: Kind::Temp(temp),
            destination,
        })
    }

    /// A buffered writer over the file.
    pub fn writer(&self) -> Result<BufWriter<Writeback>> {
        let (file, regular) = match &self.kind {
            Kind::Temp(temp) => (temp.as_file(), true),
            Kind::Direct { file, .. } => (file, false),
        };
        let file = file.try_clone().map_err(|e| Error::io(self.path(), e))?;
        Ok(BufWriter::with_capacity(
            1 << 20,
            Writeback {
                file,
                regular,
                written: 0,
                started: 0,
            },
        ))
    }

    /// Where the file is while it is written (for writers that open it by name).
    pub fn path(&self) -> &Path {
        match &self.kind {
            Kind::Temp(temp) => temp.path(),
            Kind::Direct { .. } => &self.destination,
        }
    }

    /// Where the file will be once committed.
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// A folder for scratch files of this file's writer: beside the destination, or for a
    /// destination written directly, the system's temporary folder.
    pub fn scratch_folder(&self) -> PathBuf {
        match &self.kind {
            Kind::Temp(temp) => temp
                .path()
                .parent()
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
            Kind::Direct { .. } => std::env::temp_dir(),
        }
    }

    /// Flushes the file to disk and renames it to its destination.
    pub fn commit(self) -> Result<()> {
        match self.kind {
            Kind::Temp(temp) => {
                temp.as_file()
                    .sync_all()
                    .map_err(|e| Error::io(temp.path(), e))?;
                temp.persist(&self.destination)
                    .map_err(|e| Error::io(&self.destination, e.error))?;
            }
            Kind::Direct { file, block } => {
                if block {
                    file.sync_all()
                        .map_err(|e| Error::io(&self.destination, e))?;
                }
            }
        }
        Ok(())
    }
}

/// Whether `path` names a place that cannot be replaced by a file: a device, a FIFO or a
/// socket (following symlinks). A path that does not exist can.
pub fn is_special(path: &Path) -> bool {
    special_kind(path).is_some()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Special {
    Device { block: bool },
    Fifo,
    Socket,
}

fn special_kind(path: &Path) -> Option<Special> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let kind = std::fs::metadata(path).ok()?.file_type();
        if kind.is_char_device() {
            return Some(Special::Device { block: false });
        }
        if kind.is_block_device() {
            return Some(Special::Device { block: true });
        }
        if kind.is_fifo() {
            return Some(Special::Fifo);
        }
        if kind.is_socket() {
            return Some(Special::Socket);
        }
    }
    let _ = path;
    None
}

/// `destination` opened for writing in place, when it is a device, a FIFO (this waits for a
/// reader, as a shell's redirection does) or a socket (connected to).
fn direct(destination: &Path) -> Result<Option<Kind>> {
    let Some(special) = special_kind(destination) else {
        return Ok(None);
    };
    let at = |e| Error::io(destination, e);
    let file = match special {
        #[cfg(unix)]
        Special::Socket => {
            let stream = std::os::unix::net::UnixStream::connect(destination).map_err(at)?;
            File::from(std::os::fd::OwnedFd::from(stream))
        }
        _ => std::fs::OpenOptions::new()
            .write(true)
            .open(destination)
            .map_err(at)?,
    };
    let block = special == Special::Device { block: true };
    Ok(Some(Kind::Direct { file, block }))
}

/// `path` with every symlink at its end followed: the file a write to `path` should replace.
fn resolved(path: &Path) -> Result<PathBuf> {
    let mut path = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&path) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = std::fs::read_link(&path).map_err(|e| Error::io(&path, e))?;
                // A relative target is relative to the link's folder; join keeps an absolute one.
                path = match path.parent() {
                    Some(parent) => parent.join(target),
                    None => target,
                };
            }
            _ => return Ok(path),
        }
    }
    Err(Error::Output {
        path,
        message: "too many levels of symbolic links".into(),
    })
}

/// What a run reads, so that no output replaces it: files, known by device and inode
/// whatever path reaches them (a symlink, a hard link), and folders no output may be
/// written in (a ROS 2 bag's, whose files its metadata lists).
#[derive(Debug, Default, Clone)]
pub struct Reads {
    /// Files read.
    pub files: Vec<PathBuf>,
    /// Folders read as a whole.
    pub folders: Vec<PathBuf>,
}

impl Reads {
    /// The files under `folder`, `depth` levels down (a dataset's scans, times and poses):
    /// an output may be written in the folder, but replace none of them.
    pub fn files_under(folder: &Path, depth: usize) -> Reads {
        fn walk(folder: &Path, depth: usize, files: &mut Vec<PathBuf>) {
            let Ok(entries) = std::fs::read_dir(folder) else {
                return;
            };
            for entry in entries.flatten() {
                let path = entry.path();
                match entry.file_type() {
                    Ok(t) if t.is_dir() && depth > 0 => walk(&path, depth - 1, files),
                    Ok(t) if !t.is_dir() => files.push(path),
                    _ => {}
                }
            }
        }
        let mut files = Vec::new();
        walk(folder, depth, &mut files);
        Reads {
            files,
            folders: Vec::new(),
        }
    }

    /// [`refuse`](Self::refuse) for each of `outputs`.
    pub fn refuse_all<'a>(&self, outputs: impl IntoIterator<Item = &'a Path>) -> Result<()> {
        outputs.into_iter().try_for_each(|o| self.refuse(o))
    }

    /// Refuses `output` when it is a file read, or lies in a folder read.
    pub fn refuse(&self, output: &Path) -> Result<()> {
        let output = resolved(output)?;
        if let Some(input) = self.files.iter().find(|f| same_file(f, &output)) {
            return Err(Error::Output {
                path: output.clone(),
                message: format!(
                    "is the input {} (the same file): the output would replace it; write it \
                     elsewhere",
                    input.display()
                ),
            });
        }
        // Where the output will be: its folder (which must exist), or itself if a folder.
        let place = if output.is_dir() {
            output.clone()
        } else {
            existing_parent(&output)?
        };
        let Ok(place) = place.canonicalize() else {
            return Ok(());
        };
        for folder in &self.folders {
            if folder.canonicalize().is_ok_and(|f| place.starts_with(f)) {
                return Err(Error::Output {
                    path: output.clone(),
                    message: format!(
                        "is in the input's folder {}: the output would be taken for part of \
                         it; write it elsewhere",
                        folder.display()
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Whether `a` and `b` are one file (both existing), by device and inode.
fn same_file(a: &Path, b: &Path) -> bool {
    let (Ok(a), Ok(b)) = (std::fs::metadata(a), std::fs::metadata(b)) else {
        return false;
    };
    if !a.is_file() || !b.is_file() {
        return false;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        a.dev() == b.dev() && a.ino() == b.ino()
    }
    #[cfg(not(unix))]
    {
        let _ = (a, b);
        false
    }
}

/// A file that asks the kernel to start writing its bytes to disk every [`WRITEBACK_BYTES`],
/// without waiting for it, so that the flush when it is committed has little left to wait for.
#[derive(Debug)]
pub struct Writeback {
    file: File,
    /// A regular file, whose write-back can be started early.
    regular: bool,
    written: u64,
    started: u64,
}

/// How many written bytes [`Writeback`] lets accumulate before it starts their write-back.
pub const WRITEBACK_BYTES: u64 = 8 << 20;

impl Write for Writeback {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        if self.regular && self.written - self.started >= WRITEBACK_BYTES {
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
