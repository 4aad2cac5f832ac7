//! What each joint's drive says about itself on the wire: the SII image of the software ESC and
//! the identity the master checks it against, both from the configuration.
//!
//! Identity: vendor 0x00524D54 ("RMT", a private number: not assigned by the ETG), product code
//! 0x00000402 (a CiA 402 joint drive), revision = a fingerprint of the drive parameters the master
//! relies on (the fields the iceoryx2 mailbox identity carries: gear ratio, rated torque, torque
//! resolution, encoder bits, watchdog), serial = bus position + 1, order code = joint name.

use crate::coe::{Access, ObjectDictionary, data_type as dt, mapping_value};
use crate::pdo::{self, INPUT_LEN, OUTPUT_LEN};
use crate::sii::{
    MailboxSii, Pdo, SiiDescription, SiiIdentity, SmEntry, fmmu_usage, mailbox_protocol, sm_type,
};
use rtmaster_config::Config;

pub const VENDOR_ID: u32 = 0x0052_4D54;
pub const PRODUCT_CODE: u32 = 0x0000_0402;
/// Physical start of the outputs (SM2) and inputs (SM3) buffers.
pub const OUTPUTS_START: u16 = 0x1000;
pub const INPUTS_START: u16 = 0x1100;
/// The mailboxes (SM0: master -> drive, SM1: drive -> master), 128 bytes each as on most drives.
pub const MAILBOX_RECEIVE_START: u16 = 0x1800;
pub const MAILBOX_SEND_START: u16 = 0x1880;
pub const MAILBOX_SIZE: u16 = 128;
/// SM control bytes of the mailboxes: mailbox mode, master writes / reads, PDI event.
pub const SM_MAILBOX_RECEIVE_CONTROL: u8 = 0x26;
pub const SM_MAILBOX_SEND_CONTROL: u8 = 0x22;
/// CiA 402 device type (0x1000): profile 402, servo drive (ETG.6010 §5.1).
pub const DEVICE_TYPE: u32 = 0x0002_0192;
/// SM control bytes (ETG.1000.4 Table 58): outputs buffered, master writes, PDI event, watchdog
/// trigger (0x64); inputs buffered, master reads, PDI event (0x20).
pub const SM_OUTPUTS_CONTROL: u8 = 0x64;
pub const SM_INPUTS_CONTROL: u8 = 0x20;

/// FNV-1a over the drive parameters: equal configurations give equal revisions.
fn fingerprint(cfg: &Config, in_leg: usize) -> u32 {
    let mut h: u32 = 0x811C_9DC5;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u32::from(b);
            h = h.wrapping_mul(0x0100_0193);
        }
    };
    eat(&cfg.drive.gear_ratio.to_le_bytes());
    eat(&cfg.robot.drives[in_leg].torque_limit_nm.to_le_bytes());
    eat(&cfg.drive.torque_resolution_nm.to_le_bytes());
    eat(&cfg.drive.encoder_bits.to_le_bytes());
    eat(&cfg.drive.watchdog_ms.to_le_bytes());
    h
}

/// The identity joint `bus_index` must report. None if the configuration has no such joint.
/// With `bus.drive_identity` (real drives) vendor and product code are the configured ones, and
/// so is the revision if given (else the fingerprint, which [`IdentityCheck`] then ignores).
pub fn expected_identity(cfg: &Config, bus_index: usize) -> Option<SiiIdentity> {
    let name = cfg.joint_names().nth(bus_index)?;
    let (_, in_leg) = cfg.find_joint(name)?;
    let configured = cfg.bus.drive_identity.get(bus_index);
    Some(SiiIdentity {
        vendor_id: configured.map_or(VENDOR_ID, |c| c.vendor_id),
        product_code: configured.map_or(PRODUCT_CODE, |c| c.product_code),
        revision: configured
            .and_then(|c| c.revision)
            .unwrap_or_else(|| fingerprint(cfg, in_leg)),
        serial: bus_index as u32 + 1,
    })
}

