//! One MCAP file of a session: created self-contained (schemas, channels, metadata, attachment)
//! and finished with its result checked. The records are written by the logger's own
//! [`McapWriter`] (why: `mcap_writer.rs`); `write_options` is the `mcap::Writer` set-up that
//! `recover` writes its copies with.

use super::RunInfo;
use super::bag::FileCounts;
use super::mcap_writer::{self, McapWriter};
use mcap::records::Metadata;
use mcap::{Compression, WriteOptions};
use rtmaster_shared::topics::{self, TOPICS, Topic};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// Bytes buffered per file before a `write` syscall.
pub const WRITE_BUFFER_BYTES: usize = 256 << 10;

/// A buffered file that counts its size as the writer produces it (rotation by size needs the
/// number, and the diagnostics report it) and hands its buffer back at the end, so the next
/// file reuses it: freeing and reallocating 256 KiB at every rotation fragmented the logger's
/// malloc arena and RSS stepped up by ~1.2 MB at the second rotation.
struct CountingFile {
    file: File,
    buf: Vec<u8>,
    pos: u64,
    size: Arc<AtomicU64>,
}

/// Most bytes one `write` syscall hands the kernel. The kernel (`CONFIG_PREEMPT_NONE` on the VM)
/// does not preempt a buffered write for the joints' SCHED_FIFO emulators, which share the
/// logger's CPU: one 240-KiB flush held it for up to 480 µs at a stretch and silenced whole
/// 4-kHz cycles (docs/performance.md, "The logger's write held the joints' CPU"). Between two
/// slices the thread is back in user space, where a woken emulator takes the CPU at once.
pub const WRITE_SLICE_BYTES: usize = 8 << 10;

/// `write_all` in slices of at most [`WRITE_SLICE_BYTES`].
fn write_sliced(file: &mut File, data: &[u8]) -> io::Result<()> {
    data.chunks(WRITE_SLICE_BYTES)
        .try_for_each(|slice| file.write_all(slice))
}

impl CountingFile {
    fn flush_buf(&mut self) -> io::Result<()> {
        write_sliced(&mut self.file, &self.buf)?;
        self.buf.clear();
        Ok(())
    }
}

impl Write for CountingFile {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        if self.buf.len() + data.len() > self.buf.capacity() {
            self.flush_buf()?;
        }
        if data.len() >= self.buf.capacity() {
            write_sliced(&mut self.file, data)?;
        } else {
            self.buf.extend_from_slice(data);
        }
        self.pos += data.len() as u64;
        self.size.fetch_max(self.pos, Ordering::Relaxed);
        Ok(data.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        self.flush_buf()?;
        self.file.flush()
    }
}

pub struct McapFile {
    writer: McapWriter<CountingFile>,
    pub path: PathBuf,
    size: Arc<AtomicU64>,
    /// Channel id of each topic of [`TOPICS`], by its [`topics::index`].
    channel_ids: [u16; topics::COUNT],
    /// Messages per topic and their time span, for the session's `metadata.yaml`.
    pub counts: FileCounts,
    /// Record time (ns since run start) of the first cycle written here, for time rotation.
    pub first_record_ns: Option<u64>,
    pub messages: u64,
}

/// The error and its causes: mcap's I/O error alone says "I/O error from writing", hiding the
/// ENOSPC or EIO beneath it.
fn err(path: &Path, what: &str, e: impl std::error::Error) -> String {
    let mut text = format!("{}: {what}: {e}", path.display());
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(&format!(": {c}"));
        cause = c.source();
    }
    text
}

/// `<dir>/<session>/<session>_<index>.mcap`.
pub fn file_path(session_dir: &Path, session: &str, index: usize) -> PathBuf {
    session_dir.join(format!("{session}_{index}.mcap"))
}

/// The level as the mcap crate's `u32`: it casts it back to `i32` for zstd (`as`, a bit-for-bit
/// reinterpretation), so a negative level (zstd's fast levels) passes through unchanged. The
/// test `a_negative_zstd_level_reaches_zstd_through_mcap` fails if a future mcap clamps it.
pub fn mcap_compression_level(zstd_level: i32) -> u32 {
    zstd_level as u32
}

/// The header's profile: rosbag2's MCAP conventions (ros2msg schemas, CDR messages).
pub const PROFILE: &str = "ros2";
/// The header's library: `salvage` finishes only files whose header names it.
pub const LIBRARY: &str = concat!("rtmaster ", env!("CARGO_PKG_VERSION"));

