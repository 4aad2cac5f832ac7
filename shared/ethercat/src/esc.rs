//! A software EtherCAT SubDevice Controller: the memory an ESC exposes to the wire, the datagram
//! processing with working counters (ETG.1000.4 §5.4, Tables 4-13), the SII interface, and the
//! FMMUs that map logical addresses onto process-data memory. The application side (the PDI, where
//! a real drive's microcontroller sits) reads outputs, writes inputs and answers AL requests.
//!
//! Working counter rules implemented here (ETG.1000.4 §5.4.2): a device that was addressed adds
//! 1 for a successful read, 1 for a write, 3 for a read-write (APRW/FPRW/BRW); ARMW/FRMW add 1 at
//! the addressed device (read) and 1 at every other (write); logical commands add 1 if an FMMU
//! read, 2 if one wrote (LRW: 3 when both). The distributed-clock block 0x0900-0x09FF does not
//! exist here (no DC, docs/ethercat.md): accesses to it are not counted, which is what a master
//! expects from a device that says so in register 0x0008.
//!
//! Mailbox SyncManagers (ETG.1000.4 §6.7.2, one-buffer mode): the master's write into the
//! receive mailbox is refused (no working counter) while it is full; writing its last byte fills
//! it, and the firmware (here [`crate::coe`]'s SDO server, at once) empties it and fills the send
//! mailbox, whose reads are refused while it is empty and which empties when its last byte is
//! read. Status bit 3 ("mailbox full") of each SM's status register tells the master which is
//! which, as ethercrab, SOEM and IgH poll it.

use crate::coe::ObjectDictionary;
use crate::pdo::PdoLayout;
use crate::regs::{self, dl_status, sii_control};
use crate::wire::{Cmd, DatagramMut};
#[cfg(test)]
use rtmaster_protocol::AL_ERROR_FLAG;
use rtmaster_protocol::AlMachine;

/// Physical memory: registers 0x0000-0x0FFF and 4 KiB of process-data RAM.
pub const MEMORY_LEN: usize = 0x2000;

/// Who runs the AL state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlOwner {
    /// The application behind the PDI (a joint-emulator): AL control is handed out with
    /// [`Esc::take_al_request`], AL status comes back through [`Esc::set_al_status`].
    Pdi,
    /// The ESC answers AL control itself (for tests without an application), with the same
    /// transition rules as a joint's drive (`rtmaster_protocol::AlMachine`).
    Emulated,
}

/// Where this device sits in the line: DL status says which ports have a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinePosition {
    pub index: u16,
    pub last: bool,
}

/// What the ESC counted (diagnostics; a real ESC has error counters at 0x0300).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EscCounters {
    pub datagrams: u64,
    /// Datagrams this device acted on (added to the working counter).
    pub served: u64,
    /// Frames of outputs written through an FMMU.
    pub output_writes: u64,
    pub sii_reads: u64,
    pub al_requests: u64,
    /// Mailbox requests the firmware served (SDOs and refusals).
    pub mailbox_requests: u64,
}

/// SM status register bit 3: the mailbox is full.
const SM_MAILBOX_FULL: u8 = 1 << 3;

/// A decoded FMMU (16 bytes at 0x0600 + 16 n, ETG.1000.4 Table 56).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Fmmu {
    logical: u32,
    len: u16,
    physical: u16,
    read: bool,
    write: bool,
}

pub struct Esc {
    mem: Vec<u8>,
    sii: Vec<u8>,
    owner: AlOwner,
    al: AlMachine,
    al_request: Option<u8>,
    outputs_written: bool,
    /// The firmware's object dictionary (None: no CoE, the layout is the rtmaster one).
    coe: Option<ObjectDictionary>,
    /// The process-data layout the PDO assignment gives (None: the assignment is unusable).
    layout: Option<PdoLayout>,
    mailbox_counter: u8,
    /// Faults: a silent ESC forwards every frame untouched (as a device whose ESC lost power
    /// behind a bypass would look to the master: no working counter, no data).
    pub silent: bool,
    pub counters: EscCounters,
}

