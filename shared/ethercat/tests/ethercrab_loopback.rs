//! ethercrab 0.7's real start-up and cyclic exchange against software ESCs, in process: no
//! network, no privileges. The SII identity, the mailbox SyncManagers, PRE-OP -> SAFE-OP -> OP,
//! PDI sizing over CoE (0x1C12/0x1C13 and the mappings), the master's CoE steps
//! (`rtmaster_ethercat::setup`), SDO aborts and the LRW working counter are ethercrab's own
//! code paths against our ESCs' mailbox and SDO server.

use ethercrab::error::{Error, MailboxError};
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, SubDeviceGroup, Timeouts};
use rtmaster_config::Config;
use rtmaster_ethercat::clock::monotonic_ns;
use rtmaster_ethercat::device;
use rtmaster_ethercat::esc::{AlOwner, Esc, LinePosition};
use rtmaster_ethercat::line::Line;
use rtmaster_ethercat::loopback::Loopback;
use rtmaster_ethercat::pdo::{CstInputs, CstOutputs, INPUT_LEN, OUTPUT_LEN, PdoLayout};
use rtmaster_ethercat::pdu::{Pump, run_until};
use rtmaster_ethercat::setup::{self, Assignment};
use std::time::Duration;

const MAX_SUBDEVICES: usize = 8;
const MAX_PDI: usize = 256;

fn line(cfg: &Config) -> Line {
    let n = cfg.joint_count();
    Line::new(
        (0..n)
            .map(|i| {
                Esc::new(
                    device::joint_sii(cfg, i).unwrap().image(),
                    LinePosition {
                        index: i as u16,
                        last: i + 1 == n,
                    },
                    AlOwner::Emulated,
                )
                .with_coe(device::joint_dictionary(cfg, i).unwrap())
            })
            .collect(),
    )
}

/// Room for 16 frames in flight of up to 1100 bytes each.
type Storage = PduStorage<16, { PduStorage::element_size(1100) }>;
/// What ethercrab's init returns: the SubDevices found, in PRE-OP.
type PreOpGroup = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI>;

/// A MainDevice on `storage` and the pump between it and a line of `cfg`'s joints.
fn main_device<'sto>(
    storage: &'sto Storage,
    cfg: &Config,
) -> (MainDevice<'sto>, Pump<'sto, Loopback>) {
    let (tx, rx, pdu_loop) = storage.try_split().expect("split once");
    let timeouts = Timeouts {
        pdu: Duration::from_millis(50),
        ..Default::default()
    };
    let md = MainDevice::new(pdu_loop, timeouts, MainDeviceConfig::default());
    (md, Pump::new(tx, rx, Loopback::new(line(cfg))))
}

/// 20 s from now: the bound on start-up and on the CoE steps.
fn start_up_deadline() -> u64 {
    monotonic_ns() + 20_000_000_000
}

/// `fut`'s value: it completes before `deadline` and succeeds, or the test fails naming `what`.
fn complete<T, E: std::fmt::Debug>(
    pump: &mut Pump<Loopback>,
    fut: impl Future<Output = Result<T, E>>,
    deadline: u64,
    what: &str,
) -> T {
    match run_until(pump, fut, deadline) {
        Some(Ok(v)) => v,
        Some(Err(e)) => panic!("{what}: {e:?}"),
        None => panic!("{what}: not within the deadline"),
    }
}

/// 1 s from now: the bound on one exchange.
fn in_one_second() -> u64 {
    monotonic_ns() + 1_000_000_000
}

/// ethercrab's own start-up (SII, mailbox, PDI sizing over CoE) up to PRE-OP.
fn init(md: &MainDevice, pump: &mut Pump<Loopback>, deadline: u64) -> PreOpGroup {
    let fut = md.init_single_group::<MAX_SUBDEVICES, MAX_PDI>(monotonic_ns);
    complete(pump, fut, deadline, "init")
}

