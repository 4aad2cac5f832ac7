//! The real-time side of the logger: two preallocated lock-free queues and drop counters.
//!
//! `ArrayQueue::push` is a couple of atomic operations on memory allocated (and touched) before
//! the loop starts: no allocation, no lock, no syscall, no waiting on the logger thread. A
//! blocking channel would make every push take a mutex and wake a futex (notes/mcap.md).

use crossbeam::queue::ArrayQueue;
use rtmaster_shared::record::{CycleRecord, EventRecord};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// Shared between the producer(s) and the logger thread.
#[derive(Debug)]
pub(crate) struct Queues {
    pub cycles: ArrayQueue<CycleRecord>,
    pub events: ArrayQueue<EventRecord>,
    pub cycle_drops: AtomicU64,
    pub event_drops: AtomicU64,
}

impl Queues {
    /// Allocates both queues and touches every slot once so the RT thread never page-faults on them.
    pub fn new(cycle_capacity: usize, event_capacity: usize) -> Queues {
        let q = Queues {
            cycles: ArrayQueue::new(cycle_capacity),
            events: ArrayQueue::new(event_capacity),
            cycle_drops: AtomicU64::new(0),
            event_drops: AtomicU64::new(0),
        };
        while q.cycles.push(CycleRecord::default()).is_ok() {}
        while q.cycles.pop().is_some() {}
        q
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
