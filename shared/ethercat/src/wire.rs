//! The EtherCAT frame as it travels in an Ethernet II frame (ETG.1000.4 §5, "DL PDU structure").
//!
//! ```text
//! Ethernet: dst(6) src(6) ethertype 0x88A4(2)
//! EtherCAT header (2, little endian): length of the datagrams (bits 0-10), reserved (11), type (12-15, 1 = commands)
//! datagram: cmd(1) idx(1) address(4) len(2: bits 0-10 length, 14 circulating, 15 more follow) irq(2) data(len) wkc(2)
//! ```
//! Everything is parsed in place from byte slices: no allocation, so the RT path can use it.

/// The EtherType of EtherCAT.
pub const ETHERTYPE: u16 = 0x88A4;
/// Ethernet II header: destination, source, EtherType.
pub const ETH_HEADER_LEN: usize = 14;
/// The EtherCAT frame header in front of the datagrams.
pub const ECAT_HEADER_LEN: usize = 2;
/// A datagram's header before its data: command, index, address, length/flags, IRQ.
pub const DATAGRAM_HEADER_LEN: usize = 10;
/// The working counter after a datagram's data.
pub const WKC_LEN: usize = 2;
/// EtherCAT header type "EtherCAT commands" (ETG.1000.4 Table 2).
pub const TYPE_COMMANDS: u8 = 1;
/// Bit 15 of a datagram's length word: another datagram follows.
const MORE_FOLLOWS: u16 = 1 << 15;
/// Bit 14: the frame has circulated (set by a device that closed a port).
const CIRCULATING: u16 = 1 << 14;
const LEN_MASK: u16 = 0x07FF;

/// Datagram commands (ETG.1000.4 Table 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Cmd {
    Nop = 0,
    Aprd = 1,
    Apwr = 2,
    Aprw = 3,
    Fprd = 4,
    Fpwr = 5,
    Fprw = 6,
    Brd = 7,
    Bwr = 8,
    Brw = 9,
    Lrd = 10,
    Lwr = 11,
    Lrw = 12,
    Armw = 13,
    Frmw = 14,
}

impl Cmd {
    pub fn from_u8(v: u8) -> Option<Cmd> {
        use Cmd::*;
        Some(match v {
            0 => Nop,
            1 => Aprd,
            2 => Apwr,
            3 => Aprw,
            4 => Fprd,
            5 => Fpwr,
            6 => Fprw,
            7 => Brd,
            8 => Bwr,
            9 => Brw,
            10 => Lrd,
            11 => Lwr,
            12 => Lrw,
            13 => Armw,
            14 => Frmw,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        use Cmd::*;
        match self {
            Nop => "NOP",
            Aprd => "APRD",
            Apwr => "APWR",
            Aprw => "APRW",
            Fprd => "FPRD",
            Fpwr => "FPWR",
            Fprw => "FPRW",
            Brd => "BRD",
            Bwr => "BWR",
            Brw => "BRW",
            Lrd => "LRD",
            Lwr => "LWR",
            Lrw => "LRW",
            Armw => "ARMW",
            Frmw => "FRMW",
        }
    }

    /// Logical addressing (the 32-bit address goes through the FMMUs).
    pub fn is_logical(self) -> bool {
        matches!(self, Cmd::Lrd | Cmd::Lwr | Cmd::Lrw)
    }
}

/// Why a frame could not be read as EtherCAT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireError {
    /// Shorter than the Ethernet and EtherCAT headers.
    TooShort,
    /// Not EtherType 0x88A4.
    NotEthercat,
    /// EtherCAT header type other than "commands".
    UnsupportedType(u8),
    /// A datagram (or the header's length) runs past the end of the frame.
    Truncated,
    /// The header's length and the datagrams' lengths disagree.
    LengthMismatch,
}

impl std::fmt::Display for WireError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WireError::TooShort => write!(f, "frame shorter than the Ethernet + EtherCAT headers"),
            WireError::NotEthercat => write!(f, "not EtherType 0x88A4"),
            WireError::UnsupportedType(t) => write!(f, "EtherCAT header type {t} (only 1)"),
            WireError::Truncated => write!(f, "a datagram runs past the end of the frame"),
            WireError::LengthMismatch => {
                write!(f, "EtherCAT header length disagrees with the datagrams")
            }
        }
    }
}

/// The EtherCAT payload of an Ethernet frame: (offset of the first datagram, datagrams' length).
pub fn ecat_payload(frame: &[u8]) -> Result<(usize, usize), WireError> {
    if frame.len() < ETH_HEADER_LEN + ECAT_HEADER_LEN {
        return Err(WireError::TooShort);
    }
    if u16::from_be_bytes([frame[12], frame[13]]) != ETHERTYPE {
        return Err(WireError::NotEthercat);
    }
    let h = u16::from_le_bytes([frame[14], frame[15]]);
    let ty = (h >> 12) as u8;
    if ty != TYPE_COMMANDS {
        return Err(WireError::UnsupportedType(ty));
    }
    let len = usize::from(h & LEN_MASK);
    let start = ETH_HEADER_LEN + ECAT_HEADER_LEN;
    if start + len > frame.len() {
        return Err(WireError::Truncated);
    }
    Ok((start, len))
}