#[test]
fn ethercrab_brings_software_escs_to_op_and_exchanges_cst_process_data() {
    let cfg = Config::default_config();
    let n = cfg.joint_count();
    let storage = Storage::new();
    let (md, mut pump) = main_device(&storage, &cfg);
    let deadline = start_up_deadline();

    let group = init(&md, &mut pump, deadline);
    assert_eq!(group.len(), n);
    for (i, sd) in group.iter(&md).enumerate() {
        let id = sd.identity();
        let want = device::expected_identity(&cfg, i).unwrap();
        assert_eq!(
            (id.vendor_id, id.product_id, id.revision, id.serial),
            (
                want.vendor_id,
                want.product_code,
                want.revision,
                want.serial
            ),
            "SII identity of SubDevice {i}"
        );
        assert_eq!(sd.name(), cfg.joint_names().nth(i).unwrap());
        assert_eq!(sd.configured_address(), 0x1000 + i as u16);
    }
    for e in &pump.wire.line.escs {
        assert_eq!(e.al_status(), (2, 0), "PRE-OP after init");
    }

    let group = complete(&mut pump, group.into_op(&md), deadline, "into_op");
    for e in &pump.wire.line.escs {
        assert_eq!(e.al_status(), (8, 0), "OP");
    }
    for sd in group.iter(&md) {
        assert_eq!(
            sd.inputs_raw().len(),
            INPUT_LEN,
            "input size over CoE (0x1C13, 0x1A00)"
        );
        assert_eq!(
            sd.outputs_raw().len(),
            OUTPUT_LEN,
            "output size over CoE (0x1C12, 0x1600)"
        );
    }

    for cycle in 0..3i32 {
        for (i, e) in pump.wire.line.escs.iter_mut().enumerate() {
            let mut b = [0u8; INPUT_LEN];
            CstInputs {
                statusword: 0x0237,
                mode_display: 10,
                position_actual_inc: 1000 * i as i32 + cycle,
                velocity_actual_inc_s: -(i as i32),
                torque_actual_inc: 7,
                error_code: 0,
                cycle_echo: cycle as u16 + 1,
            }
            .write(&mut b);
            e.set_inputs(&b);
        }
        for (i, sd) in group.iter(&md).enumerate() {
            CstOutputs {
                controlword: 0x000F,
                modes_of_operation: 10,
                target_torque_inc: 100 * i as i32 - cycle,
                cycle_counter: cycle as u16 + 2,
            }
            .write(&mut sd.outputs_raw_mut());
        }
        let r = complete(&mut pump, group.tx_rx(&md), in_one_second(), "tx_rx");
        assert_eq!(r.working_counter, 3 * n as u16, "LRW: 3 per SubDevice");
        for (i, sd) in group.iter(&md).enumerate() {
            let got = CstInputs::read(&sd.inputs_raw());
            assert_eq!(got.position_actual_inc, 1000 * i as i32 + cycle);
            assert_eq!(got.velocity_actual_inc_s, -(i as i32));
            assert_eq!(got.cycle_echo, cycle as u16 + 1);
        }
        for (i, e) in pump.wire.line.escs.iter().enumerate() {
            let o = CstOutputs::read(e.outputs().unwrap());
            assert_eq!(o.target_torque_inc, 100 * i as i32 - cycle);
            assert_eq!((o.controlword, o.modes_of_operation), (0x000F, 10));
            assert_eq!(o.cycle_counter, cycle as u16 + 2);
        }
    }
    assert_eq!(pump.counters.late_or_unknown, 0);
}

#[test]
fn a_late_reply_is_counted_and_the_exchange_goes_on() {
    let cfg = Config::default_config();
    let storage = Storage::new();
    let (md, mut pump) = main_device(&storage, &cfg);
    let deadline = start_up_deadline();
    let group = init(&md, &mut pump, deadline);
    let group = complete(&mut pump, group.into_op(&md), deadline, "into_op");
    // The reply is held back past our deadline: the exchange gives up (None), its slot is freed.
    pump.wire.hold = true;
    let r = run_until(&mut pump, group.tx_rx(&md), monotonic_ns() + 2_000_000);
    assert!(r.is_none(), "no reply within 2 ms");
    // It arrives now, late: counted, and the next exchange works (ethercrab's stock loop would
    // have ended here for good, issue #293).
    pump.wire.release();
    for _ in 0..3 {
        let r = complete(&mut pump, group.tx_rx(&md), in_one_second(), "tx_rx");
        assert_eq!(r.working_counter, 3 * cfg.joint_count() as u16);
    }
    assert_eq!(pump.counters.late_or_unknown, 1);
}

