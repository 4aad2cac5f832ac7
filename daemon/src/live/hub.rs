//! What the logger thread and the server's client tasks share: the connected clients, each with
//! its own bounded queue, subscriptions and counters.
//!
//! The logger thread ([`Feed`]) pushes each encoded message once into every subscribed client's
//! queue (`ArrayQueue::force_push`: never waits; when a client's queue is full its oldest message
//! is dropped and counted as lost for that client only) and wakes the client tasks once per
//! drain. The RT thread never sees any of this: the feed is fed from the records the logger has
//! already taken off the RT queue.

use crossbeam::queue::ArrayQueue;
use rtmaster_shared::topics;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};

/// "Not subscribed" in [`Client::subscription`].
const NONE: u64 = u64::MAX;

/// One message for one client: its topic, log time and the shared CDR bytes.
#[derive(Debug, Clone)]
pub struct Outgoing {
    pub topic: usize,
    pub stamp_ns: u64,
    pub data: Arc<[u8]>,
}

/// One connected client.
#[derive(Debug)]
pub struct Client {
    pub id: u32,
    pub addr: SocketAddr,
    pub queue: ArrayQueue<Outgoing>,
    /// The client's subscription id per topic, or [`NONE`].
    subscription: [AtomicU64; topics::COUNT],
    /// Keep one cycle in `decimation` of the per-cycle topics (1: full rate), from the URL's
    /// `?max_rate_hz=` (docs/live.md).
    pub decimation: u64,
    /// Messages handed to the socket.
    pub sent: AtomicU64,
    /// Messages dropped from this client's full queue.
    pub lost: AtomicU64,
    pub wake: tokio::sync::Notify,
    pub closed: AtomicBool,
}

impl Client {
    pub fn new(id: u32, addr: SocketAddr, queue_capacity: usize, decimation: u64) -> Client {
        Client {
            id,
            addr,
            queue: ArrayQueue::new(queue_capacity),
            subscription: std::array::from_fn(|_| AtomicU64::new(NONE)),
            decimation: decimation.max(1),
            sent: AtomicU64::new(0),
            lost: AtomicU64::new(0),
            wake: tokio::sync::Notify::new(),
            closed: AtomicBool::new(false),
        }
    }
    pub fn subscription(&self, topic: usize) -> Option<u32> {
        let s = self.subscription[topic].load(Relaxed);
        (s != NONE).then_some(s as u32)
    }
    pub fn subscribe(&self, topic: usize, id: u32) {
        self.subscription[topic].store(u64::from(id), Relaxed);
    }
    /// Ends subscription `id` wherever it is; true if it was one.
    pub fn unsubscribe(&self, id: u32) -> bool {
        let mut found = false;
        for s in &self.subscription {
            if s.load(Relaxed) == u64::from(id) {
                s.store(NONE, Relaxed);
                found = true;
            }
        }
        found
    }
}

/// Per-client figures for `/diagnostics`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientStats {
    pub id: u32,
    pub addr: SocketAddr,
    pub sent: u64,
    pub lost: u64,
    pub queued: usize,
    pub capacity: usize,
    pub decimation: u64,
}

/// The live view's state, shared by the logger thread and the server thread.
#[derive(Debug, Default)]
pub struct Hub {
    clients: Mutex<Vec<Arc<Client>>>,
    /// Bumped at every connect and disconnect, so the feed refreshes its copy of the list.
    generation: AtomicU64,
    next_id: AtomicU32,
    /// Totals of the clients that have left.
    departed_sent: AtomicU64,
    departed_lost: AtomicU64,
    departed_count: AtomicU64,
    pub stop: AtomicBool,
    pub stopped: tokio::sync::Notify,
}

impl Hub {
    pub fn next_client_id(&self) -> u32 {
        self.next_id.fetch_add(1, Relaxed) + 1
    }
    pub fn add(&self, c: Arc<Client>) {
        self.clients
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(c);
        self.generation.fetch_add(1, Relaxed);
    }
    pub fn remove(&self, id: u32) {
        let mut clients = self.clients.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(i) = clients.iter().position(|c| c.id == id) {
            let c = clients.swap_remove(i);
            c.closed.store(true, Relaxed);
            self.departed_sent.fetch_add(c.sent.load(Relaxed), Relaxed);
            self.departed_lost
                .fetch_add(c.lost.load(Relaxed) + c.queue.len() as u64, Relaxed);
            self.departed_count.fetch_add(1, Relaxed);
        }
        self.generation.fetch_add(1, Relaxed);
    }
    pub fn clients(&self) -> Vec<Arc<Client>> {
        self.clients
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
    pub fn generation(&self) -> u64 {
        self.generation.load(Relaxed)
    }
    pub fn stats(&self) -> (Vec<ClientStats>, LiveTotals) {
        let clients = self.clients();
        let stats: Vec<ClientStats> = clients
            .iter()
            .map(|c| ClientStats {
                id: c.id,
                addr: c.addr,
                sent: c.sent.load(Relaxed),
                lost: c.lost.load(Relaxed),
                queued: c.queue.len(),
                capacity: c.queue.capacity(),
                decimation: c.decimation,
            })
            .collect();
        let totals = LiveTotals {
            clients_now: stats.len() as u64,
            clients_total: self.departed_count.load(Relaxed) + stats.len() as u64,
            sent: self.departed_sent.load(Relaxed) + stats.iter().map(|s| s.sent).sum::<u64>(),
            lost: self.departed_lost.load(Relaxed) + stats.iter().map(|s| s.lost).sum::<u64>(),
        };
        (stats, totals)
    }
}

/// Totals over every client of the run (those connected and those gone; a departed client's
/// messages still queued when it left count as lost).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveTotals {
    pub clients_now: u64,
    pub clients_total: u64,
    pub sent: u64,
    pub lost: u64,
}

