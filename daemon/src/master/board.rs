//! What the RT thread tells the other threads, through atomics only (no lock on the RT side):
//! counters, histograms, per-joint states, and the supervisor's identity checks.

use crate::sdnotify::Heartbeat;
use crossbeam::queue::ArrayQueue;
use rtmaster_shared::bus::{RxPdo, Tunable, TxPdo};
use rtmaster_shared::config::MAX_JOINTS;
use std::sync::atomic::{
    AtomicBool, AtomicI32, AtomicU8, AtomicU16, AtomicU32, AtomicU64, Ordering::Acquire,
    Ordering::Relaxed, Ordering::Release, fence,
};
use std::sync::{Arc, Mutex};

/// Fixed 1 µs buckets up to `BUCKETS` µs, one overflow bucket; the exact maximum kept aside.
pub const BUCKETS: usize = 5000;

pub struct Histogram {
    buckets: Box<[AtomicU64]>,
    count: AtomicU64,
    max_ns: AtomicU64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            buckets: (0..=BUCKETS).map(|_| AtomicU64::new(0)).collect(),
            count: AtomicU64::new(0),
            max_ns: AtomicU64::new(0),
        }
    }
}

impl Histogram {
    pub fn record(&self, ns: u64) {
        let b = ((ns / 1000) as usize).min(BUCKETS);
        self.buckets[b].fetch_add(1, Relaxed);
        self.count.fetch_add(1, Relaxed);
        self.max_ns.fetch_max(ns, Relaxed);
    }
    pub fn count(&self) -> u64 {
        self.count.load(Relaxed)
    }
    pub fn max_ns(&self) -> u64 {
        self.max_ns.load(Relaxed)
    }
    /// Upper edge of the bucket holding quantile `q` (1 µs resolution; the overflow bucket reports the max).
    pub fn quantile_ns(&self, q: f64) -> u64 {
        let n = self.count();
        if n == 0 {
            return 0;
        }
        let target = ((n as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, b) in self.buckets.iter().enumerate() {
            seen += b.load(Relaxed);
            if seen >= target {
                return if i == BUCKETS {
                    self.max_ns()
                } else {
                    ((i as u64 + 1) * 1000).min(self.max_ns())
                };
            }
        }
        self.max_ns()
    }
}

/// Identity check states, set by the RT thread (request) and the supervisor (result).
pub mod identity {
    pub const UNKNOWN: u8 = 0;
    pub const REQUESTED: u8 = 1;
    pub const OK: u8 = 2;
    pub const MISMATCH: u8 = 3;
}

#[derive(Default)]
pub struct JointBoard {
    /// A reply of this session has been seen (a joint never seen is "not seen", not lost).
    pub seen: AtomicBool,
    pub al_state: AtomicU8,
    pub statusword: AtomicU16,
    pub al_status_code: AtomicU16,
    pub error_code: AtomicU16,
    pub consecutive_misses: AtomicU16,
    pub lost: AtomicBool,
    pub misses_total: AtomicU64,
    pub lost_events: AtomicU32,
    pub recoveries: AtomicU32,
    pub rejected_frames: AtomicU64,
    pub position_counts: AtomicU64,
    pub identity: AtomicU8,
    /// The bus index a reply on this joint's service named, plus one, when it was not this
    /// joint's (0: every reply named this slot). A process configured for another slot acts on
    /// that slot's commands: the supervisor refuses it from its first reply, in any AL state,
    /// without waiting for PRE-OP's mailbox check (which that process may never reach).
    pub foreign_bus_index: AtomicU16,
    /// The joint's slot of the last frame and its newest reply (`rtmaster pdo`).
    pub pdo: PdoSlot,
    /// Controller parameters in force, f64 bits, indexed by `Tunable as usize - 1`.
    pub params: [AtomicU64; 5],
    /// Operator hold (`rtmaster_shared::bus::hold`) and the AL state it keeps. RT thread only.
    pub hold: AtomicU8,
    pub hold_al_state: AtomicU8,
    /// The fault the hold logic last saw (a hold is set once per fault). RT thread only.
    pub fault_latched: AtomicBool,
}

/// One joint's RxPDO and TxPDO as a seqlock: the RT thread writes without waiting, a reader retries
/// until it read both from one cycle.
#[derive(Default)]
pub struct PdoSlot {
    seq: AtomicU64,
    words: [AtomicU64; 8],
}

impl PdoSlot {
    /// RT side (the only writer): a handful of relaxed stores between two sequence bumps.
    pub fn store(&self, rx: &RxPdo, tx: &TxPdo) {
        let s = self.seq.load(Relaxed);
        self.seq.store(s.wrapping_add(1), Relaxed);
        fence(Release);
        let w = pack(rx, tx);
        for (slot, v) in self.words.iter().zip(w) {
            slot.store(v, Relaxed);
        }
        self.seq.store(s.wrapping_add(2), Release);
    }

