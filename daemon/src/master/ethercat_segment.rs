//! `rtmaster esc-segment`: a software EtherCAT segment on a network interface. One process hosts
//! one software ESC per joint of the configuration, in bus order, as one line
//! (`rtmaster_ethercat::line`); each joint-emulator process sits behind its ESC's PDI, reached
//! over iceoryx2 exactly as it is by the iceoryx2 master (this process owns the same services, so
//! the emulators run unchanged: every joint keeps its own process, drive logic and physics).
//!
//! Per frame from the wire: the line processes it; when a frame wrote process data (or an AL
//! request waits), every leg gets one frame over iceoryx2 with each ESC's outputs and AL control
//! value; each joint's reply becomes its ESC's inputs, AL status and AL status code.
//!
//! Timing (docs/ethercat.md): a real ESC answers on the fly from the inputs its application
//! wrote last. Here the application is another process, so by default (`--pdi-wait-us` > 0, and
//! always in lockstep) the segment holds a process-data frame until every live joint has answered
//! it, bounded, so that frame k carries the replies to frame k as on the iceoryx2 bus; with
//! `--pdi-wait-us 0` it answers on the fly, as a real ESC, with each joint's newest answer. Either
//! way each ESC's inputs carry the echo (0x2002) of the cycle counter (0x2001) of the outputs they
//! answer, so the master labels them with the cycle they really belong to (unless the PDO
//! assignment leaves the pair out: `--no-echo`, or a master that assigns 0x1601/0x1A01).
//!
//! Each ESC also runs its drive's firmware side of the mailbox: the CoE object dictionary and
//! SDO server (`rtmaster_ethercat::coe`), answered inside the frame's pass, never held. The
//! process data is laid out as each ESC's PDO assignment says (`Esc::pdo_layout`). A held frame
//! is processed twice (once to see what it writes, once with the answers): the master never puts
//! a mailbox datagram into a process-data frame, whose mailbox effects would then happen twice.

use super::ports::Ports;
use rtmaster_ethercat::clock::monotonic_ns;
use rtmaster_ethercat::device;
use rtmaster_ethercat::esc::{AlOwner, Esc, LinePosition};
use rtmaster_ethercat::line::Line;
use rtmaster_ethercat::pdo::{self, CstInputs, CstOutputs, MAX_PD_BYTES};
use rtmaster_ethercat::pdu::{MAX_FRAME, Wire};
use rtmaster_ethercat::raw::RawSocket;
use rtmaster_ethercat::regs;
use rtmaster_shared::bus::services::{self, Role};
use rtmaster_shared::bus::wait::{self, FdWait};
use rtmaster_shared::bus::{ClockMode, FrameHeader, LegFrame, RxPdo, ServiceNames};
use rtmaster_shared::config::{Config, JOINTS_PER_LEG, MAX_JOINTS};
use std::path::PathBuf;

/// An AL request with no process-data frame after it is handed to the joint this late.
const AL_REQUEST_FORWARD_NS: u64 = 5_000_000;
/// Longest hold in lockstep (below the master's lockstep reply timeout).
const LOCKSTEP_HOLD_NS: u64 = 100_000_000;
/// Published cycles whose outputs' cycle counters (0x2001) are kept for the joints' echoes: a
/// reply older than this echoes 0 ("no answer"), as one the master gave up on long ago.
const ECHO_RING: usize = 64;