/// The `mcap::Writer` options of `recover`'s copies (the logger writes with [`McapWriter`]).
pub fn write_options(zstd_level: i32) -> WriteOptions {
    WriteOptions::new()
        .profile(PROFILE)
        .library(LIBRARY)
        .compression(Some(Compression::Zstd))
        .compression_level(mcap_compression_level(zstd_level))
        // The default is one zstd worker per core; those threads would float onto the RT core.
        .compression_threads(0)
        .chunk_size(Some(1 << 20))
        .emit_message_indexes(true)
}

/// What a file's writer reuses from the previous file: the write buffer and the writer's
/// chunk buffers and zstd context (`mcap_writer::Buffers`).
pub struct FileBuffers {
    write: Vec<u8>,
    writer: mcap_writer::Buffers,
}

impl FileBuffers {
    pub fn new(zstd_level: i32) -> Result<FileBuffers, String> {
        Ok(FileBuffers {
            write: Vec::with_capacity(WRITE_BUFFER_BYTES),
            writer: mcap_writer::Buffers::new(zstd_level)
                .map_err(|e| format!("zstd level {zstd_level}: {e}"))?,
        })
    }
}

impl McapFile {
    /// Creates the file and writes everything a reader needs before the first message, then
    /// flushes so it is on disk even if the process dies at once. `buffers` come from the
    /// previous file (or [`FileBuffers::new`]).
    pub fn create(
        path: PathBuf,
        buffers: FileBuffers,
        info: &RunInfo,
        config_toml: &str,
        file_index: usize,
    ) -> Result<McapFile, String> {
        let file = super::files::create_new(&path, super::files::FILE_MODE).map_err(|e| {
            if e.kind() == io::ErrorKind::AlreadyExists {
                format!(
                    "{}: exists: a log is never overwritten (another run of the same session \
                     name, started in the same second?)",
                    path.display()
                )
            } else {
                err(&path, "create", e)
            }
        })?;
        // A file that could not be set up (a full disk) is removed: a refused start leaves no
        // 0-byte log behind.
        Self::set_up(file, &path, buffers, info, config_toml, file_index).inspect_err(|_| {
            let _ = std::fs::remove_file(&path);
        })
    }

    fn set_up(
        file: File,
        path: &Path,
        buffers: FileBuffers,
        info: &RunInfo,
        config_toml: &str,
        file_index: usize,
    ) -> Result<McapFile, String> {
        let path = path.to_path_buf();
        // Held while the file is open, released by the kernel if we die: how the next start
        // tells a crashed file from a live one (`salvage`). Taken before the first byte.
        if let Err(e) = super::files::lock_for_writing(&file) {
            eprintln!(
                "rtmaster: warning: {}: no file lock ({e}): a salvage elsewhere could take this \
                 live file for a crashed one",
                path.display()
            );
        }
        let size = Arc::new(AtomicU64::new(0));
        let FileBuffers {
            write: mut buffer,
            writer: writer_buffers,
        } = buffers;
        buffer.clear();
        buffer.reserve(WRITE_BUFFER_BYTES);
        let counting = CountingFile {
            file,
            buf: buffer,
            pos: 0,
            size: size.clone(),
        };
        let mut writer = McapWriter::new(counting, PROFILE, LIBRARY, writer_buffers)
            .map_err(|e| err(&path, "start MCAP", e))?;
        let mut channel = |t: &Topic| -> Result<u16, String> {
            let sid = writer
                .add_schema(
                    t.schema_name(),
                    t.schema_encoding,
                    t.schema_text().as_bytes(),
                )
                .map_err(|e| err(&path, "add schema", e))?;
            let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
            writer
                .add_channel(sid, t.name, t.message_encoding, &meta)
                .map_err(|e| err(&path, "add channel", e))
        };
        let mut channel_ids = [0; topics::COUNT];
        for (id, t) in channel_ids.iter_mut().zip(&TOPICS) {
            *id = channel(t)?;
        }
        let mut metadata = info.metadata();
        metadata.insert("file_index".into(), file_index.to_string());
        writer
            .write_metadata("rtmaster", &metadata)
            .map_err(|e| err(&path, "write metadata", e))?;
        writer
            .attach(
                info.start_wall_ns,
                info.start_wall_ns,
                "config.toml",
                "application/toml",
                config_toml.as_bytes(),
            )
            .map_err(|e| err(&path, "attach config", e))?;
        writer.flush().map_err(|e| err(&path, "flush", e))?;
        Ok(McapFile {
            writer,
            path,
            size,
            channel_ids,
            counts: FileCounts::default(),
            first_record_ns: None,
            messages: 0,
        })
    }

