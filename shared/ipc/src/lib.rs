//! rtmaster-iceoryx2: the iceoryx2 transport.
//!
//! Service names, opening the services with one set of settings for both sides, the access rules
//! for the shared-memory segments, and the few syscall wrappers the cyclic exchange needs (the
//! monotonic clock, sleeping to a deadline, waiting on a listener's descriptor), and the frame
//! doorbell that wakes the joints (`doorbell`). The payloads it carries are `rtmaster-protocol`'s.

use rtmaster_config as config;

pub mod doorbell;
mod names;
pub mod services;
pub mod shm_access;
pub mod wait;

pub use names::ServiceNames;
