//! Little-endian CDR (XCDR1, the encoding ROS 2 and rosbag2 use) for the logged messages, and the
//! ros2msg schema texts that describe them.
//!
//! Hand-written rather than serde-based so the logger encodes straight from a [`CycleRecord`]
//! into one reusable buffer: after the first few messages nothing allocates. The unit tests check
//! every message byte for byte against the `cdr` crate; [`reader`] mirrors the writer so
//! `rtmaster inspect` can decode without knowing anything but these layouts.
//!
//! [`CycleRecord`]: crate::record::CycleRecord

pub mod decode;
pub mod encode;
pub mod reader;
pub mod schema;
pub mod writer;

pub use reader::{CdrError, CdrReader};
pub use writer::CdrWriter;

#[cfg(test)]
mod tests;
