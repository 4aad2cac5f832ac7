//! `rtmaster status` / `rtmaster stop`: a request-response service served by the daemon's
//! supervisor thread (never the RT thread). Fixed-size, so it travels without serialisation.

use crate::config::MAX_JOINTS;
use iceoryx2::prelude::ZeroCopySend;

/// Copy `s` into a NUL-padded fixed buffer (truncated at a char boundary).
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

pub fn read_fixed_str(b: &[u8]) -> &str {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    std::str::from_utf8(&b[..end]).unwrap_or("?")
}

/// `rt_page_faults_*` before the steady-state loop has begun (or when unreadable).
pub const NOT_IN_STEADY_STATE: u64 = u64::MAX;

#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusCommand {
    Status = 1,
    Stop = 2,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.StatusRequest.v1")]
pub struct StatusRequest {
    /// `StatusCommand`.
    pub command: u8,
    pub _pad: [u8; 7],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.JointStatus.v2")]
pub struct JointStatus {
    pub name: [u8; 32],
    /// AL status register as last reported (state | error flag).
    pub al_state: u8,
    /// `Cia402State` decoded from the last statusword.
    pub cia402_state: u8,
    /// 1 while the master counts the joint as lost.
    pub lost: u8,
    pub _pad: u8,
    pub statusword: u16,
    pub al_status_code: u16,
    pub error_code: u16,
    pub consecutive_misses: u16,
    pub misses_total: u64,
    pub lost_events: u32,
    pub recoveries: u32,
    pub rejected_frames: u64,
    pub position_actual_inc: i32,
    pub _pad2: u32,
    /// The emulator's real-time settings as it read them back (compact `RtReport` line, collected
    /// by `launch` from the emulator's start-up output; empty when the joint was started elsewhere).
    pub rt_settings: [u8; 128],
}

impl Default for JointStatus {
    fn default() -> Self {
        JointStatus {
            name: [0; 32],
            al_state: 0,
            cia402_state: 0,
            lost: 0,
            _pad: 0,
            statusword: 0,
            al_status_code: 0,
            error_code: 0,
            consecutive_misses: 0,
            misses_total: 0,
            lost_events: 0,
            recoveries: 0,
            rejected_frames: 0,
            position_actual_inc: 0,
            _pad2: 0,
            rt_settings: [0; 128],
        }
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.StatusReply.v2")]
pub struct StatusReply {
    pub pid: u32,
    pub joint_count: u8,
    /// `ClockMode`.
    pub clock: u8,
    /// 0 = tdc, 1 = st-tdc.
    pub controller: u8,
    /// 0 starting, 1 running the trajectory, 2 stopping, 3 finished.
    pub phase: u8,
    pub master_id: u64,
    pub cycle: u64,
    pub control_cycle: u64,
    pub period_ns: u64,
    pub wkc_complete: u64,
    pub wkc_incomplete: u64,
    pub wkc_zero: u64,
    pub missed_deadlines: u64,
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_max_ns: u64,
    pub round_trip_p50_ns: u64,
    pub round_trip_p99_ns: u64,
    pub round_trip_max_ns: u64,
    pub log_drops: u64,
    pub log_path: [u8; 256],
    /// The RT thread's `RtReport` line (what the kernel reports in force).
    pub rt_settings: [u8; 256],
    /// Page faults of the RT thread in the steady-state loop so far (from the arming cycle on);
    /// [`NOT_IN_STEADY_STATE`] before it.
    pub rt_page_faults_minor: u64,
    pub rt_page_faults_major: u64,
    pub joints: [JointStatus; MAX_JOINTS],
}

impl Default for StatusReply {
    fn default() -> Self {
        StatusReply {
            pid: 0,
            joint_count: 0,
            clock: 0,
            controller: 0,
            phase: 0,
            master_id: 0,
            cycle: 0,
            control_cycle: 0,
            period_ns: 0,
            wkc_complete: 0,
            wkc_incomplete: 0,
            wkc_zero: 0,
            missed_deadlines: 0,
            latency_p50_ns: 0,
            latency_p99_ns: 0,
            latency_max_ns: 0,
            round_trip_p50_ns: 0,
            round_trip_p99_ns: 0,
            round_trip_max_ns: 0,
            log_drops: 0,
            log_path: [0; 256],
            rt_settings: [0; 256],
            rt_page_faults_minor: 0,
            rt_page_faults_major: 0,
            joints: [JointStatus::default(); MAX_JOINTS],
        }
    }
}

impl StatusReply {
    pub fn phase_str(&self) -> &'static str {
        match self.phase {
            0 => "starting",
            1 => "running",
            2 => "stopping",
            _ => "finished",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_strings_round_trip_and_truncate() {
        let b: [u8; 8] = fixed_str("r_hip");
        assert_eq!(read_fixed_str(&b), "r_hip");
        let b: [u8; 4] = fixed_str("abcdef");
        assert_eq!(read_fixed_str(&b), "abcd");
        let b: [u8; 3] = fixed_str("aé");
        assert_eq!(read_fixed_str(&b), "aé");
        let b: [u8; 2] = fixed_str("aé");
        assert_eq!(read_fixed_str(&b), "a");
    }
}
