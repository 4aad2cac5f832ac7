//! The `rtmaster` library part: the MCAP logger and the log tools, linked by the binary and by
//! the system tests (which need the producer in-process to count allocations and stall the logger).

pub mod inspect;
pub mod live;
pub mod logger;
pub mod plot;
pub mod width;
