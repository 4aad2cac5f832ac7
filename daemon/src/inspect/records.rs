//! MCAP read record by record without trusting any length in the file, resynchronising past
//! damage: the one reader behind `inspect`, `recover` and the salvage at start.
//!
//! A crashed or damaged file cannot be handed to the `mcap` crate's readers: a torn page or a
//! flipped bit in a length field made them allocate 10¹¹ bytes (abort), and a chunk that fails
//! its CRC ended the whole read. Here every length is checked against the bytes left in the file
//! and against [`Limits::max_record_bytes`] before anything is allocated, a chunk is inflated to
//! at most its declared size (and never past the ceiling), and a bad record costs only itself: the
//! scan resumes at the next offset that holds a record that proves itself (a chunk whose CRC
//! matches, an attachment whose CRC matches, or a record that parses exactly and is followed by a
//! plausible record header). What was skipped is reported as [`Loss`]: bytes, reason and the
//! cycles between the last message before and the first message after.
//!
//! Format (the MCAP specification): magic `\x89MCAP0\r\n`, then records `opcode u8, length u64
//! LE, body`; strings and maps carry a `u32` byte length, chunk records a `u64` one. Memory is two
//! reusable buffers, each at most `max_record_bytes`.

use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::os::unix::fs::FileExt;

/// The 8 bytes that open and close every MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const RECORD_HEADER: u64 = 9;
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_ATTACHMENT: u8 = 0x09;
const OP_METADATA: u8 = 0x0C;
const OP_DATA_END: u8 = 0x0F;
/// Opcodes the specification defines (0x01 Header .. 0x0F DataEnd).
const KNOWN_OPCODES: std::ops::RangeInclusive<u8> = 0x01..=0x0F;

/// Ceilings a reader applies whatever the file says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest record body read or chunk inflated, bytes. rtmaster's chunks hold 1 MiB; the
    /// default leaves room for other writers' larger chunks and attachments.
    pub max_record_bytes: u64,
}

/// 256 MiB: two buffers of this size stay well inside the salvage child's address-space limit.
pub const DEFAULT_MAX_RECORD_BYTES: u64 = 256 << 20;

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            max_record_bytes: DEFAULT_MAX_RECORD_BYTES,
        }
    }
}

/// One record handed to the caller, borrowing the reader's buffers.
#[derive(Debug)]
pub enum Record<'a> {
    Schema {
        id: u16,
        name: &'a str,
        encoding: &'a str,
        data: &'a [u8],
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: &'a str,
        message_encoding: &'a str,
        metadata: BTreeMap<String, String>,
    },
    Message {
        header: MessageHeader,
        data: &'a [u8],
    },
    Metadata {
        name: &'a str,
        metadata: BTreeMap<String, String>,
    },
    Attachment {
        log_time: u64,
        create_time: u64,
        name: &'a str,
        media_type: &'a str,
        data: &'a [u8],
    },
}

/// A stretch of the file that was skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct Loss {
    /// Byte offsets `[start, end)` in the file.
    pub bytes: (u64, u64),
    /// What was wrong at `start`.
    pub reason: String,
    /// Sequence (the cycle) of the last message read before the loss.
    pub after_cycle: Option<u64>,
    /// Sequence of the first message read after it; `None` if none followed.
    pub before_cycle: Option<u64>,
}

impl Loss {
    /// The cycles that fell in the gap, inclusive; `None` if no cycle is known to be missing
    /// (the skipped bytes held an index, or the loss is before the first message read).
    pub fn cycles(&self) -> Option<(Option<u64>, Option<u64>)> {
        match (self.after_cycle, self.before_cycle) {
            (Some(a), Some(b)) if b <= a + 1 => None,
            (Some(a), Some(b)) => Some((Some(a + 1), Some(b - 1))),
            (Some(a), None) => Some((Some(a + 1), None)),
            (None, Some(0)) => None,
            (None, Some(b)) => Some((None, Some(b - 1))),
            (None, None) => Some((None, None)),
        }
    }