#[test]
fn the_masters_coe_steps_read_identity_and_mapping_and_assign_pdos() {
    let cfg = Config::default_config();
    let n = cfg.joint_count();
    let storage = Storage::new();
    let (md, mut pump) = main_device(&storage, &cfg);
    let deadline = start_up_deadline();
    let group = init(&md, &mut pump, deadline);
    for (i, sd) in group.iter(&md).enumerate() {
        // Joint 0 keeps its default assignment; the others get the CST PDOs without the echo.
        let assign = if i == 0 {
            Assignment::default()
        } else {
            Assignment {
                rx: &[0x1601],
                tx: &[0x1A01],
            }
        };
        let c = complete(
            &mut pump,
            setup::configure(&sd, assign),
            deadline,
            "CoE steps",
        );
        let want = device::expected_identity(&cfg, i).unwrap();
        assert_eq!(c.identity, want, "0x1018 of SubDevice {i}");
        let name = cfg.joint_names().nth(i).unwrap();
        assert_eq!(
            c.device_name,
            format!("rtmaster CST joint drive {name}"),
            "0x1008, a normal upload"
        );
        if i == 0 {
            assert_eq!(
                (c.rx_pdos.as_slice(), c.tx_pdos.as_slice()),
                (&[0x1600][..], &[0x1A00][..])
            );
            assert_eq!(c.layout, PdoLayout::rtmaster());
        } else {
            assert_eq!(
                (c.rx_pdos.as_slice(), c.tx_pdos.as_slice()),
                (&[0x1601][..], &[0x1A01][..])
            );
            assert_eq!(c.layout, PdoLayout::cst());
        }
        assert!(!c.mode_by_sdo, "both RxPDOs map 0x6060");
    }
    // Unknown objects, subindices and wrong sizes come back as SDO aborts, named.
    {
        let sd = group.iter(&md).next().unwrap();
        let code = |r: Result<(), Error>| match r {
            Err(Error::Mailbox(MailboxError::Aborted { code, .. })) => u32::from(code),
            other => panic!("not an abort: {other:?}"),
        };
        let r = run_until(
            &mut pump,
            async { sd.sdo_read::<u32>(0x1234, 0).await.map(|_| ()) },
            deadline,
        )
        .unwrap();
        assert_eq!(code(r), 0x0602_0000, "object does not exist");
        let r = run_until(
            &mut pump,
            async { sd.sdo_read::<u32>(0x1018, 7).await.map(|_| ()) },
            deadline,
        )
        .unwrap();
        assert_eq!(code(r), 0x0609_0011, "subindex does not exist");
        let r = run_until(&mut pump, sd.sdo_write(0x6040, 0, 5u32), deadline).unwrap();
        assert_eq!(code(r), 0x0607_0010, "length does not match");
        // The mailbox still works after the aborts.
        let v = complete(
            &mut pump,
            sd.sdo_read::<u32>(0x1000, 0),
            deadline,
            "sdo_read",
        );
        assert_eq!(v, device::DEVICE_TYPE);
    }
    // ethercrab sizes the process data over CoE from the assignments just written.
    let group = complete(&mut pump, group.into_op(&md), deadline, "into_op");
    let cst = PdoLayout::cst();
    for (i, sd) in group.iter(&md).enumerate() {
        let want = if i == 0 {
            (INPUT_LEN, OUTPUT_LEN)
        } else {
            (cst.input_len, cst.output_len)
        };
        assert_eq!(
            (sd.inputs_raw().len(), sd.outputs_raw().len()),
            want,
            "SubDevice {i}"
        );
    }
    for (i, e) in pump.wire.line.escs.iter_mut().enumerate() {
        let l = e.pdo_layout().unwrap();
        let mut b = [0u8; 64];
        CstInputs {
            position_actual_inc: 10 + i as i32,
            cycle_echo: 3,
            ..Default::default()
        }
        .write_layout(&l, &mut b);
        e.set_inputs(&b[..l.input_len]);
    }
    for (i, sd) in group.iter(&md).enumerate() {
        let l = if i == 0 { PdoLayout::rtmaster() } else { cst };
        CstOutputs {
            target_torque_inc: -(i as i32),
            cycle_counter: 4,
            ..Default::default()
        }
        .write_layout(&l, &mut sd.outputs_raw_mut());
    }
    let r = complete(&mut pump, group.tx_rx(&md), deadline, "tx_rx");
    assert_eq!(r.working_counter, 3 * n as u16);
    for (i, sd) in group.iter(&md).enumerate() {
        let l = if i == 0 { PdoLayout::rtmaster() } else { cst };
        let got = CstInputs::read_layout(&l, &sd.inputs_raw());
        assert_eq!(got.position_actual_inc, 10 + i as i32);
        assert_eq!(
            got.cycle_echo,
            if i == 0 { 3 } else { 0 },
            "only 0x1A00 maps the echo"
        );
    }
    for (i, e) in pump.wire.line.escs.iter().enumerate() {
        let o = CstOutputs::read_layout(&e.pdo_layout().unwrap(), e.outputs().unwrap());
        assert_eq!(o.target_torque_inc, -(i as i32));
        assert_eq!(o.cycle_counter, if i == 0 { 4 } else { 0 });
    }
    assert_eq!(pump.counters.late_or_unknown, 0);
}
