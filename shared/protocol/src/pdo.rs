//! Cyclic process data: the master's frame per leg and each joint's reply.
//!
//! Integers in stated units, as a drive speaks: torque in `drive.torque_resolution_nm` increments,
//! position and velocity in motor-side encoder increments. Times are CLOCK_MONOTONIC ns (realtime
//! clock) or virtual k·period ns (lockstep clock); both processes run on one host, so the clocks agree.

use crate::config::JOINTS_PER_LEG;
use iceoryx2::prelude::ZeroCopySend;

/// CiA 402 mode of operation: cyclic synchronous torque.
pub const MODE_CYCLIC_SYNC_TORQUE: i8 = 10;

/// Which clock the master runs; it changes when a new torque takes effect inside the period.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ClockMode {
    /// Wall-clock deadlines: a torque acts from the frame's arrival on.
    #[default]
    Realtime = 0,
    /// Virtual time: a torque acts exactly at the sync instant; joints notify the master on reply.
    Lockstep = 1,
}

impl ClockMode {
    pub fn from_u8(v: u8) -> ClockMode {
        if v == 1 {
            ClockMode::Lockstep
        } else {
            ClockMode::Realtime
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// One joint's outputs (master → joint).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.RxPdo.v1")]
pub struct RxPdo {
    pub cycle: u64,
    pub sync_time_ns: u64,
    /// CiA 402 0x6040.
    pub controlword: u16,
    /// CiA 402 0x6060 (10 = cyclic synchronous torque).
    pub modes_of_operation: i8,
    /// AL control: requested `AlState` code | `AL_ACK_FLAG`.
    pub requested_al_state: u8,
    /// CiA 402 0x6071, in `drive.torque_resolution_nm` increments.
    pub target_torque_inc: i32,
}

/// One joint's inputs (joint → master), latched at the sync instant after the frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.TxPdo.v1")]
pub struct TxPdo {
    /// The frame this answers.
    pub cycle: u64,
    /// The instant the inputs were latched (t_{k+1}).
    pub latch_time_ns: u64,
    /// CiA 402 0x6041.
    pub statusword: u16,
    /// CiA 402 0x6061.
    pub mode_display: i8,
    /// AL status register: `AlState` code | `AL_ERROR_FLAG`.
    pub al_state: u8,
    /// AL status code (0x0134).
    pub al_status_code: u16,
    /// CiA 402 0x603F.
    pub error_code: u16,
    /// 0x6064, motor-side encoder increments (multi-turn).
    pub position_actual_inc: i32,
    /// 0x606C, motor-side increments per second.
    pub velocity_actual_inc_s: i32,
    /// 0x6077, torque increments.
    pub torque_actual_inc: i32,
}

/// Header of every leg frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.FrameHeader.v1")]
pub struct FrameHeader {
    /// Session nonce of the sending master: a joint serves one master at a time.
    pub master_id: u64,
    pub cycle: u64,
    /// t_k.
    pub sync_time_ns: u64,
    pub period_ns: u64,
    /// `ClockMode`.
    pub clock: u8,
    pub leg_index: u8,
    pub _pad: [u8; 6],
}

/// The master's frame for one leg: every joint's RxPDO (each joint acts on its own slot and uses
/// the others' commands for its replica of the leg's dynamics).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.LegFrame.v1")]
pub struct LegFrame {
    pub header: FrameHeader,
    pub joints: [RxPdo; JOINTS_PER_LEG],
}

/// Frames a joint refused, by reason (cumulative since the emulator started).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.RejectCounters.v1")]
pub struct RejectCounters {
    pub foreign_master: u32,
    pub stale_cycle: u32,
    pub torque_out_of_range: u32,
    pub unknown_controlword: u32,
    pub unsupported_mode: u32,
    pub malformed: u32,
    pub watchdog_trips: u32,
    pub _pad: u32,
}

impl RejectCounters {
    pub fn total(&self) -> u64 {
        self.foreign_master as u64
            + self.stale_cycle as u64
            + self.torque_out_of_range as u64
            + self.unknown_controlword as u64
            + self.unsupported_mode as u64
            + self.malformed as u64
    }
}

/// One joint's reply to a frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.JointReply.v2")]
pub struct JointReply {
    /// The nonce of the frame answered (a reply to another master never counts).
    pub master_id: u64,
    /// Random per emulator process start, as in its mailbox identity: a change mid-run means another
    /// process now answers for this slot (a restart, or an impostor), whose state is not the one
    /// the master walked to OP.
    pub instance_id: u64,
    /// When the frame was taken in and when this reply was published (CLOCK_MONOTONIC ns).
    pub frame_rx_ns: u64,
    pub reply_tx_ns: u64,
    pub tx: TxPdo,
    pub rejects: RejectCounters,
    /// Bus-order index of the replying joint.
    pub joint_index: u8,
    pub _pad: [u8; 7],
}
