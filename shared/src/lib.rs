//! rtmaster-shared: the one crate both sides of the bus link.
//!
//! Everything that must agree between the master and the joint emulators lives here once: the
//! configuration schema and its units, the leg model, trajectories, controllers, process-data types,
//! service names and the cycle record with its CDR encoding.

pub mod bus;
pub mod cdr;
pub mod config;
pub mod control;
pub mod metrics;
pub mod model;
pub mod record;
pub mod rt;
pub mod trajectory;
pub mod units;
