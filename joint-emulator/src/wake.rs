//! How an emulator waits for its leg's next frame (issue 14.4).
//!
//! Two ways, chosen by `RTMASTER_JOINT_WAKE` (a benchmark knob, docs/performance.md "Round trip"):
//! - `doorbell`: sleep on the leg's doorbell until the master rings it (a futex wait: the master
//!   makes one `FUTEX_WAKE` per leg and cycle, and the joint pays a cross-CPU wake-up).
//! - `sync` (a DC-like SYNC0): on the realtime clock, sleep on the emulator's own timer to the next
//!   frame's sync instant (the last frame's `sync_time_ns + period_ns`), then poll the doorbell's
//!   count for a short window. A joint that polls is not asleep, so the master rings without a
//!   system call, and the joints answer one after the other on their CPU without being woken.
//!   When the frame does not come within the window (the master stalled, or no master), the joint
//!   falls back to the doorbell's futex wait, and the next frame it answers re-phases its timer.
//!   The window is an absolute instant shared by the leg's joints, so a late master costs the
//!   joints' CPU one window per cycle, not one per joint. Lockstep frames always use the doorbell.

use rtmaster_shared::bus::doorbell::{Doorbell, Rung};
use rtmaster_shared::bus::{ClockMode, FrameHeader, wait};

/// Environment variable choosing the wake-up (`sync` or `doorbell`).
pub const WAKE_ENV: &str = "RTMASTER_JOINT_WAKE";
/// Environment variable overriding the polling window, in µs.
pub const SPIN_ENV: &str = "RTMASTER_JOINT_SPIN_US";
/// Longest polling window: a quarter of the period, at most this.
const MAX_SPIN_NS: u64 = 100_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WakeMode {
    Doorbell,
    Sync,
}

/// How the frames of a run were woken for (printed when the emulator stops).
#[derive(Debug, Clone, Copy, Default)]
pub struct WakeCounts {
    /// The frame was there within the polling window after the emulator's own timer.
    pub polled: u64,
    /// The frame came by the doorbell's futex wait (lockstep, start-up, a stalled master).
    pub rung: u64,
    /// Time spent polling, over all cycles.
    pub polled_ns: u64,
}

pub struct FrameWait {
    mode: WakeMode,
    spin_override_ns: Option<u64>,
    /// Realtime, sync mode: the next frame's sync instant and the polling window's end.
    next: Option<(u64, u64)>,
    pub counts: WakeCounts,
}

impl FrameWait {
    /// From the environment; a value it does not know is an error naming the variable.
    pub fn from_env() -> Result<FrameWait, String> {
        let mode = match std::env::var(WAKE_ENV).as_deref() {
            Err(_) | Ok("") | Ok("sync") => WakeMode::Sync,
            Ok("doorbell") => WakeMode::Doorbell,
            Ok(other) => {
                return Err(format!(
                    "environment {WAKE_ENV}={other:?}: expected \"sync\" or \"doorbell\""
                ));
            }
        };
        let spin_override_ns = match std::env::var(SPIN_ENV) {
            Err(_) => None,
            Ok(v) => Some(
                v.parse::<u64>()
                    .map_err(|_| format!("environment {SPIN_ENV}={v:?}: not a whole number of µs"))?
                    .saturating_mul(1000),
            ),
        };
        Ok(FrameWait {
            mode,
            spin_override_ns,
            next: None,
            counts: WakeCounts::default(),
        })
    }

    pub fn mode(&self) -> WakeMode {
        self.mode
    }

    /// The frame just answered: where the next one is expected (realtime, sync mode only).
    pub fn answered(&mut self, h: &FrameHeader) {
        self.next = None;
        if self.mode == WakeMode::Sync && h.clock == ClockMode::Realtime as u8 && h.period_ns > 0 {
            let spin = self
                .spin_override_ns
                .unwrap_or((h.period_ns / 4).min(MAX_SPIN_NS));
            let sync = h.sync_time_ns + h.period_ns;
            self.next = Some((sync, sync + spin));
        }
    }

    /// Until the leg is rung past `seen`, `timeout_ns` passes or a signal comes.
    pub fn wait(&mut self, bell: &Doorbell, leg: usize, seen: u32, timeout_ns: u64) -> Rung {
        if let Some((sync, until)) = self.next.take() {
            let now = wait::monotonic_ns();
            if now < until {
                if now < sync && !wait::sleep_until(sync) {
                    return Rung::Interrupted;
                }
                let from = wait::monotonic_ns();
                loop {
                    if bell.seq(leg) != seen {
                        self.counts.polled += 1;
                        self.counts.polled_ns += wait::monotonic_ns() - from;
                        return Rung::Yes;
                    }
                    let now = wait::monotonic_ns();
                    if now >= until {
                        self.counts.polled_ns += now - from;
                        break;
                    }
                    std::hint::spin_loop();
                }
            }
        }
        let r = bell.wait(leg, seen, timeout_ns);
        self.counts.rung += (r == Rung::Yes) as u64;
        r
    }
}

/// Benchmark knob: `RTMASTER_JOINT_LEG_CPUS=0,1` pins the emulators of leg i to the i-th CPU of the
/// list (cycling), instead of `realtime.emulator_cpu` for all: the joints of two legs then answer
/// side by side instead of one after the other on one CPU (docs/performance.md, "Round trip").
pub const LEG_CPUS_ENV: &str = "RTMASTER_JOINT_LEG_CPUS";

/// Applies [`LEG_CPUS_ENV`] to this process; the CPU it pinned to, if the variable is set.
pub fn leg_cpu_from_env(leg: usize) -> Result<Option<usize>, String> {
    let Ok(v) = std::env::var(LEG_CPUS_ENV) else {
        return Ok(None);
    };
    let cpus: Vec<usize> = v
        .split(',')
        .map(|c| c.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("environment {LEG_CPUS_ENV}={v:?}: expected CPU numbers like 0,1"))?;
    if cpus.is_empty() {
        return Ok(None);
    }
    let cpu = cpus[leg % cpus.len()];
    // SAFETY: a zeroed cpu_set_t is empty; CPU_SET and sched_setaffinity get valid pointers.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        return Err(format!(
            "{LEG_CPUS_ENV}: cannot pin to CPU {cpu}: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(Some(cpu))
}
