//! The EtherCAT transport: the cyclic loop's [`Transport`] over ethercrab 0.7 on a raw socket
//! (docs/ethercat.md).
//!
//! Start-up (before the loop, on the RT thread): ethercrab's `init_single_group` (count, station
//! addresses, SII, mailbox SyncManagers), the SII identity of every SubDevice checked against the
//! configuration (vendor, product, revision, serial, name: `rtmaster_ethercat::device`), then in
//! PRE-OP over CoE (`rtmaster_ethercat::setup`): the identity object 0x1018 checked too, the PDO
//! assignment 0x1C12/0x1C13 read back and each PDO's mapping, which gives the joint's process-data
//! layout (`PdoLayout`: with or without the echo pair); then `into_pre_op_pdi`: SyncManagers and
//! FMMUs sized by ethercrab from the same SDOs (from the SII for a device without CoE). From there
//! the loop walks each joint's AL state as on the iceoryx2 bus (INIT with acknowledge, PRE-OP,
//! SAFE-OP, OP): every change of a joint's requested state is one `FPWR 0x0120`.
//!
//! Each cycle, at the last leg's `send`: the outputs (controlword 0x6040, mode 0x6060, target
//! torque 0x6071) go into ethercrab's PDI, and one `group.tx_rx` sends the LRW plus one
//! `FPRD 0x0130` per SubDevice and waits for them, bounded (3/4 of a period in realtime, the
//! lockstep reply timeout in lockstep). A joint whose AL status read came back answered the frame;
//! its inputs (statusword 0x6041, position 0x6064, velocity 0x606C, torque 0x6077, ...) become the
//! reply `receive` hands to the loop next cycle, labelled with the cycle their echo (0x2002)
//! names. In realtime, `receive` first reads every drive's inputs once more (one `LRD`): on the
//! fly, the answer to frame k is in the ESC by t_{k+1}, not yet when frame k itself passed.
//! The exchange is ethercrab's future polled on this thread by `rtmaster_ethercat::pdu::run_until`:
//! no other thread, no allocation, and the only syscalls are the socket's `send`, `recv` and
//! `ppoll`.

// Joint state lives in parallel fixed-size arrays indexed by bus order, as in `cycle.rs`.
#![allow(clippy::needless_range_loop)]

use super::board::{Board, Histogram, identity};
use super::cycle::{self, EndReason, RtOutcome, RunParams};
use super::sink::LogSink;
use super::transport::Transport;
use ethercrab::subdevice_group::PreOpPdi;
use ethercrab::{
    Command, MainDevice, MainDeviceConfig, PduStorage, Reads, SubDeviceGroup, SubDeviceState,
    Timeouts,
};
use rtmaster_ethercat::clock::monotonic_ns;
use rtmaster_ethercat::device;
use rtmaster_ethercat::pdo::{self, CstInputs, CstOutputs, MAX_PD_BYTES, PdoLayout};
use rtmaster_ethercat::pdu::{Pump, Wire, run_until};
use rtmaster_ethercat::raw::RawSocket;
use rtmaster_ethercat::regs;
use rtmaster_ethercat::setup::{self, Assignment, SetupError};
use rtmaster_ethercat::sii::SiiIdentity;
use rtmaster_shared::bus::{AL_ERROR_FLAG, ClockMode, JointReply, LegFrame, TxPdo};
use rtmaster_shared::config::{Config, JOINTS_PER_LEG, MAX_JOINTS, MAX_LEGS};
use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

const MAX_PDI: usize = MAX_JOINTS * 2 * MAX_PD_BYTES;
/// ethercrab's group capacity: a power of two (its `FnvIndexMap`), at least `MAX_JOINTS`.
const MAX_SUBDEVICES: usize = MAX_JOINTS.next_power_of_two();
/// Frames in flight at most (ethercrab: a power of two).
const FRAMES: usize = 16;
type Storage = PduStorage<FRAMES, { PduStorage::element_size(1100) }>;
type Group = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, ethercrab::DefaultLock, PreOpPdi>;

/// Logical address of the group's process image: `init_single_group` lays the one group out
/// from 0 (ethercrab 0.7.1 `maindevice.rs`, `PdiOffset::default()`), inputs first.
const PDI_START: u32 = 0;
/// Most input reads at the start of a realtime cycle ([`EthercatBus::refresh_inputs`]).
const REFRESH_READS: usize = 4;

