//! `rtmaster recover IN OUT`: a finished, compressed, indexed copy of everything readable in a
//! (possibly crashed) log, so indexed readers (Foxglove, rosbag2, Python `make_reader`) open it.

use super::read::{self, Item};
use super::records::{Limits, Loss};
use crate::logger::files;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Writer};
use rtmaster_shared::topics::{TOPICS, Topic};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct RecoverArgs {
    /// A log file (or a session folder: every file, in order, into one output).
    pub input: PathBuf,
    /// The finished copy to write.
    pub output: PathBuf,
}

#[derive(Debug, Default, PartialEq)]
pub struct Recovered {
    pub messages: u64,
    pub metadata: u64,
    pub attachments: u64,
    pub incomplete_inputs: Vec<PathBuf>,
    /// What the readers skipped, per input file: damage (a stretch with readable data after it,
    /// or in a finished file).
    pub lost: Vec<(PathBuf, Loss)>,
    /// The end of a crashed (footer-less) input that ends inside a record: the write the crash
    /// interrupted. Lost by the crash, not by damage to what was written: reported, but no cause
    /// for `recover`'s exit status, since every crashed log may end so.
    pub torn_ends: Vec<(PathBuf, Loss)>,
    /// Messages read but not copied: their channel's definition was in a lost stretch and could
    /// not be rebuilt.
    pub orphaned_messages: u64,
    /// Channels whose definition was lost where the writer put it (the first chunk) but found
    /// elsewhere: (input, channel id, topic, where from).
    pub rebuilt_channels: Vec<(PathBuf, u16, String, Rebuilt)>,
}

/// Where a lost channel definition came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rebuilt {
    /// A copy of the definition further on in the file (a finished file's summary section).
    LaterRecord,
    /// The channels every rtmaster log defines, in the logger's order
    /// (`rtmaster_shared::topics::TOPICS`), accepted only when the channel's messages decode
    /// as that type.
    LoggerTable,
}

impl Rebuilt {
    fn describe(self) -> &'static str {
        match self {
            Rebuilt::LaterRecord => "from its copy in the file's summary",
            Rebuilt::LoggerTable => {
                "from rtmaster's own channel table (its messages decode as that type)"
            }
        }
    }
}

impl Recovered {
    /// Every readable message was copied and nothing was skipped.
    pub fn lossless(&self) -> bool {
        self.lost.is_empty() && self.orphaned_messages == 0
    }
}

/// Schema and channel definitions of one file, wherever they are (the first chunk, or the summary
/// section of a finished file), keyed by the file's ids.
#[derive(Default)]
struct Definitions {
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, (u16, String, String, BTreeMap<String, String>)>,
}

/// A first pass over `source` that keeps only its definitions: a message whose channel was
/// defined in a damaged stretch is then still copied if the definition is repeated further on.
fn definitions(source: &File, path: &Path, limits: Limits) -> Result<Definitions, String> {
    let mut d = Definitions::default();
    read::read_open(source, path, limits, |item| match item {
        Item::Schema {
            id,
            name,
            encoding,
            data,
        } => {
            d.schemas.entry(id).or_insert((name, encoding, data));
        }
        Item::Channel {
            id,
            schema_id,
            topic,
            message_encoding,
            metadata,
        } => {
            d.channels
                .entry(id)
                .or_insert((schema_id, topic, message_encoding, metadata));
        }
        _ => {}
    })?;
    Ok(d)
}

/// The topic rtmaster's logger gives channel `id`, if `data` (one of its messages) decodes as
/// that topic's type.
fn logger_channel(id: u16, data: &[u8]) -> Option<&'static Topic> {
    // The logger adds them in this order, and the MCAP writer numbers channels from 1.
    let t = TOPICS.get(usize::from(id).checked_sub(1)?)?;
    t.decode(data).is_ok().then_some(t)
}

/// `<output>.recovering`: the copy is written there and renamed over `output` at the end, so an
/// interrupted or failed recover leaves `output` as it was.
fn temp_path(output: &Path) -> PathBuf {
    let mut name = output.as_os_str().to_owned();
    name.push(".recovering");
    PathBuf::from(name)
}

/// `output` resolved without requiring it to exist: its folder canonical, its name kept.
fn resolved(output: &Path) -> Option<PathBuf> {
    let name = output.file_name()?;
    let dir = match output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(dir.canonicalize().ok()?.join(name))
}

