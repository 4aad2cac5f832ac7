//! CoE (CANopen over EtherCAT, ETG.1000.6 §5.6) on the device side: an object dictionary and
//! the SDO server a drive's firmware runs behind its mailbox SyncManagers.
//!
//! Services: SDO upload and download, expedited (≤ 4 bytes in the request or response) and
//! normal (the data after a 4-byte size, in one mailbox); anything else is answered with an SDO
//! abort (ETG.1000.6 Table 41), never silently: an unknown object 0x06020000, an unknown
//! subindex 0x06090011, a length that is not the object's 0x06070010, a write to a read-only
//! entry 0x06010002, a PDO assignment written outside PRE-OP 0x08000022, or naming an absent
//! PDO 0x06090030, a subindex of an assignment written while its subindex 0 is not 0 0x06010003,
//! complete access 0x06010000, segmented transfers and unknown command specifiers 0x05040001, an
//! object longer than one mailbox 0x06010005.
//! Non-CoE mailbox requests get a mailbox error reply (ETG.1000.4 Table 30: unsupported protocol).
//!
//! The dictionary is small and built once per joint (`crate::device::joint_dictionary`); it is
//! only reached through the mailbox, at start-up and from non-RT tools, never per cycle.

use crate::sii::PdoEntry;

/// CoE data types (ETG.1000.6 Table 64).
pub mod data_type {
    pub const INTEGER8: u16 = 0x0002;
    pub const INTEGER16: u16 = 0x0003;
    pub const INTEGER32: u16 = 0x0004;
    pub const UNSIGNED8: u16 = 0x0005;
    pub const UNSIGNED16: u16 = 0x0006;
    pub const UNSIGNED32: u16 = 0x0007;
    pub const VISIBLE_STRING: u16 = 0x0009;
}

/// SDO abort codes (ETG.1000.6 Table 41, CiA 301's) this server sends. The two the iceoryx2
/// mailbox sends as well are defined once, beside it (`rtmaster_protocol::mailbox_abort`).
pub mod abort {
    pub use rtmaster_protocol::mailbox_abort::{DEVICE_STATE, NO_OBJECT};
    pub const COMMAND_SPECIFIER: u32 = 0x0504_0001;
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const SUBINDEX_0_NOT_ZERO: u32 = 0x0601_0003;
    pub const OBJECT_TOO_LARGE: u32 = 0x0601_0005;
    pub const LENGTH_MISMATCH: u32 = 0x0607_0010;
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    pub const VALUE_RANGE: u32 = 0x0609_0030;
}

/// Mailbox types (ETG.1000.4 Table 29) and the mailbox header length.
pub mod mailbox_type {
    pub const ERROR: u8 = 0x00;
    pub const COE: u8 = 0x03;
}
pub const MAILBOX_HEADER_LEN: usize = 6;

/// CoE services (ETG.1000.6 Table 29).
const SDO_REQUEST: u8 = 0x02;
const SDO_RESPONSE: u8 = 0x03;

/// Who may write an entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    ReadWrite,
    /// Writable in PRE-OP only (PDO assignment and mapping, ETG.1000.6 §5.6.7.4).
    ReadWritePreOp,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub index: u16,
    pub subindex: u8,
    pub data_type: u16,
    pub access: Access,
    pub value: Vec<u8>,
}

/// The objects of one device, sorted by (index, subindex).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ObjectDictionary {
    entries: Vec<Entry>,
}

fn type_len(data_type: u16) -> Option<usize> {
    match data_type {
        data_type::INTEGER8 | data_type::UNSIGNED8 => Some(1),
        data_type::INTEGER16 | data_type::UNSIGNED16 => Some(2),
        data_type::INTEGER32 | data_type::UNSIGNED32 => Some(4),
        _ => None,
    }
}

/// A mapping entry's value: index (16 bits), subindex (8), bit length (8) (ETG.1000.6 Table 74).
pub fn mapping_value(e: &PdoEntry) -> u32 {
    (u32::from(e.index) << 16) | (u32::from(e.subindex) << 8) | u32::from(e.bits)
}

/// The mapping entry a 32-bit value names (the data type is not in it: 0).
pub fn mapping_entry(v: u32) -> PdoEntry {
    PdoEntry {
        index: (v >> 16) as u16,
        subindex: (v >> 8) as u8,
        data_type: 0,
        bits: v as u8,
    }
}

