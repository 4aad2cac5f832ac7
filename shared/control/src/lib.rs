//! rtmaster-control: the leg model, trajectories, controllers and metrics.
//!
//! Pure maths: it depends on nalgebra, serde, `rtmaster-config` and `rtmaster-log` (for the record
//! a controller fills) and on nothing that talks to the OS, so the compiler guarantees that the
//! maths does no I/O (no iceoryx2, libc or thread-priority in its dependency tree).

pub use rtmaster_config as config;
pub use rtmaster_config::units;
pub use rtmaster_log::record;

pub mod control;
pub mod metrics;
pub mod model;
pub mod trajectory;
