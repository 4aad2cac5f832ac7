//! The fixed-size records the real-time side hands to the logger.
//!
//! They are `Copy`, hold no heap data and are pushed into a preallocated lock-free queue, so the
//! producer never allocates, locks or waits. Everything a viewer needs per cycle is in
//! [`CycleRecord`]; rare events (state changes, faults, misses) travel as [`EventRecord`]s and the
//! logger turns their codes into text.

use crate::config::MAX_JOINTS;

/// Working-counter verdict of one cycle (IgH `wc_state`).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WkcVerdict {
    /// No joint answered the previous frame.
    #[default]
    Zero = 0,
    /// Some but not all joints answered.
    Incomplete = 1,
    /// Every expected joint answered.
    Complete = 2,
}

impl WkcVerdict {
    pub fn judge(answered: u16, expected: u16) -> WkcVerdict {
        if answered == 0 {
            WkcVerdict::Zero
        } else if answered >= expected {
            WkcVerdict::Complete
        } else {
            WkcVerdict::Incomplete
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            WkcVerdict::Zero => "ZERO",
            WkcVerdict::Incomplete => "INCOMPLETE",
            WkcVerdict::Complete => "COMPLETE",
        }
    }
    pub fn from_u8(v: u8) -> WkcVerdict {
        match v {
            2 => WkcVerdict::Complete,
            1 => WkcVerdict::Incomplete,
            _ => WkcVerdict::Zero,
        }
    }
}

/// One joint's share of a cycle. Angles are link side, rad; torques N·m.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointCycle {
    pub q_des_rad: f64,
    pub qd_des_rad_s: f64,
    pub qdd_des_rad_s2: f64,
    /// Encoder-measured position (counts × resolution).
    pub q_meas_rad: f64,
    /// Finite-difference velocity from the encoder, eq. (8)'s numerator over L.
    pub qd_meas_rad_s: f64,
    /// Second difference of the encoder, the a_{k-1} of the discrete law.
    pub qdd_meas_rad_s2: f64,
    /// e = q_d − q_meas, rad (what Table 1 is computed from).
    pub error_rad: f64,
    /// ė = q̇_d − v, rad/s.
    pub error_rate_rad_s: f64,
    /// Torque sent this cycle (after saturation), N·m.
    pub torque_cmd_nm: f64,
    /// Torque the drive reports as applied (TxPDO torque actual), N·m.
    pub torque_actual_nm: f64,
    /// Sliding variable s = c_u (ė + λe), in the configured unit (rad/s or deg/s).
    pub sliding: f64,
    /// The gain M̄ in force, kg·m².
    pub gain_kgm2: f64,
    /// TDE estimate ψ̂ = τ(t−L) − M̄ q̈(t−L), eq. (8), N·m.
    pub tde_nm: f64,
    /// Raw encoder count (motor-side increments).
    pub position_counts: i32,
    /// CiA 402 statusword from the last reply.
    pub statusword: u16,
    /// AL status code of the joint (0 = no error).
    pub al_status_code: u16,
    /// EtherCAT AL state of the joint as the master sees it (`bus` state codes).
    pub al_state: u8,
    /// 1 if this joint's reply to the previous frame arrived in time.
    pub reply_ok: u8,
    /// Consecutive cycles without a valid reply.
    pub consecutive_misses: u16,
    /// CiA 402 error code (object 0x603F) from the last reply (0 = no error). For the per-joint
    /// `/diagnostics`; not a field of any per-cycle message.
    pub error_code: u16,
    /// Frames this joint's drive has refused so far (its reject counters' total, saturating at
    /// u32::MAX). For the per-joint `/diagnostics`; not a field of any per-cycle message.
    pub rejected_frames: u32,
}