    /// One message on topic `topic` (a [`topics::index`]).
    pub fn write(
        &mut self,
        topic: usize,
        sequence: u32,
        stamp_ns: u64,
        data: &[u8],
    ) -> Result<(), String> {
        self.messages += 1;
        self.counts.count(topic, stamp_ns);
        self.writer
            .write_message(self.channel_ids[topic], sequence, stamp_ns, stamp_ns, data)
            .map_err(|e| err(&self.path, "write", e))
    }

    /// A metadata record (closes the open chunk, like a flush).
    pub fn write_metadata(&mut self, m: &Metadata) -> Result<(), String> {
        self.writer
            .write_metadata(&m.name, &m.metadata)
            .map_err(|e| err(&self.path, "write metadata", e))
    }

    /// Closes the open chunk and pushes it to the kernel: bounds what a crash can lose.
    pub fn flush(&mut self) -> Result<(), String> {
        self.writer.flush().map_err(|e| err(&self.path, "flush", e))
    }

    /// Bytes handed to the kernel so far (closed chunks and records).
    pub fn size_bytes(&self) -> u64 {
        self.size.load(Ordering::Relaxed)
    }

    /// Writes the closing metadata, the summary and footer, then fsyncs. Returns the file's
    /// size and the buffers for the next file.
    pub fn finish(mut self, end: BTreeMap<String, String>) -> Result<(u64, FileBuffers), String> {
        self.writer
            .write_metadata("rtmaster_end", &end)
            .map_err(|e| err(&self.path, "write end metadata", e))?;
        self.writer
            .finish()
            .map_err(|e| err(&self.path, "finish", e))?;
        let (mut counting, writer) = self.writer.into_parts();
        counting.flush().map_err(|e| err(&self.path, "flush", e))?;
        counting
            .file
            .sync_all()
            .map_err(|e| err(&self.path, "fsync", e))?;
        Ok((
            self.size.load(Ordering::Relaxed),
            FileBuffers {
                write: counting.buf,
                writer,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::MessageHeader;
    use std::io::Cursor;

    /// Writes 3000 messages of names and slowly varying numbers (like a control log) at `level`; returns
    /// the file and the total compressed size of its chunks.
    fn write_at(level: i32) -> (Vec<u8>, u64) {
        let mut w = write_options(level)
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let sid = w.add_schema("t", "ros2msg", b"float64[] x").unwrap();
        let ch = w.add_channel(sid, "/t", "cdr", &BTreeMap::new()).unwrap();
        for k in 0..3000u32 {
            let data: Vec<u8> = (0..32)
                .map(|j| format!("joint_{j}={:.2};", (k as f64 * 1e-3 + j as f64).sin()))
                .flat_map(String::into_bytes)
                .collect();
            let header = MessageHeader {
                channel_id: ch,
                sequence: k,
                log_time: k as u64,
                publish_time: k as u64,
            };
            w.write_to_known_channel(&header, &data).unwrap();
        }
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let compressed = summary
            .chunk_indexes
            .iter()
            .map(|c| c.compressed_size)
            .sum();
        (bytes, compressed)
    }

    /// `recover`'s copies (`write_options`); the logger's own writer has the same test.
    #[test]
    fn a_negative_zstd_level_reaches_zstd_through_mcap() {
        let (file_1, size_1) = write_at(1);
        let (file_fast, size_fast) = write_at(-20);
        // zstd's fast levels trade ratio for speed: if the level were clamped to 0 or 1 the
        // chunks would be the same size or smaller.
        assert!(
            size_fast > size_1 * 11 / 10,
            "level -20 gave {size_fast} B, level 1 {size_1} B: the negative level did not reach zstd"
        );
        for file in [&file_1, &file_fast] {
            let n = mcap::MessageStream::new(file).unwrap().count();
            assert_eq!(n, 3000, "every message reads back");
        }
    }
}
