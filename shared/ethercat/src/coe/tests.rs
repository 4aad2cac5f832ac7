//! The SDO server against ETG.1000.6's frame layouts (§5.6.2, Tables 35-41), byte by byte.

use super::*;
use crate::device;
use rtmaster_config::Config;

fn od() -> ObjectDictionary {
    device::joint_dictionary(&Config::default_config(), 0).unwrap()
}

/// Serve `req` (in PRE-OP if `pre_op`): the reply's mailbox header fields and body.
fn serve(od: &mut ObjectDictionary, req: &[u8], pre_op: bool) -> (u16, u8, Vec<u8>) {
    let mut mbx = [0u8; 128];
    mbx[..req.len()].copy_from_slice(req);
    let mut resp = [0u8; 128];
    let n = od.serve(&mbx, &mut resp, pre_op, 3);
    assert!(n >= MAILBOX_HEADER_LEN, "a reply");
    let len = u16::from_le_bytes([resp[0], resp[1]]);
    assert_eq!(
        usize::from(len) + MAILBOX_HEADER_LEN,
        n,
        "header length = body length"
    );
    assert_eq!(resp[5] >> 4, 3, "the device's counter");
    (len, resp[5] & 0x0F, resp[MAILBOX_HEADER_LEN..n].to_vec())
}

fn upload(od: &mut ObjectDictionary, index: u16, sub: u8) -> Vec<u8> {
    let mut r = [0u8; 16];
    upload_request(1, index, sub, &mut r);
    serve(od, &r, true).2
}

fn download(od: &mut ObjectDictionary, index: u16, sub: u8, data: &[u8], pre_op: bool) -> Vec<u8> {
    let mut r = [0u8; 128];
    let n = if data.len() <= 4 {
        expedited_download_request(1, index, sub, data, &mut r)
    } else {
        normal_download_request(1, index, sub, data, &mut r)
    };
    serve(od, &r[..n], pre_op).2
}

/// An abort's code, or None for any other reply.
fn aborted(body: &[u8]) -> Option<u32> {
    (body[1] >> 4 == 2 && body[2] == 0x80)
        .then(|| u32::from_le_bytes(body[6..10].try_into().unwrap()))
}

#[test]
fn expedited_upload_carries_up_to_four_bytes_with_their_size() {
    let mut od = od();
    let b = upload(&mut od, 0x1018, 1);
    // CoE header: SDO response (3); command 0x43 (upload, expedited, size indicated, 4 bytes).
    assert_eq!(&b[..6], &[0x00, 0x30, 0x43, 0x18, 0x10, 0x01]);
    assert_eq!(
        u32::from_le_bytes(b[6..10].try_into().unwrap()),
        device::VENDOR_ID
    );
    // UNSIGNED8 subindex 0: 3 bytes unused (size bits 0b11).
    let b = upload(&mut od, 0x1018, 0);
    assert_eq!((b[2], b[6]), (0x43 | 3 << 2, 4));
    // UNSIGNED16 assignment entry: 2 bytes unused.
    let b = upload(&mut od, 0x1C12, 1);
    assert_eq!(
        (b[2], u16::from_le_bytes([b[6], b[7]])),
        (0x43 | 2 << 2, 0x1600)
    );
}

#[test]
fn normal_upload_carries_the_complete_size_then_the_data() {
    let mut od = od();
    let mut r = [0u8; 16];
    upload_request(1, 0x1008, 0, &mut r);
    let (len, ty, b) = serve(&mut od, &r, false);
    assert_eq!(ty, mailbox_type::COE);
    let name = b"rtmaster CST joint drive r_hip_pitch";
    assert_eq!(b[2], 0x41, "upload, size indicated, not expedited");
    assert_eq!(
        u32::from_le_bytes(b[6..10].try_into().unwrap()) as usize,
        name.len()
    );
    assert_eq!(&b[10..], name);
    assert_eq!(usize::from(len), 10 + name.len());
}

