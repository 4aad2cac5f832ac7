//! rtmaster-protocol: what travels on the bus, defined once for both sides.
//!
//! Payload types (PDOs, the mailbox, the status request and reply, the emulators' physics channel),
//! the two device state machines (EtherCAT AL, CiA 402) and the torque quantisation live here once,
//! so the master and the joint emulators cannot drift apart (a payload defined twice gets two
//! iceoryx2 type names and the services refuse to open).
//!
//! It depends on iceoryx2 only for the `ZeroCopySend` derive on the payloads (and the type names
//! it gives them), which iceoryx2 requires of anything it carries without copying; it opens no
//! services and makes no syscalls. Opening the services is `rtmaster-iceoryx2`'s job.

use rtmaster_config as config;

mod al;
mod cia402;
mod mailbox;
mod pdo;
mod physics;
mod status;
mod torque;

pub use al::{AL_ACK_FLAG, AL_ERROR_FLAG, AlMachine, AlState, AlTransition, al_code};
pub use cia402::{Cia402, Cia402State, Command, controlword, error_code, statusword};
pub use mailbox::{Identity, IdentityMismatch, MailboxRequest, MailboxResponse, mailbox_abort};
pub use pdo::{
    ClockMode, FrameHeader, JointReply, LegFrame, MODE_CYCLIC_SYNC_TORQUE, RejectCounters, RxPdo,
    TxPdo,
};
pub use physics::PhysicsState;
pub use status::{
    ALL, JointStatus, NOT_IN_STEADY_STATE, Refusal, StatusCommand, StatusReply, StatusRequest,
    Tunable, describe_operator, fixed_str, hold, operator_code, operator_name, outcome,
    read_fixed_str,
};
pub use torque::{
    TorqueError, checked_torque_to_increments, increments_to_torque, torque_to_increments,
};