/// What the master checks of joint `bus_index`'s identity. The software drives: every field and
/// the name (their serial is the bus position + 1, their order code the joint name). A real drive
/// (`bus.drive_identity`): vendor and product code, the revision only if configured; its serial
/// is its own and its order code its product's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IdentityCheck {
    pub want: SiiIdentity,
    pub revision: bool,
    pub serial_and_name: bool,
}

pub fn identity_check(cfg: &Config, bus_index: usize) -> Option<IdentityCheck> {
    let want = expected_identity(cfg, bus_index)?;
    let configured = cfg.bus.drive_identity.get(bus_index);
    Some(IdentityCheck {
        want,
        revision: configured.is_none_or(|c| c.revision.is_some()),
        serial_and_name: configured.is_none(),
    })
}

/// The SII description of joint `bus_index`'s drive.
pub fn joint_sii(cfg: &Config, bus_index: usize) -> Option<SiiDescription> {
    let identity = expected_identity(cfg, bus_index)?;
    let name = cfg.joint_names().nth(bus_index)?.to_string();
    Some(SiiDescription {
        identity,
        station_alias: 0,
        // ethercrab names a SubDevice by its order code string (`SubDevice::name`).
        device_name: format!("rtmaster CST joint drive {name}"),
        order_code: name,
        group: "Drives".into(),
        mailbox: Some(MailboxSii {
            receive_offset: MAILBOX_RECEIVE_START,
            receive_size: MAILBOX_SIZE,
            send_offset: MAILBOX_SEND_START,
            send_size: MAILBOX_SIZE,
            protocols: mailbox_protocol::COE,
            // SDO, PDO assignment (bit 2); the mappings are fixed (bit 3 clear).
            coe_details: 0x01 | 0x04,
        }),
        fmmus: vec![
            fmmu_usage::OUTPUTS,
            fmmu_usage::INPUTS,
            fmmu_usage::SYNC_MANAGER_STATUS,
        ],
        sync_managers: vec![
            SmEntry {
                start: MAILBOX_RECEIVE_START,
                length: MAILBOX_SIZE,
                control: SM_MAILBOX_RECEIVE_CONTROL,
                enable: true,
                sm_type: sm_type::MAILBOX_OUT,
            },
            SmEntry {
                start: MAILBOX_SEND_START,
                length: MAILBOX_SIZE,
                control: SM_MAILBOX_SEND_CONTROL,
                enable: true,
                sm_type: sm_type::MAILBOX_IN,
            },
            SmEntry {
                start: OUTPUTS_START,
                length: OUTPUT_LEN as u16,
                control: SM_OUTPUTS_CONTROL,
                enable: true,
                sm_type: sm_type::OUTPUTS,
            },
            SmEntry {
                start: INPUTS_START,
                length: INPUT_LEN as u16,
                control: SM_INPUTS_CONTROL,
                enable: true,
                sm_type: sm_type::INPUTS,
            },
        ],
        // The default assignment (what 0x1C12/0x1C13 hold after power-on).
        txpdos: vec![Pdo {
            index: pdo::TXPDO_INDEX,
            sm: 3,
            entries: pdo::TXPDO.to_vec(),
        }],
        rxpdos: vec![Pdo {
            index: pdo::RXPDO_INDEX,
            sm: 2,
            entries: pdo::RXPDO.to_vec(),
        }],
    })
}

/// Make a drive look like a CiA 402 drive without the vendor-specific echo pair: its default
/// PDO assignment becomes 0x1601/0x1A01 (`esc-segment --no-echo`; docs/ethercat.md, "Timing").
pub fn without_echo(sii: &mut SiiDescription, od: &mut ObjectDictionary) {
    od.assignment(0x1C12, 2, &[pdo::RXPDO_CST_INDEX]);
    od.assignment(0x1C13, 2, &[pdo::TXPDO_CST_INDEX]);
    sii.rxpdos[0].index = pdo::RXPDO_CST_INDEX;
    sii.rxpdos[0].entries = pdo::RXPDO_CST.to_vec();
    sii.txpdos[0].index = pdo::TXPDO_CST_INDEX;
    sii.txpdos[0].entries = pdo::TXPDO_CST.to_vec();
    for sm in &mut sii.sync_managers {
        match sm.sm_type {
            sm_type::OUTPUTS => sm.length = pdo::PdoLayout::cst().output_len as u16,
            sm_type::INPUTS => sm.length = pdo::PdoLayout::cst().input_len as u16,
            _ => {}
        }
    }
}