    /// One line: bytes, cycles, reason.
    pub fn describe(&self) -> String {
        let (a, b) = self.bytes;
        let cycles = match self.cycles() {
            None => "no message skipped".to_string(),
            Some((Some(x), Some(y))) => format!("cycles {x}..={y}"),
            Some((Some(x), None)) => format!("cycles from {x} on"),
            Some((None, Some(y))) => format!("cycles up to {y}"),
            Some((None, None)) => "every cycle".to_string(),
        };
        format!(
            "skipped {} bytes at {a}..{b} ({cycles}): {}",
            b - a,
            self.reason
        )
    }
}

/// How a scan ended.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    /// A footer was read.
    pub complete: bool,
    pub messages: u64,
    pub losses: Vec<Loss>,
}

type Parse<T> = Result<T, String>;

/// Bounds-checked little-endian reads over one record body.
struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn new(b: &'a [u8]) -> Self {
        Cursor { b, at: 0 }
    }
    fn take(&mut self, n: u64, what: &str) -> Parse<&'a [u8]> {
        let left = (self.b.len() - self.at) as u64;
        if n > left {
            return Err(format!(
                "{what}: length {n} exceeds the {left} bytes left in the record"
            ));
        }
        let s = &self.b[self.at..self.at + n as usize];
        self.at += n as usize;
        Ok(s)
    }
    fn u16(&mut self, what: &str) -> Parse<u16> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().unwrap()))
    }
    fn u32(&mut self, what: &str) -> Parse<u32> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn u64(&mut self, what: &str) -> Parse<u64> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }
    fn bytes32(&mut self, what: &str) -> Parse<&'a [u8]> {
        let n = self.u32(what)?;
        self.take(u64::from(n), what)
    }
    fn str(&mut self, what: &str) -> Parse<&'a str> {
        std::str::from_utf8(self.bytes32(what)?).map_err(|_| format!("{what}: not UTF-8"))
    }
    fn map(&mut self, what: &str) -> Parse<BTreeMap<String, String>> {
        let mut inner = Cursor::new(self.bytes32(what)?);
        let mut m = BTreeMap::new();
        while !inner.rest().is_empty() {
            let k = inner.str(what)?;
            let v = inner.str(what)?;
            m.insert(k.to_string(), v.to_string());
        }
        Ok(m)
    }
    fn rest(&self) -> &'a [u8] {
        &self.b[self.at..]
    }
    /// Every byte was consumed: rtmaster's writer (mcap 0.26) leaves nothing after the last field.
    fn end(&self, what: &str) -> Parse<()> {
        if self.rest().is_empty() {
            Ok(())
        } else {
            Err(format!(
                "{what}: {} unexpected bytes at its end",
                self.rest().len()
            ))
        }
    }
}

/// A chunk's header fields, the records still compressed.
struct Chunk<'a> {
    uncompressed_size: u64,
    uncompressed_crc: u32,
    compression: &'a str,
    records: &'a [u8],
}

fn parse_chunk(body: &[u8]) -> Parse<Chunk<'_>> {
    let mut c = Cursor::new(body);
    let start = c.u64("chunk start time")?;
    let end = c.u64("chunk end time")?;
    let uncompressed_size = c.u64("chunk size")?;
    let uncompressed_crc = c.u32("chunk crc")?;
    let compression = c.str("chunk compression")?;
    let n = c.u64("chunk records")?;
    let records = c.take(n, "chunk records")?;
    c.end("chunk")?;
    if start > end {
        return Err(format!("chunk: start time {start} after end time {end}"));
    }
    if !matches!(compression, "" | "zstd" | "lz4") {
        return Err(format!("chunk: unknown compression {compression:?}"));
    }
    Ok(Chunk {
        uncompressed_size,
        uncompressed_crc,
        compression,
        records,
    })
}

