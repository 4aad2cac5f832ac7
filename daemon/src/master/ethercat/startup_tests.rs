//! The transport's start-up against software ESCs in process (`rtmaster_ethercat::loopback`):
//! the CoE steps, the identity checks and the layout each joint is driven with. Deterministic:
//! no network, no timing.

use super::*;
use rtmaster_ethercat::coe::{self, ObjectDictionary};
use rtmaster_ethercat::esc::{AlOwner, Esc, LinePosition};
use rtmaster_ethercat::line::Line;
use rtmaster_ethercat::loopback::Loopback;
use rtmaster_ethercat::sii::SiiDescription;

/// A line of the configuration's drives, each changed by `edit` first.
fn wire(
    cfg: &Config,
    edit: impl Fn(usize, &mut SiiDescription, &mut ObjectDictionary),
) -> Loopback {
    let n = cfg.joint_count();
    Loopback::new(Line::new(
        (0..n)
            .map(|i| {
                let mut sii = device::joint_sii(cfg, i).unwrap();
                let mut od = device::joint_dictionary(cfg, i).unwrap();
                edit(i, &mut sii, &mut od);
                let at = LinePosition {
                    index: i as u16,
                    last: i + 1 == n,
                };
                Esc::new(sii.image(), at, AlOwner::Emulated).with_coe(od)
            })
            .collect(),
    ))
}

fn start<'a>(
    cfg: &Config,
    w: Loopback,
    board: &'a Board,
) -> Result<EthercatBus<'a, Loopback>, String> {
    EthercatBus::start(cfg, ClockMode::Lockstep, w, "loopback", board).map_err(|e| e.0)
}

#[test]
fn start_up_reads_each_drives_mapping_over_coe() {
    let cfg = Config::default_config();
    let board = Board::default();
    let bus = start(&cfg, wire(&cfg, |_, _, _| {}), &board).expect("start-up");
    for j in 0..cfg.joint_count() {
        assert_eq!(bus.layouts[j], PdoLayout::rtmaster(), "joint {j}");
        assert_eq!(board.joints[j].identity.load(Relaxed), identity::OK);
    }
    assert!(board.identity_errors.lock().unwrap().is_empty());
    // ethercrab's image: every drive's inputs, then every drive's outputs.
    assert_eq!(bus.inputs_len, cfg.joint_count() * pdo::INPUT_LEN);
    assert_eq!(bus.input_at[2], 2 * pdo::INPUT_LEN);
}

#[test]
fn drives_without_the_echo_are_driven_with_the_cst_layout() {
    let cfg = Config::default_config();
    let board = Board::default();
    let w = wire(&cfg, |_, sii, od| device::without_echo(sii, od));
    let bus = start(&cfg, w, &board).expect("start-up");
    let cst = PdoLayout::cst();
    for j in 0..cfg.joint_count() {
        assert_eq!(bus.layouts[j], cst, "joint {j}");
        assert!(!bus.layouts[j].has_echo());
    }
    assert_eq!(bus.inputs_len, cfg.joint_count() * cst.input_len);
}

#[test]
fn a_coe_identity_that_differs_from_the_sii_is_refused_by_name() {
    let cfg = Config::default_config();
    let board = Board::default();
    // Joint 3's firmware reports another product code than its SII does.
    let w = wire(&cfg, |i, _, od| {
        if i == 3 {
            od.array_u32(
                0x1018,
                coe::Access::ReadOnly,
                &[device::VENDOR_ID, 0xBAD, 1, 4],
            );
        }
    });
    let _bus = start(&cfg, w, &board).expect("start-up goes on; the loop refuses the joint");
    let errors = board.identity_errors.lock().unwrap().clone();
    assert_eq!(errors.len(), 1, "{errors:?}");
    let name = cfg.joint_names().nth(3).unwrap();
    assert!(
        errors[0].starts_with(&format!(
            "joint {name}: CoE 0x1018 product_code is 0x00000BAD on SubDevice 3 (0x1003)"
        )),
        "{}",
        errors[0]
    );
    assert_eq!(board.joints[3].identity.load(Relaxed), identity::MISMATCH);
    assert_eq!(board.joints[2].identity.load(Relaxed), identity::OK);
}

#[test]
fn a_mapping_without_the_cst_objects_fails_start_up_naming_the_object() {
    let cfg = Config::default_config();
    let board = Board::default();
    // Joint 1's TxPDO 0x1A00 maps no position: the drive cannot be controlled.
    let w = wire(&cfg, |i, _, od| {
        if i == 1 {
            let entries: Vec<u32> = pdo::TXPDO
                .iter()
                .filter(|e| e.index != 0x6064)
                .map(coe::mapping_value)
                .collect();
            od.array_u32(0x1A00, coe::Access::ReadOnly, &entries);
        }
    });
    let e = start(&cfg, w, &board).err().expect("refused");
    let name = cfg.joint_names().nth(1).unwrap();
    assert!(
        e.contains(&format!(
            "joint {name}: PDOs [1600] / [1A00] do not carry the CST layout"
        )) && e.contains("0x6064:00 (position actual value) is not mapped"),
        "{e}"
    );
}