impl ObjectDictionary {
    /// Add (or replace) one entry.
    pub fn set(&mut self, index: u16, subindex: u8, data_type: u16, access: Access, value: &[u8]) {
        let e = Entry {
            index,
            subindex,
            data_type,
            access,
            value: value.to_vec(),
        };
        match self.find(index, subindex) {
            Ok(i) => self.entries[i] = e,
            Err(i) => self.entries.insert(i, e),
        }
    }

    /// A variable (subindex 0 only).
    pub fn var(&mut self, index: u16, data_type: u16, access: Access, value: &[u8]) {
        self.set(index, 0, data_type, access, value);
    }

    /// A record or array: subindex 0 (UNSIGNED8) = `count`, subindices 1.. = `entries`, each
    /// of `entry_type`.
    fn array<const N: usize>(
        &mut self,
        index: u16,
        access: Access,
        count: usize,
        entry_type: u16,
        entries: impl IntoIterator<Item = [u8; N]>,
    ) {
        self.set(index, 0, data_type::UNSIGNED8, access, &[count as u8]);
        for (i, v) in entries.into_iter().enumerate() {
            self.set(index, i as u8 + 1, entry_type, access, &v);
        }
    }

    /// A record or array of 32-bit values: subindex 0 (UNSIGNED8) is their number.
    pub fn array_u32(&mut self, index: u16, access: Access, values: &[u32]) {
        let entries = values.iter().map(|v| v.to_le_bytes());
        self.array(index, access, values.len(), data_type::UNSIGNED32, entries);
    }

    /// An array of PDO indices (0x1C12/0x1C13) with `capacity` subindices, the first
    /// `values.len()` assigned.
    pub fn assignment(&mut self, index: u16, capacity: u8, values: &[u16]) {
        let slots =
            (0..usize::from(capacity)).map(|i| values.get(i).copied().unwrap_or(0).to_le_bytes());
        let access = Access::ReadWritePreOp;
        self.array(index, access, values.len(), data_type::UNSIGNED16, slots);
    }

    fn find(&self, index: u16, subindex: u8) -> Result<usize, usize> {
        self.entries
            .binary_search_by_key(&(index, subindex), |e| (e.index, e.subindex))
    }

    pub fn get(&self, index: u16, subindex: u8) -> Option<&Entry> {
        self.find(index, subindex).ok().map(|i| &self.entries[i])
    }

    /// Mutable value of an entry (the ESC refreshes process objects from its SM buffers).
    pub fn value_mut(&mut self, index: u16, subindex: u8) -> Option<&mut Vec<u8>> {
        self.find(index, subindex)
            .ok()
            .map(move |i| &mut self.entries[i].value)
    }

    fn has_object(&self, index: u16) -> bool {
        let i = self.entries.partition_point(|e| e.index < index);
        self.entries.get(i).is_some_and(|e| e.index == index)
    }

