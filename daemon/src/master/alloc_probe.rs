//! A counting wrapper around the system allocator: the RT thread arms it for the steady-state loop
//! and reads how many allocations reached the allocator from that thread meanwhile.
//!
//! iceoryx2 0.10 allocates one 48-byte `Rc` per `loan_uninit()` (the sample's `ChunkMutSharedState`,
//! iceoryx2/src/port/details/chunk_mut_shared_state.rs) and frees it on `send()`. While armed, such
//! blocks are recycled through a small per-probe stash filled before the loop, so the allocator
//! proper is never entered; the probe counts both: requests served from the stash and real calls.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicPtr, AtomicU64, AtomicUsize, Ordering::Relaxed};

/// pthread_self() of the armed thread (0 = disarmed).
static ARMED: AtomicU64 = AtomicU64::new(0);
/// Allocations (and reallocations) the armed thread made that reached the system allocator.
static SYSTEM_CALLS: AtomicU64 = AtomicU64::new(0);
/// Requests the armed thread made that the stash served.
static STASH_HITS: AtomicU64 = AtomicU64::new(0);

const STASH_SLOTS: usize = 8;
const STASH_SIZE: usize = 64;
const STASH_ALIGN: usize = 16;
static STASH: [AtomicPtr<u8>; STASH_SLOTS] =
    [const { AtomicPtr::new(std::ptr::null_mut()) }; STASH_SLOTS];
static STASH_LEN: AtomicUsize = AtomicUsize::new(0);

pub struct Probe;

#[global_allocator]
static GLOBAL: Probe = Probe;

fn on_armed_thread() -> bool {
    let armed = ARMED.load(Relaxed);
    // SAFETY: pthread_self has no preconditions and makes no syscall.
    armed != 0 && armed == unsafe { libc::pthread_self() } as u64
}

fn fits_stash(l: Layout) -> bool {
    l.size() <= STASH_SIZE && l.align() <= STASH_ALIGN
}

/// Only the armed thread touches the stash, so plain loads/stores in LIFO order suffice.
fn stash_pop() -> *mut u8 {
    let n = STASH_LEN.load(Relaxed);
    if n == 0 {
        return std::ptr::null_mut();
    }
    STASH_LEN.store(n - 1, Relaxed);
    STASH[n - 1].swap(std::ptr::null_mut(), Relaxed)
}

fn stash_push(p: *mut u8) -> bool {
    let n = STASH_LEN.load(Relaxed);
    if n == STASH_SLOTS {
        return false;
    }
    STASH[n].store(p, Relaxed);
    STASH_LEN.store(n + 1, Relaxed);
    true
}

fn stash_layout() -> Layout {
    Layout::from_size_align(STASH_SIZE, STASH_ALIGN).expect("layout")
}

// SAFETY: forwards to System; stash blocks are System blocks of `stash_layout()`, which covers
// every layout they are handed out for, and they are only returned to System with that layout.
unsafe impl GlobalAlloc for Probe {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if on_armed_thread() {
            if fits_stash(l) {
                let p = stash_pop();
                if !p.is_null() {
                    STASH_HITS.fetch_add(1, Relaxed);
                    return p;
                }
            }
            SYSTEM_CALLS.fetch_add(1, Relaxed);
        }
        if fits_stash(l) {
            // Every small block has the stash's size, so any of them may enter the stash later.
            return unsafe { System.alloc(stash_layout()) };
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if fits_stash(l) {
            if on_armed_thread() && stash_push(p) {
                return;
            }
            return unsafe { System.dealloc(p, stash_layout()) };
        }
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        if on_armed_thread() {
            SYSTEM_CALLS.fetch_add(1, Relaxed);
        }
        if fits_stash(l) || new_size <= STASH_SIZE {
            // Keep the invariant (small blocks are stash-sized) by moving explicitly.
            let new_l = Layout::from_size_align(new_size, l.align()).expect("layout");
            let q = unsafe { self.alloc(new_l) };
            if !q.is_null() {
                unsafe { std::ptr::copy_nonoverlapping(p, q, l.size().min(new_size)) };
                unsafe { self.dealloc(p, l) };
            }
            return q;
        }
        unsafe { System.realloc(p, l, new_size) }
    }
}

/// Counts while armed: requests served by the stash, and calls that reached the allocator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AllocCount {
    pub stash_hits: u64,
    pub system_calls: u64,
}

/// Fill the stash and start counting on the calling thread.
pub fn arm() {
    disarm();
    while STASH_LEN.load(Relaxed) < STASH_SLOTS {
        // SAFETY: a stash-layout block from System, owned by the stash from here on.
        let p = unsafe { System.alloc(stash_layout()) };
        if p.is_null() || !stash_push(p) {
            break;
        }
    }
    SYSTEM_CALLS.store(0, Relaxed);
    STASH_HITS.store(0, Relaxed);
    // SAFETY: no preconditions.
    ARMED.store(unsafe { libc::pthread_self() } as u64, Relaxed);
}

pub fn disarm() -> AllocCount {
    ARMED.store(0, Relaxed);
    AllocCount {
        stash_hits: STASH_HITS.load(Relaxed),
        system_calls: SYSTEM_CALLS.load(Relaxed),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_only_the_armed_thread_and_recycles_small_blocks() {
        let worker = std::thread::spawn(|| {
            arm();
            let v: Vec<u64> = Vec::with_capacity(4); // 32 B: from the stash
            drop(v);
            let v: Vec<u64> = Vec::with_capacity(6); // 48 B, like an iceoryx2 loan: the same block again
            drop(v);
            let big: Vec<u8> = Vec::with_capacity(4096); // reaches the allocator
            drop(big);
            let c = disarm();
            let after: Vec<u8> = Vec::with_capacity(4096);
            drop(after);
            (c, disarm())
        });
        // Meanwhile this thread allocates freely: not counted.
        let mine: Vec<Vec<u8>> = (0..100).map(|_| Vec::with_capacity(4096)).collect();
        drop(mine);
        let (c, later) = worker.join().unwrap();
        assert_eq!(
            c,
            AllocCount {
                stash_hits: 2,
                system_calls: 1
            }
        );
        assert_eq!(later, c, "disarmed: nothing more counted");
    }
}