/// Refuses an output that is, or would become, one of the inputs: the same path, a symlink to it,
/// a hard link of it, or a file the session folder being read would take as one of its own.
pub fn refuse_overlap(input: &Path, files: &[PathBuf], output: &Path) -> Result<(), String> {
    let refuse = |why: String| {
        Err(format!(
            "{}: refused: {why}; recover writes a new file and never replaces its input",
            output.display()
        ))
    };
    if output.is_dir() {
        return refuse("a folder".into());
    }
    let out_meta = std::fs::metadata(output).ok();
    let out_resolved = resolved(output);
    for f in files {
        let same_inode = out_meta.as_ref().is_some_and(|o| {
            std::fs::metadata(f).is_ok_and(|m| m.dev() == o.dev() && m.ino() == o.ino())
        });
        let same_path = out_resolved.is_some() && f.canonicalize().ok() == out_resolved;
        if same_inode || same_path {
            return refuse(format!("it is the input {}", f.display()));
        }
    }
    if input.is_dir()
        && let (Some(out), Ok(dir)) = (&out_resolved, input.canonicalize())
        && out.parent() == Some(dir.as_path())
        && read::log_files(&dir).is_ok_and(|_| {
            out.file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.rsplit_once('_'))
                .is_some_and(|(_, n)| n.parse::<u64>().is_ok())
                && out.extension().is_some_and(|x| x == "mcap")
        })
    {
        return refuse(format!(
            "inside the session folder {} it would be read as one of its files",
            input.display()
        ));
    }
    Ok(())
}

