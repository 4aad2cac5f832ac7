//! Page faults of the calling thread, so the loop can show it took none after the prefault.

use std::ops::Sub;

/// Page faults counted by the kernel for one thread since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PageFaults {
    /// Served without I/O (first touch of an anonymous page, page-cache hit).
    pub minor: u64,
    /// Needed I/O: a disk read on the RT path.
    pub major: u64,
}

impl PageFaults {
    /// Minor plus major.
    pub fn total(self) -> u64 {
        self.minor + self.major
    }
}

impl Sub for PageFaults {
    type Output = PageFaults;

    /// Faults between two readings (saturating, in case the readings came from different threads).
    fn sub(self, earlier: PageFaults) -> PageFaults {
        PageFaults {
            minor: self.minor.saturating_sub(earlier.minor),
            major: self.major.saturating_sub(earlier.major),
        }
    }
}

/// The calling thread's page faults (`getrusage(RUSAGE_THREAD)`): one syscall, no allocation, so the
/// loop may read it at the end of a run or every few seconds. Zero if the kernel would not say.
pub fn page_faults() -> PageFaults {
    // SAFETY: an all-zero rusage is valid; getrusage writes into it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `usage` is a valid, writable rusage.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) };
    if rc != 0 {
        return PageFaults::default();
    }
    PageFaults {
        minor: u64::try_from(usage.ru_minflt).unwrap_or(0),
        major: u64::try_from(usage.ru_majflt).unwrap_or(0),
    }
}