/// Parses a record that is not a chunk; `None` for those readers here do not need (indexes,
/// summary records, header, footer), after checking the ones with a fixed shape.
fn parse_record(opcode: u8, body: &[u8]) -> Parse<Option<Record<'_>>> {
    let mut c = Cursor::new(body);
    Ok(Some(match opcode {
        OP_SCHEMA => {
            let id = c.u16("schema id")?;
            let name = c.str("schema name")?;
            let encoding = c.str("schema encoding")?;
            let data = c.bytes32("schema data")?;
            c.end("schema")?;
            Record::Schema {
                id,
                name,
                encoding,
                data,
            }
        }
        OP_CHANNEL => {
            let id = c.u16("channel id")?;
            let schema_id = c.u16("channel schema id")?;
            let topic = c.str("channel topic")?;
            let message_encoding = c.str("channel encoding")?;
            let metadata = c.map("channel metadata")?;
            c.end("channel")?;
            Record::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
                metadata,
            }
        }
        OP_MESSAGE => {
            let header = MessageHeader {
                channel_id: c.u16("message channel")?,
                sequence: c.u32("message sequence")?,
                log_time: c.u64("message log time")?,
                publish_time: c.u64("message publish time")?,
            };
            Record::Message {
                header,
                data: c.rest(),
            }
        }
        OP_METADATA => {
            let name = c.str("metadata name")?;
            let metadata = c.map("metadata")?;
            c.end("metadata")?;
            Record::Metadata { name, metadata }
        }
        OP_ATTACHMENT => {
            let log_time = c.u64("attachment log time")?;
            let create_time = c.u64("attachment create time")?;
            let name = c.str("attachment name")?;
            let media_type = c.str("attachment media type")?;
            let n = c.u64("attachment data")?;
            let data = c.take(n, "attachment data")?;
            let covered = c.at;
            let crc = c.u32("attachment crc")?;
            c.end("attachment")?;
            if crc != 0 && crc32fast::hash(&body[..covered]) != crc {
                return Err("attachment: CRC mismatch".into());
            }
            Record::Attachment {
                log_time,
                create_time,
                name,
                media_type,
                data,
            }
        }
        OP_HEADER => {
            c.str("header profile")?;
            c.str("header library")?;
            c.end("header")?;
            return Ok(None);
        }
        OP_FOOTER => {
            c.take(20, "footer")?;
            c.end("footer")?;
            return Ok(None);
        }
        OP_DATA_END => {
            c.u32("data end crc")?;
            c.end("data end")?;
            return Ok(None);
        }
        OP_MESSAGE_INDEX => {
            c.u16("message index channel")?;
            let n = c.u32("message index")?;
            if n % 16 != 0 {
                return Err(format!("message index: {n} bytes is not a list of pairs"));
            }
            c.take(u64::from(n), "message index")?;
            c.end("message index")?;
            return Ok(None);
        }
        _ => return Ok(None),
    }))
}

/// What [`Reader::attempt`] left in the buffers.
#[derive(Debug, Clone, Copy)]
enum Held {
    /// A top-level record other than a chunk, in `body`.
    Record(u8),
    /// A chunk, inflated into `inflated`.
    Chunk,
}

/// Reads one file.
struct Reader<'f> {
    file: &'f File,
    len: u64,
    limits: Limits,
    body: Vec<u8>,
    inflated: Vec<u8>,
}

fn bounded_inflate(
    compression: &str,
    data: &[u8],
    size: u64,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    out.clear();
    // One byte past the declared size tells "more than declared" from "exactly".
    let limit = size + 1;
    let result = match compression {
        "" => {
            out.extend_from_slice(data);
            Ok(())
        }
        "zstd" => zstd::stream::read::Decoder::with_buffer(data).and_then(|mut d| {
            // 2^27 = 128 MiB: zstd's own default ceiling, stated so a frame cannot raise it.
            d.window_log_max(27)?;
            d.take(limit).read_to_end(out).map(|_| ())
        }),
        "lz4" => lz4::Decoder::new(data).and_then(|d| d.take(limit).read_to_end(out).map(|_| ())),
        other => return Err(format!("chunk: unknown compression {other:?}")),
    };
    result.map_err(|e| format!("chunk: {compression} data does not decompress: {e}"))?;
    if out.len() as u64 != size {
        return Err(format!(
            "chunk: inflates to {}{} bytes, declared {size}",
            out.len(),
            if out.len() as u64 == limit {
                " or more"
            } else {
                ""
            }
        ));
    }
    Ok(())
}