    /// Reader side: a consistent pair (spins while the RT thread is mid-write, a few stores long).
    pub fn load(&self) -> (RxPdo, TxPdo) {
        loop {
            let s1 = self.seq.load(Acquire);
            if s1 & 1 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let w: [u64; 8] = std::array::from_fn(|i| self.words[i].load(Relaxed));
            fence(Acquire);
            if self.seq.load(Relaxed) == s1 {
                return unpack(&w);
            }
        }
    }
}

fn pack(rx: &RxPdo, tx: &TxPdo) -> [u64; 8] {
    [
        rx.cycle,
        rx.sync_time_ns,
        u64::from(rx.controlword)
            | u64::from(rx.modes_of_operation as u8) << 16
            | u64::from(rx.requested_al_state) << 24
            | u64::from(rx.target_torque_inc as u32) << 32,
        tx.cycle,
        tx.latch_time_ns,
        u64::from(tx.statusword)
            | u64::from(tx.mode_display as u8) << 16
            | u64::from(tx.al_state) << 24
            | u64::from(tx.al_status_code) << 32
            | u64::from(tx.error_code) << 48,
        u64::from(tx.position_actual_inc as u32) | u64::from(tx.velocity_actual_inc_s as u32) << 32,
        u64::from(tx.torque_actual_inc as u32),
    ]
}

fn unpack(w: &[u64; 8]) -> (RxPdo, TxPdo) {
    let rx = RxPdo {
        cycle: w[0],
        sync_time_ns: w[1],
        controlword: w[2] as u16,
        modes_of_operation: (w[2] >> 16) as u8 as i8,
        requested_al_state: (w[2] >> 24) as u8,
        target_torque_inc: (w[2] >> 32) as u32 as i32,
    };
    let tx = TxPdo {
        cycle: w[3],
        latch_time_ns: w[4],
        statusword: w[5] as u16,
        mode_display: (w[5] >> 16) as u8 as i8,
        al_state: (w[5] >> 24) as u8,
        al_status_code: (w[5] >> 32) as u16,
        error_code: (w[5] >> 48) as u16,
        position_actual_inc: w[6] as u32 as i32,
        velocity_actual_inc_s: (w[6] >> 32) as u32 as i32,
        torque_actual_inc: w[7] as u32 as i32,
    };
    (rx, tx)
}

impl JointBoard {
    /// RT side: the parameter `t` in force (NaN: not the running controller's).
    pub fn store_param(&self, t: Tunable, v: f64) {
        self.params[t as usize - 1].store(v.to_bits(), Relaxed);
    }
    pub fn param(&self, t: Tunable) -> f64 {
        f64::from_bits(self.params[t as usize - 1].load(Relaxed))
    }
}

/// An operator command on its way from the supervisor to the RT thread (`commands.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Matches the verdict to the request waiting for it.
    pub seq: u64,
    /// `StatusCommand` code.
    pub command: u8,
    /// Bus index (`Reset`, `State`).
    pub joint: u8,
    /// `State`: AL state code; `SetGain`: `Tunable` code.
    pub arg: u8,
    /// `SetGain`: role or `bus::ALL`.
    pub role: u8,
    pub value: f64,
    /// A refusal the supervisor already decided (range, stability bound): the RT thread only logs
    /// it, so every refusal is an event of the log like every command.
    pub refused: Option<rtmaster_shared::bus::Refusal>,
}

