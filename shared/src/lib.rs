//! rtmaster-shared: the facade over the crates both sides of the bus link.
//!
//! Each responsibility is its own crate under `shared/` (see docs/design.md, "Crates and dependency
//! direction"); this crate re-exports them under the module paths the daemon, the joint emulator and
//! the tests have always used (`rtmaster_shared::config`, `rtmaster_shared::bus`, ...).

pub use rtmaster_config as config;
pub use rtmaster_config::units;
pub use rtmaster_control::{control, metrics, model, trajectory};
pub use rtmaster_log::{cdr, record, topics};
pub use rtmaster_rt as rt;

/// The bus: what it carries (`rtmaster-protocol`) and the iceoryx2 transport that carries it
/// (`rtmaster-iceoryx2`).
pub mod bus {
    pub use rtmaster_iceoryx2::{ServiceNames, doorbell, services, shm_access, wait};
    pub use rtmaster_protocol::*;
}
