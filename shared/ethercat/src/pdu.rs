//! Our own TX/RX loop on ethercrab's `PduTx`/`PduRx`, and an executor that runs one ethercrab
//! future on the calling thread with a deadline.
//!
//! ethercrab's stock `tx_rx_task` returns for good on the first reply it cannot match (one that
//! arrives after its PDU timed out, or an unknown index: ethercrab issue #293), and `try_split`
//! works once, so a master using it must restart. [`Pump`] counts such frames and carries on.
//! [`run_until`] polls the future, sends what it queued, waits on the wire until a reply or the
//! next timer is due, and repeats; past the deadline the future is dropped, which releases its
//! frame slot (ethercrab `ReceiveFrameFut::drop`), so a reply still on its way is counted late.

use crate::clock::{monotonic_ns, take_next_wake_ns};
use core::future::Future;
use core::pin::pin;
use core::task::{Context, Poll, Waker};
use ethercrab::{PduRx, PduTx, ReceiveAction};

/// Longest single wait on the wire inside [`run_until`].
const MAX_WAIT_NS: u64 = 20_000_000;

/// Largest Ethernet frame handled (no jumbo frames).
pub const MAX_FRAME: usize = 1536;

/// How frames reach the segment and come back: a raw socket, or an in-process line of ESCs.
pub trait Wire {
    /// Put one frame on the wire. Err: it was not sent (the caller counts it).
    fn send(&mut self, frame: &[u8]) -> std::io::Result<()>;
    /// Wait up to `timeout_ns` for one frame (0: do not wait); its length, or None.
    fn recv(&mut self, buf: &mut [u8], timeout_ns: u64) -> std::io::Result<Option<usize>>;
}

/// What the TX/RX loop counted since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PduCounters {
    pub frames_sent: u64,
    pub frames_received: u64,
    /// Replies ethercrab could not match: late (their PDU had timed out) or of an unknown index.
    pub late_or_unknown: u64,
    /// Frames that are not replies (other EtherTypes, our own frames seen again).
    pub ignored: u64,
    pub send_errors: u64,
    pub recv_errors: u64,
}

pub struct Pump<'sto, W: Wire> {
    tx: PduTx<'sto>,
    rx: PduRx<'sto>,
    pub wire: W,
    buf: [u8; MAX_FRAME],
    pub counters: PduCounters,
}

impl<'sto, W: Wire> Pump<'sto, W> {
    pub fn new(tx: PduTx<'sto>, rx: PduRx<'sto>, wire: W) -> Self {
        Pump {
            tx,
            rx,
            wire,
            buf: [0; MAX_FRAME],
            counters: PduCounters::default(),
        }
    }

    /// Send every frame ethercrab has queued.
    pub fn flush(&mut self) {
        while let Some(frame) = self.tx.next_sendable_frame() {
            let wire = &mut self.wire;
            let sent = frame.send_blocking(|b| {
                wire.send(b)
                    .map(|_| b.len())
                    .map_err(|_| ethercrab::error::Error::SendFrame)
            });
            match sent {
                Ok(_) => self.counters.frames_sent += 1,
                Err(_) => self.counters.send_errors += 1,
            }
        }
    }

    /// Wait up to `timeout_ns` for a frame, then take in every frame already there. The number
    /// of replies handed to ethercrab.
    pub fn receive(&mut self, timeout_ns: u64) -> usize {
        let mut handed = 0;
        let mut wait = timeout_ns;
        loop {
            match self.wire.recv(&mut self.buf, wait) {
                Ok(Some(n)) => match self.rx.receive_frame(&self.buf[..n]) {
                    Ok(ReceiveAction::Processed) => {
                        self.counters.frames_received += 1;
                        handed += 1;
                    }
                    Ok(ReceiveAction::Ignored) => self.counters.ignored += 1,
                    Err(_) => self.counters.late_or_unknown += 1,
                },
                Ok(None) => return handed,
                Err(_) => {
                    self.counters.recv_errors += 1;
                    return handed;
                }
            }
            wait = 0;
        }
    }
}

/// Drive `fut` on this thread until it completes or `deadline_ns` (CLOCK_MONOTONIC) passes;
/// None on the deadline (the future is dropped). Allocates nothing; its syscalls are the wire's.
pub fn run_until<F: Future, W: Wire>(
    pump: &mut Pump<'_, W>,
    fut: F,
    deadline_ns: u64,
) -> Option<F::Output> {
    let mut fut = pin!(fut);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        take_next_wake_ns();
        if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
            return Some(v);
        }
        pump.flush();
        let now = monotonic_ns();
        if now >= deadline_ns {
            return None;
        }
        // Never sleep past the deadline, the next timer, or MAX_WAIT_NS (stay responsive).
        let until = take_next_wake_ns().min(deadline_ns).min(now + MAX_WAIT_NS);
        // A timer already due: poll again at once (after taking in whatever is there).
        pump.receive(until.saturating_sub(now));
    }
}