/// One datagram, borrowed mutably from its frame (devices change data, WKC and the address).
pub struct DatagramMut<'a> {
    buf: &'a mut [u8],
}

impl<'a> DatagramMut<'a> {
    pub fn cmd_raw(&self) -> u8 {
        self.buf[0]
    }
    pub fn cmd(&self) -> Option<Cmd> {
        Cmd::from_u8(self.buf[0])
    }
    pub fn index(&self) -> u8 {
        self.buf[1]
    }
    /// Position (auto-increment) or station address: the first address word.
    pub fn adp(&self) -> u16 {
        u16::from_le_bytes([self.buf[2], self.buf[3]])
    }
    pub fn set_adp(&mut self, v: u16) {
        self.buf[2..4].copy_from_slice(&v.to_le_bytes());
    }
    /// Register offset: the second address word.
    pub fn ado(&self) -> u16 {
        u16::from_le_bytes([self.buf[4], self.buf[5]])
    }
    /// The 32-bit logical address of LRD/LWR/LRW.
    pub fn logical(&self) -> u32 {
        u32::from_le_bytes([self.buf[2], self.buf[3], self.buf[4], self.buf[5]])
    }
    pub fn len(&self) -> usize {
        usize::from(self.len_word() & LEN_MASK)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn len_word(&self) -> u16 {
        u16::from_le_bytes([self.buf[6], self.buf[7]])
    }
    pub fn more_follows(&self) -> bool {
        self.len_word() & MORE_FOLLOWS != 0
    }
    pub fn circulating(&self) -> bool {
        self.len_word() & CIRCULATING != 0
    }
    pub fn data(&self) -> &[u8] {
        let n = self.len();
        &self.buf[DATAGRAM_HEADER_LEN..DATAGRAM_HEADER_LEN + n]
    }
    pub fn data_mut(&mut self) -> &mut [u8] {
        let n = self.len();
        &mut self.buf[DATAGRAM_HEADER_LEN..DATAGRAM_HEADER_LEN + n]
    }
    pub fn wkc(&self) -> u16 {
        let n = DATAGRAM_HEADER_LEN + self.len();
        u16::from_le_bytes([self.buf[n], self.buf[n + 1]])
    }
    pub fn set_wkc(&mut self, v: u16) {
        let n = DATAGRAM_HEADER_LEN + self.len();
        self.buf[n..n + 2].copy_from_slice(&v.to_le_bytes());
    }
    pub fn add_wkc(&mut self, v: u16) {
        let w = self.wkc().wrapping_add(v);
        self.set_wkc(w);
    }
}

/// Calls `f` on every datagram of an Ethernet frame, in order. Checks the whole chain first, so a
/// malformed frame is refused before any device acts on it (a real ESC would drop it on its CRC).
pub fn for_each_datagram(
    frame: &mut [u8],
    mut f: impl FnMut(&mut DatagramMut<'_>),
) -> Result<usize, WireError> {
    let (start, len) = ecat_payload(frame)?;
    let spans = walk(&frame[start..start + len])?;
    let mut off = start;
    let mut count = 0;
    for _ in 0..spans {
        let n = DATAGRAM_HEADER_LEN
            + usize::from(u16::from_le_bytes([frame[off + 6], frame[off + 7]]) & LEN_MASK)
            + WKC_LEN;
        let mut d = DatagramMut {
            buf: &mut frame[off..off + n],
        };
        f(&mut d);
        off += n;
        count += 1;
    }
    Ok(count)
}

/// Validate a datagram chain; the number of datagrams in it.
fn walk(p: &[u8]) -> Result<usize, WireError> {
    let mut off = 0;
    let mut count = 0;
    loop {
        if off + DATAGRAM_HEADER_LEN > p.len() {
            return Err(WireError::Truncated);
        }
        let lw = u16::from_le_bytes([p[off + 6], p[off + 7]]);
        let n = DATAGRAM_HEADER_LEN + usize::from(lw & LEN_MASK) + WKC_LEN;
        if off + n > p.len() {
            return Err(WireError::Truncated);
        }
        off += n;
        count += 1;
        if lw & MORE_FOLLOWS == 0 {
            break;
        }
    }
    if off != p.len() {
        return Err(WireError::LengthMismatch);
    }
    Ok(count)
}

/// A read-only summary of one datagram (tests, captures, diagnostics).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatagramInfo {
    pub cmd: u8,
    pub index: u8,
    pub adp: u16,
    pub ado: u16,
    pub data: Vec<u8>,
    pub wkc: u16,
}

/// Every datagram of a frame, copied out (not for the RT path).
pub fn datagrams(frame: &[u8]) -> Result<Vec<DatagramInfo>, WireError> {
    let mut copy = frame.to_vec();
    let mut out = Vec::new();
    for_each_datagram(&mut copy, |d| {
        out.push(DatagramInfo {
            cmd: d.cmd_raw(),
            index: d.index(),
            adp: d.adp(),
            ado: d.ado(),
            data: d.data().to_vec(),
            wkc: d.wkc(),
        })
    })?;
    Ok(out)
}

/// Builds an Ethernet frame of datagrams into a caller's buffer (no allocation).
pub struct FrameBuilder<'a> {
    buf: &'a mut [u8],
    len: usize,
    last_header: Option<usize>,
}

