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
use rtmaster_shared::bus::wait::{self, FdWait};
use rtmaster_shared::bus::{JointReply, LegFrame};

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

    fn wait_for_replies(&mut self, timeout_ns: u64) {
        if wait::wait_readable(self.reply_fd, timeout_ns) == FdWait::Ready {
            let _ = self.reply_listener.try_wait(|_| {});
        }
    }

    fn send(&mut self, leg: usize, frame: &LegFrame) -> bool {
        self.send_frame(leg, frame)
    }

    fn update_connections(&mut self) {
        Ports::update_connections(self)
    }
}
