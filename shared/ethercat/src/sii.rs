//! SII EEPROM images (ETG.2010 "EtherCAT Slave Information"): the fixed words 0x00-0x3F and the
//! categories from word 0x40 on, each a (type, length in words) header and its data, up to End.
//!
//! An image may declare a mailbox (words 0x14-0x1C: bootstrap and standard mailbox offsets and
//! sizes, the protocols; the General category's CoE details): ethercrab then configures the
//! mailbox SyncManagers in INIT and sizes the process data over CoE (0x1C12/0x1C13 and the
//! mapping objects). Without one it sizes it from the TxPDO/RxPDO categories. No image declares
//! DC (docs/ethercat.md).

/// Category types (ETG.2010 Table 3).
pub mod category {
    pub const STRINGS: u16 = 10;
    pub const GENERAL: u16 = 30;
    pub const FMMU: u16 = 40;
    pub const SYNC_MANAGER: u16 = 41;
    pub const TXPDO: u16 = 50;
    pub const RXPDO: u16 = 51;
    pub const END: u16 = 0xFFFF;
}

/// Word addresses of the fixed part (ETG.2010 Table 2).
pub mod word {
    pub const STATION_ALIAS: usize = 0x04;
    pub const CHECKSUM: usize = 0x07;
    pub const VENDOR_ID: usize = 0x08;
    pub const PRODUCT_CODE: usize = 0x0A;
    pub const REVISION: usize = 0x0C;
    pub const SERIAL: usize = 0x0E;
    pub const BOOTSTRAP_RX_MAILBOX_OFFSET: usize = 0x14;
    pub const STD_RX_MAILBOX_OFFSET: usize = 0x18;
    pub const MAILBOX_PROTOCOL: usize = 0x1C;
    pub const SIZE: usize = 0x3E;
    pub const VERSION: usize = 0x3F;
    pub const FIRST_CATEGORY: usize = 0x40;
}

/// FMMU usage bytes of the FMMU category.
pub mod fmmu_usage {
    pub const OUTPUTS: u8 = 1;
    pub const INPUTS: u8 = 2;
    pub const SYNC_MANAGER_STATUS: u8 = 3;
}

/// SyncManager types of the SM category.
pub mod sm_type {
    pub const MAILBOX_OUT: u8 = 1;
    pub const MAILBOX_IN: u8 = 2;
    pub const OUTPUTS: u8 = 3;
    pub const INPUTS: u8 = 4;
}

/// The vendor, product, revision and serial number (SII words 0x08-0x0F).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SiiIdentity {
    pub vendor_id: u32,
    pub product_code: u32,
    pub revision: u32,
    pub serial: u32,
}

/// One SyncManager entry: physical start, default length, control byte, enable, type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmEntry {
    pub start: u16,
    pub length: u16,
    /// SM control register value (ETG.1000.4 Table 58): bits 0-1 mode (0 buffered, 2 mailbox),
    /// bits 2-3 direction (0 master reads, 1 master writes), bit 5 PDI event, bit 6 watchdog.
    pub control: u8,
    pub enable: bool,
    pub sm_type: u8,
}

/// One object mapped into a PDO: index, subindex, CoE data type code, bit length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoEntry {
    pub index: u16,
    pub subindex: u8,
    pub data_type: u8,
    pub bits: u8,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pdo {
    pub index: u16,
    /// The SyncManager it is assigned to.
    pub sm: u8,
    pub entries: Vec<PdoEntry>,
}

impl Pdo {
    pub fn bits(&self) -> u32 {
        self.entries.iter().map(|e| u32::from(e.bits)).sum()
    }
}