fn u16_at(m: &[u8], a: usize) -> u16 {
    u16::from_le_bytes([m[a], m[a + 1]])
}

impl Esc {
    /// An ESC with this SII image, at this position of a line. Starts in INIT.
    pub fn new(sii: Vec<u8>, at: LinePosition, owner: AlOwner) -> Esc {
        let mut mem = vec![0u8; MEMORY_LEN];
        // Not a Beckhoff type code: 0xC0 marks this software ESC in captures.
        mem[usize::from(regs::TYPE)] = 0xC0;
        mem[usize::from(regs::REVISION)] = 1;
        mem[usize::from(regs::FMMU_COUNT)] = 8;
        mem[usize::from(regs::SM_COUNT)] = 8;
        mem[usize::from(regs::RAM_SIZE)] = ((MEMORY_LEN - 0x1000) / 1024) as u8;
        // Ports 0 and 1 MII (0b11 each), 2 and 3 not implemented.
        mem[usize::from(regs::PORT_DESCRIPTOR)] = 0x0F;
        // 0x0008 support flags stay 0: no DC, no 64-bit DC, no enhanced sync.
        let mut dl = dl_status::PDI_OPERATIONAL | dl_status::link(0) | dl_status::communication(0);
        if !at.last {
            dl |= dl_status::link(1) | dl_status::communication(1);
        }
        mem[usize::from(regs::DL_STATUS)..][..2].copy_from_slice(&dl.to_le_bytes());
        // Station alias from SII word 4.
        mem[usize::from(regs::STATION_ALIAS)] = sii[8];
        mem[usize::from(regs::STATION_ALIAS) + 1] = sii[9];
        mem[usize::from(regs::SII_CONTROL)] = sii_control::READ_8_BYTES as u8;
        let mut esc = Esc {
            mem,
            sii,
            owner,
            al: AlMachine::new(),
            al_request: None,
            outputs_written: false,
            coe: None,
            layout: Some(PdoLayout::rtmaster()),
            mailbox_counter: 0,
            silent: false,
            counters: EscCounters::default(),
        };
        esc.publish_al();
        esc
    }

    /// The firmware's CoE object dictionary (its SII must declare the mailbox).
    pub fn with_coe(mut self, od: ObjectDictionary) -> Esc {
        self.coe = Some(od);
        self.update_layout();
        self
    }

    pub fn object_dictionary(&self) -> Option<&ObjectDictionary> {
        self.coe.as_ref()
    }

    /// PDI: how the process data is laid out under the current PDO assignment (None: the
    /// assignment the master wrote maps no usable CST layout).
    pub fn pdo_layout(&self) -> Option<PdoLayout> {
        self.layout
    }

    fn update_layout(&mut self) {
        if let Some(od) = &self.coe {
            self.layout = PdoLayout::new(&od.mapped(0x1C12), &od.mapped(0x1C13)).ok();
        }
    }

    pub fn station_address(&self) -> u16 {
        u16_at(&self.mem, usize::from(regs::STATION_ADDRESS))
    }

    /// AL status register (state | error flag) and AL status code.
    pub fn al_status(&self) -> (u8, u16) {
        (
            self.mem[usize::from(regs::AL_STATUS)],
            u16_at(&self.mem, usize::from(regs::AL_STATUS_CODE)),
        )
    }

    /// PDI: the AL control value written since the last call (the ESC's AL event).
    pub fn take_al_request(&mut self) -> Option<u8> {
        self.al_request.take()
    }

    /// PDI: the application's AL state (register value, with the error flag) and status code.
    pub fn set_al_status(&mut self, status: u8, code: u16) {
        let a = usize::from(regs::AL_STATUS);
        self.mem[a] = status;
        self.mem[a + 1] = 0;
        self.mem[usize::from(regs::AL_STATUS_CODE)..][..2].copy_from_slice(&code.to_le_bytes());
    }

