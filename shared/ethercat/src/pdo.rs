//! The CiA 402 cyclic-synchronous-torque process data on the wire: the byte layout of the RxPDO
//! (master → drive) and TxPDO (drive → master), one source for the SII image, the software ESC's
//! joint glue and the master's transport.
//!
//! Objects are those of CiA 402 (IEC 61800-7-201); two deviate on purpose and are listed in
//! docs/ethercat.md: target torque 0x6071 and actual torque 0x6077 are mapped as INTEGER32 in
//! `drive.torque_resolution_nm` increments (CiA 402: INTEGER16 in per-mille of rated torque),
//! so the wire carries the iceoryx2 bus's torque values exactly.
//!
//! One pair of entries is vendor-specific (the manufacturer range 0x2000-0x5FFF): the master's
//! cycle counter 0x2001 in the outputs, and in the inputs its echo 0x2002, the counter of the
//! outputs whose response these inputs are. A drive latches its inputs at its SYNC instant, not
//! when the frame passes; the echo says which cycle they belong to, so the master labels each
//! joint's inputs with the cycle they really answer (late ones included), as a Beckhoff TxPDO
//! toggle or a drive's input timestamp would (docs/ethercat.md, "Timing").

use crate::sii::PdoEntry;

/// CoE data type codes (ETG.1000.6 Table 64).
pub mod data_type {
    pub const INTEGER8: u8 = 0x02;
    pub const INTEGER32: u8 = 0x04;
    pub const UNSIGNED16: u8 = 0x06;
}

/// RxPDO 0x1600 and its entries, in wire order (the rtmaster layout, with the cycle counter).
pub const RXPDO_INDEX: u16 = 0x1600;
pub const RXPDO: [PdoEntry; 4] = [
    entry(0x6040, data_type::UNSIGNED16, 16), // controlword
    entry(0x6060, data_type::INTEGER8, 8),    // modes of operation
    entry(0x6071, data_type::INTEGER32, 32),  // target torque
    entry(0x2001, data_type::UNSIGNED16, 16), // cycle counter (vendor-specific)
];
/// TxPDO 0x1A00 and its entries, in wire order (with the cycle counter echo).
pub const TXPDO_INDEX: u16 = 0x1A00;
pub const TXPDO: [PdoEntry; 7] = [
    entry(0x6041, data_type::UNSIGNED16, 16), // statusword
    entry(0x6061, data_type::INTEGER8, 8),    // modes of operation display
    entry(0x6064, data_type::INTEGER32, 32),  // position actual value
    entry(0x606C, data_type::INTEGER32, 32),  // velocity actual value
    entry(0x6077, data_type::INTEGER32, 32),  // torque actual value
    entry(0x603F, data_type::UNSIGNED16, 16), // error code
    entry(0x2002, data_type::UNSIGNED16, 16), // cycle counter echo (vendor-specific)
];

/// The same CST objects without the vendor-specific echo pair, as a CiA 402 drive maps them
/// (RxPDO 0x1601, TxPDO 0x1A01): what the master must cope with on a real drive.
pub const RXPDO_CST_INDEX: u16 = 0x1601;
pub const TXPDO_CST_INDEX: u16 = 0x1A01;
pub const RXPDO_CST: [PdoEntry; 3] = [RXPDO[0], RXPDO[1], RXPDO[2]];
pub const TXPDO_CST: [PdoEntry; 6] = [TXPDO[0], TXPDO[1], TXPDO[2], TXPDO[3], TXPDO[4], TXPDO[5]];

const fn entry(index: u16, data_type: u8, bits: u8) -> PdoEntry {
    PdoEntry {
        index,
        subindex: 0,
        data_type,
        bits,
    }
}

const fn bytes(entries: &[PdoEntry]) -> usize {
    let mut bits = 0;
    let mut i = 0;
    while i < entries.len() {
        bits += entries[i].bits as usize;
        i += 1;
    }
    bits / 8
}

/// Bytes of the outputs (RxPDO) and inputs (TxPDO) per drive.
pub const OUTPUT_LEN: usize = bytes(&RXPDO);
pub const INPUT_LEN: usize = bytes(&TXPDO);

/// What the master writes to one drive each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CstOutputs {
    pub controlword: u16,
    pub modes_of_operation: i8,
    pub target_torque_inc: i32,
    /// 0x2001: [`cycle_counter`] of the master's cycle.
    pub cycle_counter: u16,
}