impl<'a> FrameBuilder<'a> {
    /// Start a frame with these MAC addresses. `buf` must hold at least the headers.
    pub fn new(buf: &'a mut [u8], dst: [u8; 6], src: [u8; 6]) -> FrameBuilder<'a> {
        buf[0..6].copy_from_slice(&dst);
        buf[6..12].copy_from_slice(&src);
        buf[12..14].copy_from_slice(&ETHERTYPE.to_be_bytes());
        FrameBuilder {
            buf,
            len: ETH_HEADER_LEN + ECAT_HEADER_LEN,
            last_header: None,
        }
    }

    /// Append a datagram; `address` is ADP | ADO << 16 or the logical address. None if it does not fit.
    pub fn push(&mut self, cmd: Cmd, index: u8, address: u32, data: &[u8]) -> Option<usize> {
        let n = DATAGRAM_HEADER_LEN + data.len() + WKC_LEN;
        if data.len() > usize::from(LEN_MASK) || self.len + n > self.buf.len() {
            return None;
        }
        if let Some(h) = self.last_header {
            let lw = u16::from_le_bytes([self.buf[h + 6], self.buf[h + 7]]) | MORE_FOLLOWS;
            self.buf[h + 6..h + 8].copy_from_slice(&lw.to_le_bytes());
        }
        let o = self.len;
        let b = &mut self.buf[o..o + n];
        b[0] = cmd as u8;
        b[1] = index;
        b[2..6].copy_from_slice(&address.to_le_bytes());
        b[6..8].copy_from_slice(&(data.len() as u16).to_le_bytes());
        b[8..10].fill(0);
        b[10..10 + data.len()].copy_from_slice(data);
        b[10 + data.len()..].fill(0);
        self.last_header = Some(o);
        self.len += n;
        Some(o + DATAGRAM_HEADER_LEN)
    }

    /// Write the EtherCAT header; the frame's length (padded to Ethernet's 60-byte minimum).
    pub fn finish(self) -> usize {
        let payload = (self.len - ETH_HEADER_LEN - ECAT_HEADER_LEN) as u16;
        let h = payload | (u16::from(TYPE_COMMANDS) << 12);
        self.buf[14..16].copy_from_slice(&h.to_le_bytes());
        let total = self.len.max(60).min(self.buf.len());
        self.buf[self.len..total].fill(0);
        total
    }
}

/// Station-address datagram address: ADP (position or station) and ADO (register).
pub fn address(adp: u16, ado: u16) -> u32 {
    u32::from(adp) | u32::from(ado) << 16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_built_frame_parses_back_with_its_flags() {
        let mut buf = [0u8; 128];
        let mut b = FrameBuilder::new(&mut buf, [0xff; 6], [0x10; 6]);
        b.push(Cmd::Brd, 7, address(0, 0x0130), &[0, 0]).unwrap();
        b.push(Cmd::Lrw, 8, 0x0001_0000, &[1, 2, 3]).unwrap();
        let n = b.finish();
        // 14 + 2 + (10+2+2) + (10+3+2) = 45 -> padded to 60.
        assert_eq!(n, 60);
        assert_eq!(u16::from_le_bytes([buf[14], buf[15]]), 29 | 0x1000);
        let d = datagrams(&buf[..n]).unwrap();
        assert_eq!(d.len(), 2);
        assert_eq!((d[0].cmd, d[0].index, d[0].ado), (7, 7, 0x0130));
        assert_eq!(d[1].data, [1, 2, 3]);
        let mut more = Vec::new();
        for_each_datagram(&mut buf[..n], |d| more.push(d.more_follows())).unwrap();
        assert_eq!(more, [true, false]);
    }

    #[test]
    fn malformed_frames_are_refused_before_any_datagram_is_seen() {
        let mut buf = [0u8; 64];
        let mut b = FrameBuilder::new(&mut buf, [0xff; 6], [0x10; 6]);
        b.push(Cmd::Fprd, 1, address(0x1000, 0x0130), &[0, 0])
            .unwrap();
        let n = b.finish();
        let mut bad = buf;
        bad[14] = 40; // header length beyond the datagrams
        let mut seen = 0;
        assert_eq!(
            for_each_datagram(&mut bad[..n], |_| seen += 1),
            Err(WireError::LengthMismatch)
        );
        let mut cut = buf;
        cut[16 + 6] = 0x50; // datagram length 80: past the end
        assert_eq!(
            for_each_datagram(&mut cut[..n], |_| seen += 1),
            Err(WireError::Truncated)
        );
        let mut other = buf;
        other[12] = 0x08;
        assert_eq!(
            for_each_datagram(&mut other[..n], |_| seen += 1),
            Err(WireError::NotEthercat)
        );
        assert_eq!(seen, 0);
    }
}