#[test]
fn a_configured_pdo_assignment_is_written_and_read_back() {
    let mut cfg = Config::default_config();
    cfg.bus.rx_pdos = vec![pdo::RXPDO_CST_INDEX];
    cfg.bus.tx_pdos = vec![pdo::TXPDO_CST_INDEX];
    let board = Board::default();
    let bus = start(&cfg, wire(&cfg, |_, _, _| {}), &board).expect("start-up");
    for j in 0..cfg.joint_count() {
        assert_eq!(bus.layouts[j], PdoLayout::cst(), "joint {j}");
    }
    // The drives hold it: their own dictionaries say so.
    for e in &bus.pump.wire.line.escs {
        let od = e.object_dictionary().unwrap();
        assert_eq!(
            (od.assigned(0x1C12), od.assigned(0x1C13)),
            (vec![0x1601], vec![0x1A01])
        );
    }
    // An assignment the drive refuses (no such PDO) fails start-up with the SDO abort.
    let mut bad = cfg.clone();
    bad.bus.rx_pdos = vec![0x1605];
    let e = start(&bad, wire(&bad, |_, _, _| {}), &Board::default())
        .err()
        .expect("refused");
    assert!(
        e.contains("CoE PDO assignment 0x1C12 = [1605]") && e.contains("0x06090030"),
        "{e}"
    );
}

#[test]
fn real_drives_identities_come_from_the_configuration() {
    let mut cfg = Config::default_config();
    let id = |product_code, revision| rtmaster_shared::config::DriveIdentity {
        vendor_id: 0x0000_0002,
        product_code,
        revision,
    };
    cfg.bus.drive_identity = vec![id(0x6002, None); cfg.joint_count()];
    // The software drives report what is configured (their serials and names are not checked).
    let board = Board::default();
    start(&cfg, wire(&cfg, |_, _, _| {}), &board).expect("start-up");
    assert!(board.identity_errors.lock().unwrap().is_empty());
    // A drive of another product is refused by name, from its SII first.
    let mut other = cfg.clone();
    other.bus.drive_identity[4] = id(0x6003, Some(7));
    let board = Board::default();
    let _bus = start(&other, wire(&cfg, |_, _, _| {}), &board).expect("start-up");
    let errors = board.identity_errors.lock().unwrap().clone();
    let name = cfg.joint_names().nth(4).unwrap();
    assert_eq!(
        errors,
        [format!(
            "joint {name}: SII product_code is 0x00006002 on SubDevice 4 (0x1004) but 0x00006003 \
             in the configuration"
        )]
    );
}

#[test]
fn a_drive_whose_rxpdo_lacks_the_mode_gets_cst_over_sdo() {
    let cfg = Config::default_config();
    let board = Board::default();
    // Every drive's 0x1600 maps no 0x6060: the master must write modes of operation itself.
    let w = wire(&cfg, |_, _, od| {
        let entries: Vec<u32> = pdo::RXPDO
            .iter()
            .filter(|e| e.index != 0x6060)
            .map(coe::mapping_value)
            .collect();
        od.array_u32(0x1600, coe::Access::ReadOnly, &entries);
    });
    let bus = start(&cfg, w, &board).expect("start-up");
    for (j, e) in bus.pump.wire.line.escs.iter().enumerate() {
        let od = e.object_dictionary().unwrap();
        assert_eq!(
            od.get(0x6060, 0).unwrap().value,
            [10],
            "0x6060 of drive {j}"
        );
        assert_eq!(bus.layouts[j].modes_of_operation, None);
        assert_eq!(bus.layouts[j].output_len, pdo::OUTPUT_LEN - 1);
    }
}

/// A drive without a mailbox (its SII declares none, process data on SM0/SM1): no CoE.
fn without_mailbox(sii: &mut SiiDescription) {
    use rtmaster_ethercat::sii::sm_type;
    sii.mailbox = None;
    sii.sync_managers
        .retain(|sm| matches!(sm.sm_type, sm_type::OUTPUTS | sm_type::INPUTS));
    sii.rxpdos[0].sm = 0;
    sii.txpdos[0].sm = 1;
}

#[test]
fn a_drive_without_coe_is_laid_out_from_its_sii() {
    let cfg = Config::default_config();
    let n = cfg.joint_count();
    for echo in [true, false] {
        let escs = (0..n)
            .map(|i| {
                let mut sii = device::joint_sii(&cfg, i).unwrap();
                let mut od = device::joint_dictionary(&cfg, i).unwrap();
                if !echo {
                    device::without_echo(&mut sii, &mut od);
                }
                without_mailbox(&mut sii);
                let at = LinePosition {
                    index: i as u16,
                    last: i + 1 == n,
                };
                Esc::new(sii.image(), at, AlOwner::Emulated)
            })
            .collect();
        let board = Board::default();
        let bus = start(&cfg, Loopback::new(Line::new(escs)), &board).expect("start-up");
        let want = if echo {
            PdoLayout::rtmaster()
        } else {
            PdoLayout::cst()
        };
        for j in 0..n {
            assert_eq!(bus.layouts[j], want, "joint {j}, echo {echo}");
        }
        assert!(board.identity_errors.lock().unwrap().is_empty());
    }
}
