//! The bus: the one definition both sides of iceoryx2 link against.
//!
//! Payload types, service names, the two device state machines (EtherCAT AL, CiA 402), the torque
//! quantisation and the few syscall wrappers the cyclic exchange needs all live here once, so the
//! master and the joint emulators cannot drift apart (a payload defined twice gets two iceoryx2 type
//! names and the services refuse to open).

mod al;
mod cia402;
mod mailbox;
mod names;
mod pdo;
mod physics;
pub mod services;
pub mod shm_access;
mod status;
mod torque;
pub mod wait;

pub use al::{AL_ACK_FLAG, AL_ERROR_FLAG, AlMachine, AlState, AlTransition, al_code};
pub use cia402::{Cia402, Cia402State, Command, controlword, error_code, statusword};
pub use mailbox::{Identity, IdentityMismatch, MailboxRequest, MailboxResponse, mailbox_abort};
pub use names::ServiceNames;
pub use pdo::{
    ClockMode, FrameHeader, JointReply, LegFrame, MODE_CYCLIC_SYNC_TORQUE, RejectCounters, RxPdo,
    TxPdo,
};
pub use physics::PhysicsState;
pub use status::{
    JointStatus, NOT_IN_STEADY_STATE, StatusCommand, StatusReply, StatusRequest, fixed_str,
    read_fixed_str,
};
pub use torque::{
    TorqueError, checked_torque_to_increments, increments_to_torque, torque_to_increments,
};
