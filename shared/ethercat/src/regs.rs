//! The ESC register map, as far as ethercrab 0.7 and this emulator use it (ETG.1000.4 §6 and the
//! Beckhoff ESC datasheet section II, "Register description"). Addresses are byte offsets in the
//! ESC's physical memory; multi-byte registers are little endian.

/// Type (1 B). `BRD 0x0000` counts the devices by its working counter.
pub const TYPE: u16 = 0x0000;
pub const REVISION: u16 = 0x0001;
pub const BUILD: u16 = 0x0002;
/// Number of FMMUs (1 B).
pub const FMMU_COUNT: u16 = 0x0004;
/// Number of SyncManagers (1 B).
pub const SM_COUNT: u16 = 0x0005;
/// RAM size in KiB (1 B).
pub const RAM_SIZE: u16 = 0x0006;
/// Port descriptor (1 B): 2 bits per port, 0b11 = MII.
pub const PORT_DESCRIPTOR: u16 = 0x0007;
/// ESC features supported (2 B): bit 2 DC, bit 3 64-bit DC, bit 8 enhanced DC sync.
pub const SUPPORT_FLAGS: u16 = 0x0008;
/// Configured station address (2 B), written by the master (`APWR`).
pub const STATION_ADDRESS: u16 = 0x0010;
/// Configured station alias (2 B), loaded from SII word 4.
pub const STATION_ALIAS: u16 = 0x0012;
/// DL status (2 B): bit 0 PDI operational, bits 4-7 link on ports 0-3, bits 9/11/13/15
/// communication established on ports 0-3.
pub const DL_STATUS: u16 = 0x0110;
/// AL control (2 B): requested state (bits 0-3), error acknowledge (bit 4).
pub const AL_CONTROL: u16 = 0x0120;
/// AL status (2 B): state (bits 0-3), error (bit 4).
pub const AL_STATUS: u16 = 0x0130;
/// AL status code (2 B).
pub const AL_STATUS_CODE: u16 = 0x0134;
/// PDI control (1 B).
pub const PDI_CONTROL: u16 = 0x0140;
/// SII EEPROM configuration / access owner (0x0500: 0 = EtherCAT, 1 = PDI).
pub const SII_CONFIG: u16 = 0x0500;
/// SII control/status (2 B): bit 6 read size (1 = 8 bytes), bit 8 read, bit 9 write, bit 15 busy.
pub const SII_CONTROL: u16 = 0x0502;
/// SII address (4 B): the word address to read.
pub const SII_ADDRESS: u16 = 0x0504;
/// SII data (8 B here: 0x0508-0x050F).
pub const SII_DATA: u16 = 0x0508;
/// FMMU n at 0x0600 + 16 n (16 B each).
pub const FMMU_BASE: u16 = 0x0600;
pub const FMMU_LEN: u16 = 16;
/// SyncManager n at 0x0800 + 8 n (8 B each).
pub const SM_BASE: u16 = 0x0800;
pub const SM_LEN: u16 = 8;
/// The distributed-clock block this emulator does not have (ETG.1000.4 §6.8): 0x0900-0x09FF.
pub const DC_FIRST: u16 = 0x0900;
pub const DC_LAST: u16 = 0x09FF;

/// SII control bits.
pub mod sii_control {
    /// Read size: 1 = 8 bytes per read (0 = 4).
    pub const READ_8_BYTES: u16 = 1 << 6;
    pub const READ: u16 = 1 << 8;
    pub const WRITE: u16 = 1 << 9;
    pub const RELOAD: u16 = 1 << 10;
    pub const BUSY: u16 = 1 << 15;
}

/// DL status bits.
pub mod dl_status {
    pub const PDI_OPERATIONAL: u16 = 1 << 0;
    /// Link detected on port n: bit 4 + n.
    pub const fn link(port: u16) -> u16 {
        1 << (4 + port)
    }
    /// Communication established on port n: bit 9 + 2 n.
    pub const fn communication(port: u16) -> u16 {
        1 << (9 + 2 * port)
    }
}
