//! The logger's own MCAP writer: the records of the MCAP specification (mcap.dev/spec), written
//! the way the logger uses them, and nothing else.
//!
//! Why not `mcap::Writer` (still used by `recover`, `inspect/recover.rs`): it streams every
//! message into a zstd stream as it arrives, through three CRC-counting layers, in six or seven
//! small `write` calls per message record (each a `ZSTD_compressStream2` call), and keeps a
//! `BTreeMap` of index entries per chunk. At 3 000 messages a second that machinery cost more of
//! the logger thread than the compression itself (docs/logging.md, "Benchmark"). Here a message
//! record is one append to the open chunk's buffer (its index entry one push into a reused
//! vector), and a chunk is compressed in one call when it closes (`ZSTD_compress2` on a reused
//! context, with the chunk's size known). The file is byte-for-byte standard MCAP: magic,
//! header, schemas, channels, metadata, attachments, zstd chunks each followed by its message
//! indexes, data end with the data section's CRC, a summary (schemas, channels, statistics,
//! chunk, attachment and metadata indexes), summary offsets, footer with the summary's CRC.
//!
//! The buffers (open chunk, compressed chunk, index vectors, chunk indexes) and the zstd context
//! live in [`Buffers`], which a finished file hands back for the next one: rotation allocates
//! nothing and maps no new zstd context (docs/logging.md, "Memory").

use std::collections::BTreeMap;
use std::io::{self, Write};

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Record opcodes (MCAP specification, "Records").
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Channels one file may declare (the logger declares one per topic of `TOPICS`).
pub const MAX_CHANNELS: usize = 8;
/// A chunk closes before a message would start beyond this many uncompressed bytes (what
/// `mcap::WriteOptions::chunk_size` did), whatever the flush period: bounds the chunk buffer.
pub const CHUNK_LIMIT_BYTES: usize = 1 << 20;
/// Chunk index entries reserved when the buffers are made: a file of up to this many chunks
/// (≈ 4 min at the default 250-ms flush) allocates nothing for its index; beyond, the vector
/// grows as a `Vec` does (`tests/tests/logger_memory.rs` measures both).
pub const CHUNK_INDEX_RESERVED: usize = 1024;
/// Message record header: opcode, length, channel id, sequence, log time, publish time.
const MESSAGE_HEADER_BYTES: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// What one chunk's index entry in the summary needs (a fixed size: 120 B of heap per chunk
/// until the file ends).
#[derive(Debug, Clone, Copy, Default)]
struct ChunkIndex {
    start_ns: u64,
    end_ns: u64,
    offset: u64,
    length: u64,
    /// Offset of each channel's message index record (channel id − 1); 0 = none in this chunk.
    message_index_offsets: [u64; MAX_CHANNELS],
    message_index_length: u64,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// An attachment's entry in the summary (record offset and length include opcode and length).
#[derive(Debug, Clone)]
struct AttachmentIndex {
    offset: u64,
    length: u64,
    log_time: u64,
    create_time: u64,
    data_size: u64,
    name: String,
    media_type: String,
}

/// Memory a writer uses, reused from file to file (see the module's doc).
pub struct Buffers {
    /// Bytes on their way to the output (everything but the compressed chunks, which go out as
    /// they are).
    record: Vec<u8>,
    chunk: Vec<u8>,
    compressed: Vec<u8>,
    /// (log time, offset in the chunk) of each message of the open chunk, per channel id − 1.
    index: [Vec<(u64, u64)>; MAX_CHANNELS],
    chunk_indexes: Vec<ChunkIndex>,
    zstd: zstd::bulk::Compressor<'static>,
}

impl Buffers {
    /// `zstd_level` as zstd takes it (negative: its fast levels).
    pub fn new(zstd_level: i32) -> io::Result<Buffers> {
        Ok(Buffers {
            record: Vec::with_capacity(64 << 10),
            chunk: Vec::with_capacity(512 << 10),
            compressed: Vec::with_capacity(256 << 10),
            index: Default::default(),
            chunk_indexes: Vec::with_capacity(CHUNK_INDEX_RESERVED),
            zstd: zstd::bulk::Compressor::new(zstd_level)?,
        })
    }

