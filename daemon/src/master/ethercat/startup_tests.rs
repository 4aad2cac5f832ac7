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