/// The logger thread's end of the live view.
#[derive(Debug)]
pub struct Feed {
    hub: Arc<Hub>,
    clients: Vec<Arc<Client>>,
    generation: u64,
    /// Clients that were given something since the last [`Feed::wake_clients`].
    pending: Vec<bool>,
}

impl Feed {
    pub fn new(hub: Arc<Hub>) -> Feed {
        Feed {
            hub,
            clients: Vec::new(),
            generation: u64::MAX,
            pending: Vec::new(),
        }
    }

    pub fn hub(&self) -> &Arc<Hub> {
        &self.hub
    }

    fn refresh(&mut self) {
        let g = self.hub.generation();
        if g != self.generation {
            self.generation = g;
            self.clients = self.hub.clients();
            self.pending = vec![false; self.clients.len()];
        }
    }

    /// True if some client is subscribed to something (the logger then drains more often).
    pub fn has_subscribers(&mut self) -> bool {
        self.refresh();
        self.clients
            .iter()
            .any(|c| (0..topics::COUNT).any(|t| c.subscription(t).is_some()))
    }

    /// One encoded message of `topic`, as the log wrote it. `cycle` decides decimation of the
    /// per-cycle topics (`None` for the others: never decimated).
    pub fn publish(&mut self, topic: usize, cycle: Option<u64>, stamp_ns: u64, data: &[u8]) {
        self.refresh();
        let mut shared: Option<Arc<[u8]>> = None;
        for (c, pending) in self.clients.iter().zip(&mut self.pending) {
            if c.subscription(topic).is_none()
                || cycle.is_some_and(|k| !k.is_multiple_of(c.decimation))
            {
                continue;
            }
            let data = shared.get_or_insert_with(|| Arc::from(data)).clone();
            if c.queue
                .force_push(Outgoing {
                    topic,
                    stamp_ns,
                    data,
                })
                .is_some()
            {
                c.lost.fetch_add(1, Relaxed);
            }
            *pending = true;
        }
    }

    /// Wakes every client that was given messages (once per drain, not per message).
    pub fn wake_clients(&mut self) {
        for (c, pending) in self.clients.iter().zip(&mut self.pending) {
            if std::mem::take(pending) {
                c.wake.notify_one();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr() -> SocketAddr {
        "127.0.0.1:1".parse().unwrap()
    }

    #[test]
    fn a_full_queue_loses_its_oldest_and_counts_it_for_that_client_only() {
        let hub = Arc::new(Hub::default());
        let slow = Arc::new(Client::new(1, addr(), 4, 1));
        let fast = Arc::new(Client::new(2, addr(), 64, 1));
        slow.subscribe(0, 10);
        fast.subscribe(0, 20);
        hub.add(slow.clone());
        hub.add(fast.clone());
        let mut feed = Feed::new(hub.clone());
        assert!(feed.has_subscribers());
        for k in 0..10u64 {
            feed.publish(0, Some(k), k, &[k as u8]);
        }
        feed.publish(1, None, 0, &[0]);
        assert_eq!(slow.lost.load(Relaxed), 6);
        assert_eq!(fast.lost.load(Relaxed), 0);
        assert_eq!(fast.queue.len(), 10, "topic 1 has no subscriber");
        let kept: Vec<u64> = std::iter::from_fn(|| slow.queue.pop().map(|m| m.stamp_ns)).collect();
        assert_eq!(kept, [6, 7, 8, 9], "the newest are kept");
        let (stats, totals) = hub.stats();
        assert_eq!(stats.len(), 2);
        assert_eq!(totals.lost, 6);
        hub.remove(2);
        let (_, totals) = hub.stats();
        assert_eq!(
            (totals.clients_now, totals.clients_total, totals.lost),
            (1, 2, 16),
            "a departed client's unsent messages count as lost"
        );
    }

    #[test]
    fn decimation_keeps_one_cycle_in_n_of_the_per_cycle_topics_only() {
        let hub = Arc::new(Hub::default());
        let c = Arc::new(Client::new(1, addr(), 64, 10));
        c.subscribe(0, 1);
        c.subscribe(3, 2);
        hub.add(c.clone());
        let mut feed = Feed::new(hub);
        for k in 0..100u64 {
            feed.publish(0, Some(k), k, &[]);
        }
        feed.publish(3, None, 5, &[]);
        assert_eq!(c.queue.len(), 11);
        assert!(c.unsubscribe(1));
        assert!(!c.unsubscribe(1));
        assert_eq!(c.subscription(0), None);
        assert_eq!(c.subscription(3), Some(2));
    }
}