    fn clear(&mut self) {
        self.record.clear();
        self.chunk.clear();
        self.compressed.clear();
        self.index.iter_mut().for_each(Vec::clear);
        self.chunk_indexes.clear();
    }
}

/// Little-endian record fields appended to a byte buffer.
trait Put {
    fn u8(&mut self, v: u8);
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn u64(&mut self, v: u64);
    fn str(&mut self, s: &str);
    /// Opcode and a length placeholder; returns where the record starts.
    fn begin(&mut self, opcode: u8) -> usize;
    /// Writes the length of the record begun at `start`.
    fn end(&mut self, start: usize);
}

impl Put for Vec<u8> {
    fn u8(&mut self, v: u8) {
        self.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.extend_from_slice(s.as_bytes());
    }
    fn begin(&mut self, opcode: u8) -> usize {
        let start = self.len();
        self.push(opcode);
        self.u64(0);
        start
    }
    fn end(&mut self, start: usize) {
        let len = (self.len() - start - 9) as u64;
        self[start + 1..start + 9].copy_from_slice(&len.to_le_bytes());
    }
}

/// A string map: its byte length, then key and value strings.
fn put_map(b: &mut Vec<u8>, map: &BTreeMap<String, String>) {
    let at = b.len();
    b.u32(0);
    for (k, v) in map {
        b.str(k);
        b.str(v);
    }
    let len = (b.len() - at - 4) as u32;
    b[at..at + 4].copy_from_slice(&len.to_le_bytes());
}

pub struct McapWriter<W: Write> {
    out: W,
    /// Bytes written to `out` so far: every record's offset.
    pos: u64,
    /// CRC of the data section so far (magic included, as `mcap::Writer` computes it).
    data_crc: crc32fast::Hasher,
    b: Buffers,
    /// The schema and channel records as written, repeated in the summary.
    schema_records: Vec<u8>,
    channel_records: Vec<u8>,
    schemas: u16,
    channels: u16,
    attachment_indexes: Vec<AttachmentIndex>,
    /// (offset, length, name).
    metadata_indexes: Vec<(u64, u64, String)>,
    channel_message_counts: [u64; MAX_CHANNELS],
    message_bounds: Option<(u64, u64)>,
    chunk_bounds: Option<(u64, u64)>,
}

impl<W: Write> McapWriter<W> {
    /// Writes the magic and the header record.
    pub fn new(out: W, profile: &str, library: &str, mut buffers: Buffers) -> io::Result<Self> {
        buffers.clear();
        let mut w = McapWriter {
            out,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            b: buffers,
            schema_records: Vec::new(),
            channel_records: Vec::new(),
            schemas: 0,
            channels: 0,
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            channel_message_counts: [0; MAX_CHANNELS],
            message_bounds: None,
            chunk_bounds: None,
        };
        w.b.record.extend_from_slice(MAGIC);
        let r = w.b.record.begin(op::HEADER);
        w.b.record.str(profile);
        w.b.record.str(library);
        w.b.record.end(r);
        w.emit_record_buffer()?;
        Ok(w)
    }

    /// The record buffer into the data section.
    fn emit_record_buffer(&mut self) -> io::Result<()> {
        self.out.write_all(&self.b.record)?;
        self.data_crc.update(&self.b.record);
        self.pos += self.b.record.len() as u64;
        self.b.record.clear();
        Ok(())
    }

    /// Returns the schema id (1, 2, …).
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        self.close_chunk()?;
        self.schemas += 1;
        let id = self.schemas;
        let start = self.b.record.len();
        let r = self.b.record.begin(op::SCHEMA);
        self.b.record.u16(id);
        self.b.record.str(name);
        self.b.record.str(encoding);
        self.b.record.u32(data.len() as u32);
        self.b.record.extend_from_slice(data);
        self.b.record.end(r);
        self.schema_records
            .extend_from_slice(&self.b.record[start..]);
        self.emit_record_buffer()?;
        Ok(id)
    }