/// One control cycle, as logged.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    pub cycle: u64,
    /// Scheduled deadline t_k, ns since the run's monotonic start (k × period in realtime mode).
    pub scheduled_ns: u64,
    /// Wake − deadline, ns (0 in simulation and lockstep).
    pub wake_latency_ns: i64,
    /// Time from wake-up to frame sent, ns.
    pub compute_ns: u32,
    /// Newest reply's arrival − frame send of the previous cycle, ns (0 when unknown).
    pub round_trip_ns: u32,
    /// Deadlines missed so far in this run (cycles skipped because the loop woke too late).
    pub missed_deadlines_total: u64,
    /// Cycles in which the log queue was full so far (records dropped before this one).
    pub log_drops_total: u64,
    pub wkc_answered: u16,
    pub wkc_expected: u16,
    pub wkc_verdict: u8,
    /// `ControllerKind::code()` (shared/config/src/schema.rs): 0 tdc, 1 st-tdc, 2 pd-gravity.
    pub controller: u8,
    pub joint_count: u8,
    pub _pad: u8,
    pub joints: [JointCycle; MAX_JOINTS],
}

impl Default for CycleRecord {
    fn default() -> Self {
        CycleRecord {
            cycle: 0,
            scheduled_ns: 0,
            wake_latency_ns: 0,
            compute_ns: 0,
            round_trip_ns: 0,
            missed_deadlines_total: 0,
            log_drops_total: 0,
            wkc_answered: 0,
            wkc_expected: 0,
            wkc_verdict: 0,
            controller: 0,
            joint_count: 0,
            _pad: 0,
            joints: [JointCycle::default(); MAX_JOINTS],
        }
    }
}

impl CycleRecord {
    pub fn joints(&self) -> &[JointCycle] {
        &self.joints[..self.joint_count as usize]
    }
    pub fn verdict(&self) -> WkcVerdict {
        WkcVerdict::from_u8(self.wkc_verdict)
    }
}

/// Severity of an event, with the values of `rcl_interfaces/msg/Log`.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventLevel {
    Debug = 10,
    Info = 20,
    Warn = 30,
    Error = 40,
    Fatal = 50,
}

/// What happened. The logger renders the text; the RT side only fills numbers.
#[repr(u16)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// Run started (value = period in ns).
    RunStarted = 1,
    /// Run ended normally (value = cycles run).
    RunFinished = 2,
    /// A joint changed AL state (value = new state code, value2 = old).
    JointStateChanged = 10,
    /// A joint was silent for `bus.lost_after_silence_ms` (value = silence, ms; value2 = 0), or
    /// another process answers for its slot (value2 = 1: its replies name another instance id).
    JointLost = 11,
    /// A lost joint answered again and was brought back (value = cycles it was lost).
    JointRecovered = 12,
    /// The others were quick-stopped because a joint was lost (value 0), its drive faulted (1) or
    /// an operator command took it out of control (2).
    QuickStop = 13,
    /// Every joint fell silent at once: a bus or host stall, not joint failures (value = cycles
    /// silent; value2 = 0: ridden through, torques held; 1: it reached the loss budget and every
    /// joint is lost).
    BusStall = 14,
    /// A drive reported a fault: AL error or CiA 402 fault (value = AL status code, value2 = CiA
    /// 402 error code), logged before the master acknowledges it.
    DriveFault = 15,
    /// The loop woke after one or more deadlines had passed (value = cycles skipped, value2 = lateness ns).
    DeadlineMissed = 20,
    /// Warnings of this kind were suppressed by the rate limit (value = count).
    Suppressed = 21,
    /// The controller produced a non-finite or out-of-bound output (value = offending value).
    ControllerFault = 30,
    /// Divergence detected in simulation (value = offending value).
    Diverged = 31,
    /// A real-time setting was refused by the system (value = setting code).
    RtSettingRefused = 40,
    /// The logger failed to write (value = errno if known).
    LogWriteFailed = 50,
    /// An operator command took effect at this cycle (value = command code, value2 = its argument:
    /// the AL state asked for, or the new parameter value; `rtmaster_protocol::describe_operator`).
    OperatorCommand = 60,
    /// An operator command was refused (value = command code, value2 = refusal code).
    OperatorRefused = 61,
}

/// A rare event pushed by the real-time side (or by the supervisor) into the event queue.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventRecord {
    pub cycle: u64,
    pub scheduled_ns: u64,
    pub level: EventLevel,
    pub kind: EventKind,
    /// Joint index (bus order) or `NO_JOINT`.
    pub joint: u8,
    pub value: f64,
    pub value2: f64,
}

pub const NO_JOINT: u8 = u8::MAX;
