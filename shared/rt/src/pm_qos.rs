//! The CPU wake-up latency limit (PM QoS, `/dev/cpu_dma_latency`), held while the loop runs.
//!
//! Why: an idle CPU sleeps in the deepest state whose exit latency the system's limit allows. On the
//! VMs this project runs on, the cpuidle driver is `haltpoll`, whose one sleeping state halts the
//! vCPU (HLT, a VM exit); a timer wake-up from there reached the RT thread 50 µs (p50) after its
//! deadline where cyclictest's took 25 µs. cyclictest holds a 0-µs limit by default, which keeps idle
//! CPUs in the POLL state; that was the whole difference (`bench/trace-wakeup.sh`, docs/performance.md).
//! The price: an idle CPU spins instead of halting, so the host sees it 100 % busy.
//!
//! The kernel keeps one request per open file and applies the smallest: the limit is system-wide and
//! lasts exactly as long as [`CpuLatencyLimit`] lives, so a crashed daemon cannot leave it behind.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};

/// The PM QoS device; opening it needs root (mode 0600).
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// A held latency limit. Dropping it withdraws the request.
#[derive(Debug)]
pub struct CpuLatencyLimit {
    _file: File,
    /// What this process asked for.
    pub requested_us: u32,
}

/// Ask the kernel to keep every CPU's wake-up latency at or below `limit_us`.
pub fn hold(limit_us: u32) -> io::Result<CpuLatencyLimit> {
    let limit = i32::try_from(limit_us)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "limit above i32::MAX µs"))?;
    let mut file = OpenOptions::new().read(true).write(true).open(DEVICE)?;
    // The device takes a binary s32 (or a hex string); a short write would be no request at all.
    file.write_all(&limit.to_ne_bytes())?;
    Ok(CpuLatencyLimit {
        _file: file,
        requested_us: limit_us,
    })
}

/// The limit in force system-wide (the smallest request of every process), in µs; `None` if the
/// device cannot be read (not root, or no PM QoS in this kernel).
pub fn in_force_us() -> Option<i32> {
    let mut file = File::open(DEVICE).ok()?;
    let mut raw = [0u8; 4];
    file.read_exact(&mut raw).ok()?;
    Some(i32::from_ne_bytes(raw))
}