/// `rtmaster recover`: reads `input` (a file or a session folder), writes `<output>.recovering`
/// (0600) and renames it over `output` once finished and fsynced.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, String> {
    let files = read::log_files(input)?;
    refuse_overlap(input, &files, output)?;
    let mut sources = Vec::with_capacity(files.len());
    for p in &files {
        let f = File::open(p).map_err(|e| format!("{}: {e}", p.display()))?;
        sources.push((p.clone(), f));
    }
    let tmp = temp_path(output);
    let file = files::create_replacing_stale(&tmp, files::FILE_MODE)?;
    let result = recover_into(&sources, file, Limits::default(), output).and_then(|r| {
        std::fs::rename(&tmp, output)
            .map_err(|x| format!("{}: rename {}: {x}", output.display(), tmp.display()))?;
        let _ = files::fsync_dir(output.parent().unwrap_or(Path::new(".")));
        Ok(r)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Copies every readable record of `sources` (opened by the caller, read in order) into `out`,
/// then finishes, flushes and fsyncs it. `name` is what errors call the output.
pub fn recover_into(
    sources: &[(PathBuf, File)],
    out_file: File,
    limits: Limits,
    name: &Path,
) -> Result<Recovered, String> {
    let mut salvage = Salvage::start(out_file, name)?;
    for (path, source) in sources {
        salvage.copy_input(path, source, limits)?;
    }
    salvage.finish(sources)
}

/// An error of the output `name`'s: what failed, and why.
fn fail(name: &Path, what: &str, err: &dyn std::fmt::Display) -> String {
    format!("{}: {what}: {err}", name.display())
}

/// The output being written, and what has gone into it so far.
struct Salvage<'a> {
    writer: Writer<BufWriter<File>>,
    out: Recovered,
    /// What errors call the output.
    name: &'a Path,
}

/// One input's schema and channel ids mapped to the output's, and its definitions wherever they
/// are in the file.
struct InputIds {
    defs: Definitions,
    schemas: HashMap<u16, u16>,
    channels: HashMap<u16, u16>,
    /// Channels not defined where the reader met their messages: rebuilt once (Some), or known
    /// to be beyond repair (None).
    rebuilt: HashMap<u16, Option<u16>>,
}

impl<'a> Salvage<'a> {
    fn start(out_file: File, name: &'a Path) -> Result<Salvage<'a>, String> {
        // Like every writer of ours: held while writing, so a salvage never takes the
        // half-written output for a crashed log.
        let _ = files::lock_for_writing(&out_file);
        let writer = crate::logger::write_options(3)
            .create(BufWriter::new(out_file))
            .map_err(|x| fail(name, "start MCAP", &x))?;
        Ok(Salvage {
            writer,
            out: Recovered::default(),
            name,
        })
    }

    /// Every readable record of one input, then what its reader skipped; the first error of the
    /// output ends the copy (the records after it are not written).
    fn copy_input(&mut self, path: &Path, source: &File, limits: Limits) -> Result<(), String> {
        let mut ids = InputIds {
            defs: definitions(source, path, limits)?,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            rebuilt: HashMap::new(),
        };
        let mut first_error: Option<String> = None;
        let report = read::read_open(source, path, limits, |item| {
            if first_error.is_none()
                && let Err(msg) = self.copy_item(&mut ids, path, item)
            {
                first_error = Some(msg);
            }
        })?;
        if let Some(msg) = first_error {
            return Err(msg);
        }
        self.account(path, source, report);
        Ok(())
    }

    fn copy_item(&mut self, ids: &mut InputIds, path: &Path, item: Item) -> Result<(), String> {
        let name = self.name;
        match item {
            Item::Schema {
                id,
                name: schema,
                encoding,
                data,
            } => {
                let new = self
                    .writer
                    .add_schema(&schema, &encoding, &data)
                    .map_err(|x| fail(name, "schema", &x))?;
                ids.schemas.insert(id, new);
            }
            Item::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
                metadata,
            } => {
                let sid = if schema_id == 0 {
                    0
                } else {
                    *ids.schemas
                        .get(&schema_id)
                        .ok_or("channel before its schema")?
                };
                let new = self
                    .writer
                    .add_channel(sid, &topic, &message_encoding, &metadata)
                    .map_err(|x| fail(name, "channel", &x))?;
                ids.channels.insert(id, new);
            }
            Item::Message { header, data } => self.copy_message(ids, path, header, &data)?,
            Item::Metadata {
                name: key,
                metadata,
            } => {
                self.writer
                    .write_metadata(&Metadata {
                        name: key,
                        metadata,
                    })
                    .map_err(|x| fail(name, "metadata", &x))?;
                self.out.metadata += 1;
            }
            Item::Attachment {
                log_time,
                create_time,
                name: file_name,
                media_type,
                data,
            } => {
                self.writer
                    .attach(&Attachment {
                        log_time,
                        create_time,
                        name: file_name,
                        media_type,
                        data: Cow::Owned(data),
                    })
                    .map_err(|x| fail(name, "attachment", &x))?;
                self.out.attachments += 1;
            }
        }
        Ok(())
    }

    /// A message on its output channel; on a channel rebuilt for it if its definition was lost
    /// (counted as orphaned if it cannot be).
    fn copy_message(
        &mut self,
        ids: &mut InputIds,
        path: &Path,
        header: MessageHeader,
        data: &[u8],
    ) -> Result<(), String> {
        let id = header.channel_id;
        let ch = match ids.channels.get(&id).copied() {
            Some(ch) => Some(ch),
            None => *ids.rebuilt.entry(id).or_insert_with(|| {
                rebuild_channel(&mut self.writer, &ids.defs, id, data).map(|(ch, how, topic)| {
                    let rebuilt = (path.to_path_buf(), id, topic, how);
                    self.out.rebuilt_channels.push(rebuilt);
                    ch
                })
            }),
        };
        let Some(ch) = ch else {
            self.out.orphaned_messages += 1;
            return Ok(());
        };
        let header = MessageHeader {
            channel_id: ch,
            ..header
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|x| fail(self.name, "write", &x))?;
        self.out.messages += 1;
        Ok(())
    }

    /// What the reader of one input skipped: the torn end of a crashed input apart, as lost.
    fn account(&mut self, path: &Path, source: &File, report: read::FileReport) {
        let mut lost = report.lost;
        if !report.complete {
            self.out.incomplete_inputs.push(path.to_path_buf());
            let len = source.metadata().map_or(u64::MAX, |m| m.len());
            if lost.last().is_some_and(|l| l.bytes.1 == len) {
                let tail = lost.pop().expect("checked");
                self.out.torn_ends.push((path.to_path_buf(), tail));
            }
        }
        let lost = lost.into_iter().map(|l| (path.to_path_buf(), l));
        self.out.lost.extend(lost);
    }

    /// The `rtmaster_recovered` metadata, the summary and the footer; then flushed and fsynced.
    fn finish(mut self, sources: &[(PathBuf, File)]) -> Result<Recovered, String> {
        let name = self.name;
        let provenance = provenance(sources, &self.out);
        self.writer
            .write_metadata(&provenance)
            .map_err(|x| fail(name, "metadata", &x))?;
        self.writer.finish().map_err(|x| fail(name, "finish", &x))?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|x| fail(name, "flush", &x.error()))?;
        file.sync_all().map_err(|x| fail(name, "fsync", &x))?;
        Ok(self.out)
    }
}