#[test]
fn aborts_name_the_reason() {
    let mut od = od();
    assert_eq!(aborted(&upload(&mut od, 0x1234, 0)), Some(abort::NO_OBJECT));
    assert_eq!(
        aborted(&upload(&mut od, 0x1018, 9)),
        Some(abort::NO_SUBINDEX)
    );
    // The abort names the object: index and subindex echoed.
    let b = upload(&mut od, 0x1018, 9);
    assert_eq!((&b[3..5], b[5]), (&[0x18u8, 0x10][..], 9));
    // 0x6040 is UNSIGNED16: four bytes do not fit, one does not either.
    assert_eq!(
        aborted(&download(&mut od, 0x6040, 0, &[1, 2, 3, 4], true)),
        Some(abort::LENGTH_MISMATCH)
    );
    assert_eq!(
        aborted(&download(&mut od, 0x6040, 0, &[1], true)),
        Some(abort::LENGTH_MISMATCH)
    );
    assert_eq!(
        aborted(&download(&mut od, 0x1018, 1, &[0; 4], true)),
        Some(abort::READ_ONLY)
    );
    assert_eq!(
        aborted(&download(&mut od, 0x7000, 0, &[0], true)),
        Some(abort::NO_OBJECT)
    );
    // Complete access (bit 4) is not offered (the SII's CoE details say so).
    let mut r = [0u8; 16];
    upload_request(1, 0x1018, 0, &mut r);
    r[8] |= 0x10;
    assert_eq!(
        aborted(&serve(&mut od, &r, true).2),
        Some(abort::UNSUPPORTED_ACCESS)
    );
    // An upload segment request: no segmented transfer was started.
    r[8] = 0x60;
    assert_eq!(
        aborted(&serve(&mut od, &r, true).2),
        Some(abort::COMMAND_SPECIFIER)
    );
}

#[test]
fn downloads_expedited_and_normal_store_the_value() {
    let mut od = od();
    let b = download(&mut od, 0x6040, 0, &0x000Fu16.to_le_bytes(), false);
    assert_eq!(
        &b[..6],
        &[0x00, 0x30, 0x60, 0x40, 0x60, 0x00],
        "download response"
    );
    assert_eq!(od.get(0x6040, 0).unwrap().value, [0x0F, 0x00]);
    download(&mut od, 0x6060, 0, &[10], false);
    assert_eq!(od.get(0x6060, 0).unwrap().value, [10]);
    // A normal download (size, then data) of the same 4-byte object.
    let mut r = [0u8; 128];
    let n = normal_download_request(2, 0x6071, 0, &(-5i32).to_le_bytes(), &mut r);
    assert_eq!(r[8], 0x21, "download, size indicated, not expedited");
    let (_, _, b) = serve(&mut od, &r[..n], false);
    assert_eq!(b[2], 0x60);
    assert_eq!(od.get(0x6071, 0).unwrap().value, (-5i32).to_le_bytes());
}

#[test]
fn pdo_assignment_follows_the_pre_op_rules() {
    let mut od = od();
    let w = |od: &mut ObjectDictionary, sub: u8, v: &[u8], pre_op| {
        aborted(&download(od, 0x1C12, sub, v, pre_op))
    };
    assert_eq!(
        w(&mut od, 0, &[0], false),
        Some(abort::DEVICE_STATE),
        "outside PRE-OP"
    );
    assert_eq!(
        w(&mut od, 1, &0x1601u16.to_le_bytes(), true),
        Some(abort::SUBINDEX_0_NOT_ZERO)
    );
    assert_eq!(w(&mut od, 0, &[0], true), None);
    assert_eq!(
        w(&mut od, 1, &0x1A00u16.to_le_bytes(), true),
        Some(abort::VALUE_RANGE),
        "a TxPDO"
    );
    assert_eq!(
        w(&mut od, 1, &0x1605u16.to_le_bytes(), true),
        Some(abort::VALUE_RANGE),
        "absent"
    );
    assert_eq!(w(&mut od, 1, &0x1601u16.to_le_bytes(), true), None);
    assert_eq!(
        w(&mut od, 0, &[3], true),
        Some(abort::VALUE_RANGE),
        "beyond the capacity"
    );
    assert_eq!(w(&mut od, 0, &[1], true), None);
    assert_eq!(od.assigned(0x1C12), [0x1601]);
    let mapped: Vec<u16> = od.mapped(0x1C12).iter().map(|e| e.index).collect();
    assert_eq!(
        mapped,
        [0x6040, 0x6060, 0x6071],
        "the CST mapping, no cycle counter"
    );
}

#[test]
fn other_protocols_and_services_get_a_mailbox_error() {
    let mut od = od();
    let mut r = [0u8; 16];
    upload_request(1, 0x1000, 0, &mut r);
    r[5] = (r[5] & 0xF0) | 0x04; // FoE
    let (len, ty, b) = serve(&mut od, &r, true);
    assert_eq!((len, ty), (4, mailbox_type::ERROR));
    assert_eq!(
        b,
        [0x01, 0x00, 0x02, 0x00],
        "mailbox command, unsupported protocol"
    );
    upload_request(1, 0x1000, 0, &mut r);
    r[7] = 0x08 << 4; // SDO information
    let (_, ty, b) = serve(&mut od, &r, true);
    assert_eq!(
        (ty, b[2]),
        (mailbox_type::ERROR, 0x04),
        "service not supported"
    );
}
