//! Memory locking and prefaulting: after these, the loop's stack and heap are resident and stay so.

/// Bytes touched per stack frame while prefaulting; one write per 4 KiB reaches every page.
const STACK_CHUNK_BYTES: usize = 16 * 1024;
const TOUCH_STRIDE_BYTES: usize = 4096;
/// Stack left untouched below the prefault, for the guard page and the frames of the touch itself.
const STACK_MARGIN_BYTES: usize = 64 * 1024;

/// Blocks of this size or more are mapped and unmapped on their own (glibc `mmap`), the rest
/// come from the heap.
pub const MMAP_THRESHOLD_BYTES: i32 = 512 * 1024;

/// Keep freed heap inside the process (no trimming back to the kernel), so the prefaulted heap
/// is never handed back and faulted in again, but give blocks of 512 KiB and more their own
/// mapping, at a fixed threshold (glibc otherwise raises it after the first free). The only such
/// blocks after start-up are the logger's zstd context (≈ 1.2 MB), made anew for every log file:
/// from the heap, fragmentation left the old one's space unusable and RSS stepped up ≈ 1.2 MB at
/// a rotation; mapped, it goes back to the kernel at the file's end. The RT thread never allocates
/// in its loop (tested), so the mapping's page faults land on the logger thread only.
/// Process-wide; glibc only.
pub(super) fn configure_allocator(warnings: &mut Vec<String>) {
    #[cfg(target_env = "gnu")]
    {
        // SAFETY: mallopt only changes allocator tunables.
        let trim_ok = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, -1) } == 1;
        // SAFETY: as above.
        let mmap_ok = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) } == 1;
        if !(trim_ok && mmap_ok) {
            warnings.push(
                "mallopt(M_TRIM_THRESHOLD/M_MMAP_THRESHOLD) refused: freed heap may fault again"
                    .into(),
            );
        }
    }
    #[cfg(not(target_env = "gnu"))]
    warnings
        .push("allocator tuning needs glibc: freed heap may be returned and fault again".into());
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: every mapped page now and later stays in RAM.
pub(super) fn lock_all() -> Result<(), String> {
    // Without CAP_IPC_LOCK (not root) the kernel accepts MCL_FUTURE under a finite RLIMIT_MEMLOCK and
    // then fails every later mapping past the limit: the process would abort on its next large
    // allocation instead of warning. Refuse up front in that case.
    // SAFETY: geteuid has no preconditions; getrlimit writes into the struct we pass.
    let euid = unsafe { libc::geteuid() };
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    if euid != 0
        && unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0
        && lim.rlim_cur != libc::RLIM_INFINITY
    {
        return Err(format!(
            "RLIMIT_MEMLOCK is {} KiB and the process lacks CAP_IPC_LOCK: locking all future memory \
             under it would make later allocations fail; not locking (LimitMEMLOCK=infinity in the \
             unit, or `ulimit -l unlimited`)",
            lim.rlim_cur / 1024
        ));
    }
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        return Ok(());
    }
    let e = std::io::Error::last_os_error();
    let hint = match e.raw_os_error() {
        Some(libc::ENOMEM) | Some(libc::EPERM) => {
            " (raise RLIMIT_MEMLOCK: LimitMEMLOCK=infinity in the unit, or `ulimit -l unlimited`)"
        }
        _ => "",
    };
    Err(format!("{e}{hint}"))
}

/// Allocate, touch and free `kib` of heap from the calling thread's arena, so the loop's later
/// allocations (if any slip in) reuse resident pages. Only lasting after `configure_allocator`.
/// Pieces stay below [`MMAP_THRESHOLD_BYTES`]: one large block would be mapped on its own and
/// unmapped when freed, leaving nothing behind.
pub(super) fn prefault_heap(kib: usize) {
    const PIECE_BYTES: usize = MMAP_THRESHOLD_BYTES as usize / 2;
    let mut pieces: Vec<Vec<u8>> = Vec::with_capacity((kib * 1024).div_ceil(PIECE_BYTES));
    let mut left = kib * 1024;
    while left > 0 {
        let mut block = vec![0u8; left.min(PIECE_BYTES)];
        for i in (0..block.len()).step_by(TOUCH_STRIDE_BYTES) {
            // SAFETY: `i` is in bounds; a volatile write cannot be elided by the optimiser.
            unsafe { std::ptr::write_volatile(block.as_mut_ptr().add(i), 1) };
        }
        left -= block.len();
        pieces.push(block);
    }
    std::hint::black_box(&pieces);
}

/// Touch `kib` of stack below the caller, clamped to what the thread's stack holds (a warning says
/// so), so that deep calls in the loop never take a first-touch fault.
pub(super) fn prefault_stack(kib: usize, warnings: &mut Vec<String>) {
    let mut bytes = kib * 1024;
    if let Some(free) = stack_free_bytes() {
        let usable = free.saturating_sub(STACK_MARGIN_BYTES);
        if bytes > usable {
            warnings.push(format!(
                "stack prefault clamped from {kib} KiB to {} KiB: the thread's stack is smaller \
                 (spawn the RT thread with a larger stack_size)",
                usable / 1024
            ));
            bytes = usable;
        }
    }
    let chunks = bytes.div_ceil(STACK_CHUNK_BYTES);
    if chunks > 0 {
        touch_stack(chunks);
    }
}

/// One frame of `STACK_CHUNK_BYTES`, written page by page, then the next frame below it. The array
/// is read again after the recursive call, so the call cannot become a jump that reuses the frame.
#[inline(never)]
fn touch_stack(chunks: usize) {
    let mut chunk = [0u8; STACK_CHUNK_BYTES];
    for i in (0..STACK_CHUNK_BYTES).step_by(TOUCH_STRIDE_BYTES) {
        // SAFETY: `i` is in bounds; a volatile write cannot be elided.
        unsafe { std::ptr::write_volatile(chunk.as_mut_ptr().add(i), 1) };
    }
    if chunks > 1 {
        touch_stack(chunks - 1);
    }
    std::hint::black_box(&chunk);
}

/// Bytes between the current stack position and the lowest address of the thread's stack.
fn stack_free_bytes() -> Option<usize> {
    // SAFETY: pthread_getattr_np fills `attr`, which is destroyed after reading it.
    unsafe {
        let mut attr: libc::pthread_attr_t = std::mem::zeroed();
        if libc::pthread_getattr_np(libc::pthread_self(), &mut attr) != 0 {
            return None;
        }
        let mut low: *mut libc::c_void = std::ptr::null_mut();
        let mut size: libc::size_t = 0;
        let rc = libc::pthread_attr_getstack(&attr, &mut low, &mut size);
        libc::pthread_attr_destroy(&mut attr);
        if rc != 0 {
            return None;
        }
        let here = std::ptr::addr_of!(size) as usize;
        here.checked_sub(low as usize)
    }
}

/// Locked memory of the process (`VmLck` in `/proc/self/status`), `None` if unreadable.
pub(super) fn locked_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_vm_lck_kib(&status)
}

/// The `VmLck:   1234 kB` line of a `/proc/<pid>/status` text.
pub(super) fn parse_vm_lck_kib(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmLck:"))?;
    line["VmLck:".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}