impl<'f> Reader<'f> {
    /// Opcode and length at `at`, if a record header fits there.
    fn header_at(&self, at: u64) -> std::io::Result<Option<(u8, u64)>> {
        if at + RECORD_HEADER > self.len {
            return Ok(None);
        }
        let mut h = [0u8; 9];
        self.file.read_exact_at(&mut h, at)?;
        Ok(Some((h[0], u64::from_le_bytes(h[1..].try_into().unwrap()))))
    }

    /// The length fits the file and the ceiling.
    fn plausible_length(&self, at: u64, len: u64) -> bool {
        len <= self.limits.max_record_bytes && len <= self.len - at - RECORD_HEADER
    }

    /// A record could start at `at`: a known opcode whose length fits, or the closing magic, or
    /// the end of the file.
    fn plausible_next(&self, at: u64) -> std::io::Result<bool> {
        if at == self.len {
            return Ok(true);
        }
        if at + MAGIC.len() as u64 == self.len {
            let mut m = [0u8; 8];
            self.file.read_exact_at(&mut m, at)?;
            return Ok(&m == MAGIC);
        }
        Ok(match self.header_at(at)? {
            Some((op, len)) => KNOWN_OPCODES.contains(&op) && self.plausible_length(at, len),
            None => false,
        })
    }

    /// Reads and checks the record at `at`, leaving it in the buffers. `strict` (after damage):
    /// the record must prove itself (a CRC, or the next record header must be plausible).
    fn attempt(&mut self, at: u64, strict: bool) -> Result<(Held, u64), String> {
        let io = |e: std::io::Error| format!("read at {at}: {e}");
        let (opcode, len) = self
            .header_at(at)
            .map_err(io)?
            .ok_or("a record header cut by the end of the file")?;
        if !KNOWN_OPCODES.contains(&opcode) && opcode < 0x80 {
            return Err(format!("unknown opcode 0x{opcode:02x}"));
        }
        if len > self.limits.max_record_bytes {
            return Err(format!(
                "record 0x{opcode:02x} claims {len} bytes, above the {} byte ceiling",
                self.limits.max_record_bytes
            ));
        }
        if len > self.len - at - RECORD_HEADER {
            return Err(format!(
                "record 0x{opcode:02x} claims {len} bytes, the file has {} left",
                self.len - at - RECORD_HEADER
            ));
        }
        let next = at + RECORD_HEADER + len;
        self.body.clear();
        self.body.resize(len as usize, 0);
        self.file
            .read_exact_at(&mut self.body, at + RECORD_HEADER)
            .map_err(io)?;
        let held = if opcode == OP_CHUNK {
            let chunk = parse_chunk(&self.body)?;
            if chunk.uncompressed_size > self.limits.max_record_bytes {
                return Err(format!(
                    "chunk claims {} uncompressed bytes, above the {} byte ceiling",
                    chunk.uncompressed_size, self.limits.max_record_bytes
                ));
            }
            bounded_inflate(
                chunk.compression,
                chunk.records,
                chunk.uncompressed_size,
                &mut self.inflated,
            )?;
            if chunk.uncompressed_crc != 0
                && crc32fast::hash(&self.inflated) != chunk.uncompressed_crc
            {
                return Err("chunk: CRC mismatch".into());
            }
            // Every inner record must parse: a chunk is kept or lost whole.
            let mut inner = 0u64;
            while inner < self.inflated.len() as u64 {
                let (op, n) = inner_header(&self.inflated, inner)?;
                let body = &self.inflated[(inner + RECORD_HEADER) as usize..][..n as usize];
                parse_record(op, body)
                    .map_err(|e| format!("chunk: inner record at {inner}: {e}"))?;
                inner += RECORD_HEADER + n;
            }
            if strict && chunk.uncompressed_crc == 0 && !self.plausible_next(next).map_err(io)? {
                return Err("chunk without CRC not followed by a record".into());
            }
            Held::Chunk
        } else {
            parse_record(opcode, &self.body)?;
            // A footer ends the read: one anywhere but just before the closing magic is damage.
            if opcode == OP_FOOTER && next + MAGIC.len() as u64 != self.len {
                return Err("a footer that is not at the end of the file".into());
            }
            let proves_itself = match opcode {
                OP_ATTACHMENT => {
                    u32::from_le_bytes(self.body[len as usize - 4..].try_into().unwrap()) != 0
                }
                // Only where the file ends: 20 bytes, then the magic.
                OP_FOOTER => next + MAGIC.len() as u64 == self.len,
                _ => false,
            };
            if strict && !proves_itself && !self.plausible_next(next).map_err(io)? {
                return Err(format!("record 0x{opcode:02x} not followed by a record"));
            }
            Held::Record(opcode)
        };
        Ok((held, next))
    }

