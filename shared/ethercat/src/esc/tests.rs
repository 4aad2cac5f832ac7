//! Checks against facts of the EtherCAT specification (ETG.1000.4 §5.4 working counter rules,
//! §6 registers) and of ETG.2010 (SII), on a line of software ESCs.

use super::*;
use crate::device;
use crate::line::Line;
use crate::wire::{self, FrameBuilder, address};
use rtmaster_config::Config;

fn line(n: usize) -> Line {
    let cfg = Config::default_config();
    let escs = (0..n)
        .map(|i| {
            let sii = device::joint_sii(&cfg, i).unwrap().image();
            Esc::new(
                sii,
                LinePosition {
                    index: i as u16,
                    last: i + 1 == n,
                },
                AlOwner::Emulated,
            )
        })
        .collect();
    Line::new(escs)
}

/// Send one datagram through the line; (data, wkc, adp) as it comes back.
fn one(l: &mut Line, cmd: Cmd, adp: u16, ado: u16, data: &[u8]) -> (Vec<u8>, u16, u16) {
    let mut buf = [0u8; 256];
    let mut b = FrameBuilder::new(&mut buf, [0xff; 6], [0x10; 6]);
    b.push(cmd, 1, address(adp, ado), data).unwrap();
    let n = b.finish();
    l.process(&mut buf[..n]).unwrap();
    assert_eq!(buf[6], 0x12, "U/L bit set on the way back");
    let d = &wire::datagrams(&buf[..n]).unwrap()[0];
    (d.data.clone(), d.wkc, d.adp)
}

fn logical(l: &mut Line, cmd: Cmd, addr: u32, data: &[u8]) -> (Vec<u8>, u16) {
    let mut buf = [0u8; 256];
    let mut b = FrameBuilder::new(&mut buf, [0xff; 6], [0x10; 6]);
    b.push(cmd, 2, addr, data).unwrap();
    let n = b.finish();
    l.process(&mut buf[..n]).unwrap();
    let d = &wire::datagrams(&buf[..n]).unwrap()[0];
    (d.data.clone(), d.wkc)
}

fn addressed(l: &mut Line) {
    for i in 0..l.escs.len() as u16 {
        // APWR with position -i (the master sends 0 - i: each device increments on the way).
        let (_, wkc, _) = one(
            l,
            Cmd::Apwr,
            0u16.wrapping_sub(i),
            0x0010,
            &(0x1000 + i).to_le_bytes(),
        );
        assert_eq!(
            wkc, 1,
            "exactly the device at position {i} takes its address"
        );
    }
}

#[test]
fn broadcast_read_counts_every_device_and_ors_the_data() {
    let mut l = line(3);
    let (_, wkc, adp) = one(&mut l, Cmd::Brd, 0, regs::TYPE, &[0]);
    assert_eq!(wkc, 3, "BRD: +1 per device");
    assert_eq!(adp, 3, "each device increments the position field");
    // AL status of INIT (1) everywhere; one device in PRE-OP (2) ORs to 3.
    addressed(&mut l);
    one(&mut l, Cmd::Fpwr, 0x1001, regs::AL_CONTROL, &[2, 0]);
    let (d, wkc, _) = one(&mut l, Cmd::Brd, 0, regs::AL_STATUS, &[0, 0]);
    assert_eq!((d[0], wkc), (1 | 2, 3));
}

#[test]
fn position_and_station_addressing_reach_one_device() {
    let mut l = line(3);
    addressed(&mut l);
    for (i, e) in l.escs.iter().enumerate() {
        assert_eq!(e.station_address(), 0x1000 + i as u16);
    }
    let (d, wkc, _) = one(&mut l, Cmd::Fprd, 0x1002, regs::STATION_ADDRESS, &[0, 0]);
    assert_eq!((u16::from_le_bytes([d[0], d[1]]), wkc), (0x1002, 1));
    let (_, wkc, _) = one(&mut l, Cmd::Fprd, 0x2000, regs::STATION_ADDRESS, &[0, 0]);
    assert_eq!(wkc, 0, "no device has station 0x2000");
    // APRD at position 1 (sent as 0xFFFF).
    let (d, wkc, _) = one(&mut l, Cmd::Aprd, 0xFFFF, regs::STATION_ADDRESS, &[0, 0]);
    assert_eq!((u16::from_le_bytes([d[0], d[1]]), wkc), (0x1001, 1));
}