    fn publish_al(&mut self) {
        let (reg, code) = (self.al.register(), self.al.status_code());
        self.set_al_status(reg, code);
    }

    /// The SyncManager (start, length) of the first enabled SM whose control byte says "master
    /// writes" (`outputs = true`) or "master reads".
    fn pd_area(&self, outputs: bool) -> Option<(usize, usize)> {
        (0..8).find_map(|n| {
            let b = usize::from(regs::SM_BASE + n * regs::SM_LEN);
            let m = &self.mem[b..b + 8];
            let (start, len, control, enabled) = (u16_at(m, 0), u16_at(m, 2), m[4], m[6] & 1 != 0);
            let mailbox = control & 0x03 == 0x02;
            let master_writes = (control >> 2) & 0x03 == 0x01;
            (enabled && !mailbox && len > 0 && master_writes == outputs)
                .then_some((usize::from(start), usize::from(len)))
        })
    }

    /// PDI: the process-data outputs as the master configured them (None before SAFE-OP set-up).
    pub fn outputs(&self) -> Option<&[u8]> {
        self.pd_area(true).and_then(|(s, n)| self.mem.get(s..s + n))
    }

    /// PDI: true once after the master wrote outputs through an FMMU.
    pub fn take_outputs_written(&mut self) -> bool {
        std::mem::take(&mut self.outputs_written)
    }

    /// PDI: write the inputs the master reads next (no effect before the inputs SM is set up).
    pub fn set_inputs(&mut self, data: &[u8]) {
        if let Some((s, n)) = self.pd_area(false) {
            let n = n.min(data.len());
            if s + n <= self.mem.len() {
                self.mem[s..s + n].copy_from_slice(&data[..n]);
            }
        }
    }

    /// Physical memory (tests and diagnostics).
    pub fn memory(&self) -> &[u8] {
        &self.mem
    }

    /// Process one datagram as it passes this device; changes data, WKC and the position address.
    pub fn process(&mut self, d: &mut DatagramMut<'_>) {
        if self.silent {
            return;
        }
        self.counters.datagrams += 1;
        let Some(cmd) = d.cmd() else {
            return;
        };
        let adp = d.adp();
        let here = match cmd {
            Cmd::Nop => return,
            Cmd::Aprd | Cmd::Apwr | Cmd::Aprw | Cmd::Armw => {
                // Position addressing: the device that sees 0 is addressed; each one increments.
                d.set_adp(adp.wrapping_add(1));
                adp == 0
            }
            Cmd::Brd | Cmd::Bwr | Cmd::Brw => {
                d.set_adp(adp.wrapping_add(1));
                true
            }
            Cmd::Fprd | Cmd::Fpwr | Cmd::Fprw | Cmd::Frmw => adp == self.station_address(),
            Cmd::Lrd | Cmd::Lwr | Cmd::Lrw => return self.logical(cmd, d),
        };
        let wkc = match cmd {
            Cmd::Aprd | Cmd::Fprd if here => self.read(d, false) as u16,
            Cmd::Brd => self.read(d, true) as u16,
            Cmd::Apwr | Cmd::Fpwr | Cmd::Bwr if here => self.write(d) as u16,
            Cmd::Aprw | Cmd::Fprw | Cmd::Brw if here => 3 * self.read_write(d) as u16,
            Cmd::Armw | Cmd::Frmw if here => self.read(d, false) as u16,
            Cmd::Armw | Cmd::Frmw => self.write(d) as u16,
            _ => 0,
        };
        if wkc > 0 {
            self.counters.served += 1;
            d.add_wkc(wkc);
        }
    }

    /// The physical range a datagram touches, if this device has it.
    fn range(&self, d: &DatagramMut<'_>) -> Option<(usize, usize)> {
        let (a, n) = (d.ado(), d.len());
        let end = usize::from(a) + n;
        let dc = a <= regs::DC_LAST && end > usize::from(regs::DC_FIRST);
        (n > 0 && end <= self.mem.len() && !dc).then_some((usize::from(a), n))
    }

