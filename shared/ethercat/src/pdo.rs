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

/// RxPDO 0x1600 and its entries, in wire order.
pub const RXPDO_INDEX: u16 = 0x1600;
pub const RXPDO: [PdoEntry; 4] = [
    entry(0x6040, data_type::UNSIGNED16, 16), // controlword
    entry(0x6060, data_type::INTEGER8, 8),    // modes of operation
    entry(0x6071, data_type::INTEGER32, 32),  // target torque
    entry(0x2001, data_type::UNSIGNED16, 16), // cycle counter (vendor-specific)
];
/// TxPDO 0x1A00 and its entries, in wire order.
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