/// The standard mailbox (SII words 0x18-0x1C; the bootstrap mailbox, words 0x14-0x17, is the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MailboxSii {
    /// Master -> device ("receive") mailbox: start and size in bytes.
    pub receive_offset: u16,
    pub receive_size: u16,
    /// Device -> master ("send") mailbox.
    pub send_offset: u16,
    pub send_size: u16,
    /// Protocols (word 0x1C): bit 2 CoE.
    pub protocols: u16,
    /// General category byte 5, CoE details: bit 0 SDO, 2 PDO assign, 3 PDO configuration.
    pub coe_details: u8,
}

pub mod mailbox_protocol {
    pub const COE: u16 = 0x0004;
}

/// Everything an image describes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SiiDescription {
    pub identity: SiiIdentity,
    pub station_alias: u16,
    /// Strings, referenced 1-based from the General category.
    pub device_name: String,
    pub order_code: String,
    pub group: String,
    pub mailbox: Option<MailboxSii>,
    pub fmmus: Vec<u8>,
    pub sync_managers: Vec<SmEntry>,
    pub txpdos: Vec<Pdo>,
    pub rxpdos: Vec<Pdo>,
}

/// ETG.2010 checksum of words 0-6: CRC-8, polynomial x^8 + x^2 + x + 1, initial value 0xFF.
pub fn crc8(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

fn push_u16(v: &mut Vec<u8>, x: u16) {
    v.extend_from_slice(&x.to_le_bytes());
}

fn category(out: &mut Vec<u8>, ty: u16, mut data: Vec<u8>) {
    if data.len() % 2 == 1 {
        data.push(0);
    }
    push_u16(out, ty);
    push_u16(out, (data.len() / 2) as u16);
    out.extend_from_slice(&data);
}

fn pdo_category(pdos: &[Pdo]) -> Vec<u8> {
    let mut d = Vec::new();
    for p in pdos {
        push_u16(&mut d, p.index);
        d.push(p.entries.len() as u8);
        d.push(p.sm);
        d.push(0); // DC sync
        d.push(0); // name string
        push_u16(&mut d, 0); // flags
        for e in &p.entries {
            push_u16(&mut d, e.index);
            d.push(e.subindex);
            d.push(0); // name string
            d.push(e.data_type);
            d.push(e.bits);
            push_u16(&mut d, 0); // flags
        }
    }
    d
}

impl SiiDescription {
    /// The EEPROM contents, byte by byte (little-endian words), padded to a whole kbit count.
    pub fn image(&self) -> Vec<u8> {
        let mut w = [0u16; word::FIRST_CATEGORY];
        w[word::STATION_ALIAS] = self.station_alias;
        let id = self.identity;
        for (at, v) in [
            (word::VENDOR_ID, id.vendor_id),
            (word::PRODUCT_CODE, id.product_code),
            (word::REVISION, id.revision),
            (word::SERIAL, id.serial),
        ] {
            w[at] = v as u16;
            w[at + 1] = (v >> 16) as u16;
        }
        // Without a mailbox, offsets, sizes and protocols (0x14-0x1C) stay 0.
        if let Some(m) = self.mailbox {
            for base in [
                word::BOOTSTRAP_RX_MAILBOX_OFFSET,
                word::STD_RX_MAILBOX_OFFSET,
            ] {
                w[base] = m.receive_offset;
                w[base + 1] = m.receive_size;
                w[base + 2] = m.send_offset;
                w[base + 3] = m.send_size;
            }
            w[word::MAILBOX_PROTOCOL] = m.protocols;
        }
        w[word::VERSION] = 1;
        let mut out: Vec<u8> = w.iter().flat_map(|x| x.to_le_bytes()).collect();

        let strings = [&self.group, &self.order_code, &self.device_name];
        let mut s = vec![strings.len() as u8];
        for t in strings {
            s.push(t.len() as u8);
            s.extend_from_slice(t.as_bytes());
        }
        category(&mut out, category::STRINGS, s);
        // General (ETG.2010 Table 5), 32 bytes: group, image, order, name string indices, then
        // the CoE details (0 without a mailbox), FoE/EoE 0, flags 0, port usage 0x0011 (ports 0
        // and 1 MII).
        let mut g = [0u8; 32];
        g[0] = 1; // group
        g[1] = 0; // image
        g[2] = 2; // order code
        g[3] = 3; // device name
        g[5] = self.mailbox.map_or(0, |m| m.coe_details);
        g[16..18].copy_from_slice(&0x0011u16.to_le_bytes());
        category(&mut out, category::GENERAL, g.to_vec());
        category(&mut out, category::FMMU, self.fmmus.clone());
        let mut sm = Vec::new();
        for e in &self.sync_managers {
            push_u16(&mut sm, e.start);
            push_u16(&mut sm, e.length);
            sm.push(e.control);
            sm.push(0);
            sm.push(e.enable as u8);
            sm.push(e.sm_type);
        }
        category(&mut out, category::SYNC_MANAGER, sm);
        category(&mut out, category::TXPDO, pdo_category(&self.txpdos));
        category(&mut out, category::RXPDO, pdo_category(&self.rxpdos));
        push_u16(&mut out, category::END);
        push_u16(&mut out, 0);
        // Size word: kbit − 1, at least 1 kbit (128 bytes).
        let kbit = out.len().div_ceil(128).max(1);
        out.resize(kbit * 128, 0xFF);
        out[word::SIZE * 2..word::SIZE * 2 + 2].copy_from_slice(&((kbit - 1) as u16).to_le_bytes());
        let crc = crc8(&out[0..14]);
        out[word::CHECKSUM * 2] = crc;
        out[word::CHECKSUM * 2 + 1] = 0;
        out
    }
}

/// The categories of an image: (type, data), in order, up to End (tests and diagnostics).
pub fn categories(image: &[u8]) -> Vec<(u16, Vec<u8>)> {
    let mut out = Vec::new();
    let mut at = word::FIRST_CATEGORY * 2;
    while at + 4 <= image.len() {
        let ty = u16::from_le_bytes([image[at], image[at + 1]]);
        let len = usize::from(u16::from_le_bytes([image[at + 2], image[at + 3]])) * 2;
        if ty == category::END {
            break;
        }
        let data = image.get(at + 4..at + 4 + len).unwrap_or(&[]).to_vec();
        out.push((ty, data));
        at += 4 + len;
    }
    out
}

/// The PDO entries an image assigns to its process-data SyncManagers, as ethercrab's EEPROM path
/// sizes them (`configure_pdos_eeprom`: the PDOs whose SM is each SM of that type): (outputs from
/// the RxPDO category into SMs of type 3, inputs from the TxPDO category into SMs of type 4).
pub fn assigned_pdo_entries(image: &[u8]) -> (Vec<PdoEntry>, Vec<PdoEntry>) {
    let cats = categories(image);
    let sm_types: Vec<u8> = cats
        .iter()
        .filter(|(t, _)| *t == category::SYNC_MANAGER)
        .flat_map(|(_, d)| d.chunks_exact(8).map(|e| e[7]))
        .collect();
    let entries = |cat: u16, sm_type: u8| -> Vec<PdoEntry> {
        let mut out = Vec::new();
        for (_, d) in cats.iter().filter(|(t, _)| *t == cat) {
            let mut at = 0;
            while at + 8 <= d.len() {
                let (n, sm) = (usize::from(d[at + 2]), usize::from(d[at + 3]));
                let items = d.get(at + 8..at + 8 + 8 * n).unwrap_or(&[]);
                if sm_types.get(sm) == Some(&sm_type) {
                    out.extend(items.chunks_exact(8).map(|e| PdoEntry {
                        index: u16::from_le_bytes([e[0], e[1]]),
                        subindex: e[2],
                        data_type: e[4],
                        bits: e[5],
                    }));
                }
                at += 8 + 8 * n;
            }
        }
        out
    };
    (
        entries(category::RXPDO, sm_type::OUTPUTS),
        entries(category::TXPDO, sm_type::INPUTS),
    )
}

/// The identity words of an image.
pub fn identity(image: &[u8]) -> SiiIdentity {
    let u32_at = |w: usize| {
        u32::from_le_bytes([
            image[w * 2],
            image[w * 2 + 1],
            image[w * 2 + 2],
            image[w * 2 + 3],
        ])
    };
    SiiIdentity {
        vendor_id: u32_at(word::VENDOR_ID),
        product_code: u32_at(word::PRODUCT_CODE),
        revision: u32_at(word::REVISION),
        serial: u32_at(word::SERIAL),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc8_matches_real_devices_eeproms() {
        // Words 0-6 and the checksum byte of two real Beckhoff EEPROMs (an EK1100 coupler and
        // an EL2004 terminal, dumps published in the ethercrab repository, `dumps/*.bin`).
        let ek1100 = [0x00, 0x0d, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        assert_eq!(crc8(&ek1100), 0x46);
        let el2004 = [0x04, 0x01, 0, 0, 0, 0, 0x0f, 0, 0, 0, 0, 0, 0, 0];
        assert_eq!(crc8(&el2004), 0xD8);
    }

    fn desc() -> SiiDescription {
        SiiDescription {
            identity: SiiIdentity {
                vendor_id: 0x11,
                product_code: 0x2233_4455,
                revision: 7,
                serial: 9,
            },
            station_alias: 0,
            device_name: "knee".into(),
            order_code: "RM-1".into(),
            group: "Drives".into(),
            mailbox: None,
            fmmus: vec![fmmu_usage::OUTPUTS, fmmu_usage::INPUTS],
            sync_managers: vec![SmEntry {
                start: 0x1000,
                length: 7,
                control: 0x64,
                enable: true,
                sm_type: sm_type::OUTPUTS,
            }],
            txpdos: vec![],
            rxpdos: vec![Pdo {
                index: 0x1600,
                sm: 0,
                entries: vec![PdoEntry {
                    index: 0x6040,
                    subindex: 0,
                    data_type: 6,
                    bits: 16,
                }],
            }],
        }
    }

    #[test]
    fn image_layout_follows_etg2010() {
        let img = desc().image();
        assert_eq!(img.len() % 128, 0);
        assert_eq!(identity(&img), desc().identity);
        assert_eq!(
            img[14],
            crc8(&img[0..14]),
            "word 7 low byte is the checksum"
        );
        let size_kbit = u16::from_le_bytes([img[0x7C], img[0x7D]]) + 1;
        assert_eq!(usize::from(size_kbit) * 128, img.len());
        let cats = categories(&img);
        let types: Vec<u16> = cats.iter().map(|c| c.0).collect();
        assert_eq!(types, [10, 30, 40, 41, 50, 51]);
        // Strings: count, then length-prefixed strings.
        assert_eq!(&cats[0].1[..8], &[3, 6, b'D', b'r', b'i', b'v', b'e', b's']);
        // SyncManager entry: start, length, control, status, enable, type.
        assert_eq!(cats[3].1, [0x00, 0x10, 7, 0, 0x64, 0, 1, 3]);
        // RxPDO: header (8 bytes) + one entry (8 bytes), 16 bits of 0x6040:00.
        assert_eq!(cats[5].1.len(), 16);
        assert_eq!(&cats[5].1[0..4], &[0x00, 0x16, 1, 0]);
        assert_eq!(&cats[5].1[8..14], &[0x40, 0x60, 0, 0, 6, 16]);
        assert!(img[0x30..0x3A].iter().all(|&b| b == 0), "no mailbox");
        // The RxPDO is assigned to SM0, of type outputs: its entry is the outputs'.
        let (rx, tx) = assigned_pdo_entries(&img);
        assert_eq!((rx.len(), tx.len()), (1, 0));
        assert_eq!((rx[0].index, rx[0].bits, rx[0].data_type), (0x6040, 16, 6));
    }
}