/// Longest start-up (init, SII reads, PDI configuration) before it is given up.
const STARTUP_TIMEOUT_NS: u64 = 30_000_000_000;

/// What the transport counted (printed at the end of the run, docs/ethercat.md).
#[derive(Default)]
pub struct EthercatStats {
    pub exchanges: u64,
    pub wkc_complete: u64,
    pub timeouts: u64,
    pub errors: u64,
    pub al_writes: u64,
    pub al_status_reads: u64,
    pub round_trip: Histogram,
    /// Input reads (`LRD` at the start of a realtime cycle), failed ones, and the joints'
    /// replies they brought in newer than the last `LRW`'s.
    pub refreshes: u64,
    pub refresh_timeouts: u64,
    pub refresh_errors: u64,
    pub refreshed: u64,
    /// Reads repeated because some drive had not answered the last frame yet.
    pub rereads: u64,
    pub refresh_round_trip: Histogram,
}

pub struct EthercatBus<'a, W: Wire + 'static> {
    md: &'static MainDevice<'static>,
    group: Group,
    pump: Pump<'static, W>,
    board: &'a Board,
    n: usize,
    legs: usize,
    lockstep: bool,
    period_ns: u64,
    lockstep_timeout_ns: u64,
    /// When this cycle's [`Transport::receive`] began (the input read at the cycle's start).
    read_started_ns: u64,
    addresses: [u16; MAX_JOINTS],
    /// Each joint's process-data layout (from its PDO mapping) and where its inputs start in
    /// the image's input half; the input half's length.
    layouts: [PdoLayout; MAX_JOINTS],
    input_at: [usize; MAX_JOINTS],
    inputs_len: usize,
    verdict: [u8; MAX_JOINTS],
    /// The AL control value last written to each SubDevice (None: not yet / write failed).
    al_written: [Option<u8>; MAX_JOINTS],
    al_error: [bool; MAX_JOINTS],
    al_code: [u16; MAX_JOINTS],
    /// Each joint's AL state (with the error flag) as its last answered AL status read gave it
    /// (0: never answered).
    al_state: [u8; MAX_JOINTS],
    frames: [LegFrame; MAX_LEGS],
    replies: [Option<JointReply>; MAX_JOINTS],
    pub stats: EthercatStats,
    pub interface: String,
}

fn state_code(s: SubDeviceState) -> u8 {
    match s {
        SubDeviceState::None => 0,
        SubDeviceState::Init => 1,
        SubDeviceState::PreOp => 2,
        SubDeviceState::Bootstrap => 3,
        SubDeviceState::SafeOp => 4,
        SubDeviceState::Op => 8,
        SubDeviceState::Other(v) => v,
    }
}

/// A refusal of the bus as the configuration describes it (exit status 4, start-up failed).
pub struct StartupError(pub String);

/// The first identity field `got` (from `source`: the SII or CoE 0x1018) differs in from the
/// configuration's, as a message naming the joint, the field and both values.
fn identity_mismatch(
    name: &str,
    source: &str,
    at: &str,
    got: SiiIdentity,
    check: device::IdentityCheck,
) -> Option<String> {
    let want = check.want;
    [
        ("vendor_id", got.vendor_id, want.vendor_id, true),
        ("product_code", got.product_code, want.product_code, true),
        ("revision", got.revision, want.revision, check.revision),
        ("serial", got.serial, want.serial, check.serial_and_name),
    ]
    .iter()
    .find(|(_, g, w, checked)| *checked && g != w)
    .map(|(f, g, w, _)| {
        format!(
            "joint {name}: {source} {f} is 0x{g:08X} on {at} but 0x{w:08X} in the configuration"
        )
    })
}

