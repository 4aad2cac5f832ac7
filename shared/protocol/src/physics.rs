//! The joint-to-joint simulation channel of one leg (full-replica physics, docs/control-notes.md).
//! Never read by the master: a real leg couples its joints through the mechanics, not the bus.

use iceoryx2::prelude::ZeroCopySend;

/// One joint's own coordinate at t_{cycle}, published by its owner after integrating frame cycle−1.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.PhysicsState.v1")]
pub struct PhysicsState {
    pub master_id: u64,
    /// The state holds at t_cycle.
    pub cycle: u64,
    pub q_rad: f64,
    pub qd_rad_s: f64,
    /// Index in the leg (0 hip, 1 knee, 2 ankle).
    pub joint_in_leg: u8,
    /// Stick–slip lock flag of the friction model.
    pub stuck: u8,
    pub release_dir: i8,
    pub _pad: [u8; 5],
}