    /// The first offset at or after `from` where [`Reader::attempt`] succeeds strictly.
    fn resync(&mut self, from: u64) -> std::io::Result<Option<(u64, Held, u64)>> {
        const WINDOW: u64 = 1 << 20;
        let mut window = vec![0u8; (WINDOW + RECORD_HEADER) as usize];
        let mut start = from;
        while start + RECORD_HEADER <= self.len {
            let n = (WINDOW + RECORD_HEADER).min(self.len - start) as usize;
            self.file.read_exact_at(&mut window[..n], start)?;
            let last = n - RECORD_HEADER as usize;
            for i in 0..=last {
                let op = window[i];
                if !KNOWN_OPCODES.contains(&op) {
                    continue;
                }
                let len = u64::from_le_bytes(window[i + 1..i + 9].try_into().unwrap());
                let at = start + i as u64;
                if !self.plausible_length(at, len) {
                    continue;
                }
                if let Ok((held, next)) = self.attempt(at, true) {
                    return Ok(Some((at, held, next)));
                }
            }
            start += last as u64 + 1;
        }
        Ok(None)
    }
}

fn inner_header(buf: &[u8], at: u64) -> Parse<(u8, u64)> {
    let left = buf.len() as u64 - at;
    if left < RECORD_HEADER {
        return Err(format!("chunk: {left} stray bytes at its end"));
    }
    let h = &buf[at as usize..];
    let op = h[0];
    let n = u64::from_le_bytes(h[1..9].try_into().unwrap());
    if n > left - RECORD_HEADER {
        return Err(format!(
            "chunk: inner record at {at} claims {n} bytes, {} left",
            left - RECORD_HEADER
        ));
    }
    Ok((op, n))
}

/// Counts messages and fills in the cycles around each loss as messages arrive.
struct Progress {
    scan: Scan,
    last_cycle: Option<u64>,
    /// Losses at the end of `scan.losses` still waiting for the first message after them.
    open_losses: usize,
}

impl Progress {
    fn lose(&mut self, bytes: (u64, u64), reason: String) {
        self.scan.losses.push(Loss {
            bytes,
            reason,
            after_cycle: self.last_cycle,
            before_cycle: None,
        });
        self.open_losses += 1;
    }

    fn emit(&mut self, r: &Reader<'_>, held: Held, visit: &mut impl FnMut(Record<'_>)) {
        let mut on = |rec: Record<'_>| {
            if let Record::Message { header, .. } = &rec {
                let cycle = u64::from(header.sequence);
                self.scan.messages += 1;
                self.last_cycle = Some(cycle);
                let n = self.scan.losses.len();
                for l in &mut self.scan.losses[n - self.open_losses..] {
                    l.before_cycle = Some(cycle);
                }
                self.open_losses = 0;
            }
            visit(rec);
        };
        match held {
            Held::Record(op) => {
                if let Ok(Some(rec)) = parse_record(op, &r.body) {
                    on(rec);
                }
            }
            Held::Chunk => {
                let mut inner = 0u64;
                while let Ok((op, n)) = inner_header(&r.inflated, inner) {
                    let body = &r.inflated[(inner + RECORD_HEADER) as usize..][..n as usize];
                    if let Ok(Some(rec)) = parse_record(op, body) {
                        on(rec);
                    }
                    inner += RECORD_HEADER + n;
                }
            }
        }
    }
}