#[derive(Debug, Clone, clap::Args)]
pub struct SegmentArgs {
    /// Network interface the segment answers on (its peer is the master's `bus.interface`).
    #[arg(long, value_name = "IFACE")]
    pub interface: String,
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Open the interface inside this network namespace (a file such as `/run/netns/NAME`;
    /// `launch --transport ethercat` gives its segment namespace, docs/ethercat.md).
    #[arg(long, value_name = "FILE", hide = true)]
    pub netns: Option<PathBuf>,
    /// Service prefix towards the joint emulators (overrides `bus.service_prefix`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Lockstep: hold every process-data frame until the joints answered (virtual time).
    #[arg(long)]
    pub lockstep: bool,
    /// Realtime: hold a process-data frame up to this long for the joints' answers (0: answer on
    /// the fly with each joint's newest answer, as a real ESC).
    #[arg(long, default_value_t = 400)]
    pub pdi_wait_us: u64,
    /// Pin the segment to this CPU instead of `realtime.emulator_cpu` (`launch --transport
    /// ethercat` puts it beside the master: docs/ethercat.md, "Figures").
    #[arg(long, value_name = "CPU", hide = true)]
    pub cpu: Option<usize>,
    /// Drives without the vendor-specific echo pair 0x2001/0x2002: their default PDO assignment
    /// is the CST one (0x1601/0x1A01), as a real CiA 402 drive's (docs/ethercat.md, "Timing").
    #[arg(long, hide = true)]
    pub no_echo: bool,
    /// Fault injection `JOINT_INDEX:FRAME:COUNT`: that joint's ESC passes COUNT process-data
    /// frames from FRAME on untouched (an ESC that stopped answering).
    #[arg(long, value_name = "JOINT:FRAME:COUNT", hide = true)]
    pub inject_silent: Option<String>,
    /// Fault injection `FRAME`: the reply to that process-data frame leaves corrupted (its
    /// EtherCAT length disagrees with its datagrams), as a frame damaged in flight.
    #[arg(long, value_name = "FRAME", hide = true)]
    pub inject_corrupt: Option<u64>,
}

/// What the segment counted (printed at the end).
#[derive(Debug, Default)]
struct Counts {
    frames: u64,
    pd_frames: u64,
    malformed: u64,
    held_complete: u64,
    held_timeouts: u64,
    al_forwards: u64,
}

struct Segment {
    line: Line,
    ports: Ports,
    n: usize,
    legs: usize,
    id: u64,
    /// The frame cycle last published to the joints, and the one before it.
    cycle: u64,
    prev_cycle: u64,
    /// The master's cycle counter (0x2001) in the outputs last published (None: none yet).
    last_counter: Option<u16>,
    /// When the segment last published a frame to the joints (None: never).
    last_publish_ns: Option<u64>,
    period_ns: u64,
    lockstep: bool,
    hold_ns: u64,
    /// The last cycle each joint answered (None: never).
    answered: [Option<u64>; MAX_JOINTS],
    /// Each ESC's cycle counter (0x2001) in the outputs published as segment cycle c, at
    /// `c % ECHO_RING`: a joint's reply to c puts it back as its echo (0x2002).
    counters: [[u16; MAX_JOINTS]; ECHO_RING],
    al_pending_since: Option<u64>,
    silent: Option<(usize, u64, u64)>,
    corrupt: Option<u64>,
    counts: Counts,
}

fn parse_silent(s: &str, n: usize) -> Result<(usize, u64, u64), String> {
    let p: Vec<&str> = s.split(':').collect();
    let bad = || format!("--inject-silent {s:?}: expected JOINT_INDEX:FRAME:COUNT");
    let [j, f, c] = p[..] else { return Err(bad()) };
    let j: usize = j.parse().map_err(|_| bad())?;
    if j >= n {
        return Err(format!(
            "--inject-silent {s:?}: joint index beyond the {n} joints"
        ));
    }
    Ok((
        j,
        f.parse().map_err(|_| bad())?,
        c.parse().map_err(|_| bad())?,
    ))
}

impl Segment {
    fn publish(&mut self) {
        self.prev_cycle = self.cycle;
        self.cycle += self.master_cycles_since_last_publish();
        let now = monotonic_ns();
        let sync = if self.lockstep {
            self.cycle * self.period_ns
        } else {
            now
        };
        for leg in 0..self.legs {
            let mut f = LegFrame {
                header: FrameHeader {
                    master_id: self.id,
                    cycle: self.cycle,
                    sync_time_ns: sync,
                    period_ns: self.period_ns,
                    clock: if self.lockstep {
                        ClockMode::Lockstep as u8
                    } else {
                        ClockMode::Realtime as u8
                    },
                    leg_index: leg as u8,
                    _pad: [0; 6],
                },
                ..Default::default()
            };
            for s in 0..JOINTS_PER_LEG {
                let e = &self.line.escs[leg * JOINTS_PER_LEG + s];
                let o = outputs_of(e);
                self.counters[self.cycle as usize % ECHO_RING][leg * JOINTS_PER_LEG + s] =
                    o.cycle_counter;
                f.joints[s] = RxPdo {
                    cycle: self.cycle,
                    sync_time_ns: sync,
                    controlword: o.controlword,
                    modes_of_operation: o.modes_of_operation,
                    requested_al_state: e.memory()[usize::from(regs::AL_CONTROL)],
                    target_torque_inc: o.target_torque_inc,
                };
            }
            self.ports.send_frame(leg, &f);
        }
        self.al_pending_since = None;
    }

