//! A line of ESCs as one segment: every datagram of a frame passes the devices in order (port 0
//! in, port 1 out, back through the line from the last one), each processing it on the fly. On
//! the way back the first device's port 0 sets the U/L bit of the source MAC (a real ESC does, and
//! ethercrab drops frames whose source is still its own, `src/pdu_loop/pdu_rx.rs`).

use crate::esc::Esc;
use crate::wire::{self, WireError};

pub struct Line {
    pub escs: Vec<Esc>,
}

impl Line {
    pub fn new(escs: Vec<Esc>) -> Line {
        Line { escs }
    }

    /// Process an Ethernet frame in place. Err for a frame that is not a valid EtherCAT frame
    /// (it is then not returned to the master: a real segment drops a frame whose CRC fails).
    pub fn process(&mut self, frame: &mut [u8]) -> Result<usize, WireError> {
        let escs = &mut self.escs;
        let n = wire::for_each_datagram(frame, |d| {
            for e in escs.iter_mut() {
                e.process(d);
            }
        })?;
        frame[6] |= 0x02;
        Ok(n)
    }
}