/// The object dictionary of joint `bus_index`'s drive (ETG.1000.6 §5.6.7, ETG.6010): the
/// communication area (0x1000 device type, 0x1001 error register, 0x1008-0x100A names and
/// versions, 0x1018 identity, 0x1C00 SM types, 0x1C12/0x1C13 PDO assignment), the PDO mappings
/// (0x1600/0x1A00 with the echo pair, 0x1601/0x1A01 without: docs/ethercat.md, "PDO layout"),
/// the CiA 402 objects (0x603F, 0x6040/0x6041, 0x6060/0x6061, 0x6064, 0x606C, 0x6071,
/// 0x6072, 0x6076, 0x6077, 0x6502) and the vendor-specific 0x2001/0x2002.
pub fn joint_dictionary(cfg: &Config, bus_index: usize) -> Option<ObjectDictionary> {
    let id = expected_identity(cfg, bus_index)?;
    let name = cfg.joint_names().nth(bus_index)?;
    let (_, in_leg) = cfg.find_joint(name)?;
    let rated_torque_mnm = (cfg.robot.drives[in_leg].torque_limit_nm * 1000.0).round() as u32;
    let mut od = ObjectDictionary::default();
    let (ro, rw) = (Access::ReadOnly, Access::ReadWrite);
    od.var(0x1000, dt::UNSIGNED32, ro, &DEVICE_TYPE.to_le_bytes());
    od.var(0x1001, dt::UNSIGNED8, ro, &[0]);
    let device_name = format!("rtmaster CST joint drive {name}");
    od.var(0x1008, dt::VISIBLE_STRING, ro, device_name.as_bytes());
    od.var(0x1009, dt::VISIBLE_STRING, ro, b"software ESC");
    od.var(
        0x100A,
        dt::VISIBLE_STRING,
        ro,
        env!("CARGO_PKG_VERSION").as_bytes(),
    );
    od.array_u32(
        0x1018,
        ro,
        &[id.vendor_id, id.product_code, id.revision, id.serial],
    );
    // 0x1C00: SM communication types, UNSIGNED8 each (1 mailbox out, 2 mailbox in, 3 outputs,
    // 4 inputs).
    od.set(0x1C00, 0, dt::UNSIGNED8, ro, &[4]);
    for (sub, ty) in [(1u8, 1u8), (2, 2), (3, 3), (4, 4)] {
        od.set(0x1C00, sub, dt::UNSIGNED8, ro, &[ty]);
    }
    od.assignment(0x1C12, 2, &[pdo::RXPDO_INDEX]);
    od.assignment(0x1C13, 2, &[pdo::TXPDO_INDEX]);
    for (index, entries) in [
        (pdo::RXPDO_INDEX, &pdo::RXPDO[..]),
        (pdo::RXPDO_CST_INDEX, &pdo::RXPDO_CST[..]),
        (pdo::TXPDO_INDEX, &pdo::TXPDO[..]),
        (pdo::TXPDO_CST_INDEX, &pdo::TXPDO_CST[..]),
    ] {
        let values: Vec<u32> = entries.iter().map(mapping_value).collect();
        od.array_u32(index, ro, &values);
    }
    od.var(0x2001, dt::UNSIGNED16, rw, &[0; 2]);
    od.var(0x2002, dt::UNSIGNED16, ro, &[0; 2]);
    od.var(0x603F, dt::UNSIGNED16, ro, &[0; 2]);
    od.var(0x6040, dt::UNSIGNED16, rw, &[0; 2]);
    od.var(0x6041, dt::UNSIGNED16, ro, &[0; 2]);
    // Modes of operation: 0 (none) until the master asks for CST (10), by PDO or SDO.
    od.var(0x6060, dt::INTEGER8, rw, &[0]);
    od.var(0x6061, dt::INTEGER8, ro, &[0]);
    od.var(0x6064, dt::INTEGER32, ro, &[0; 4]);
    od.var(0x606C, dt::INTEGER32, ro, &[0; 4]);
    od.var(0x6071, dt::INTEGER32, rw, &[0; 4]);
    od.var(0x6072, dt::UNSIGNED16, rw, &1000u16.to_le_bytes());
    od.var(0x6076, dt::UNSIGNED32, ro, &rated_torque_mnm.to_le_bytes());
    od.var(0x6077, dt::INTEGER32, ro, &[0; 4]);
    // Supported drive modes: bit 9, cyclic synchronous torque.
    od.var(0x6502, dt::UNSIGNED32, ro, &(1u32 << 9).to_le_bytes());
    Some(od)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_follows_the_drive_parameters() {
        let cfg = Config::default_config();
        let a = expected_identity(&cfg, 0).unwrap();
        assert_eq!(
            (a.vendor_id, a.product_code, a.serial),
            (VENDOR_ID, PRODUCT_CODE, 1)
        );
        let mut other = cfg.clone();
        other.drive.gear_ratio = 50.0;
        assert_ne!(expected_identity(&other, 0).unwrap().revision, a.revision);
        assert!(expected_identity(&cfg, cfg.joint_count()).is_none());
        let check = identity_check(&cfg, 0).unwrap();
        assert!(check.revision && check.serial_and_name);
        // A real drive's configured identity: vendor and product, revision only if given.
        let mut real = cfg.clone();
        let id = |revision| rtmaster_config::DriveIdentity {
            vendor_id: 2,
            product_code: 0x6002,
            revision,
        };
        real.bus.drive_identity = vec![id(None); cfg.joint_count()];
        real.bus.drive_identity[1] = id(Some(0x10));
        let c0 = identity_check(&real, 0).unwrap();
        assert_eq!((c0.want.vendor_id, c0.want.product_code), (2, 0x6002));
        assert!(!c0.revision && !c0.serial_and_name);
        let c1 = identity_check(&real, 1).unwrap();
        assert!(c1.revision && c1.want.revision == 0x10);
        let sii = joint_sii(&cfg, 1).unwrap();
        assert_eq!(sii.rxpdos[0].bits() as usize, OUTPUT_LEN * 8);
        assert_eq!(sii.txpdos[0].bits() as usize, INPUT_LEN * 8);
    }

    #[test]
    fn the_dictionary_maps_what_the_sii_declares() {
        let cfg = Config::default_config();
        let od = joint_dictionary(&cfg, 2).unwrap();
        let sii = joint_sii(&cfg, 2).unwrap();
        // The default assignment maps exactly the SII's PDO entries (data types aside).
        let strip = |v: &[crate::sii::PdoEntry]| -> Vec<(u16, u8, u8)> {
            v.iter().map(|e| (e.index, e.subindex, e.bits)).collect()
        };
        assert_eq!(strip(&od.mapped(0x1C12)), strip(&sii.rxpdos[0].entries));
        assert_eq!(strip(&od.mapped(0x1C13)), strip(&sii.txpdos[0].entries));
        let id = expected_identity(&cfg, 2).unwrap();
        let u32_of =
            |sub| u32::from_le_bytes(od.get(0x1018, sub).unwrap().value[..].try_into().unwrap());
        assert_eq!(
            [u32_of(1), u32_of(2), u32_of(3), u32_of(4)],
            [id.vendor_id, id.product_code, id.revision, id.serial]
        );
        // Every mapped object exists with the width it is mapped with.
        for pdo in [0x1600, 0x1601, 0x1A00, 0x1A01] {
            let n = od.get(pdo, 0).unwrap().value[0];
            for sub in 1..=n {
                let v = u32::from_le_bytes(od.get(pdo, sub).unwrap().value[..].try_into().unwrap());
                let e = crate::coe::mapping_entry(v);
                let obj = od.get(e.index, e.subindex).unwrap();
                assert_eq!(
                    obj.value.len() * 8,
                    usize::from(e.bits),
                    "0x{:04X}",
                    e.index
                );
            }
        }
    }
}
