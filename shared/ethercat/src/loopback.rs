//! The deterministic path: frames go through an in-process [`Line`] of software ESCs instead of
//! a network (no CAP_NET_RAW, no namespaces), as KickCAT's `LoopbackSocket` does. For unit tests
//! and CI; it allocates per frame and is not for the RT path.

use crate::line::Line;
use crate::pdu::Wire;
use std::collections::VecDeque;

/// The application behind the PDIs, run after every frame the line processed.
pub type Application = Box<dyn FnMut(&mut Line) + Send>;

pub struct Loopback {
    pub line: Line,
    replies: VecDeque<Vec<u8>>,
    /// Replies kept back while `hold` is set (a reply arriving late), until [`Loopback::release`].
    held: VecDeque<Vec<u8>>,
    pub hold: bool,
    pub application: Option<Application>,
    /// Fault injection: drop the reply to every frame for which this returns true.
    pub drop_reply: Option<Box<dyn FnMut(u64) -> bool + Send>>,
    pub frames: u64,
    /// Frames the line refused as malformed.
    pub malformed: u64,
}

impl Loopback {
    pub fn new(line: Line) -> Loopback {
        Loopback {
            line,
            replies: VecDeque::new(),
            held: VecDeque::new(),
            hold: false,
            application: None,
            drop_reply: None,
            frames: 0,
            malformed: 0,
        }
    }
}

impl Loopback {
    /// Deliver the replies kept back (they now arrive, late).
    pub fn release(&mut self) {
        self.hold = false;
        self.replies.extend(self.held.drain(..));
    }
}

impl Wire for Loopback {
    fn send(&mut self, frame: &[u8]) -> std::io::Result<()> {
        let mut f = frame.to_vec();
        let n = self.frames;
        self.frames += 1;
        if self.line.process(&mut f).is_err() {
            self.malformed += 1;
            return Ok(());
        }
        if let Some(app) = self.application.as_mut() {
            app(&mut self.line);
        }
        if self.drop_reply.as_mut().is_some_and(|d| d(n)) {
            return Ok(());
        }
        if self.hold {
            self.held.push_back(f);
        } else {
            self.replies.push_back(f);
        }
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], _timeout_ns: u64) -> std::io::Result<Option<usize>> {
        Ok(self.replies.pop_front().map(|f| {
            let n = f.len().min(buf.len());
            buf[..n].copy_from_slice(&f[..n]);
            n
        }))
    }
}