    /// How far the frame cycle advances at this publish: the master cycles that passed since the
    /// last one, from the cycle counter (0x2001) its outputs carry. A drive's physics must see
    /// the periods the master skipped (a stall, `skip` in `master/cycle.rs`) as a gap it holds
    /// through (`joint-emulator/src/joint.rs`, as on the iceoryx2 bus), not as one period: else
    /// the joint's time falls behind the master's grid by a period at every skipped deadline, and
    /// every sample after it is labelled a period late. At least 1 (a publish with the same
    /// outputs, e.g. an AL request forwarded in start-up, is a frame of its own). Drives whose
    /// PDOs carry no counter (`--no-echo`) go by the clock in realtime instead, as a real drive's
    /// physics does: the periods elapsed since the last publish, rounded (1 in lockstep).
    fn master_cycles_since_last_publish(&mut self) -> u64 {
        let counter = self.line.escs[..self.n]
            .iter()
            .map(|e| outputs_of(e).cycle_counter)
            .find(|&c| c != 0);
        let now = monotonic_ns();
        let by_clock = match self.last_publish_ns {
            Some(t) if !self.lockstep => {
                (now.saturating_sub(t) + self.period_ns / 2) / self.period_ns
            }
            _ => 1,
        };
        self.last_publish_ns = Some(now);
        let unmapped = self.line.escs[..self.n]
            .iter()
            .all(|e| e.pdo_layout().is_none_or(|l| l.cycle_counter.is_none()));
        let advance = match (self.last_counter, counter) {
            (Some(from), Some(to)) => pdo::counter_advance(from, to).max(1),
            (_, None) if unmapped => by_clock.max(1),
            _ => 1,
        };
        if counter.is_some() {
            self.last_counter = counter;
        }
        advance
    }

    /// Every joint reply waiting: into its ESC.
    fn take_replies(&mut self) {
        for j in 0..self.n {
            while let Ok(Some(s)) = self.ports.reply_subs[j].receive() {
                let r = *s.payload();
                if r.master_id != self.id {
                    continue;
                }
                let t = r.tx;
                let fresh = t.cycle <= self.cycle && self.cycle - t.cycle < ECHO_RING as u64;
                let e = &mut self.line.escs[j];
                // No usable PDO assignment (the master wrote one without the CST objects): the
                // inputs stay as they are; AL status still reaches the master.
                let layout = e.pdo_layout().unwrap_or_default();
                let mut b = [0u8; MAX_PD_BYTES];
                CstInputs {
                    statusword: t.statusword,
                    mode_display: t.mode_display,
                    position_actual_inc: t.position_actual_inc,
                    velocity_actual_inc_s: t.velocity_actual_inc_s,
                    torque_actual_inc: t.torque_actual_inc,
                    error_code: t.error_code,
                    cycle_echo: if fresh {
                        self.counters[t.cycle as usize % ECHO_RING][j]
                    } else {
                        0
                    },
                }
                .write_layout(&layout, &mut b);
                e.set_inputs(&b[..layout.input_len]);
                e.set_al_status(t.al_state, t.al_status_code);
                self.answered[j] = Some(t.cycle);
            }
        }
    }