    fn read(&mut self, d: &mut DatagramMut<'_>, or: bool) -> bool {
        let Some((a, n)) = self.range(d) else {
            return false;
        };
        if self.mailbox_refuses(a, n, false) {
            return false;
        }
        let src = &self.mem[a..a + n];
        let dst = d.data_mut();
        if or {
            dst.iter_mut().zip(src).for_each(|(x, y)| *x |= *y);
        } else {
            dst.copy_from_slice(src);
        }
        self.after_mailbox_access(a, n, false);
        true
    }

    fn write(&mut self, d: &mut DatagramMut<'_>) -> bool {
        let Some((a, n)) = self.range(d) else {
            return false;
        };
        if self.mailbox_refuses(a, n, true) {
            return false;
        }
        for (i, &b) in d.data().iter().enumerate() {
            if writable(a + i) {
                self.mem[a + i] = b;
            }
        }
        self.after_write(a, n);
        self.after_mailbox_access(a, n, true);
        true
    }

    fn read_write(&mut self, d: &mut DatagramMut<'_>) -> bool {
        let Some((a, n)) = self.range(d) else {
            return false;
        };
        if self.mailbox_refuses(a, n, true) || self.mailbox_refuses(a, n, false) {
            return false;
        }
        for i in 0..n {
            let old = self.mem[a + i];
            if writable(a + i) {
                self.mem[a + i] = d.data()[i];
            }
            d.data_mut()[i] = old;
        }
        self.after_write(a, n);
        true
    }

    /// Side effects of a write covering [a, a+n): AL control, SII commands.
    fn after_write(&mut self, a: usize, n: usize) {
        let touches = |r: u16, len: usize| a < usize::from(r) + len && a + n > usize::from(r);
        if touches(regs::AL_CONTROL, 1) {
            let control = self.mem[usize::from(regs::AL_CONTROL)];
            self.counters.al_requests += 1;
            match self.owner {
                AlOwner::Pdi => self.al_request = Some(control),
                AlOwner::Emulated => {
                    self.al.request(control);
                    self.publish_al();
                }
            }
        }
        if touches(regs::SII_CONTROL, 2) {
            self.sii_command();
        }
        // A SyncManager written is (re)configured: its mailbox starts empty.
        for sm in 0..8u16 {
            if touches(regs::SM_BASE + sm * regs::SM_LEN, usize::from(regs::SM_LEN)) {
                self.set_sm_full(usize::from(sm), false);
            }
        }
    }

    /// The enabled mailbox SM the master writes (`master_writes`) or reads: (index, start, len).
    fn mailbox_sm(&self, master_writes: bool) -> Option<(usize, usize, usize)> {
        (0..8).find_map(|n| {
            let b = usize::from(regs::SM_BASE) + n * usize::from(regs::SM_LEN);
            let m = &self.mem[b..b + 8];
            let (start, len, control, enabled) = (u16_at(m, 0), u16_at(m, 2), m[4], m[6] & 1 != 0);
            let mailbox = control & 0x03 == 0x02;
            let writes = (control >> 2) & 0x03 == 0x01;
            (enabled && mailbox && len > 0 && writes == master_writes).then_some((
                n,
                usize::from(start),
                usize::from(len),
            ))
        })
    }

    fn sm_full(&self, sm: usize) -> bool {
        let s = usize::from(regs::SM_BASE) + sm * usize::from(regs::SM_LEN) + 5;
        self.mem[s] & SM_MAILBOX_FULL != 0
    }

    fn set_sm_full(&mut self, sm: usize, full: bool) {
        let s = usize::from(regs::SM_BASE) + sm * usize::from(regs::SM_LEN) + 5;
        if full {
            self.mem[s] |= SM_MAILBOX_FULL;
        } else {
            self.mem[s] &= !SM_MAILBOX_FULL;
        }
    }