/// What one drive returns each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CstInputs {
    pub statusword: u16,
    pub mode_display: i8,
    pub position_actual_inc: i32,
    pub velocity_actual_inc_s: i32,
    pub torque_actual_inc: i32,
    pub error_code: u16,
    /// 0x2002: the 0x2001 value of the outputs these inputs answer (0: none yet).
    pub cycle_echo: u16,
}

/// The counters cycle through 1..=65535 (65 s at 1 kHz); 0 is kept for "no answer yet".
const COUNTER_SPAN: u64 = 65_535;

/// 0x2001 for the master's cycle `k`.
pub fn cycle_counter(k: u64) -> u16 {
    (k % COUNTER_SPAN) as u16 + 1
}

/// How many master cycles lie between two [`cycle_counter`] values (`from` sent first): 1 for
/// consecutive cycles, more after the master skipped deadlines, 0 for the same cycle. Meaningful
/// while fewer than 65 535 cycles pass between them.
pub fn counter_advance(from: u16, to: u16) -> u64 {
    (u64::from(to) + COUNTER_SPAN - u64::from(from)) % COUNTER_SPAN
}

/// The master's cycle (at most `newest`, the last one sent) whose [`cycle_counter`] a drive
/// echoes; None for 0 (no answer yet) or a counter from before cycle 0. An echo older than 65535
/// cycles is taken for a recent one: a drive that silent was lost long before.
pub fn echoed_cycle(echo: u16, newest: u64) -> Option<u64> {
    if echo == 0 {
        return None;
    }
    let behind = (u64::from(cycle_counter(newest)) + COUNTER_SPAN - u64::from(echo)) % COUNTER_SPAN;
    newest.checked_sub(behind)
}

/// Most process-data bytes per direction and device the layout accepts.
pub const MAX_PD_BYTES: usize = 64;

/// Where each object the master uses sits in one device's process data: byte offsets from
/// the device's PDO mapping (read over CoE from 0x1C12/0x1C13 and the mapping objects, or the
/// SII's PDO categories), so the same code serves the rtmaster layout, the CST layout without
/// the echo and any order a drive chooses. Copy, fixed size: the RT loop keeps one per joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PdoLayout {
    pub output_len: usize,
    pub input_len: usize,
    pub controlword: Option<usize>,
    pub modes_of_operation: Option<usize>,
    pub target_torque: Option<usize>,
    pub cycle_counter: Option<usize>,
    pub statusword: Option<usize>,
    pub mode_display: Option<usize>,
    pub position_actual: Option<usize>,
    pub velocity_actual: Option<usize>,
    pub torque_actual: Option<usize>,
    pub error_code: Option<usize>,
    pub cycle_echo: Option<usize>,
}

/// The objects the master knows: (index, bits, name, required), per direction.
const KNOWN_OUTPUTS: [(u16, u8, &str, bool); 4] = [
    (0x6040, 16, "controlword", true),
    (0x6060, 8, "modes of operation", false),
    (0x6071, 32, "target torque", true),
    (0x2001, 16, "cycle counter", false),
];
const KNOWN_INPUTS: [(u16, u8, &str, bool); 7] = [
    (0x6041, 16, "statusword", true),
    (0x6061, 8, "modes of operation display", false),
    (0x6064, 32, "position actual value", true),
    (0x606C, 32, "velocity actual value", true),
    (0x6077, 32, "torque actual value", true),
    (0x603F, 16, "error code", false),
    (0x2002, 16, "cycle counter echo", false),
];