/// What the RT thread did with a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    pub seq: u64,
    pub refused: Option<rtmaster_shared::bus::Refusal>,
    /// The cycle the command took effect (or was refused) at.
    pub cycle: u64,
}

/// Operator commands in, verdicts out: two preallocated lock-free queues (one producer, one
/// consumer each). The RT thread pops and pushes without blocking or allocating; a full verdict
/// queue drops the verdict and the supervisor answers "not taken in time".
pub struct CommandBus {
    pub inbox: ArrayQueue<Command>,
    pub verdicts: ArrayQueue<Verdict>,
}

/// Commands in flight at most (more wait in the supervisor; an operator types one at a time).
pub const COMMAND_CAPACITY: usize = 16;

impl Default for CommandBus {
    fn default() -> Self {
        CommandBus {
            inbox: ArrayQueue::new(COMMAND_CAPACITY),
            verdicts: ArrayQueue::new(COMMAND_CAPACITY),
        }
    }
}

impl JointBoard {
    /// This cycle's view of the joint, for `status` and the supervisor (atomics only: RT-safe).
    pub fn publish(
        &self,
        t: &super::joints::JointTrack,
        tx: &rtmaster_shared::bus::TxPdo,
        consecutive_misses: u16,
    ) {
        self.al_state.store(tx.al_state, Relaxed);
        self.statusword.store(tx.statusword, Relaxed);
        self.al_status_code.store(tx.al_status_code, Relaxed);
        self.error_code.store(tx.error_code, Relaxed);
        self.consecutive_misses.store(consecutive_misses, Relaxed);
        self.lost.store(t.lost, Relaxed);
        self.misses_total.store(t.misses_total, Relaxed);
        self.position_counts
            .store(tx.position_actual_inc as u32 as u64, Relaxed);
        if let Some(r) = t.last_reply {
            self.rejected_frames.store(r.rejects.total(), Relaxed);
        }
    }
}

pub mod phase {
    #[allow(
        dead_code,
        reason = "the value a fresh board starts with; named for the status reply"
    )]
    pub const STARTING: u8 = 0;
    pub const RUNNING: u8 = 1;
    pub const STOPPING: u8 = 2;
    pub const FINISHED: u8 = 3;
}

/// Shared between the RT thread, the supervisor, the logger drain and `launch`.
#[derive(Default)]
pub struct Board {
    pub stop: AtomicBool,
    /// Set once the RT thread has created every bus service (emulators may start).
    pub bus_ready: AtomicBool,
    pub phase: AtomicU8,
    pub master_id: AtomicU64,
    pub cycle: AtomicU64,
    pub control_cycle: AtomicU64,
    pub wkc_complete: AtomicU64,
    pub wkc_incomplete: AtomicU64,
    pub wkc_zero: AtomicU64,
    pub missed_deadlines: AtomicU64,
    pub log_drops: AtomicU64,
    pub latency: Histogram,
    pub round_trip: Histogram,
    pub compute: Histogram,
    pub joints: [JointBoard; MAX_JOINTS],
    /// Written by the supervisor only (never touched by the RT thread).
    pub identity_errors: Mutex<Vec<String>>,
    /// Bus operations the supervisor saw fail (first error per joint), written by the supervisor
    /// only: a start-up that times out names them as its cause.
    pub port_errors: Mutex<Vec<String>>,
    /// The cycle the control phase started at, plus one (0: not yet). Stored by the RT thread
    /// before it pushes that cycle's record, so the log side numbers control cycles like the loop.
    pub control_start: AtomicU64,
    /// The RT loop's sign of life for the systemd watchdog: one relaxed store per cycle.
    pub heartbeat: Arc<Heartbeat>,
    /// Kernel thread id of the RT thread (0 until it runs), so the supervisor can read the RT
    /// thread's fault counters from /proc without the loop making a syscall.
    pub rt_tid: AtomicI32,
    /// The RT thread's page-fault counters when the steady state began (read once, at the cycle
    /// the allocation probe is armed); `rt_faults_armed` says they are valid.
    pub rt_faults_armed: AtomicBool,
    pub rt_faults_base_minor: AtomicU64,
    pub rt_faults_base_major: AtomicU64,
    /// Each emulator's `RtReport` line, by bus index, as `launch` collected it (written by launch's
    /// reader threads, read by the supervisor; never by the RT thread).
    pub emulator_rt: Mutex<Vec<String>>,
    /// Operator commands to the RT thread and its verdicts.
    pub commands: CommandBus,
}