impl<'a, W: Wire + 'static> EthercatBus<'a, W> {
    /// ethercrab's start-up on `wire`; identities are checked and entered on `board` (a mismatch
    /// is reported like the iceoryx2 mailbox check's: the loop then refuses to start).
    ///
    /// The PDU storage and the MainDevice are leaked: they live as long as the process (one bus
    /// per `run`), which lets the per-cycle futures borrow them without self-reference.
    pub fn start(
        cfg: &Config,
        clock: ClockMode,
        wire: W,
        interface: &str,
        board: &'a Board,
    ) -> Result<Self, StartupError> {
        let fail = |what: String| StartupError(format!("EtherCAT on {interface:?}: {what}"));
        let storage: &'static Storage = Box::leak(Box::new(Storage::new()));
        let (tx, rx, pdu_loop) = storage
            .try_split()
            .map_err(|_| fail("PDU storage already split".into()))?;
        let timeouts = Timeouts {
            pdu: Duration::from_millis(50),
            wait_loop_delay: Duration::from_millis(1),
            ..Default::default()
        };
        let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(
            pdu_loop,
            timeouts,
            MainDeviceConfig::default(),
        )));
        let mut pump = Pump::new(tx, rx, wire);
        let deadline = monotonic_ns() + STARTUP_TIMEOUT_NS;
        let group = run_until(
            &mut pump,
            md.init_single_group::<MAX_SUBDEVICES, MAX_PDI>(monotonic_ns),
            deadline,
        )
        .ok_or_else(|| fail("start-up (init, SII reads) timed out".into()))?
        .map_err(|e| fail(format!("init failed: {e}")))?;
        let n = cfg.joint_count();
        if group.len() != n {
            return Err(fail(format!(
                "found {} SubDevice(s); the configuration has {n} joints (is the segment running, \
                 is the cable in?)",
                group.len()
            )));
        }
        let mut addresses = [0u16; MAX_JOINTS];
        let mut verdict = [identity::UNKNOWN; MAX_JOINTS];
        // Each joint's layout, from its mapping over CoE or, without CoE, from its SII.
        let mut found = [PdoLayout::default(); MAX_JOINTS];
        for (j, sd) in group.iter(md).enumerate() {
            addresses[j] = sd.configured_address();
            let got = sd.identity();
            let name = cfg.joint_names().nth(j).unwrap_or("?");
            let check = device::identity_check(cfg, j).expect("joint in configuration");
            let at = format!("SubDevice {j} (0x{:04X})", sd.configured_address());
            let sii = SiiIdentity {
                vendor_id: got.vendor_id,
                product_code: got.product_id,
                revision: got.revision,
                serial: got.serial,
            };
            let mut mismatch = identity_mismatch(name, "SII", &at, sii, check).or_else(|| {
                (check.serial_and_name && sd.name() != name)
                    .then(|| format!("joint {name}: {at} is named {:?} in its SII", sd.name()))
            });
            // PRE-OP over CoE: the identity object, the PDO assignment and mapping.
            let assign = Assignment {
                rx: &cfg.bus.rx_pdos,
                tx: &cfg.bus.tx_pdos,
            };
            let coe = run_until(&mut pump, setup::configure(&sd, assign), deadline)
                .ok_or_else(|| fail(format!("joint {name}: CoE start-up timed out")))?;
            match coe {
                Ok(c) => {
                    mismatch = mismatch
                        .or_else(|| identity_mismatch(name, "CoE 0x1018", &at, c.identity, check));
                    eprintln!(
                        "rtmaster: ethercat: joint {name} = {at} {:?}: PDOs {:04X?} / {:04X?}, \
                         {}{}",
                        c.device_name,
                        c.rx_pdos,
                        c.tx_pdos,
                        if c.layout.has_echo() {
                            "inputs labelled by their echo 0x2002"
                        } else {
                            "no echo 0x2001/0x2002: inputs labelled by the cycle contract"
                        },
                        if c.mode_by_sdo {
                            ", 0x6060 = 10 over SDO"
                        } else {
                            ""
                        }
                    );
                    found[j] = c.layout;
                }
                Err(SetupError::NoMailbox) => {
                    // No CoE: the mapping from the SII's PDO categories.
                    let l = run_until(&mut pump, setup::sii_layout(&sd, md), deadline)
                        .ok_or_else(|| fail(format!("joint {name}: SII read timed out")))?
                        .map_err(|e| fail(format!("joint {name}: {e}")))?;
                    found[j] = l;
                }
                Err(SetupError::Failed(e)) => return Err(fail(format!("joint {name}: {e}"))),
            }
            verdict[j] = match mismatch {
                None => identity::OK,
                Some(msg) => {
                    eprintln!("rtmaster: refusing joint: {msg}");
                    board
                        .identity_errors
                        .lock()
                        .expect("identity errors")
                        .push(msg);
                    identity::MISMATCH
                }
            };
            board.joints[j].identity.store(verdict[j], Relaxed);
        }
        let group = run_until(&mut pump, group.into_pre_op_pdi(md), deadline)
            .ok_or_else(|| fail("PDI configuration timed out".into()))?
            .map_err(|e| fail(format!("PDI configuration failed: {e}")))?;
        let mut layouts = [PdoLayout::default(); MAX_JOINTS];
        let mut input_at = [0usize; MAX_JOINTS];
        let mut inputs_len = 0;
        for (j, sd) in group.iter(md).enumerate() {
            let (i, o) = (sd.inputs_raw().len(), sd.outputs_raw().len());
            let layout = found[j];
            if (layout.input_len, layout.output_len) != (i, o) {
                return Err(fail(format!(
                    "SubDevice {j} maps {i} input and {o} output bytes; its PDO mapping says {} \
                     and {}",
                    layout.input_len, layout.output_len
                )));
            }
            layouts[j] = layout;
            input_at[j] = inputs_len;
            inputs_len += i;
        }
        Ok(EthercatBus {
            md,
            group,
            pump,
            board,
            n,
            legs: cfg.legs.len(),
            lockstep: clock == ClockMode::Lockstep,
            period_ns: cfg.cycle.period_ns,
            read_started_ns: 0,
            lockstep_timeout_ns: u64::from(cfg.bus.lockstep_reply_timeout_ms) * 1_000_000,
            addresses,
            layouts,
            input_at,
            inputs_len,
            verdict,
            al_written: [None; MAX_JOINTS],
            al_error: [false; MAX_JOINTS],
            al_code: [0; MAX_JOINTS],
            al_state: [0; MAX_JOINTS],
            frames: [LegFrame::default(); MAX_LEGS],
            replies: [None; MAX_JOINTS],
            stats: EthercatStats::default(),
            interface: interface.to_string(),
        })
    }

    /// How long the cycle's exchange may wait for its frame. In realtime, 3/4 of a period, but
    /// never past 9/10 of the period after this cycle's input read began (and at least 1/10 of a
    /// period): with the cable out, both the input read (up to 3/5) and the exchange time out in
    /// every cycle, and their sum must leave the loop its period, or every cycle misses its
    /// deadline for as long as the wire is down (test
    /// `pulling_the_cable_for_2_s_is_a_loss_the_drives_fault_and_all_are_walked_back`).
    fn deadline(&self, now: u64) -> u64 {
        if self.lockstep {
            now + self.lockstep_timeout_ns
        } else {
            realtime_exchange_deadline(now, self.read_started_ns, self.period_ns)
        }
    }

    /// Write AL control where the loop asks for a change, or re-acknowledge while in error.
    fn write_al_controls(&mut self, deadline: u64) {
        for j in 0..self.n {
            let want =
                self.frames[j / JOINTS_PER_LEG].joints[j % JOINTS_PER_LEG].requested_al_state;
            let ack = want & rtmaster_shared::bus::AL_ACK_FLAG != 0;
            if self.al_written[j] == Some(want) && !(ack && self.al_error[j]) {
                continue;
            }
            let write =
                Command::fpwr(self.addresses[j], regs::AL_CONTROL).send(self.md, [want, 0u8]);
            self.stats.al_writes += 1;
            self.al_written[j] = match run_until(&mut self.pump, write, deadline) {
                Some(Ok(())) => Some(want),
                _ => None,
            };
        }
    }

    /// The AL status register and code of joint j, read only when its state is not the one asked
    /// for or it was in error (refusals, faults): `(status, code)`.
    fn read_al_status(&mut self, j: usize, deadline: u64) -> Option<(u8, u16)> {
        self.stats.al_status_reads += 1;
        let read = Command::fprd(self.addresses[j], regs::AL_STATUS).receive_slice(self.md, 6);
        match run_until(&mut self.pump, read, deadline) {
            Some(Ok(b)) => Some((b[0], u16::from_le_bytes([b[4], b[5]]))),
            _ => None,
        }
    }

    /// One cycle's exchange (at the last leg's `send`).
    fn exchange(&mut self) {
        let t0 = monotonic_ns();
        let deadline = self.deadline(t0);
        for j in 0..self.n {
            let id = &self.board.joints[j].identity;
            if id.load(Relaxed) == identity::REQUESTED {
                // A re-check after a loss: the identity read at start-up (a device swapped while
                // lost is not noticed: docs/ethercat.md, "Not supported yet").
                id.store(self.verdict[j], Relaxed);
            }
        }
        for (j, sd) in self.group.iter(self.md).enumerate().take(self.n) {
            let rx = &self.frames[j / JOINTS_PER_LEG].joints[j % JOINTS_PER_LEG];
            CstOutputs {
                controlword: rx.controlword,
                modes_of_operation: rx.modes_of_operation,
                target_torque_inc: rx.target_torque_inc,
                cycle_counter: pdo::cycle_counter(self.frames[j / JOINTS_PER_LEG].header.cycle),
            }
            .write_layout(&self.layouts[j], &mut sd.outputs_raw_mut());
        }
        self.write_al_controls(deadline);
        let t_sent = monotonic_ns();
        let res = run_until(&mut self.pump, self.group.tx_rx(self.md), deadline);
        let t_back = monotonic_ns();
        self.stats.exchanges += 1;
        let resp = match res {
            Some(Ok(r)) => r,
            Some(Err(_)) => {
                self.stats.errors += 1;
                return;
            }
            None => {
                self.stats.timeouts += 1;
                return;
            }
        };
        self.stats.round_trip.record(t_back - t_sent);
        if usize::from(resp.working_counter) == 3 * self.n {
            self.stats.wkc_complete += 1;
        }
        let mut states = [0u8; MAX_JOINTS];
        for (j, s) in resp.subdevice_states.iter().enumerate().take(self.n) {
            states[j] = state_code(*s);
        }
        for j in 0..self.n {
            let state = states[j];
            if state == 0 {
                // Its AL status read came back unanswered: the device did not see this frame.
                continue;
            }
            let rx = self.frames[j / JOINTS_PER_LEG].joints[j % JOINTS_PER_LEG];
            if state != rx.requested_al_state & 0x0F || self.al_error[j] {
                if let Some((status, code)) = self.read_al_status(j, deadline) {
                    self.al_error[j] = status & AL_ERROR_FLAG != 0;
                    self.al_code[j] = code;
                }
            } else {
                self.al_code[j] = 0;
            }
            let Some(sd) = self.group.iter(self.md).nth(j) else {
                continue;
            };
            let i = CstInputs::read_layout(&self.layouts[j], &sd.inputs_raw());
            self.al_state[j] = state | if self.al_error[j] { AL_ERROR_FLAG } else { 0 };
            // Without the echo: in lockstep the segment holds frame k until the joints answered
            // it; in realtime this LRW reads what was latched at this cycle's sync instant, the
            // answer to frame k-1 (docs/ethercat.md, "Timing").
            let h = self.frames[j / JOINTS_PER_LEG].header;
            let contract = if self.lockstep {
                Some(h.cycle)
            } else {
                h.cycle.checked_sub(1)
            };
            self.replies[j] = self.reply(j, &i, contract, t_sent, t_back);
        }
    }

    /// Joint j's reply from its inputs `i`, labelled with the cycle their echo (0x2002) names:
    /// the frame whose outputs they answer, latched at the next sync instant (None: the drive has
    /// answered none of this master's frames yet). A drive without the echo is labelled with
    /// `contract`, the cycle the read answers by the cycle contract. The AL state is the one read
    /// last.
    fn reply(
        &self,
        j: usize,
        i: &CstInputs,
        contract: Option<u64>,
        t_sent: u64,
        t_back: u64,
    ) -> Option<JointReply> {
        let h = self.frames[j / JOINTS_PER_LEG].header;
        let cycle = if self.layouts[j].has_echo() {
            pdo::echoed_cycle(i.cycle_echo, h.cycle)?
        } else {
            contract?
        };
        // The sync instants are a grid: t0 + k·period (realtime) or k·period (lockstep).
        let sync_ns = h
            .sync_time_ns
            .saturating_sub((h.cycle - cycle) * h.period_ns);
        Some(JointReply {
            master_id: h.master_id,
            // One device per slot for the whole run (a device swapped while lost is not told
            // apart: docs/ethercat.md, "Not supported yet").
            instance_id: 1,
            frame_rx_ns: t_sent,
            reply_tx_ns: t_back,
            tx: TxPdo {
                cycle,
                latch_time_ns: sync_ns + h.period_ns,
                statusword: i.statusword,
                mode_display: i.mode_display,
                al_state: self.al_state[j],
                al_status_code: self.al_code[j],
                error_code: i.error_code,
                position_actual_inc: i.position_actual_inc,
                velocity_actual_inc_s: i.velocity_actual_inc_s,
                torque_actual_inc: i.torque_actual_inc,
            },
            rejects: Default::default(),
            joint_index: j as u8,
            _pad: [0; 7],
        })
    }

    /// Realtime, at the start of a cycle: an `LRD` of every drive's inputs as latched now. On the
    /// fly, the `LRW` at the end of cycle k reads each drive's answer to frame k−1 (its outputs
    /// arrive with that very frame); the answer to frame k is in the ESC by t_{k+1}, and this read
    /// hands it to cycle k+1's controller, labelled by its echo, instead of one period later
    /// (docs/ethercat.md, "Timing"). While some drive's answer to the last frame is not in yet,
    /// the read is repeated, at most [`REFRESH_READS`] times within 3/5 of the period; a drive
    /// still behind then keeps its older answer, labelled as such (the loop counts it late).
    fn refresh_inputs(&mut self) {
        let Some(last_sent) = (self.stats.exchanges > 0).then_some(self.frames[0].header.cycle)
        else {
            return;
        };
        let t_start = monotonic_ns();
        let deadline = t_start + self.period_ns * 3 / 5;
        let len = self.inputs_len;
        let mut inputs = [0u8; MAX_PDI];
        for _ in 0..REFRESH_READS {
            let t_sent = monotonic_ns();
            if t_sent >= deadline {
                break;
            }
            let mut lrd = Command::fprd(0, 0);
            lrd.command = Reads::Lrd { address: PDI_START };
            let read = lrd.ignore_wkc().receive_slice(self.md, len as u16);
            self.stats.refreshes += 1;
            let res = run_until(&mut self.pump, read, deadline);
            let t_back = monotonic_ns();
            match res {
                Some(Ok(data)) if data.len() == len => inputs[..len].copy_from_slice(&data),
                Some(_) => {
                    self.stats.refresh_errors += 1;
                    return;
                }
                None => {
                    self.stats.refresh_timeouts += 1;
                    return;
                }
            }
            self.stats.refresh_round_trip.record(t_back - t_sent);
            let mut behind = false;
            for j in 0..self.n {
                if self.al_state[j] == 0 {
                    continue;
                }
                let at = self.input_at[j];
                let i = CstInputs::read_layout(&self.layouts[j], &inputs[at..len]);
                // Read after this cycle's sync instant: the answer to the last frame sent.
                let Some(r) = self.reply(j, &i, Some(last_sent), t_sent, t_back) else {
                    continue;
                };
                behind |= r.tx.cycle < last_sent;
                if self.replies[j].is_none_or(|p| r.tx.cycle > p.tx.cycle) {
                    self.replies[j] = Some(r);
                    self.stats.refreshed += 1;
                }
            }
            if !behind {
                return;
            }
            self.stats.rereads += 1;
        }
    }

    /// One line for the end of the run.
    pub fn summary(&self) -> String {
        let s = &self.stats;
        let c = self.pump.counters;
        let us = |ns: u64| ns as f64 / 1000.0;
        format!(
            "ethercat on {}: {} exchanges, LRW WKC complete {} ({:.3} %), timeouts {}, errors {}; \
             frames sent {} received {}, late or unknown {}, send errors {}; AL writes {}, AL \
             status reads {}; round trip p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs; input \
             reads {} (again {}, timeouts {}, errors {}, newer replies {}), round trip p50 {:.0} / \
             p99 {:.0} / max {:.0} µs",
            self.interface,
            s.exchanges,
            s.wkc_complete,
            100.0 * s.wkc_complete as f64 / s.exchanges.max(1) as f64,
            s.timeouts,
            s.errors,
            c.frames_sent,
            c.frames_received,
            c.late_or_unknown,
            c.send_errors,
            s.al_writes,
            s.al_status_reads,
            us(s.round_trip.quantile_ns(0.5)),
            us(s.round_trip.quantile_ns(0.99)),
            us(s.round_trip.quantile_ns(0.999)),
            us(s.round_trip.max_ns()),
            s.refreshes,
            s.rereads,
            s.refresh_timeouts,
            s.refresh_errors,
            s.refreshed,
            us(s.refresh_round_trip.quantile_ns(0.5)),
            us(s.refresh_round_trip.quantile_ns(0.99)),
            us(s.refresh_round_trip.max_ns()),
        )
    }
}