    /// A write into a full receive mailbox, or a read of an empty send mailbox (or the wrong
    /// direction of either) is refused: no data moves and no working counter is added.
    fn mailbox_refuses(&self, a: usize, n: usize, write: bool) -> bool {
        let overlaps = |(_, s, l): (usize, usize, usize)| a < s + l && a + n > s;
        let hit = |mb: Option<(usize, usize, usize)>| mb.filter(|&m| overlaps(m));
        if let Some((sm, ..)) = hit(self.mailbox_sm(true)) {
            return !write || self.sm_full(sm);
        }
        if let Some((sm, ..)) = hit(self.mailbox_sm(false)) {
            return write || !self.sm_full(sm);
        }
        false
    }

    /// After an access that was allowed: the last byte written fills the receive mailbox, the
    /// last byte read empties the send mailbox; then the firmware runs.
    fn after_mailbox_access(&mut self, a: usize, n: usize, write: bool) {
        let last = |(_, s, l): (usize, usize, usize)| a < s + l && a + n >= s + l;
        let mb = self.mailbox_sm(write);
        match mb {
            Some(m) if last(m) => self.set_sm_full(m.0, write),
            _ => return,
        }
        self.serve_mailbox();
    }

    /// The firmware: a full receive mailbox and an empty send mailbox -> one request served.
    /// Without CoE the request is dropped unanswered (the SII then declares no mailbox).
    fn serve_mailbox(&mut self) {
        let (Some(rx), Some(tx)) = (self.mailbox_sm(true), self.mailbox_sm(false)) else {
            return;
        };
        if !self.sm_full(rx.0) || self.sm_full(tx.0) || rx.1 + rx.2 > self.mem.len() {
            return;
        }
        self.set_sm_full(rx.0, false);
        let Some(mut od) = self.coe.take() else {
            return;
        };
        self.counters.mailbox_requests += 1;
        self.refresh_process_objects(&mut od);
        let request = self.mem[rx.1..rx.1 + rx.2].to_vec();
        let mut response = vec![0u8; tx.2];
        let pre_op = self.mem[usize::from(regs::AL_STATUS)] & 0x0F == 2;
        self.mailbox_counter = self.mailbox_counter % 7 + 1;
        let n = od.serve(&request, &mut response, pre_op, self.mailbox_counter);
        self.coe = Some(od);
        self.update_layout();
        if n > 0 && tx.1 + tx.2 <= self.mem.len() {
            self.mem[tx.1..tx.1 + tx.2].copy_from_slice(&response);
            self.set_sm_full(tx.0, true);
        }
    }

    /// SDO uploads of mapped objects (0x6041, 0x6064, ...) answer what the process data holds:
    /// copy each mapped entry's bytes from the SM buffers into the dictionary.
    fn refresh_process_objects(&self, od: &mut ObjectDictionary) {
        for (assign, outputs) in [(0x1C12u16, true), (0x1C13, false)] {
            let Some((start, len)) = self
                .pd_area(outputs)
                .filter(|(s, l)| s + l <= self.mem.len())
            else {
                continue;
            };
            let mut bit = 0usize;
            for e in od.mapped(assign) {
                let (first, n) = (bit, usize::from(e.bits) / 8);
                bit += usize::from(e.bits);
                let at = first / 8;
                if !first.is_multiple_of(8) || !e.bits.is_multiple_of(8) || at + n > len {
                    continue;
                }
                if let Some(v) = od.value_mut(e.index, e.subindex)
                    && v.len() == n
                {
                    v.copy_from_slice(&self.mem[start + at..start + at + n]);
                }
            }
        }
    }

