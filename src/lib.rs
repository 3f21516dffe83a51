//! scanmap: LiDAR logs into MCAP, and maps out of them.
//!
//! Convert a KITTI odometry sequence into a ROS 2 MCAP log that Foxglove, ROS 2 and Rerun open
//! as it is:
//!
//! ```no_run
//! use scanmap::{convert, kitti};
//!
//! let seq = kitti::Sequence::open("sequences/00".as_ref(), &Default::default())?;
//! let summary = convert::convert(&seq, "00.mcap".as_ref(), &Default::default(), &mut |_| {})?;
//! println!("{} scans, {:.1} MB/s", summary.scans, summary.mb_per_s);
//! # Ok::<(), scanmap::Error>(())
//! ```
//!
//! Pipeline stages are modules:
//! - datasets: [`kitti`], [`kitti_raw`] and [`scan_folder`] (with [`cloud_file`]), which
//!   [`convert`] writes as logs;
//! - logs: [`source`] reads every form behind one seam, over [`mcap_io`] (MCAP, which it also
//!   writes), [`bag`] (ROS 1 bags) and [`ros2_bag`] (ROS 2 bags);
//! - messages: [`ros2`] and [`ros1`] encode and decode them, [`profile`] says which a log uses;
//! - [`process`] maps a log, [`odometry`] poses bare scans, [`synth`] makes test sequences
//!   with ground truth.

#![warn(missing_docs)]

pub mod bag;
pub mod cli;
pub mod cloud_file;
pub mod convert;
pub mod error;
pub mod evaluate;
pub mod grid;
pub mod input;
pub mod interrupt;
pub mod kitti;
pub mod kitti_raw;
pub mod loops;
pub mod map3d;
pub mod math;
pub mod mcap_io;
pub mod names;
pub mod octomap;
pub mod odometry;
pub mod output;
pub mod png;
pub mod pointcloud;
pub mod process;
pub mod profile;
pub mod register;
pub mod ros1;
pub mod ros2;
pub mod ros2_bag;
pub mod scan_folder;
pub mod source;
pub mod synth;
pub mod tf;
pub mod trajectory;
#[cfg(feature = "rerun")]
pub mod viz;
pub mod voxel;

pub use error::{Error, Result};