    /// The abort for an entry that is not there: its object is, or is not either.
    fn missing(&self, index: u16) -> u32 {
        if self.has_object(index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    fn u8_at(&self, index: u16, subindex: u8) -> Option<u8> {
        self.get(index, subindex)
            .and_then(|e| e.value.first().copied())
    }

    fn u16_at(&self, index: u16, subindex: u8) -> Option<u16> {
        let v = &self.get(index, subindex)?.value;
        Some(u16::from_le_bytes([*v.first()?, *v.get(1)?]))
    }

    fn u32_at(&self, index: u16, subindex: u8) -> Option<u32> {
        let v = &self.get(index, subindex)?.value;
        Some(u32::from_le_bytes(v.get(..4)?.try_into().ok()?))
    }

    /// The PDOs assigned in 0x1C12 (`assign` = 0x1C12) or 0x1C13.
    pub fn assigned(&self, assign: u16) -> Vec<u16> {
        let n = self.u8_at(assign, 0).unwrap_or(0);
        (1..=n).filter_map(|i| self.u16_at(assign, i)).collect()
    }

    /// The entries mapped by the PDOs assigned in `assign`, in order (ETG.1000.6 §5.6.7.4).
    pub fn mapped(&self, assign: u16) -> Vec<PdoEntry> {
        let mut out = Vec::new();
        for pdo in self.assigned(assign) {
            let n = self.u8_at(pdo, 0).unwrap_or(0);
            out.extend((1..=n).filter_map(|i| self.u32_at(pdo, i).map(mapping_entry)));
        }
        out
    }

    /// Serve one mailbox request (`request`: the whole write mailbox) into `response` (the
    /// read mailbox, zeroed by the caller); `pre_op`: the device is in PRE-OP; `counter`: the
    /// device's mailbox counter for this reply. The length of the reply (0: none is due).
    pub fn serve(
        &mut self,
        request: &[u8],
        response: &mut [u8],
        pre_op: bool,
        counter: u8,
    ) -> usize {
        if request.len() < MAILBOX_HEADER_LEN || response.len() < MAILBOX_HEADER_LEN + 10 {
            return 0;
        }
        let len = usize::from(u16::from_le_bytes([request[0], request[1]]));
        let body = &request[MAILBOX_HEADER_LEN..(MAILBOX_HEADER_LEN + len).min(request.len())];
        let out = &mut response[MAILBOX_HEADER_LEN..];
        let (ty, body_len) = if request[5] & 0x0F != mailbox_type::COE {
            (mailbox_type::ERROR, mailbox_error(out, 0x02)) // unsupported protocol
        } else if body.len() < 6 {
            (mailbox_type::ERROR, mailbox_error(out, 0x06)) // size too short
        } else if body[1] >> 4 != SDO_REQUEST {
            (mailbox_type::ERROR, mailbox_error(out, 0x04)) // service not supported
        } else {
            (mailbox_type::COE, self.sdo(body, out, pre_op))
        };
        if body_len == 0 {
            return 0;
        }
        response[0..2].copy_from_slice(&(body_len as u16).to_le_bytes());
        response[2..5].fill(0);
        response[5] = ((counter & 0x07) << 4) | ty;
        MAILBOX_HEADER_LEN + body_len
    }

    /// One SDO request (`body`: from the CoE header on), its response into `out`; the
    /// response length (0: none, for an abort the master sent).
    fn sdo(&mut self, body: &[u8], out: &mut [u8], pre_op: bool) -> usize {
        let cmd = body[2];
        let index = u16::from_le_bytes([body[3], body[4]]);
        let sub = body[5];
        let ccs = cmd >> 5;
        let complete = cmd & 0x10 != 0;
        let result = match ccs {
            1 | 2 if complete => Err(abort::UNSUPPORTED_ACCESS),
            // Initiate upload.
            2 => self.upload(index, sub).map(Some),
            // Initiate download: expedited (data in bytes 6..10) or normal (size, then data).
            1 => {
                let data = if cmd & 0x02 != 0 {
                    let n = if cmd & 0x01 != 0 {
                        4 - usize::from((cmd >> 2) & 0x03)
                    } else {
                        self.get(index, sub).map_or(4, |e| e.value.len().min(4))
                    };
                    body.get(6..6 + n)
                } else {
                    let size = body
                        .get(6..10)
                        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
                    size.and_then(|n| body.get(10..10 + n))
                };
                match data {
                    Some(d) => self.download(index, sub, d, pre_op).map(|_| None),
                    // A normal download longer than this mailbox would be segmented.
                    None => Err(abort::OBJECT_TOO_LARGE),
                }
            }
            // An abort from the master: nothing to answer (no transfer is ever in progress).
            4 => return 0,
            // Segments (download 0, upload 3): this server never starts a segmented transfer.
            _ => Err(abort::COMMAND_SPECIFIER),
        };
        let result = match result {
            // Longer than one mailbox: would need a segmented upload.
            Ok(Some(v)) if v.len() > 4 && 10 + v.len() > out.len() => Err(abort::OBJECT_TOO_LARGE),
            r => r,
        };
        out[0] = 0;
        out[3..5].copy_from_slice(&index.to_le_bytes());
        out[5] = sub;
        out[6..10].fill(0);
        match result {
            Err(code) => {
                out[1] = SDO_REQUEST << 4;
                out[2] = 0x80;
                out[6..10].copy_from_slice(&code.to_le_bytes());
                10
            }
            Ok(None) => {
                out[1] = SDO_RESPONSE << 4;
                out[2] = 0x60;
                10
            }
            Ok(Some(v)) if v.len() <= 4 => {
                out[1] = SDO_RESPONSE << 4;
                out[2] = 0x43 | ((4 - v.len() as u8) << 2);
                out[6..6 + v.len()].copy_from_slice(&v);
                10
            }
            Ok(Some(v)) => {
                out[1] = SDO_RESPONSE << 4;
                out[2] = 0x41;
                out[6..10].copy_from_slice(&(v.len() as u32).to_le_bytes());
                out[10..10 + v.len()].copy_from_slice(&v);
                10 + v.len()
            }
        }
    }

    fn upload(&self, index: u16, sub: u8) -> Result<Vec<u8>, u32> {
        self.get(index, sub)
            .map(|e| e.value.clone())
            .ok_or_else(|| self.missing(index))
    }

    /// A download's checks and effect.
    pub fn download(&mut self, index: u16, sub: u8, data: &[u8], pre_op: bool) -> Result<(), u32> {
        let e = self.get(index, sub).ok_or_else(|| self.missing(index))?;
        match e.access {
            Access::ReadOnly => return Err(abort::READ_ONLY),
            Access::ReadWritePreOp if !pre_op => return Err(abort::DEVICE_STATE),
            _ => {}
        }
        let want = type_len(e.data_type).unwrap_or(e.value.len());
        if data.len() != want {
            return Err(abort::LENGTH_MISMATCH);
        }
        if matches!(index, 0x1C12 | 0x1C13) {
            self.check_assignment(index, sub, data)?;
        }
        *self.value_mut(index, sub).expect("found above") = data.to_vec();
        Ok(())
    }

    /// PDO assignment rules (ETG.1000.6 §5.6.7.4): subindices 1.. only while subindex 0 is 0;
    /// subindex 0 = n only up to the capacity and if 1..n name existing PDOs of the direction
    /// (0x16xx RxPDOs in 0x1C12, 0x1Axx TxPDOs in 0x1C13).
    fn check_assignment(&self, index: u16, sub: u8, data: &[u8]) -> Result<(), u32> {
        let range = if index == 0x1C12 {
            0x1600..=0x17FF
        } else {
            0x1A00..=0x1BFF
        };
        if sub > 0 {
            if self.u8_at(index, 0) != Some(0) {
                return Err(abort::SUBINDEX_0_NOT_ZERO);
            }
            let pdo = u16::from_le_bytes([data[0], data[1]]);
            let ok = pdo == 0 || (range.contains(&pdo) && self.has_object(pdo));
            return if ok { Ok(()) } else { Err(abort::VALUE_RANGE) };
        }
        let n = data[0];
        for i in 1..=n {
            let pdo = self.u16_at(index, i).ok_or(abort::VALUE_RANGE)?;
            if !range.contains(&pdo) || !self.has_object(pdo) {
                return Err(abort::VALUE_RANGE);
            }
        }
        Ok(())
    }
}

/// A mailbox error reply body (ETG.1000.4 Table 30): type 0x0001 (mailbox command), detail.
fn mailbox_error(out: &mut [u8], detail: u16) -> usize {
    out[0..2].copy_from_slice(&1u16.to_le_bytes());
    out[2..4].copy_from_slice(&detail.to_le_bytes());
    4
}

/// A request the master side builds (tests, tools): an SDO upload of (index, sub).
pub fn upload_request(counter: u8, index: u16, sub: u8, out: &mut [u8]) -> usize {
    sdo_request(counter, 0x40, index, sub, &[0; 4], out)
}

/// An expedited download of 1-4 bytes.
pub fn expedited_download_request(
    counter: u8,
    index: u16,
    sub: u8,
    data: &[u8],
    out: &mut [u8],
) -> usize {
    let mut d = [0u8; 4];
    d[..data.len()].copy_from_slice(data);
    let cmd = 0x23 | ((4 - data.len() as u8) << 2);
    sdo_request(counter, cmd, index, sub, &d, out)
}

/// A normal download: size, then the data, in one mailbox.
pub fn normal_download_request(
    counter: u8,
    index: u16,
    sub: u8,
    data: &[u8],
    out: &mut [u8],
) -> usize {
    let n = sdo_request(
        counter,
        0x21,
        index,
        sub,
        &(data.len() as u32).to_le_bytes(),
        out,
    );
    out[n..n + data.len()].copy_from_slice(data);
    let len = (10 + data.len()) as u16;
    out[0..2].copy_from_slice(&len.to_le_bytes());
    n + data.len()
}

fn sdo_request(counter: u8, cmd: u8, index: u16, sub: u8, data: &[u8; 4], out: &mut [u8]) -> usize {
    out[0..2].copy_from_slice(&10u16.to_le_bytes());
    out[2..5].fill(0);
    out[5] = ((counter & 0x07) << 4) | mailbox_type::COE;
    out[6] = 0;
    out[7] = SDO_REQUEST << 4;
    out[8] = cmd;
    out[9..11].copy_from_slice(&index.to_le_bytes());
    out[11] = sub;
    out[12..16].copy_from_slice(data);
    16
}

#[cfg(test)]
mod tests;