/// Byte offsets of the known objects in `entries` (None: not mapped), and the length in bytes.
fn place<const K: usize>(
    entries: &[PdoEntry],
    known: &[(u16, u8, &str, bool); K],
    what: &str,
) -> Result<([Option<usize>; K], usize), String> {
    let mut at = [None; K];
    let mut bit = 0usize;
    for e in entries {
        if let Some(k) = known.iter().position(|x| x.0 == e.index && e.subindex == 0) {
            let (index, bits, name, _) = known[k];
            if e.bits != bits {
                return Err(format!(
                    "{what}: 0x{index:04X}:00 ({name}) is mapped with {} bits; rtmaster needs \
                     {bits} (docs/ethercat.md, \"PDO layout\")",
                    e.bits
                ));
            }
            if !bit.is_multiple_of(8) {
                return Err(format!(
                    "{what}: 0x{index:04X}:00 ({name}) starts at bit {bit}, not on a byte"
                ));
            }
            if at[k].is_some() {
                return Err(format!("{what}: 0x{index:04X}:00 ({name}) is mapped twice"));
            }
            at[k] = Some(bit / 8);
        }
        bit += usize::from(e.bits);
    }
    if let Some((index, _, name, _)) = known
        .iter()
        .zip(at.iter())
        .find(|(k, a)| k.3 && a.is_none())
        .map(|(k, _)| *k)
    {
        return Err(format!(
            "{what}: 0x{index:04X}:00 ({name}) is not mapped; the master needs it"
        ));
    }
    let len = bit.div_ceil(8);
    if len > MAX_PD_BYTES {
        return Err(format!("{what}: {len} bytes, more than {MAX_PD_BYTES}"));
    }
    Ok((at, len))
}

impl PdoLayout {
    /// The layout of a device whose outputs map `rx` and inputs `tx`, in order; an error names
    /// the object that is missing, mapped twice, of the wrong width or not on a byte.
    pub fn new(rx: &[PdoEntry], tx: &[PdoEntry]) -> Result<PdoLayout, String> {
        let (o, output_len) = place(rx, &KNOWN_OUTPUTS, "outputs (RxPDO)")?;
        let (i, input_len) = place(tx, &KNOWN_INPUTS, "inputs (TxPDO)")?;
        Ok(PdoLayout {
            output_len,
            input_len,
            controlword: o[0],
            modes_of_operation: o[1],
            target_torque: o[2],
            cycle_counter: o[3],
            statusword: i[0],
            mode_display: i[1],
            position_actual: i[2],
            velocity_actual: i[3],
            torque_actual: i[4],
            error_code: i[5],
            cycle_echo: i[6],
        })
    }

    /// The rtmaster layout (0x1600/0x1A00, with the echo pair).
    pub fn rtmaster() -> PdoLayout {
        PdoLayout::new(&RXPDO, &TXPDO).expect("the rtmaster layout is valid")
    }

    /// The CST layout without the echo pair (0x1601/0x1A01).
    pub fn cst() -> PdoLayout {
        PdoLayout::new(&RXPDO_CST, &TXPDO_CST).expect("the CST layout is valid")
    }

    /// Whether the inputs carry the echo 0x2002 and the outputs the counter 0x2001: without
    /// both, inputs are labelled by the cycle contract (docs/ethercat.md, "Timing").
    pub fn has_echo(&self) -> bool {
        self.cycle_echo.is_some() && self.cycle_counter.is_some()
    }
}

fn put(b: &mut [u8], at: Option<usize>, v: &[u8]) {
    if let Some(o) = at {
        b[o..o + v.len()].copy_from_slice(v);
    }
}

fn get<const N: usize>(b: &[u8], at: Option<usize>) -> Option<[u8; N]> {
    at.map(|o| b[o..o + N].try_into().expect("N bytes"))
}

impl CstOutputs {
    /// Into a device's outputs laid out as `l` (`b` at least `l.output_len` bytes); objects
    /// it does not map are left out.
    pub fn write_layout(&self, l: &PdoLayout, b: &mut [u8]) {
        put(b, l.controlword, &self.controlword.to_le_bytes());
        put(
            b,
            l.modes_of_operation,
            &self.modes_of_operation.to_le_bytes(),
        );
        put(b, l.target_torque, &self.target_torque_inc.to_le_bytes());
        put(b, l.cycle_counter, &self.cycle_counter.to_le_bytes());
    }
    /// From outputs laid out as `l`; objects not mapped read 0.
    pub fn read_layout(l: &PdoLayout, b: &[u8]) -> CstOutputs {
        CstOutputs {
            controlword: get(b, l.controlword).map_or(0, u16::from_le_bytes),
            modes_of_operation: get(b, l.modes_of_operation).map_or(0, i8::from_le_bytes),
            target_torque_inc: get(b, l.target_torque).map_or(0, i32::from_le_bytes),
            cycle_counter: get(b, l.cycle_counter).map_or(0, u16::from_le_bytes),
        }
    }
}