/// Page faults of the RT thread since the steady state began, read from another thread through
/// `/proc/self/task/<tid>/stat` (the same kernel counters `getrusage(RUSAGE_THREAD)` reports).
/// `None` before the steady state or if the file is unreadable.
pub fn steady_state_faults(board: &Board) -> Option<(u64, u64)> {
    if !board.rt_faults_armed.load(Relaxed) {
        return None;
    }
    let (minor, major) = thread_faults(board.rt_tid.load(Relaxed))?;
    Some((
        minor.saturating_sub(board.rt_faults_base_minor.load(Relaxed)),
        major.saturating_sub(board.rt_faults_base_major.load(Relaxed)),
    ))
}

/// (minflt, majflt) of thread `tid` of this process.
fn thread_faults(tid: i32) -> Option<(u64, u64)> {
    if tid <= 0 {
        return None;
    }
    let stat = std::fs::read_to_string(format!("/proc/self/task/{tid}/stat")).ok()?;
    // The command name may hold spaces and parentheses: fields are counted after the last ')'.
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // After ')': state(3) ppid pgrp session tty_nr tpgid flags minflt(10) cminflt majflt(12).
    Some((f.get(7)?.parse().ok()?, f.get(9)?.parse().ok()?))
}

impl Board {
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_thread_faults_match_getrusage() {
        // SAFETY: gettid has no preconditions.
        let tid = unsafe { libc::gettid() };
        let before = rtmaster_shared::rt::page_faults();
        let (minor, major) = thread_faults(tid).expect("readable");
        let after = rtmaster_shared::rt::page_faults();
        assert!(
            minor >= before.minor && minor <= after.minor + 1,
            "{minor} vs {before:?}..{after:?}"
        );
        assert!(major >= before.major && major <= after.major);
        assert_eq!(thread_faults(0), None);
    }

    #[test]
    fn pdo_slot_round_trips_every_field() {
        let rx = RxPdo {
            cycle: 123_456_789_012,
            sync_time_ns: 987_654_321,
            controlword: 0x008F,
            modes_of_operation: -3,
            requested_al_state: 0x18,
            target_torque_inc: -123_456,
        };
        let tx = TxPdo {
            cycle: 123_456_789_011,
            latch_time_ns: 55,
            statusword: 0x1237,
            mode_display: 10,
            al_state: 0x14,
            al_status_code: 0x001B,
            error_code: 0x8130,
            position_actual_inc: -7_000_000,
            velocity_actual_inc_s: -1,
            torque_actual_inc: i32::MIN,
        };
        let slot = PdoSlot::default();
        slot.store(&rx, &tx);
        assert_eq!(slot.load(), (rx, tx));
        let b = JointBoard::default();
        b.store_param(Tunable::Delta, 0.25);
        assert_eq!(b.param(Tunable::Delta), 0.25);
    }

    #[test]
    fn quantiles_from_the_histogram() {
        let h = Histogram::default();
        for us in 1..=100u64 {
            h.record(us * 1000 - 500);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile_ns(0.5), 50_000);
        assert_eq!(h.quantile_ns(0.99), 99_000);
        assert_eq!(h.max_ns(), 99_500);
        h.record(7_000_000_000);
        assert_eq!(
            h.quantile_ns(1.0),
            7_000_000_000,
            "overflow bucket reports the maximum"
        );
    }
}
