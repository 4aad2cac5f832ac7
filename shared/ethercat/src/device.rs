//! What each joint's drive says about itself on the wire: the SII image of the software ESC and
//! the identity the master checks it against, both from the configuration.
//!
//! Identity: vendor 0x00524D54 ("RMT", a private number: not assigned by the ETG), product code
//! 0x00000402 (a CiA 402 joint drive), revision = a fingerprint of the drive parameters the master
//! relies on (the fields the iceoryx2 mailbox identity carries: gear ratio, rated torque, torque
//! resolution, encoder bits, watchdog), serial = bus position + 1, order code = joint name.

use crate::pdo::{self, INPUT_LEN, OUTPUT_LEN};
use crate::sii::{Pdo, SiiDescription, SiiIdentity, SmEntry, fmmu_usage, sm_type};
use rtmaster_config::Config;

pub const VENDOR_ID: u32 = 0x0052_4D54;
pub const PRODUCT_CODE: u32 = 0x0000_0402;
/// Physical start of the outputs (SM0) and inputs (SM1) buffers.
pub const OUTPUTS_START: u16 = 0x1000;
pub const INPUTS_START: u16 = 0x1100;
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
pub fn expected_identity(cfg: &Config, bus_index: usize) -> Option<SiiIdentity> {
    let name = cfg.joint_names().nth(bus_index)?;
    let (_, in_leg) = cfg.find_joint(name)?;
    Some(SiiIdentity {
        vendor_id: VENDOR_ID,
        product_code: PRODUCT_CODE,
        revision: fingerprint(cfg, in_leg),
        serial: bus_index as u32 + 1,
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
        fmmus: vec![fmmu_usage::OUTPUTS, fmmu_usage::INPUTS],
        sync_managers: vec![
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
        txpdos: vec![Pdo {
            index: pdo::TXPDO_INDEX,
            sm: 1,
            entries: pdo::TXPDO.to_vec(),
        }],
        rxpdos: vec![Pdo {
            index: pdo::RXPDO_INDEX,
            sm: 0,
            entries: pdo::RXPDO.to_vec(),
        }],
    })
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
        let sii = joint_sii(&cfg, 1).unwrap();
        assert_eq!(sii.rxpdos[0].bits() as usize, OUTPUT_LEN * 8);
        assert_eq!(sii.txpdos[0].bits() as usize, INPUT_LEN * 8);
    }
}