impl CstInputs {
    /// Into a device's inputs laid out as `l`.
    pub fn write_layout(&self, l: &PdoLayout, b: &mut [u8]) {
        put(b, l.statusword, &self.statusword.to_le_bytes());
        put(b, l.mode_display, &self.mode_display.to_le_bytes());
        put(
            b,
            l.position_actual,
            &self.position_actual_inc.to_le_bytes(),
        );
        put(
            b,
            l.velocity_actual,
            &self.velocity_actual_inc_s.to_le_bytes(),
        );
        put(b, l.torque_actual, &self.torque_actual_inc.to_le_bytes());
        put(b, l.error_code, &self.error_code.to_le_bytes());
        put(b, l.cycle_echo, &self.cycle_echo.to_le_bytes());
    }
    /// From inputs laid out as `l`; objects not mapped read 0 (echo 0: "none", so a layout
    /// without the echo is labelled by the contract instead, not by this field).
    pub fn read_layout(l: &PdoLayout, b: &[u8]) -> CstInputs {
        CstInputs {
            statusword: get(b, l.statusword).map_or(0, u16::from_le_bytes),
            mode_display: get(b, l.mode_display).map_or(0, i8::from_le_bytes),
            position_actual_inc: get(b, l.position_actual).map_or(0, i32::from_le_bytes),
            velocity_actual_inc_s: get(b, l.velocity_actual).map_or(0, i32::from_le_bytes),
            torque_actual_inc: get(b, l.torque_actual).map_or(0, i32::from_le_bytes),
            error_code: get(b, l.error_code).map_or(0, u16::from_le_bytes),
            cycle_echo: get(b, l.cycle_echo).map_or(0, u16::from_le_bytes),
        }
    }
}

impl CstOutputs {
    pub fn write(&self, b: &mut [u8]) {
        b[0..2].copy_from_slice(&self.controlword.to_le_bytes());
        b[2] = self.modes_of_operation as u8;
        b[3..7].copy_from_slice(&self.target_torque_inc.to_le_bytes());
        b[7..9].copy_from_slice(&self.cycle_counter.to_le_bytes());
    }
    pub fn read(b: &[u8]) -> CstOutputs {
        CstOutputs {
            controlword: u16::from_le_bytes([b[0], b[1]]),
            modes_of_operation: b[2] as i8,
            target_torque_inc: i32::from_le_bytes([b[3], b[4], b[5], b[6]]),
            cycle_counter: u16::from_le_bytes([b[7], b[8]]),
        }
    }
}