impl<W: Wire + 'static> Transport for EthercatBus<'_, W> {
    fn receive(&mut self, master_id: u64, newest: &mut [Option<JointReply>]) {
        self.read_started_ns = monotonic_ns();
        if !self.lockstep {
            self.refresh_inputs();
        }
        for (slot, r) in newest.iter_mut().zip(self.replies.iter_mut()) {
            if let Some(reply) = r.take()
                && reply.master_id == master_id
            {
                *slot = Some(reply);
            }
        }
    }

    fn wait_for_replies(&mut self, timeout_ns: u64) {
        // The exchange already waited for its frame: a missing reply is not coming later.
        rtmaster_shared::bus::wait::sleep_until(monotonic_ns() + timeout_ns.min(self.period_ns));
    }

    fn send(&mut self, leg: usize, frame: &LegFrame) -> bool {
        self.frames[leg] = *frame;
        if leg + 1 == self.legs {
            self.exchange();
        }
        true
    }

    fn update_connections(&mut self) {}
}

impl<W: Wire + 'static> Drop for EthercatBus<'_, W> {
    fn drop(&mut self) {
        eprintln!("rtmaster: {}", self.summary());
    }
}

/// The network namespace the master's socket is opened in (None: this thread's own). Set once,
/// before the loop starts, by `launch --transport ethercat` (`daemon/src/launch/netns.rs`).
static MASTER_NETNS: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();