#[test]
fn read_write_commands_count_three_and_return_the_old_value() {
    let mut l = line(3);
    addressed(&mut l);
    let (d, wkc, _) = one(&mut l, Cmd::Fprw, 0x1001, 0x0600, &[0xAA, 0xBB]);
    assert_eq!((d, wkc), (vec![0, 0], 3), "FPRW: read 1 + write 2");
    let (d, wkc, _) = one(&mut l, Cmd::Fprd, 0x1001, 0x0600, &[0, 0]);
    assert_eq!((d, wkc), (vec![0xAA, 0xBB], 1));
    let (_, wkc, _) = one(&mut l, Cmd::Brw, 0, 0x0610, &[1, 2]);
    assert_eq!(wkc, 9, "BRW: 3 per device");
    let (_, wkc, _) = one(&mut l, Cmd::Bwr, 0, 0x0620, &[1]);
    assert_eq!(wkc, 3, "BWR: +1 per device");
}

#[test]
fn frmw_reads_at_the_addressed_device_and_writes_at_the_others() {
    let mut l = line(3);
    addressed(&mut l);
    one(&mut l, Cmd::Fpwr, 0x1000, 0x0600, &[7, 7]);
    let (d, wkc, _) = one(&mut l, Cmd::Frmw, 0x1000, 0x0600, &[0, 0]);
    assert_eq!(
        (d, wkc),
        (vec![7, 7], 3),
        "1 read + 1 write per other device"
    );
    for e in &l.escs {
        assert_eq!(&e.memory()[0x0600..0x0602], &[7, 7]);
    }
}

#[test]
fn the_dc_block_does_not_exist_so_its_accesses_are_not_counted() {
    let mut l = line(2);
    // ethercrab's latch `BWR 0x0900` expects the number of DC devices: 0 here.
    let (_, wkc, _) = one(&mut l, Cmd::Bwr, 0, regs::DC_FIRST, &[0; 4]);
    assert_eq!(wkc, 0);
    let (_, wkc, _) = one(&mut l, Cmd::Brd, 0, regs::SUPPORT_FLAGS, &[0, 0]);
    assert_eq!(wkc, 2);
    assert_eq!(
        l.escs[0].memory()[usize::from(regs::SUPPORT_FLAGS)] & 0x04,
        0,
        "no DC"
    );
}

#[test]
fn dl_status_describes_a_line() {
    let l = line(3);
    let dl = |e: &Esc| u16::from_le_bytes([e.memory()[0x110], e.memory()[0x111]]);
    for e in &l.escs[..2] {
        assert_eq!(dl(e) & 0x00F0, 0x0030, "ports 0 and 1 linked");
    }
    assert_eq!(
        dl(&l.escs[2]) & 0x00F0,
        0x0010,
        "the last device: port 0 only"
    );
}

#[test]
fn sii_reads_return_the_image_eight_bytes_at_a_time() {
    let mut l = line(2);
    addressed(&mut l);
    let image = l.escs[1].sii.clone();
    // Read request: control = read (bit 8), word address 0x0008 (vendor id).
    let (_, wkc, _) = one(
        &mut l,
        Cmd::Fpwr,
        0x1001,
        regs::SII_CONTROL,
        &[0, 1, 8, 0, 0, 0],
    );
    assert_eq!(wkc, 1);
    let (c, _, _) = one(&mut l, Cmd::Fprd, 0x1001, regs::SII_CONTROL, &[0, 0]);
    let control = u16::from_le_bytes([c[0], c[1]]);
    assert_eq!(control & sii_control::BUSY, 0, "never busy");
    assert_ne!(control & sii_control::READ_8_BYTES, 0, "8-byte reads");
    let (d, wkc, _) = one(&mut l, Cmd::Fprd, 0x1001, regs::SII_DATA, &[0; 8]);
    assert_eq!((d.as_slice(), wkc), (&image[16..24], 1));
    assert_eq!(
        u32::from_le_bytes([d[0], d[1], d[2], d[3]]),
        device::VENDOR_ID
    );
}