impl CstInputs {
    pub fn write(&self, b: &mut [u8]) {
        b[0..2].copy_from_slice(&self.statusword.to_le_bytes());
        b[2] = self.mode_display as u8;
        b[3..7].copy_from_slice(&self.position_actual_inc.to_le_bytes());
        b[7..11].copy_from_slice(&self.velocity_actual_inc_s.to_le_bytes());
        b[11..15].copy_from_slice(&self.torque_actual_inc.to_le_bytes());
        b[15..17].copy_from_slice(&self.error_code.to_le_bytes());
        b[17..19].copy_from_slice(&self.cycle_echo.to_le_bytes());
    }
    pub fn read(b: &[u8]) -> CstInputs {
        let i32_at = |o: usize| i32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        CstInputs {
            statusword: u16::from_le_bytes([b[0], b[1]]),
            mode_display: b[2] as i8,
            position_actual_inc: i32_at(3),
            velocity_actual_inc_s: i32_at(7),
            torque_actual_inc: i32_at(11),
            error_code: u16::from_le_bytes([b[15], b[16]]),
            cycle_echo: u16::from_le_bytes([b[17], b[18]]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_the_sum_of_the_mapped_bits() {
        assert_eq!(OUTPUT_LEN, (16 + 8 + 32 + 16) / 8);
        assert_eq!(INPUT_LEN, (16 + 8 + 32 + 32 + 32 + 16 + 16) / 8);
    }

    #[test]
    fn round_trip_little_endian() {
        let o = CstOutputs {
            controlword: 0x000F,
            modes_of_operation: 10,
            target_torque_inc: -123_456,
            cycle_counter: 0xBEEF,
        };
        let mut b = [0u8; OUTPUT_LEN];
        o.write(&mut b);
        assert_eq!(b[0..3], [0x0F, 0x00, 10]);
        assert_eq!(CstOutputs::read(&b), o);
        let i = CstInputs {
            statusword: 0x1237,
            mode_display: 10,
            position_actual_inc: -5,
            velocity_actual_inc_s: 77,
            torque_actual_inc: 1 << 20,
            error_code: 0x8130,
            cycle_echo: 0x0102,
        };
        let mut b = [0u8; INPUT_LEN];
        i.write(&mut b);
        assert_eq!(CstInputs::read(&b), i);
        assert_eq!(b[15..17], [0x30, 0x81]);
        assert_eq!(b[17..19], [0x02, 0x01]);
    }

    #[test]
    fn a_layout_follows_the_mapping_in_any_order() {
        let rt = PdoLayout::rtmaster();
        assert_eq!((rt.output_len, rt.input_len), (OUTPUT_LEN, INPUT_LEN));
        assert!(rt.has_echo());
        // The fixed codec and the layout's agree byte for byte.
        let o = CstOutputs {
            controlword: 0x1234,
            modes_of_operation: 10,
            target_torque_inc: -77,
            cycle_counter: 9,
        };
        let (mut a, mut b) = ([0u8; OUTPUT_LEN], [0u8; OUTPUT_LEN]);
        o.write(&mut a);
        o.write_layout(&rt, &mut b);
        assert_eq!(a, b);
        assert_eq!(CstOutputs::read_layout(&rt, &a), o);
        let cst = PdoLayout::cst();
        assert_eq!((cst.output_len, cst.input_len), (7, 17));
        assert!(!cst.has_echo());
        // Reversed, with 8 bits of padding (0x0000) first: offsets move, values survive.
        let mut rx: Vec<PdoEntry> = RXPDO_CST.to_vec();
        rx.reverse();
        rx.insert(0, entry(0, 0, 8));
        let l = PdoLayout::new(&rx, &TXPDO_CST).unwrap();
        assert_eq!(
            (l.target_torque, l.modes_of_operation, l.controlword),
            (Some(1), Some(5), Some(6))
        );
        let mut c = [0u8; 7 + 1];
        o.write_layout(&l, &mut c);
        let back = CstOutputs::read_layout(&l, &c);
        assert_eq!(
            (back.controlword, back.target_torque_inc, back.cycle_counter),
            (0x1234, -77, 0)
        );
    }

    #[test]
    fn a_layout_names_what_it_cannot_use() {
        let no_torque = [RXPDO[0], RXPDO[1]];
        let e = PdoLayout::new(&no_torque, &TXPDO).unwrap_err();
        assert!(e.contains("0x6071:00 (target torque) is not mapped"), "{e}");
        let mut narrow = RXPDO;
        narrow[2].bits = 16;
        let e = PdoLayout::new(&narrow, &TXPDO).unwrap_err();
        assert!(
            e.contains("0x6071:00 (target torque) is mapped with 16 bits"),
            "{e}"
        );
        let twice = [RXPDO[0], RXPDO[2], RXPDO[0]];
        assert!(
            PdoLayout::new(&twice, &TXPDO)
                .unwrap_err()
                .contains("mapped twice")
        );
        let odd = [entry(0, 0, 1), RXPDO[0], RXPDO[2]];
        assert!(
            PdoLayout::new(&odd, &TXPDO)
                .unwrap_err()
                .contains("not on a byte")
        );
    }

    #[test]
    fn an_echo_names_the_cycle_it_answers() {
        for newest in [0u64, 1, 7, 65_534, 65_535, 65_536, 1 << 40] {
            for behind in [0u64, 1, 2, 100, 65_534] {
                let Some(k) = newest.checked_sub(behind) else {
                    continue;
                };
                let c = cycle_counter(k);
                assert_ne!(c, 0);
                assert_eq!(echoed_cycle(c, newest), Some(k), "k {k}, newest {newest}");
            }
        }
        assert_eq!(echoed_cycle(0, 10), None, "0: no answer yet");
        // Counter 5 is cycle 4; at newest 2 it would be from before cycle 0.
        assert_eq!(echoed_cycle(cycle_counter(4), 2), None);
    }

    #[test]
    fn the_counter_advance_is_the_number_of_cycles_between() {
        for k in [0u64, 1, 65_533, 65_534, 65_535, 1 << 40] {
            for d in [0u64, 1, 2, 50, 2_000, 65_534] {
                assert_eq!(
                    counter_advance(cycle_counter(k), cycle_counter(k + d)),
                    d,
                    "k {k}, d {d}"
                );
            }
        }
    }
}