/// Open `bus.interface` inside the network namespace file `netns` (`launch --transport ethercat`).
pub fn set_master_netns(netns: std::path::PathBuf) -> Result<(), String> {
    MASTER_NETNS
        .set(netns)
        .map_err(|p| format!("master network namespace set twice ({})", p.display()))
}

/// `run` with `bus.transport = "ethercat"`: the bus on `bus.interface`, then the same loop.
pub fn run(p: &RunParams, board: &Board, sink: &mut dyn LogSink) -> RtOutcome {
    let iface = p.cfg.bus.interface.clone();
    let opened = match MASTER_NETNS.get() {
        Some(ns) => RawSocket::open_in(ns, &iface),
        None => RawSocket::open(&iface),
    };
    let wire = match opened {
        Ok(w) => w,
        Err(e) => {
            return RtOutcome {
                error: Some(format!("bus.interface: {e}")),
                end: EndReason::BusSetup,
                ..Default::default()
            };
        }
    };
    let bus = match EthercatBus::start(&p.cfg, p.clock, wire, &iface, board) {
        Ok(b) => b,
        Err(StartupError(e)) => {
            return RtOutcome {
                error: Some(e),
                end: EndReason::StartupFailed,
                ..Default::default()
            };
        }
    };
    board.bus_ready.store(true, Relaxed);
    cycle::run_on(p, board, sink, bus)
}