/// What the copy came from and what it lacks, as the metadata record `rtmaster_recovered`.
fn provenance(sources: &[(PathBuf, File)], out: &Recovered) -> Metadata {
    let described = |losses: &[(PathBuf, Loss)]| {
        losses
            .iter()
            .map(|(p, l)| format!("{}: {}", p.display(), l.describe()))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let sources = sources
        .iter()
        .map(|(p, _)| p.display().to_string())
        .collect::<Vec<_>>()
        .join(",");
    Metadata {
        name: "rtmaster_recovered".into(),
        metadata: BTreeMap::from([
            ("sources".to_string(), sources),
            ("messages".to_string(), out.messages.to_string()),
            (
                "incomplete_sources".to_string(),
                out.incomplete_inputs.len().to_string(),
            ),
            ("lost".to_string(), described(&out.lost)),
            (
                "orphaned_messages".to_string(),
                out.orphaned_messages.to_string(),
            ),
            ("torn_ends".to_string(), described(&out.torn_ends)),
        ]),
    }
}

/// Channel `id` of the input, met on a message before (or without) its definition: defined in the
/// output from the file's own definition found further on, else from rtmaster's logger table if
/// `data` decodes as that channel's type. (output channel, how, topic); `None`: it stays orphaned.
fn rebuild_channel(
    writer: &mut Writer<BufWriter<File>>,
    defs: &Definitions,
    id: u16,
    data: &[u8],
) -> Option<(u16, Rebuilt, String)> {
    if let Some((schema_id, topic, encoding, metadata)) = defs.channels.get(&id) {
        let sid = match *schema_id {
            0 => 0,
            s => {
                let (name, enc, text) = defs.schemas.get(&s)?;
                writer.add_schema(name, enc, text).ok()?
            }
        };
        let ch = writer.add_channel(sid, topic, encoding, metadata).ok()?;
        return Some((ch, Rebuilt::LaterRecord, topic.clone()));
    }
    let t = logger_channel(id, data)?;
    let sid = writer
        .add_schema(
            t.schema_name(),
            t.schema_encoding,
            t.schema_text().as_bytes(),
        )
        .ok()?;
    let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
    let ch = writer
        .add_channel(sid, t.name, t.message_encoding, &meta)
        .ok()?;
    Some((ch, Rebuilt::LoggerTable, t.name.to_string()))
}

/// `rtmaster recover`. Exit 0 only if every message of the input was copied and nothing was
/// skipped but a crashed file's torn end; a finished copy of a damaged input exits
/// [`EXIT_DATA_LOST`] (the lines before say what is missing), a failure 1. Err: (exit status,
/// reason).
pub fn main(args: RecoverArgs) -> Result<(), (u8, String)> {
    let r = recover(&args.input, &args.output).map_err(|e| (1, e))?;
    for p in &r.incomplete_inputs {
        println!("{}: incomplete (no footer)", p.display());
    }
    for (p, l) in &r.lost {
        println!("{}: {}", p.display(), l.describe());
    }
    for (p, l) in &r.torn_ends {
        println!(
            "{}: the write the crash interrupted: {}",
            p.display(),
            l.describe()
        );
    }
    for (p, id, topic, how) in &r.rebuilt_channels {
        println!(
            "{}: channel {id} ({topic}): its definition was lost; rebuilt {}",
            p.display(),
            how.describe()
        );
    }
    if r.orphaned_messages > 0 {
        println!(
            "{} messages not copied: their channel was defined in a skipped stretch",
            r.orphaned_messages
        );
    }
    println!(
        "{}: {} messages, {} metadata, {} attachments; finished and indexed{}",
        args.output.display(),
        r.messages,
        r.metadata,
        r.attachments,
        if r.lossless() && r.torn_ends.is_empty() {
            "; every message of the input was copied"
        } else if r.lossless() {
            "; everything the crash left readable was copied"
        } else {
            "; the input was damaged: see the lines above for what is missing"
        }
    );
    if r.lossless() {
        return Ok(());
    }
    let bytes: u64 = r.lost.iter().map(|(_, l)| l.bytes.1 - l.bytes.0).sum();
    Err((
        EXIT_DATA_LOST,
        format!(
            "{}: the copy is finished, but the input was damaged: {bytes} bytes in {} stretch(es) \
             skipped, {} messages not copied",
            args.output.display(),
            r.lost.len(),
            r.orphaned_messages
        ),
    ))
}

/// `recover`'s exit status when the copy is finished but lacks part of the input (README, "Exit
/// status"): 5, as a run's "completed, but control was interrupted" (`daemon/src/master/mod.rs`).
pub const EXIT_DATA_LOST: u8 = 5;