#[test]
fn al_control_walks_and_refuses_with_a_status_code() {
    let mut l = line(1);
    addressed(&mut l);
    one(&mut l, Cmd::Fpwr, 0x1000, regs::AL_CONTROL, &[8, 0]); // INIT -> OP: not allowed
    let (d, _, _) = one(&mut l, Cmd::Fprd, 0x1000, regs::AL_STATUS, &[0; 6]);
    assert_eq!(d[0], 1 | AL_ERROR_FLAG, "INIT + error");
    assert_eq!(
        u16::from_le_bytes([d[4], d[5]]),
        0x0011,
        "invalid requested state change"
    );
    // Acknowledge and request PRE-OP.
    one(&mut l, Cmd::Fpwr, 0x1000, regs::AL_CONTROL, &[0x12, 0]);
    assert_eq!(l.escs[0].al_status(), (2, 0));
}

/// Configure SM0/SM1 and FMMU0/1 of device `i` as ethercrab's EEPROM path does (FMMU index = SM
/// index): outputs at `out_log`, inputs at `in_log`.
fn map_process_data(l: &mut Line, i: u16, in_log: u32, out_log: u32) {
    use crate::pdo::{INPUT_LEN, OUTPUT_LEN};
    let st = 0x1000 + i;
    let sm = |start: u16, len: usize, control: u8| {
        let mut b = [0u8; 8];
        b[0..2].copy_from_slice(&start.to_le_bytes());
        b[2..4].copy_from_slice(&(len as u16).to_le_bytes());
        b[4] = control;
        b[6] = 1;
        b
    };
    let fmmu = |log: u32, len: usize, phys: u16, read: bool| {
        let mut b = [0u8; 16];
        b[0..4].copy_from_slice(&log.to_le_bytes());
        b[4..6].copy_from_slice(&(len as u16).to_le_bytes());
        b[7] = 7;
        b[8..10].copy_from_slice(&phys.to_le_bytes());
        b[11] = if read { 1 } else { 2 };
        b[12] = 1;
        b
    };
    let s0 = sm(
        device::OUTPUTS_START,
        OUTPUT_LEN,
        device::SM_OUTPUTS_CONTROL,
    );
    let s1 = sm(device::INPUTS_START, INPUT_LEN, device::SM_INPUTS_CONTROL);
    let f0 = fmmu(out_log, OUTPUT_LEN, device::OUTPUTS_START, false);
    let f1 = fmmu(in_log, INPUT_LEN, device::INPUTS_START, true);
    assert_eq!(one(l, Cmd::Fpwr, st, 0x0800, &s0).1, 1);
    assert_eq!(one(l, Cmd::Fpwr, st, 0x0808, &s1).1, 1);
    assert_eq!(one(l, Cmd::Fpwr, st, 0x0600, &f0).1, 1);
    assert_eq!(one(l, Cmd::Fpwr, st, 0x0610, &f1).1, 1);
}

