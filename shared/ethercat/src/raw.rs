//! An AF_PACKET raw socket on one interface for EtherType 0x88A4 (packet(7)), as ethercrab's own
//! `src/std/unix/linux.rs` opens it: needs CAP_NET_RAW in the network namespace's user namespace.
//! Sends and receives whole Ethernet frames; waits are `ppoll` with a timeout, so every call is
//! bounded. No allocation after `open`.

use crate::pdu::Wire;
use crate::wire::ETHERTYPE;
use std::ffi::CString;
use std::io;
use std::os::fd::AsRawFd;
use std::path::Path;

pub struct RawSocket {
    fd: i32,
    pub interface: String,
}

fn last_error(what: &str, interface: &str) -> io::Error {
    let e = io::Error::last_os_error();
    let hint = if e.raw_os_error() == Some(libc::EPERM) {
        " (needs CAP_NET_RAW: run as root, `sudo setcap cap_net_raw=pe` on the binary, or inside \
         `unshare --user --map-root-user --net`)"
    } else {
        ""
    };
    io::Error::new(
        e.kind(),
        format!("{what} on interface {interface:?}: {e}{hint}"),
    )
}

impl RawSocket {
    pub fn open(interface: &str) -> io::Result<RawSocket> {
        let name = CString::new(interface)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "interface name has a NUL"))?;
        // SAFETY: plain syscalls with valid arguments; the fd is owned by the returned value.
        unsafe {
            let index = libc::if_nametoindex(name.as_ptr());
            if index == 0 {
                return Err(io::Error::new(
                    io::ErrorKind::NotFound,
                    format!("no network interface {interface:?} (see `ip link`)"),
                ));
            }
            let proto = (ETHERTYPE).to_be() as i32;
            let fd = libc::socket(libc::AF_PACKET, libc::SOCK_RAW | libc::SOCK_NONBLOCK, proto);
            if fd < 0 {
                return Err(last_error("socket(AF_PACKET)", interface));
            }
            let mut sll: libc::sockaddr_ll = std::mem::zeroed();
            sll.sll_family = libc::AF_PACKET as u16;
            sll.sll_protocol = ETHERTYPE.to_be();
            sll.sll_ifindex = index as i32;
            let r = libc::bind(
                fd,
                &sll as *const libc::sockaddr_ll as *const libc::sockaddr,
                std::mem::size_of::<libc::sockaddr_ll>() as u32,
            );
            if r < 0 {
                let e = last_error("bind", interface);
                libc::close(fd);
                return Err(e);
            }
            Ok(RawSocket {
                fd,
                interface: interface.to_string(),
            })
        }
    }

    /// [`RawSocket::open`] inside the network namespace `netns` (a file such as
    /// `/run/netns/NAME`). setns(2) with `CLONE_NEWNET` moves only the calling thread, so this
    /// thread enters the namespace for the interface lookup and the `socket`/`bind` calls, then
    /// returns to its own; a socket stays in the namespace it was made in (and keeps it alive).
    /// Needs CAP_SYS_ADMIN. `rtmaster launch --transport ethercat` opens the master's and the
    /// segment's sockets so, each in a namespace of its own (`daemon/src/launch/netns.rs`).
    pub fn open_in(netns: &Path, interface: &str) -> io::Result<RawSocket> {
        let within = |e: io::Error| {
            io::Error::new(
                e.kind(),
                format!("network namespace {}: {e}", netns.display()),
            )
        };
        let own = std::fs::File::open("/proc/thread-self/ns/net").map_err(within)?;
        let target = std::fs::File::open(netns).map_err(within)?;
        setns(&target).map_err(within)?;
        let opened = RawSocket::open(interface).map_err(within);
        // Back to this thread's own namespace, or fail: later sockets of this thread must not
        // land in the segment's namespace unawares.
        setns(&own).map_err(|e| {
            io::Error::new(
                e.kind(),
                format!("returning from network namespace {}: {e}", netns.display()),
            )
        })?;
        opened
    }

    pub fn fd(&self) -> i32 {
        self.fd
    }

    /// Wait until readable or `timeout_ns` passed; true if readable.
    pub fn wait_readable(&self, timeout_ns: u64) -> bool {
        let mut p = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let r = unsafe { libc::ppoll(&mut p, 1, &ts, std::ptr::null()) };
        r > 0 && p.revents & libc::POLLIN != 0
    }
}

/// This thread into the network namespace `ns` (setns(2)).
fn setns(ns: &std::fs::File) -> io::Result<()> {
    // SAFETY: a valid descriptor of a namespace file; affects only the calling thread.
    if unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

impl Wire for RawSocket {
    fn send(&mut self, frame: &[u8]) -> io::Result<()> {
        // SAFETY: the buffer is valid for its length.
        let n = unsafe { libc::send(self.fd, frame.as_ptr().cast(), frame.len(), 0) };
        if n as usize == frame.len() {
            Ok(())
        } else {
            Err(io::Error::last_os_error())
        }
    }

    fn recv(&mut self, buf: &mut [u8], timeout_ns: u64) -> io::Result<Option<usize>> {
        loop {
            // SAFETY: the buffer is valid for its length.
            let n = unsafe { libc::recv(self.fd, buf.as_mut_ptr().cast(), buf.len(), 0) };
            if n >= 0 {
                return Ok(Some(n as usize));
            }
            let e = io::Error::last_os_error();
            match e.raw_os_error() {
                Some(libc::EAGAIN) if timeout_ns > 0 => {
                    if !self.wait_readable(timeout_ns) {
                        return Ok(None);
                    }
                    // Readable now: the next recv returns the frame (one more turn at most).
                    return self.recv(buf, 0);
                }
                Some(libc::EAGAIN) => return Ok(None),
                Some(libc::EINTR) => continue,
                _ => return Err(e),
            }
        }
    }
}

impl Drop for RawSocket {
    fn drop(&mut self) {
        // SAFETY: our own fd, closed once.
        unsafe { libc::close(self.fd) };
    }
}
