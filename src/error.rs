//! The library's one error type. Every variant carries what a user needs to find the fault:
//! the file, and the line, byte offset, frame or topic.

use std::path::PathBuf;

/// Result with scanmap's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong reading a dataset or a log, or writing an output. Fields are
/// named for what they hold: `path` the file, `line` its 1-based line, `frame` a frame number.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)]
pub enum Error {
    /// The run was asked to stop ([`crate::interrupt`]).
    #[error("interrupted")]
    Interrupted,
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A text file (poses, times, calibration) has a malformed line.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },

    /// A binary file is damaged at a byte offset.
    #[error("{}: byte {offset}: {message}", path.display())]
    Corrupt {
        path: PathBuf,
        offset: usize,
        message: String,
    },

    /// A `.bin` scan's size is not a whole number of 16-byte points.
    #[error(
        "{}: size {len} bytes is not a multiple of 16 (x, y, z, reflectance as float32); \
         the last whole point ends at byte offset {}",
        path.display(), len - len % 16
    )]
    BinSize { path: PathBuf, len: u64 },

    /// A scan's frame number has no line in a poses or times file.
    #[error(
        "{}: frame {frame} (from {}) is past the end of the file, which has {available} entries",
        path.display(), scan.display()
    )]
    FrameOutOfRange {
        path: PathBuf,
        scan: PathBuf,
        frame: usize,
        available: usize,
    },

    /// A dataset folder is missing or holds no scans, or a scan cannot be held in a message.
    #[error("{}: {message}", path.display())]
    Dataset { path: PathBuf, message: String },

    /// An output cannot go where it was asked to: its folder does not exist, or a picture
    /// folder is there already with files in it.
    #[error("{}: {message}", path.display())]
    Output { path: PathBuf, message: String },

    /// A file that should be an MCAP log does not start with MCAP's magic.
    #[error("{}: not an MCAP file (no MCAP magic at byte 0)", path.display())]
    NotMcap { path: PathBuf },

    /// An MCAP file could not be read or written.
    #[error("{}: {source}", path.display())]
    Mcap {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },

    /// An MCAP file is readable but not what the command needs.
    #[error("{}: {message}", path.display())]
    Log { path: PathBuf, message: String },

    /// A CDR payload does not decode as its type.
    #[error("cannot decode {type_name}: {message}")]
    Decode { type_name: String, message: String },

    /// A message could not be encoded.
    #[error("cannot encode message: {message}")]
    Encode { message: String },

    /// The Rerun recording could not be started or written.
    #[error("rerun: {message}")]
    Viewer { message: String },

    /// A schema or channel id of a log being written is taken by another one: two inputs
    /// disagree, or a log holds more than 65535 channels.
    #[error("{name}: {what} id {id} is already taken{}", taken_by(by))]
    IdTaken {
        what: &'static str,
        id: u16,
        name: String,
        by: Option<String>,
    },
}

/// Who holds a taken id, for [`Error::IdTaken`]: nobody named means the ids ran out.
fn taken_by(by: &Option<String>) -> String {
    match by {
        Some(holder) => format!(" by {holder}"),
        None => "; a log holds at most 65535 channels".into(),
    }
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// An [`Error::Mcap`] for `path`.
    pub fn mcap(path: impl Into<PathBuf>, source: mcap::McapError) -> Self {
        Error::Mcap {
            path: path.into(),
            source,
        }
    }
}