#[test]
fn lrw_through_the_fmmus_counts_three_per_device_and_moves_both_ways() {
    use crate::pdo::{INPUT_LEN, OUTPUT_LEN};
    let mut l = line(2);
    addressed(&mut l);
    // ethercrab's layout: all inputs first, then all outputs (IIOO).
    let n = 2u32;
    for i in 0..2u16 {
        let in_log = u32::from(i) * INPUT_LEN as u32;
        let out_log = n * INPUT_LEN as u32 + u32::from(i) * OUTPUT_LEN as u32;
        map_process_data(&mut l, i, in_log, out_log);
    }
    for (i, e) in l.escs.iter_mut().enumerate() {
        e.set_inputs(&[i as u8 + 1; INPUT_LEN]);
    }
    let total = 2 * (INPUT_LEN + OUTPUT_LEN);
    let mut pdi = vec![0u8; total];
    pdi[2 * INPUT_LEN..2 * INPUT_LEN + OUTPUT_LEN].fill(0xA1);
    pdi[2 * INPUT_LEN + OUTPUT_LEN..].fill(0xB2);
    let (back, wkc) = logical(&mut l, Cmd::Lrw, 0, &pdi);
    assert_eq!(
        wkc,
        2 * 3,
        "LRW: +1 input FMMU read, +2 output FMMU write, per device"
    );
    assert!(back[..INPUT_LEN].iter().all(|&b| b == 1));
    assert!(back[INPUT_LEN..2 * INPUT_LEN].iter().all(|&b| b == 2));
    assert_eq!(l.escs[0].outputs().unwrap(), &[0xA1; OUTPUT_LEN]);
    assert_eq!(l.escs[1].outputs().unwrap(), &[0xB2; OUTPUT_LEN]);
    assert!(l.escs[0].take_outputs_written());
    assert!(!l.escs[0].take_outputs_written(), "once per write");
    let (_, wkc) = logical(&mut l, Cmd::Lrd, 0, &pdi);
    assert_eq!(wkc, 2, "LRD: +1 per device with an input FMMU hit");
    let (_, wkc) = logical(&mut l, Cmd::Lwr, 0, &pdi);
    assert_eq!(wkc, 4, "LWR: +1 per device with an output FMMU hit");
    let (_, wkc) = logical(&mut l, Cmd::Lrw, 0x1_0000, &pdi);
    assert_eq!(wkc, 0, "no FMMU maps that logical range");
}

#[test]
fn a_silent_esc_leaves_the_frame_untouched() {
    let mut l = line(2);
    addressed(&mut l);
    l.escs[1].silent = true;
    let (_, wkc, _) = one(&mut l, Cmd::Brd, 0, regs::TYPE, &[0]);
    assert_eq!(wkc, 1);
}

/// Configure the two mailbox SyncManagers of device `i` as the SII declares them (ethercrab
/// does so in INIT, `configure_mailbox_sms`).
fn configure_mailboxes(l: &mut Line, i: u16) {
    let st = 0x1000 + i;
    for (n, start, control) in [
        (
            0u16,
            device::MAILBOX_RECEIVE_START,
            device::SM_MAILBOX_RECEIVE_CONTROL,
        ),
        (
            1,
            device::MAILBOX_SEND_START,
            device::SM_MAILBOX_SEND_CONTROL,
        ),
    ] {
        let mut b = [0u8; 8];
        b[0..2].copy_from_slice(&start.to_le_bytes());
        b[2..4].copy_from_slice(&device::MAILBOX_SIZE.to_le_bytes());
        b[4] = control;
        b[6] = 1;
        assert_eq!(one(l, Cmd::Fpwr, st, 0x0800 + 8 * n, &b).1, 1);
    }
}

fn line_with_coe(n: usize) -> Line {
    let cfg = Config::default_config();
    let mut l = line(n);
    l.escs = l
        .escs
        .drain(..)
        .enumerate()
        .map(|(i, e)| e.with_coe(device::joint_dictionary(&cfg, i).unwrap()))
        .collect();
    l
}

const MBX_FULL: u8 = 1 << 3;

