//! The seam between the cyclic loop and the bus: what the loop needs from a fieldbus, nothing more.
//!
//! The loop (`cycle.rs`) sends one frame per leg and reads each joint's newest reply; how frames
//! travel is the transport's business. [`Ports`] carries them over iceoryx2 shared memory to the
//! joint-emulator processes. An EtherCAT transport (ethercrab) maps onto the same three calls:
//! `send` fills the group's output image and `receive` reads its input image, the pair being one
//! `tx_rx` (or `tx_rx_dc`) of the process-data LRW; the AL walk the loop commands per joint goes to
//! the SubDevice group's state requests, and the identity check to the SII/CoE reads the supervisor
//! does today over the mailbox service (docs/design.md, "Transport seam").

use super::ports::Ports;
use rtmaster_shared::bus::wait;
use rtmaster_shared::bus::{ClockMode, JointReply, LegFrame};

/// Lockstep only: how long the master polls for replies before it sleeps on the reply event.
const LOCKSTEP_SPIN_NS: u64 = 300_000;

/// A fieldbus as the cyclic loop sees it. Every method is called on the RT thread and must neither
/// allocate nor block beyond the bounded wait of [`Transport::wait_for_replies`].
pub trait Transport {
    /// Take in every reply that arrived since the last call; `newest[j]` keeps joint j's newest
    /// one of session `master_id` (replies of another master are never ours).
    fn receive(&mut self, master_id: u64, newest: &mut [Option<JointReply>]);
    /// Lockstep only: sleep until a joint signals a reply or `timeout_ns` passes.
    fn wait_for_replies(&mut self, timeout_ns: u64);
    /// Put leg `leg`'s frame on the bus and wake its joints. False if it could not be sent.
    fn send(&mut self, leg: usize, frame: &LegFrame) -> bool;
    /// Connect to every peer present now, so that no first send maps memory mid-cycle.
    fn update_connections(&mut self);
}

impl Transport for Ports {
    fn receive(&mut self, master_id: u64, newest: &mut [Option<JointReply>]) {
        for (sub, slot) in self.reply_subs.iter().zip(newest.iter_mut()) {
            while let Ok(Some(s)) = sub.receive() {
                let r = *s.payload();
                if r.master_id == master_id {
                    *slot = Some(r);
                }
            }
        }
    }

    /// Polls the reply subscribers for up to [`LOCKSTEP_SPIN_NS`] before it sleeps on the reply
    /// event: a master asleep in `ppoll` turns every joint's notification into a cross-CPU wake-up,
    /// which `perf` showed as most of lockstep's cost (docs/design.md, "Lockstep speed"). While it
    /// polls, the doorbell page says so and the joints send no notification at all; before it
    /// sleeps it says it no longer polls and looks once more (a reply published in between was
    /// not notified). The notifications are drained either way, so the event's socket never fills.
    fn wait_for_replies(&mut self, timeout_ns: u64) {
        self.doorbell.replies_polled();
        let start = wait::monotonic_ns();
        let spin_until = start + timeout_ns.min(LOCKSTEP_SPIN_NS);
        loop {
            if self
                .reply_subs
                .iter()
                .any(|s| s.has_samples().unwrap_or(false))
            {
                break;
            }
            let now = wait::monotonic_ns();
            if now >= spin_until {
                self.doorbell.replies_unpolled();
                if self
                    .reply_subs
                    .iter()
                    .any(|s| s.has_samples().unwrap_or(false))
                {
                    break;
                }
                let left = (start + timeout_ns).saturating_sub(now);
                let _ = wait::wait_readable(self.reply_fd, left);
                break;
            }
            std::hint::spin_loop();
        }
        let _ = self.reply_listener.try_wait(|_| {});
    }

    /// In lockstep the master polls for the replies right after its frames
    /// ([`Transport::wait_for_replies`]): said before the frame goes out, so that no joint
    /// notifies a master that is not asleep.
    fn send(&mut self, leg: usize, frame: &LegFrame) -> bool {
        if frame.header.clock == ClockMode::Lockstep as u8 {
            self.doorbell.replies_polled();
        }
        self.send_frame(leg, frame)
    }

    fn update_connections(&mut self) {
        Ports::update_connections(self)
    }
}