    /// Returns the channel id (1, 2, …; at most [`MAX_CHANNELS`]).
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<u16> {
        if self.channels as usize >= MAX_CHANNELS {
            return Err(io::Error::other(format!(
                "more than {MAX_CHANNELS} channels in one file"
            )));
        }
        self.close_chunk()?;
        self.channels += 1;
        let id = self.channels;
        let start = self.b.record.len();
        let r = self.b.record.begin(op::CHANNEL);
        self.b.record.u16(id);
        self.b.record.u16(schema_id);
        self.b.record.str(topic);
        self.b.record.str(message_encoding);
        put_map(&mut self.b.record, metadata);
        self.b.record.end(r);
        self.channel_records
            .extend_from_slice(&self.b.record[start..]);
        self.emit_record_buffer()?;
        Ok(id)
    }

    /// One message record into the open chunk (opened by it if none is).
    pub fn write_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        let slot = channel_id.wrapping_sub(1) as usize;
        if slot >= self.channels as usize {
            return Err(io::Error::other(format!("unknown channel {channel_id}")));
        }
        if self.b.chunk.len() > CHUNK_LIMIT_BYTES {
            self.close_chunk()?;
        }
        let c = &mut self.b.chunk;
        self.b.index[slot].push((log_time, c.len() as u64));
        c.reserve(MESSAGE_HEADER_BYTES + data.len());
        c.push(op::MESSAGE);
        c.u64((MESSAGE_HEADER_BYTES - 9 + data.len()) as u64);
        c.u16(channel_id);
        c.u32(sequence);
        c.u64(log_time);
        c.u64(publish_time);
        c.extend_from_slice(data);
        self.channel_message_counts[slot] += 1;
        let widen = |b: Option<(u64, u64)>| {
            b.map_or((log_time, log_time), |(s, e)| {
                (s.min(log_time), e.max(log_time))
            })
        };
        self.chunk_bounds = Some(widen(self.chunk_bounds));
        self.message_bounds = Some(widen(self.message_bounds));
        Ok(())
    }

    /// Compresses and writes the open chunk and its message indexes (nothing if none is open).
    fn close_chunk(&mut self) -> io::Result<()> {
        let Some((start_ns, end_ns)) = self.chunk_bounds.take() else {
            return Ok(());
        };
        let b = &mut self.b;
        let uncompressed_crc = crc32fast::hash(&b.chunk);
        b.compressed.clear();
        b.compressed
            .reserve(zstd::zstd_safe::compress_bound(b.chunk.len()));
        b.zstd.compress_to_buffer(&b.chunk[..], &mut b.compressed)?;
        let chunk_offset = self.pos;
        let r = b.record.begin(op::CHUNK);
        b.record.u64(start_ns);
        b.record.u64(end_ns);
        b.record.u64(b.chunk.len() as u64);
        b.record.u32(uncompressed_crc);
        b.record.str("zstd");
        b.record.u64(b.compressed.len() as u64);
        let header_len = b.record.len() - r;
        let len = (header_len - 9 + b.compressed.len()) as u64;
        b.record[r + 1..r + 9].copy_from_slice(&len.to_le_bytes());
        self.out.write_all(&b.record)?;
        self.data_crc.update(&b.record);
        self.out.write_all(&b.compressed)?;
        self.data_crc.update(&b.compressed);
        let chunk_length = (header_len + b.compressed.len()) as u64;
        self.pos += chunk_length;
        b.record.clear();
        let mut idx = ChunkIndex {
            start_ns,
            end_ns,
            offset: chunk_offset,
            length: chunk_length,
            compressed_size: b.compressed.len() as u64,
            uncompressed_size: b.chunk.len() as u64,
            ..ChunkIndex::default()
        };
        let indexes_start = self.pos;
        for (slot, entries) in b.index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            idx.message_index_offsets[slot] = indexes_start + b.record.len() as u64;
            let r = b.record.begin(op::MESSAGE_INDEX);
            b.record.u16(slot as u16 + 1);
            b.record.u32((entries.len() * 16) as u32);
            for &(t, o) in entries.iter() {
                b.record.u64(t);
                b.record.u64(o);
            }
            b.record.end(r);
            entries.clear();
        }
        idx.message_index_length = b.record.len() as u64;
        b.chunk.clear();
        b.chunk_indexes.push(idx);
        self.emit_record_buffer()
    }

    /// A metadata record (closes the open chunk, as `mcap::Writer` does).
    pub fn write_metadata(&mut self, name: &str, map: &BTreeMap<String, String>) -> io::Result<()> {
        self.close_chunk()?;
        let offset = self.pos;
        let r = self.b.record.begin(op::METADATA);
        self.b.record.str(name);
        put_map(&mut self.b.record, map);
        self.b.record.end(r);
        let length = self.b.record.len() as u64;
        self.emit_record_buffer()?;
        self.metadata_indexes
            .push((offset, length, name.to_string()));
        Ok(())
    }

    /// An attachment record with its CRC (closes the open chunk).
    pub fn attach(
        &mut self,
        log_time: u64,
        create_time: u64,
        name: &str,
        media_type: &str,
        data: &[u8],
    ) -> io::Result<()> {
        self.close_chunk()?;
        let offset = self.pos;
        let rec = &mut self.b.record;
        let r = rec.begin(op::ATTACHMENT);
        rec.u64(log_time);
        rec.u64(create_time);
        rec.str(name);
        rec.str(media_type);
        rec.u64(data.len() as u64);
        rec.extend_from_slice(data);
        let crc = crc32fast::hash(&rec[r + 9..]);
        rec.u32(crc);
        rec.end(r);
        let length = rec.len() as u64;
        self.emit_record_buffer()?;
        self.attachment_indexes.push(AttachmentIndex {
            offset,
            length,
            log_time,
            create_time,
            data_size: data.len() as u64,
            name: name.to_string(),
            media_type: media_type.to_string(),
        });
        Ok(())
    }

    /// Closes the open chunk and flushes the output: everything so far is in the kernel's hands.
    pub fn flush(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        self.out.flush()
    }

    /// Data end, the summary, the summary offsets, the footer and the closing magic, then a
    /// flush of the output.
    pub fn finish(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        let r = self.b.record.begin(op::DATA_END);
        self.b.record.u32(self.data_crc.clone().finalize());
        self.b.record.end(r);
        self.out.write_all(&self.b.record)?;
        self.pos += self.b.record.len() as u64;
        self.b.record.clear();

        let summary_start = self.pos;
        let s = &mut self.b.record;
        let mut groups: Vec<(u8, usize, usize)> = Vec::with_capacity(6);
        let mut group = |s: &mut Vec<u8>, opcode: u8, from: usize| {
            if s.len() > from {
                groups.push((opcode, from, s.len() - from));
            }
        };
        let from = s.len();
        s.extend_from_slice(&self.schema_records);
        group(s, op::SCHEMA, from);
        let from = s.len();
        s.extend_from_slice(&self.channel_records);
        group(s, op::CHANNEL, from);

        let from = s.len();
        let r = s.begin(op::STATISTICS);
        let messages: u64 = self.channel_message_counts.iter().sum();
        let (start_ns, end_ns) = self.message_bounds.unwrap_or((0, 0));
        s.u64(messages);
        s.u16(self.schemas);
        s.u32(self.channels as u32);
        s.u32(self.attachment_indexes.len() as u32);
        s.u32(self.metadata_indexes.len() as u32);
        s.u32(self.b.chunk_indexes.len() as u32);
        s.u64(start_ns);
        s.u64(end_ns);
        let counted = self
            .channel_message_counts
            .iter()
            .filter(|&&n| n > 0)
            .count();
        s.u32((counted * 10) as u32);
        for (slot, &n) in self.channel_message_counts.iter().enumerate() {
            if n > 0 {
                s.u16(slot as u16 + 1);
                s.u64(n);
            }
        }
        s.end(r);
        group(s, op::STATISTICS, from);

        let from = s.len();
        for c in &self.b.chunk_indexes {
            let r = s.begin(op::CHUNK_INDEX);
            s.u64(c.start_ns);
            s.u64(c.end_ns);
            s.u64(c.offset);
            s.u64(c.length);
            let with_index = c.message_index_offsets.iter().filter(|&&o| o > 0).count();
            s.u32((with_index * 10) as u32);
            for (slot, &o) in c.message_index_offsets.iter().enumerate() {
                if o > 0 {
                    s.u16(slot as u16 + 1);
                    s.u64(o);
                }
            }
            s.u64(c.message_index_length);
            s.str("zstd");
            s.u64(c.compressed_size);
            s.u64(c.uncompressed_size);
            s.end(r);
        }
        group(s, op::CHUNK_INDEX, from);

        let from = s.len();
        for a in &self.attachment_indexes {
            let r = s.begin(op::ATTACHMENT_INDEX);
            s.u64(a.offset);
            s.u64(a.length);
            s.u64(a.log_time);
            s.u64(a.create_time);
            s.u64(a.data_size);
            s.str(&a.name);
            s.str(&a.media_type);
            s.end(r);
        }
        group(s, op::ATTACHMENT_INDEX, from);

        let from = s.len();
        for (offset, length, name) in &self.metadata_indexes {
            let r = s.begin(op::METADATA_INDEX);
            s.u64(*offset);
            s.u64(*length);
            s.str(name);
            s.end(r);
        }
        group(s, op::METADATA_INDEX, from);

        let summary_offset_start = summary_start + s.len() as u64;
        for &(opcode, from, len) in &groups {
            let r = s.begin(op::SUMMARY_OFFSET);
            s.u8(opcode);
            s.u64(summary_start + from as u64);
            s.u64(len as u64);
            s.end(r);
        }
        // The footer's CRC covers the summary and the footer up to itself, its length included,
        // so the length is written first rather than patched afterwards.
        s.u8(op::FOOTER);
        s.u64(8 + 8 + 4);
        s.u64(summary_start);
        s.u64(summary_offset_start);
        let summary_crc = crc32fast::hash(s);
        s.u32(summary_crc);
        s.extend_from_slice(MAGIC);
        self.out.write_all(s)?;
        self.pos += s.len() as u64;
        s.clear();
        self.out.flush()
    }

    /// Bytes written to the output so far.
    pub fn position(&self) -> u64 {
        self.pos
    }

    /// The output and the buffers, for the next file.
    pub fn into_parts(self) -> (W, Buffers) {
        (self.out, self.b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file of `n` messages on two channels, with metadata and an attachment, flushed every
    /// `per_chunk` messages; read back by the `mcap` crate (the reference reader here; the
    /// system tests add Python's, rosbags' and Foxglove's).
    fn write_file(n: u32, per_chunk: u32, level: i32) -> Vec<u8> {
        let mut w =
            McapWriter::new(Vec::new(), "ros2", "test", Buffers::new(level).unwrap()).unwrap();
        let s1 = w.add_schema("a/msg/A", "ros2msg", b"float64 x").unwrap();
        let s2 = w.add_schema("b/msg/B", "ros2msg", b"string y").unwrap();
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
        let c1 = w.add_channel(s1, "/a", "cdr", &meta).unwrap();
        let c2 = w.add_channel(s2, "/b", "cdr", &BTreeMap::new()).unwrap();
        let _unused = w
            .add_channel(s2, "/never", "cdr", &BTreeMap::new())
            .unwrap();
        w.write_metadata("first", &BTreeMap::from([("k".into(), "v".into())]))
            .unwrap();
        w.attach(5, 6, "config.toml", "application/toml", b"x = 1\n")
            .unwrap();
        for k in 0..n {
            let data: Vec<u8> = format!("m{k}:{:.4}", (k as f64 * 1e-2).sin()).into_bytes();
            let ch = if k % 3 == 0 { c2 } else { c1 };
            w.write_message(ch, k, 1_000 + u64::from(k), 2_000 + u64::from(k), &data)
                .unwrap();
            if (k + 1) % per_chunk == 0 {
                w.flush().unwrap();
            }
        }
        w.write_metadata("end", &BTreeMap::new()).unwrap();
        w.finish().unwrap();
        let pos = w.position();
        let (out, _) = w.into_parts();
        assert_eq!(pos, out.len() as u64);
        out
    }

    #[test]
    fn the_mcap_crate_reads_every_record_and_index_back() {
        let n = 1000;
        let file = write_file(n, 128, 1);
        // Linear read, chunk CRCs checked.
        let msgs: Vec<_> = mcap::MessageStream::new(&file)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(msgs.len(), n as usize);
        for (k, m) in msgs.iter().enumerate() {
            assert_eq!(m.sequence, k as u32);
            assert_eq!(m.log_time, 1_000 + k as u64);
            assert_eq!(m.publish_time, 2_000 + k as u64);
            assert_eq!(m.channel.topic, if k % 3 == 0 { "/b" } else { "/a" });
            assert_eq!(
                &m.data[..],
                format!("m{k}:{:.4}", (k as f64 * 1e-2).sin()).as_bytes()
            );
        }
        // The summary: statistics, chunk indexes and through them every message index.
        let summary = mcap::Summary::read(&file).unwrap().expect("a summary");
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, u64::from(n));
        assert_eq!((stats.schema_count, stats.channel_count), (2, 3));
        assert_eq!((stats.attachment_count, stats.metadata_count), (1, 2));
        assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
        assert_eq!(summary.chunk_indexes.len(), (n as usize).div_ceil(128));
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (1_000, 1_000 + u64::from(n) - 1)
        );
        assert_eq!(stats.channel_message_counts.get(&2), Some(&334));
        assert_eq!(stats.channel_message_counts.get(&3), None);
        assert_eq!(summary.channels.len(), 3);
        assert_eq!(summary.schemas.len(), 2);
        assert_eq!(summary.attachment_indexes[0].name, "config.toml");
        let names: Vec<_> = summary.metadata_indexes.iter().map(|m| &m.name).collect();
        assert_eq!(names, ["first", "end"]);
        let mut seen = 0;
        for ci in &summary.chunk_indexes {
            let indexes = summary.read_message_indexes(&file, ci).unwrap();
            for entries in indexes.values() {
                for e in entries {
                    let m = summary.seek_message(&file, ci, e).unwrap();
                    assert_eq!(m.log_time, e.log_time);
                    seen += 1;
                }
            }
        }
        assert_eq!(seen, n);
        // The footer's summary CRC and the data end's CRC are what mcap computes.
        let footer = mcap::read::footer(&file).unwrap();
        let s = footer.summary_start as usize;
        let crc_end = file.len() - 8 - 4;
        assert_eq!(footer.summary_crc, crc32fast::hash(&file[s..crc_end]));
        let data_end = s - 13;
        assert_eq!(file[data_end], op::DATA_END);
        let data_crc = u32::from_le_bytes(file[data_end + 9..data_end + 13].try_into().unwrap());
        assert_eq!(data_crc, crc32fast::hash(&file[..data_end]));
    }

    #[test]
    fn a_negative_zstd_level_reaches_zstd() {
        let size = |file: &[u8]| -> u64 {
            let s = mcap::Summary::read(file).unwrap().unwrap();
            s.chunk_indexes.iter().map(|c| c.compressed_size).sum()
        };
        let (fast, one) = (write_file(3000, 3000, -20), write_file(3000, 3000, 1));
        assert!(
            size(&fast) > size(&one) * 11 / 10,
            "level -20 gave {} B, level 1 {} B: the negative level did not reach zstd",
            size(&fast),
            size(&one)
        );
    }

    #[test]
    fn a_chunk_closes_at_its_size_limit_without_a_flush() {
        let mut w = McapWriter::new(Vec::new(), "ros2", "test", Buffers::new(1).unwrap()).unwrap();
        let s = w.add_schema("a/msg/A", "ros2msg", b"uint8[] x").unwrap();
        let c = w.add_channel(s, "/a", "cdr", &BTreeMap::new()).unwrap();
        let data = vec![7u8; 100 << 10];
        for k in 0..25 {
            w.write_message(c, k, u64::from(k), u64::from(k), &data)
                .unwrap();
        }
        w.finish().unwrap();
        let (file, _) = w.into_parts();
        let summary = mcap::Summary::read(&file).unwrap().unwrap();
        assert_eq!(
            summary.chunk_indexes.len(),
            3,
            "11 + 11 + 3 messages of 100 KiB"
        );
        assert!(
            summary
                .chunk_indexes
                .iter()
                .all(|c| c.uncompressed_size <= (CHUNK_LIMIT_BYTES + (101 << 10)) as u64)
        );
        assert_eq!(mcap::MessageStream::new(&file).unwrap().count(), 25);
    }
}