#[test]
fn mailbox_sync_managers_gate_the_buffers_by_their_full_flag() {
    let mut l = line_with_coe(2);
    addressed(&mut l);
    configure_mailboxes(&mut l, 1);
    let st = 0x1001;
    let status = |l: &mut Line, sm: u16| one(l, Cmd::Fprd, st, 0x0805 + 8 * sm, &[0]).0[0];
    let (rx, tx, size) = (
        device::MAILBOX_RECEIVE_START,
        device::MAILBOX_SEND_START,
        usize::from(device::MAILBOX_SIZE),
    );
    assert_eq!(status(&mut l, 1) & MBX_FULL, 0, "send mailbox empty");
    // Reading an empty send mailbox is refused: no working counter.
    assert_eq!(one(&mut l, Cmd::Fprd, st, tx, &vec![0; size]).1, 0);
    // An SDO upload of 0x1018:02 (product code), the whole mailbox written at once.
    let mut req = vec![0u8; size];
    crate::coe::upload_request(1, 0x1018, 2, &mut req);
    assert_eq!(one(&mut l, Cmd::Fpwr, st, rx, &req).1, 1);
    assert_eq!(l.escs[1].counters.mailbox_requests, 1, "served at once");
    assert_eq!(
        status(&mut l, 0) & MBX_FULL,
        0,
        "the firmware took the request"
    );
    assert_eq!(status(&mut l, 1) & MBX_FULL, MBX_FULL, "the response waits");
    // A second request while the response waits is taken, but not served until it is read.
    assert_eq!(one(&mut l, Cmd::Fpwr, st, rx, &req).1, 1);
    assert_eq!(
        status(&mut l, 0) & MBX_FULL,
        MBX_FULL,
        "receive mailbox full"
    );
    assert_eq!(
        one(&mut l, Cmd::Fpwr, st, rx, &req).1,
        0,
        "a write into a full mailbox is refused"
    );
    let (resp, wkc, _) = one(&mut l, Cmd::Fprd, st, tx, &vec![0; size]);
    assert_eq!(wkc, 1);
    assert_eq!(resp[5] & 0x0F, 3, "a CoE reply");
    assert_eq!(&resp[8..12], &[0x43, 0x18, 0x10, 0x02]);
    assert_eq!(
        u32::from_le_bytes(resp[12..16].try_into().unwrap()),
        device::PRODUCT_CODE
    );
    // Reading its last byte emptied it, and the waiting request was served into it.
    assert_eq!(l.escs[1].counters.mailbox_requests, 2);
    assert_eq!(status(&mut l, 0) & MBX_FULL, 0);
    let (again, wkc, _) = one(&mut l, Cmd::Fprd, st, tx, &vec![0; size]);
    assert_eq!(wkc, 1);
    assert_eq!(
        again[5] >> 4,
        (resp[5] >> 4) % 7 + 1,
        "the device's next mailbox counter"
    );
    // Device 0's mailboxes are not configured: the same write is plain memory there.
    assert_eq!(l.escs[0].counters.mailbox_requests, 0);
}

#[test]
fn a_pdo_assignment_over_coe_changes_the_process_data_layout() {
    let mut l = line_with_coe(1);
    addressed(&mut l);
    configure_mailboxes(&mut l, 0);
    l.escs[0].set_al_status(2, 0); // PRE-OP
    assert_eq!(
        l.escs[0].pdo_layout(),
        Some(crate::pdo::PdoLayout::rtmaster())
    );
    let size = usize::from(device::MAILBOX_SIZE);
    let sdo = |l: &mut Line, index: u16, sub: u8, v: &[u8]| {
        let mut req = vec![0u8; size];
        crate::coe::expedited_download_request(1, index, sub, v, &mut req);
        assert_eq!(
            one(l, Cmd::Fpwr, 0x1000, device::MAILBOX_RECEIVE_START, &req).1,
            1
        );
        let (resp, wkc, _) = one(
            l,
            Cmd::Fprd,
            0x1000,
            device::MAILBOX_SEND_START,
            &vec![0; size],
        );
        assert_eq!(
            (wkc, resp[8]),
            (1, 0x60),
            "download response for 0x{index:04X}:{sub}"
        );
    };
    for (index, pdo) in [(0x1C12u16, 0x1601u16), (0x1C13, 0x1A01)] {
        sdo(&mut l, index, 0, &[0]);
        sdo(&mut l, index, 1, &pdo.to_le_bytes());
        sdo(&mut l, index, 0, &[1]);
    }
    assert_eq!(l.escs[0].pdo_layout(), Some(crate::pdo::PdoLayout::cst()));
}
