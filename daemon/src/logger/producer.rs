//! The real-time side of the logger: two preallocated lock-free queues and drop counters.
//!
//! `ArrayQueue::push` is a couple of atomic operations on memory allocated (and touched) before
//! the loop starts: no allocation, no lock, no syscall, no waiting on the logger thread. A
//! blocking channel would make every push take a mutex and wake a futex (docs/logging.md, "Why a lock-free queue").

use crossbeam::queue::ArrayQueue;
use rtmaster_shared::record::{CycleRecord, EventRecord};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::Thread;
use std::time::Duration;

/// Shared between the producer(s) and the logger thread.
#[derive(Debug)]
pub(crate) struct Queues {
    pub cycles: ArrayQueue<CycleRecord>,
    pub events: ArrayQueue<EventRecord>,
    pub cycle_drops: AtomicU64,
    pub event_drops: AtomicU64,
    /// Set by the logger thread when it stops writing for good (error or finish).
    pub closed: AtomicBool,
    /// The logger thread, set when it starts: a waiting producer (never the RT thread) wakes it
    /// on a full queue instead of waiting for its next flush.
    pub logger: OnceLock<Thread>,
}

impl Queues {
    /// Allocates both queues and touches every slot once so the RT thread never page-faults on them.
    pub fn new(cycle_capacity: usize, event_capacity: usize) -> Queues {
        let q = Queues {
            cycles: ArrayQueue::new(cycle_capacity),
            events: ArrayQueue::new(event_capacity),
            cycle_drops: AtomicU64::new(0),
            event_drops: AtomicU64::new(0),
            closed: AtomicBool::new(false),
            logger: OnceLock::new(),
        };
        while q.cycles.push(CycleRecord::default()).is_ok() {}
        while q.cycles.pop().is_some() {}
        let blank = EventRecord {
            cycle: 0,
            scheduled_ns: 0,
            level: rtmaster_shared::record::EventLevel::Debug,
            kind: rtmaster_shared::record::EventKind::RunStarted,
            joint: rtmaster_shared::record::NO_JOINT,
            value: 0.0,
            value2: 0.0,
        };
        while q.events.push(blank).is_ok() {}
        while q.events.pop().is_some() {}
        q
    }

    /// A full queue and a producer that may wait: wake the logger, then give it a moment.
    fn wake_logger_and_wait(&self) {
        if let Some(t) = self.logger.get() {
            t.unpark();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Handle the RT thread (and the supervisor) push records through. Cheap to clone.
#[derive(Debug, Clone)]
pub struct LogProducer {
    pub(crate) queues: Arc<Queues>,
}

impl LogProducer {
    /// Queues one cycle; `false` (and a counted drop) when the queue is full. Never blocks.
    #[inline]
    pub fn push_cycle(&self, rec: &CycleRecord) -> bool {
        let ok = self.queues.cycles.push(*rec).is_ok();
        if !ok {
            self.queues.cycle_drops.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    /// Queues one event; `false` (and a counted drop) when the queue is full. Never blocks.
    #[inline]
    pub fn push_event(&self, ev: &EventRecord) -> bool {
        let ok = self.queues.events.push(*ev).is_ok();
        if !ok {
            self.queues.event_drops.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    /// For callers without a deadline (`sim`, lockstep runs faster than real time): waits for
    /// room instead of dropping, so the log holds every cycle. Returns `false` (a counted drop)
    /// only once the logger has stopped writing (failed or finished). Not for the RT thread.
    pub fn push_cycle_waiting(&self, rec: &CycleRecord) -> bool {
        loop {
            if self.queues.cycles.push(*rec).is_ok() {
                return true;
            }
            if self.queues.closed.load(Ordering::Acquire) {
                self.queues.cycle_drops.fetch_add(1, Ordering::Relaxed);
                return false;
            }
            self.queues.wake_logger_and_wait();
        }
    }

    /// As [`push_cycle_waiting`](Self::push_cycle_waiting), for events.
    pub fn push_event_waiting(&self, ev: &EventRecord) -> bool {
        loop {
            if self.queues.events.push(*ev).is_ok() {
                return true;
            }
            if self.queues.closed.load(Ordering::Acquire) {
                self.queues.event_drops.fetch_add(1, Ordering::Relaxed);
                return false;
            }
            self.queues.wake_logger_and_wait();
        }
    }

    /// Cycle records dropped so far: what the RT side writes into `CycleRecord::log_drops_total`,
    /// so the log itself tells where it has holes.
    #[inline]
    pub fn cycle_drops_total(&self) -> u64 {
        self.queues.cycle_drops.load(Ordering::Relaxed)
    }

    #[inline]
    pub fn event_drops_total(&self) -> u64 {
        self.queues.event_drops.load(Ordering::Relaxed)
    }

    pub fn cycle_capacity(&self) -> usize {
        self.queues.cycles.capacity()
    }
}