    /// Wait (bounded) until every joint that answered the previous frame answered this one.
    fn hold(&mut self) {
        let until = monotonic_ns()
            + if self.lockstep {
                LOCKSTEP_HOLD_NS
            } else {
                self.hold_ns
            };
        let prev = self.prev_cycle;
        loop {
            self.take_replies();
            let waiting =
                (0..self.n).any(|j| self.answered[j].is_some_and(|c| c >= prev && c < self.cycle));
            let now = monotonic_ns();
            if !waiting {
                self.counts.held_complete += 1;
                return;
            }
            if now >= until {
                self.counts.held_timeouts += 1;
                return;
            }
            if wait::wait_readable(self.ports.reply_fd, until - now) == FdWait::Ready {
                let _ = self.ports.reply_listener.try_wait(|_| {});
            }
        }
    }

    fn apply_silence(&mut self) {
        if let Some((j, from, count)) = self.silent {
            let k = self.counts.pd_frames;
            self.line.escs[j].silent = k >= from && k < from + count;
        }
    }

    /// One frame from the wire, processed in place: whether to send it back (false: dropped as
    /// malformed), and whether the joints get its outputs after it left (on the fly: the reply
    /// does not wait for the iceoryx2 publish).
    fn on_frame(&mut self, frame: &mut [u8]) -> (bool, bool) {
        self.counts.frames += 1;
        let holding = self.lockstep || self.hold_ns > 0;
        let mut peek = [0u8; MAX_FRAME];
        let n = frame.len().min(MAX_FRAME);
        peek[..n].copy_from_slice(&frame[..n]);
        if self.line.process(&mut peek[..n]).is_err() {
            self.counts.malformed += 1;
            return (false, false);
        }
        let pd = self
            .line
            .escs
            .iter_mut()
            .fold(false, |a, e| e.take_outputs_written() | a);
        let al = self
            .line
            .escs
            .iter_mut()
            .fold(false, |a, e| e.take_al_request().is_some() | a);
        if al && self.al_pending_since.is_none() {
            self.al_pending_since = Some(monotonic_ns());
        }
        if !pd {
            frame[..n].copy_from_slice(&peek[..n]);
            return (true, false);
        }
        self.counts.pd_frames += 1;
        self.apply_silence();
        if holding {
            self.publish();
            self.hold();
            // The frame for real, now with the joints' answers in the ESCs.
            let _ = self.line.process(frame);
            for e in self.line.escs.iter_mut() {
                e.take_outputs_written();
                e.take_al_request();
            }
        } else {
            frame[..n].copy_from_slice(&peek[..n]);
        }
        if self.corrupt == Some(self.counts.pd_frames) {
            frame[14] ^= 0x40;
        }
        (true, !holding)
    }
}

/// What the master asked of an ESC's drive: its outputs as its PDO assignment lays them out;
/// modes of operation from the dictionary (0x6060, written over SDO) when no RxPDO maps it.
fn outputs_of(e: &Esc) -> CstOutputs {
    let Some(l) = e.pdo_layout() else {
        return CstOutputs::default();
    };
    let mut o = e
        .outputs()
        .filter(|b| b.len() >= l.output_len)
        .map(|b| CstOutputs::read_layout(&l, b))
        .unwrap_or_default();
    if l.modes_of_operation.is_none() {
        let od = e.object_dictionary().and_then(|od| od.get(0x6060, 0));
        o.modes_of_operation = od.map_or(0, |v| v.value[0] as i8);
    }
    o
}

pub fn main(args: SegmentArgs) -> Result<(), String> {
    // Started by `launch --transport ethercat`: stop when it dies, as its joint emulators do, so
    // a killed `launch` leaves no segment answering in its namespace.
    joint_emulator::stop_with_launch("segment")?;
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(p) = &args.prefix {
        cfg.override_service_prefix(p).map_err(|e| e.to_string())?;
    }
    rtmaster_shared::rt::signals::install_signal_handlers();
    let mut request = rtmaster_shared::rt::RtRequest::emulator(&cfg.realtime);
    if let Some(cpu) = args.cpu {
        request.cpu = Some(cpu);
    }
    let report = rtmaster_shared::rt::apply(&request);
    for w in &report.warnings {
        eprintln!("esc-segment: warning: real-time setting refused, carrying on: {w}");
    }
    let n = cfg.joint_count();
    let silent = args
        .inject_silent
        .as_deref()
        .map(|s| parse_silent(s, n))
        .transpose()?;
    let mut sock = match &args.netns {
        Some(ns) => RawSocket::open_in(ns, &args.interface),
        None => RawSocket::open(&args.interface),
    }
    .map_err(|e| e.to_string())?;
    let ports = Ports::create(&cfg)?;
    // The joints also wait for their mailbox services; this process owns them (unused: the
    // identity travels in the SII).
    let names = ServiceNames::from_config(&cfg);
    let node = services::node(&format!("{}-segment", names.master_node()))?;
    let _mailboxes = cfg
        .joint_names()
        .map(|j| services::mailbox(&node, &names.joint_mailbox(j), Role::Owner))
        .collect::<Result<Vec<_>, _>>()?;
    let escs = (0..n)
        .map(|i| {
            let mut sii = device::joint_sii(&cfg, i).expect("joint");
            let mut od = device::joint_dictionary(&cfg, i).expect("joint");
            if args.no_echo {
                device::without_echo(&mut sii, &mut od);
            }
            Esc::new(
                sii.image(),
                LinePosition {
                    index: i as u16,
                    last: i + 1 == n,
                },
                AlOwner::Pdi,
            )
            .with_coe(od)
        })
        .collect();
    let mut seg = Segment {
        line: Line::new(escs),
        ports,
        n,
        legs: cfg.legs.len(),
        id: (monotonic_ns().rotate_left(29) ^ u64::from(std::process::id())) | 1,
        cycle: 0,
        period_ns: cfg.cycle.period_ns,
        lockstep: args.lockstep,
        hold_ns: args.pdi_wait_us * 1000,
        prev_cycle: 0,
        last_counter: None,
        last_publish_ns: None,
        answered: [None; MAX_JOINTS],
        counters: [[0; MAX_JOINTS]; ECHO_RING],
        al_pending_since: None,
        silent,
        corrupt: args.inject_corrupt,
        counts: Counts::default(),
    };
    eprintln!(
        "esc-segment: {n} ESCs on {:?}, joints on prefix {:?} ({}; rt: {report})",
        args.interface,
        names.prefix,
        if args.lockstep {
            "lockstep: frames held until the joints answer".to_string()
        } else if args.pdi_wait_us > 0 {
            format!("frames held up to {} µs for the joints", args.pdi_wait_us)
        } else {
            "answering on the fly".to_string()
        }
    );
    let mut buf = [0u8; MAX_FRAME];
    while !rtmaster_shared::rt::signals::stop_requested() {
        let mut fds = [
            libc::pollfd {
                fd: sock.fd(),
                events: libc::POLLIN,
                revents: 0,
            },
            libc::pollfd {
                fd: seg.ports.reply_fd,
                events: libc::POLLIN,
                revents: 0,
            },
        ];
        let ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 2_000_000,
        };
        // SAFETY: two valid pollfds and a valid timespec.
        unsafe { libc::ppoll(fds.as_mut_ptr(), 2, &ts, std::ptr::null()) };
        if fds[1].revents & libc::POLLIN != 0 {
            let _ = seg.ports.reply_listener.try_wait(|_| {});
        }
        seg.take_replies();
        while let Ok(Some(len)) = sock.recv(&mut buf, 0) {
            let (reply, publish) = seg.on_frame(&mut buf[..len]);
            if reply {
                let _ = sock.send(&buf[..len]);
            }
            if publish {
                seg.publish();
            }
        }
        if seg
            .al_pending_since
            .is_some_and(|t| monotonic_ns() - t > AL_REQUEST_FORWARD_NS)
        {
            seg.counts.al_forwards += 1;
            seg.publish();
        }
    }
    eprintln!("esc-segment: stopping: {:?}", seg.counts);
    Ok(())
}