    /// Run the SII command just written to 0x0502 at once (never busy): a read fills 0x0508-0x050F
    /// with 8 bytes from the word address at 0x0504; writes and reloads are refused with the
    /// command-error bit (this image is read-only).
    fn sii_command(&mut self) {
        let c = usize::from(regs::SII_CONTROL);
        let control = u16_at(&self.mem, c);
        let mut status = sii_control::READ_8_BYTES;
        if control & sii_control::READ != 0 {
            let a = usize::from(regs::SII_ADDRESS);
            let word = u32::from_le_bytes([
                self.mem[a],
                self.mem[a + 1],
                self.mem[a + 2],
                self.mem[a + 3],
            ]) as usize;
            for i in 0..8 {
                self.mem[usize::from(regs::SII_DATA) + i] =
                    self.sii.get(word * 2 + i).copied().unwrap_or(0xFF);
            }
            self.counters.sii_reads += 1;
        } else if control & (sii_control::WRITE | sii_control::RELOAD) != 0 {
            status |= 1 << 13; // command error
        }
        self.mem[c..c + 2].copy_from_slice(&status.to_le_bytes());
    }

    fn fmmu(&self, n: usize) -> Option<Fmmu> {
        let b = usize::from(regs::FMMU_BASE) + n * usize::from(regs::FMMU_LEN);
        let m = &self.mem[b..b + 16];
        (m[12] & 1 != 0).then(|| Fmmu {
            logical: u32::from_le_bytes([m[0], m[1], m[2], m[3]]),
            len: u16_at(m, 4),
            physical: u16_at(m, 8),
            read: m[11] & 1 != 0,
            write: m[11] & 2 != 0,
        })
    }

    /// An SM must be enabled over the FMMU's physical start for the FMMU to move data.
    fn sm_enabled_at(&self, physical: u16) -> bool {
        (0..8).any(|n| {
            let b = usize::from(regs::SM_BASE + n * regs::SM_LEN);
            let (start, len) = (u16_at(&self.mem, b), u16_at(&self.mem, b + 2));
            self.mem[b + 6] & 1 != 0 && physical >= start && physical < start.saturating_add(len)
        })
    }

    /// LRD/LWR/LRW through the FMMUs (byte granularity; bit-wise FMMUs are not supported).
    fn logical(&mut self, cmd: Cmd, d: &mut DatagramMut<'_>) {
        let l0 = d.logical();
        let n = d.len() as u32;
        let (mut read_hit, mut write_hit) = (false, false);
        for f in 0..8 {
            let Some(fm) = self.fmmu(f) else { continue };
            let lo = fm.logical.max(l0);
            let hi = (fm.logical + u32::from(fm.len)).min(l0 + n);
            if lo >= hi || !self.sm_enabled_at(fm.physical) {
                continue;
            }
            let phys = usize::from(fm.physical) + (lo - fm.logical) as usize;
            let off = (lo - l0) as usize;
            let len = (hi - lo) as usize;
            if phys + len > self.mem.len() {
                continue;
            }
            if fm.read && matches!(cmd, Cmd::Lrd | Cmd::Lrw) {
                d.data_mut()[off..off + len].copy_from_slice(&self.mem[phys..phys + len]);
                read_hit = true;
            }
            if fm.write && matches!(cmd, Cmd::Lwr | Cmd::Lrw) {
                self.mem[phys..phys + len].copy_from_slice(&d.data()[off..off + len]);
                write_hit = true;
            }
        }
        if write_hit {
            self.outputs_written = true;
            self.counters.output_writes += 1;
        }
        let wkc = read_hit as u16 + 2 * write_hit as u16;
        if wkc > 0 {
            self.counters.served += 1;
            d.add_wkc(wkc);
        }
    }
}

/// Registers the master may write; the rest are read-only (their writes are dropped, the
/// datagram still counted, as by a real ESC).
fn writable(a: usize) -> bool {
    if (0x0800..=0x087F).contains(&a) {
        // Byte 5 of each SyncManager is its status: read-only.
        return (a - 0x0800) % 8 != 5;
    }
    matches!(a,
        0x0010..=0x0013      // station address, alias
        | 0x0100..=0x0103    // DL control
        | 0x0120..=0x0121    // AL control
        | 0x0400..=0x0443    // watchdogs
        | 0x0500..=0x050F    // SII configuration, control, address, data
        | 0x0600..=0x06FF    // FMMUs
        | 0x1000..) // process-data RAM
}

#[cfg(test)]
mod tests;