/// Hands every record of `file` that can be read to `visit`, in file order, skipping and
/// reporting damage. Fails only if the file cannot be read at all or holds no MCAP record.
pub fn scan_file(
    file: &File,
    limits: Limits,
    mut visit: impl FnMut(Record<'_>),
) -> Result<Scan, String> {
    let read_err = |e: std::io::Error| format!("read: {e}");
    let len = file.metadata().map_err(|e| format!("stat: {e}"))?.len();
    let mut r = Reader {
        file,
        len,
        limits,
        body: Vec::new(),
        inflated: Vec::new(),
    };
    let mut p = Progress {
        scan: Scan::default(),
        last_cycle: None,
        open_losses: 0,
    };
    let mut magic = [0u8; 8];
    let head = file.read_at(&mut magic, 0).map_err(read_err)?;
    let mut pending: Option<(u64, Held, u64)> = None;
    let mut at = MAGIC.len() as u64;
    if head < 8 || &magic != MAGIC {
        // A damaged start (a torn page, a flipped bit) still holds a log if the Header record or
        // a chunk further on proves itself; anything else without the magic is another kind of
        // file.
        // The reading resumes at the first chunk or Header record that reads: records before it
        // that survived the damage (the logger's own writer puts the last channel, metadata and
        // attachment records on the first page, outside any chunk, where their schemas may be
        // gone) are skipped with it, and the definitions come from the summary as for a page
        // that held them.
        let mut proof = r.resync(0).map_err(read_err)?;
        while let Some((_, held, next)) = proof {
            if matches!(held, Held::Chunk | Held::Record(OP_HEADER)) {
                break;
            }
            proof = r.resync(next).map_err(read_err)?;
        }
        match proof {
            Some(found) => {
                p.lose(
                    (0, found.0),
                    "no MCAP magic (the start of the file is damaged)".into(),
                );
                at = found.0;
                pending = Some(found);
            }
            _ => return Err("not an MCAP file (no MCAP magic at its start)".into()),
        }
    }
    loop {
        let (held, next) = match pending.take() {
            Some((_, held, next)) => (held, next),
            None => {
                if at == len {
                    break;
                }
                match r.attempt(at, false) {
                    Ok(found) => found,
                    Err(reason) => {
                        let found = r.resync(at + 1).map_err(read_err)?;
                        let end = found.as_ref().map_or(len, |f| f.0);
                        p.lose((at, end), format!("at byte {at}: {reason}"));
                        match found {
                            Some(f) => {
                                at = f.0;
                                pending = Some(f);
                                continue;
                            }
                            None => break,
                        }
                    }
                }
            }
        };
        p.emit(&r, held, &mut visit);
        if matches!(held, Held::Record(OP_FOOTER)) {
            p.scan.complete = true;
            break;
        }
        at = next;
    }
    Ok(p.scan)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use std::io::Write;

    /// A finished file of `n` messages, one chunk per 10 (the writer's chunk is closed by flush).
    fn log(n: u32) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let ch = w.add_channel(0, "/t", "raw", &BTreeMap::new()).unwrap();
        for k in 0..n {
            let h = MessageHeader {
                channel_id: ch,
                sequence: k,
                log_time: u64::from(k),
                publish_time: u64::from(k),
            };
            w.write_to_known_channel(&h, &k.to_le_bytes()).unwrap();
            if k % 10 == 9 {
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    fn scan(bytes: &[u8], limits: Limits) -> (Result<Scan, String>, Vec<u32>) {
        let mut f = tempfile();
        f.write_all(bytes).unwrap();
        let mut seqs = Vec::new();
        let r = scan_file(&f, limits, |r| {
            if let Record::Message { header, .. } = r {
                seqs.push(header.sequence);
            }
        });
        (r, seqs)
    }

    fn tempfile() -> File {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let p = std::env::temp_dir().join(format!(
            "rtm-records-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let f = File::options()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&p)
            .unwrap();
        std::fs::remove_file(&p).unwrap();
        f
    }

    /// Offsets of the top-level chunk records (the clean file's lengths are trusted).
    fn chunks(b: &[u8]) -> Vec<usize> {
        let (mut at, mut out) = (8, Vec::new());
        while at + 9 <= b.len() && b[at] != OP_FOOTER {
            if b[at] == OP_CHUNK {
                out.push(at);
            }
            at += 9 + u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap()) as usize;
        }
        out
    }

    #[test]
    fn a_clean_file_reads_whole() {
        let (r, seqs) = scan(&log(50), Limits::default());
        let r = r.unwrap();
        assert!(r.complete && r.losses.is_empty(), "{r:?}");
        assert_eq!(seqs, (0..50).collect::<Vec<_>>());
    }

    #[test]
    fn a_bad_chunk_costs_its_cycles_only_and_says_which() {
        let mut b = log(50);
        let c = chunks(&b);
        // The third chunk of messages (cycles 20..=29): a bit of its compressed data.
        let third = c[2];
        let body_len = u64::from_le_bytes(b[third + 1..third + 9].try_into().unwrap()) as usize;
        b[third + 9 + body_len - 3] ^= 0x40;
        let (r, seqs) = scan(&b, Limits::default());
        let r = r.unwrap();
        assert_eq!(seqs, (0..20).chain(30..50).collect::<Vec<_>>());
        assert_eq!(r.losses.len(), 1, "{r:?}");
        let l = &r.losses[0];
        assert_eq!(l.bytes.0, third as u64);
        assert_eq!(l.cycles(), Some((Some(20), Some(29))));
        assert!(l.describe().contains("cycles 20..=29"), "{}", l.describe());
        assert!(r.complete, "the footer after the damage is still read");
    }

    #[test]
    fn lengths_beyond_the_file_or_the_ceiling_allocate_nothing() {
        let clean = log(50);
        let c = chunks(&clean);
        for crafted in [u64::MAX, 1 << 40, clean.len() as u64] {
            let mut b = clean.clone();
            b[c[1] + 1..c[1] + 9].copy_from_slice(&crafted.to_le_bytes());
            let (r, seqs) = scan(&b, Limits::default());
            assert_eq!(seqs.len(), 40, "{crafted}: {r:?}");
        }
        // A chunk declaring more uncompressed bytes than the ceiling is refused before inflating.
        let limits = Limits {
            max_record_bytes: 64,
        };
        let (r, seqs) = scan(&clean, limits);
        let r = r.unwrap();
        assert!(seqs.is_empty() && !r.losses.is_empty(), "{r:?}");
        assert!(r.losses[0].reason.contains("ceiling"), "{r:?}");
    }

    #[test]
    fn a_damaged_magic_is_survived_and_another_kind_of_file_refused() {
        let mut b = log(30);
        b[3] ^= 0x01;
        let (r, seqs) = scan(&b, Limits::default());
        assert_eq!(seqs.len(), 30, "{r:?}");
        assert_eq!(r.unwrap().losses[0].bytes.0, 0);
        let (r, _) = scan(
            b"PNG\r\n\x1a\nnot a log at all, not a log at all",
            Limits::default(),
        );
        assert!(r.unwrap_err().contains("not an MCAP file"));
        let (r, _) = scan(b"", Limits::default());
        assert!(r.unwrap_err().contains("not an MCAP file"));
    }

    #[test]
    fn inflating_stops_at_the_declared_size() {
        let data = zstd::encode_all(&vec![0u8; 1 << 20][..], 1).unwrap();
        let mut out = Vec::new();
        let e = bounded_inflate("zstd", &data, 4096, &mut out).unwrap_err();
        assert!(e.contains("4097 or more"), "{e}");
        assert_eq!(
            out.len(),
            4097,
            "read one byte past the declared size, no further"
        );
        bounded_inflate("zstd", &data, 1 << 20, &mut out).unwrap();
    }
}
