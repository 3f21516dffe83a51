//! MCAP at the edges: a ROS 2 log writer that registers each schema and channel once, and the
//! summary reader behind `scanmap info`.

mod chunk;
mod info;
mod reader;
mod recover;
mod writer;

pub use info::{ChannelInfo, ChunkInfo, LogInfo, log_info, summary_info};
pub use reader::{InputMessage, LogEvent, LogReader, RawChunk};
pub use recover::ScanReport;
pub use writer::{Compression, LogWriter, WriterParams};
