//! Reading MCAP files record by record, tolerating a missing footer (a crashed writer) and
//! damage (a torn page, a flipped bit): [`super::records`] skips what is bad, resynchronises on
//! the next record that proves itself and reports each skipped stretch, so `inspect`, `recover`
//! and the salvage at start share this one path and lose only the damaged part.

use super::records::{self, Limits, Loss, Record};
use mcap::records::MessageHeader;
use std::fs::File;
use std::path::{Path, PathBuf};

/// One record a reader cares about, owned.
#[derive(Debug, Clone)]
pub enum Item {
    Schema {
        id: u16,
        name: String,
        encoding: String,
        data: Vec<u8>,
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
        metadata: std::collections::BTreeMap<String, String>,
    },
    Message {
        header: MessageHeader,
        data: Vec<u8>,
    },
    Metadata {
        name: String,
        metadata: std::collections::BTreeMap<String, String>,
    },
    Attachment {
        log_time: u64,
        create_time: u64,
        name: String,
        media_type: String,
        data: Vec<u8>,
    },
}

/// How reading one file ended.
#[derive(Debug, Clone, PartialEq)]
pub struct FileReport {
    pub path: PathBuf,
    /// A footer was read: the writer finished the file.
    pub complete: bool,
    /// What was skipped, one line per stretch (bytes, cycles, reason), if anything was.
    pub error: Option<String>,
    pub messages: u64,
    /// Every stretch skipped, in file order.
    pub lost: Vec<Loss>,
}

/// Reads `path` in file order, calling `visit` for each record; never fails on a truncated tail
/// or a damaged stretch (see [`FileReport::lost`]).
pub fn read_file(path: &Path, visit: impl FnMut(Item)) -> Result<FileReport, String> {
    let file = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    read_open(&file, path, Limits::default(), visit)
}

/// As [`read_file`], on a file the caller opened (the salvager opens without following links
/// and holds a lock), with explicit ceilings.
pub fn read_open(
    file: &File,
    path: &Path,
    limits: Limits,
    mut visit: impl FnMut(Item),
) -> Result<FileReport, String> {
    let scan = records::scan_file(file, limits, |r| visit(to_item(r)))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let error = (!scan.losses.is_empty()).then(|| {
        scan.losses
            .iter()
            .map(Loss::describe)
            .collect::<Vec<_>>()
            .join("; ")
    });
    Ok(FileReport {
        path: path.to_path_buf(),
        complete: scan.complete,
        error,
        messages: scan.messages,
        lost: scan.losses,
    })
}

fn to_item(record: Record<'_>) -> Item {
    match record {
        Record::Schema {
            id,
            name,
            encoding,
            data,
        } => Item::Schema {
            id,
            name: name.to_string(),
            encoding: encoding.to_string(),
            data: data.to_vec(),
        },
        Record::Channel {
            id,
            schema_id,
            topic,
            message_encoding,
            metadata,
        } => Item::Channel {
            id,
            schema_id,
            topic: topic.to_string(),
            message_encoding: message_encoding.to_string(),
            metadata,
        },
        Record::Message { header, data } => Item::Message {
            header,
            data: data.to_vec(),
        },
        Record::Metadata { name, metadata } => Item::Metadata {
            name: name.to_string(),
            metadata,
        },
        Record::Attachment {
            log_time,
            create_time,
            name,
            media_type,
            data,
        } => Item::Attachment {
            log_time,
            create_time,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: data.to_vec(),
        },
    }
}

/// The files of a log: the file itself, or every `<name>_<N>.mcap` of a session folder by N.
pub fn log_files(path: &Path) -> Result<Vec<PathBuf>, String> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut files: Vec<(u64, PathBuf)> = std::fs::read_dir(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .filter_map(|p| {
            let stem = p.file_stem()?.to_str()?;
            let n = stem.rsplit_once('_')?.1.parse().ok()?;
            Some((n, p))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no <session>_<N>.mcap files", path.display()));
    }
    Ok(files.into_iter().map(|(_, p)| p).collect())
}
