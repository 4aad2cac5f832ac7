//! rtmaster-log: the log format.
//!
//! The fixed-size records the real-time side hands to the logger ([`record`]) and their CDR
//! encoding with the ros2msg schemas that describe them ([`cdr`]), and the one table of logged
//! topics that the logger, the live view and `inspect` iterate ([`topics`]). Pure: no I/O, so
//! the controller crate can fill a record without linking any transport.

use rtmaster_config as config;

pub mod cdr;
pub mod record;
pub mod topics;