/// [`EthercatBus::deadline`] on the realtime clock, for an exchange starting at `now` in a cycle
/// whose input read began at `read_started_ns`.
fn realtime_exchange_deadline(now: u64, read_started_ns: u64, period_ns: u64) -> u64 {
    (now + period_ns * 3 / 4)
        .min(read_started_ns + period_ns * 9 / 10)
        .max(now + period_ns / 10)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn the_exchange_waits_three_quarters_of_a_period_when_the_read_was_quick() {
        let read = 5 * P;
        let now = read + 30_000;
        assert_eq!(realtime_exchange_deadline(now, read, P), now + 3 * P / 4);
    }

    #[test]
    fn with_the_cable_out_read_and_exchange_together_stay_within_the_period() {
        // The input read timed out at 3/5 of the period (`refresh_inputs`), the controller ran.
        let read = 5 * P;
        let now = read + 3 * P / 5 + 10_000;
        let d = realtime_exchange_deadline(now, read, P);
        assert_eq!(d, read + 9 * P / 10);
        assert!(d - read < P, "the next cycle's deadline is not passed");
    }

    #[test]
    fn a_late_exchange_still_gets_a_tenth_of_a_period() {
        let read = 5 * P;
        let now = read + 95 * P / 100;
        assert_eq!(realtime_exchange_deadline(now, read, P), now + P / 10);
    }
}

/// Start-up over CoE against software ESCs in process (`ethercat/startup_tests.rs`).
#[cfg(test)]
mod startup_tests;
