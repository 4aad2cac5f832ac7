//! Reading MCAP files record by record, tolerating a missing footer (a crashed writer).
//!
//! The indexed readers need the summary at the end of the file; a killed logger never wrote it.
//! The linear reader with `skip_end_magic` reads every complete record in file order and reports
//! where the data stopped, so `inspect` and `recover` share this one path.

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::io::Read;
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
    /// Why reading stopped early (truncated chunk, bad CRC, …), if it did.
    pub error: Option<String>,
    pub messages: u64,
}

/// Reads `path` in file order, calling `visit` for each record; never fails on a truncated tail.
pub fn read_file(path: &Path, mut visit: impl FnMut(Item)) -> Result<FileReport, String> {
    let mut file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true),
    );
    let mut report = FileReport {
        path: path.to_path_buf(),
        complete: false,
        error: None,
        messages: 0,
    };
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need);
                let n = loop {
                    match file.read(buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(format!("{}: {e}", path.display())),
                    }
                };
                reader.notify_read(n);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(record) => {
                        if let Record::Message { .. } = record {
                            report.messages += 1;
                        }
                        if let Record::Footer(_) = record {
                            report.complete = true;
                        }
                        if let Some(item) = to_item(record) {
                            visit(item);
                        }
                    }
                    Err(e) => {
                        report.error = Some(e.to_string());
                        break;
                    }
                }
            }
            Err(e) => {
                report.error = Some(e.to_string());
                break;
            }
        }
    }
    if report.complete {
        // Anything after the footer is not our concern; a clean file has nothing.
        report.error = None;
    }
    Ok(report)
}

fn to_item(record: Record<'_>) -> Option<Item> {
    Some(match record {
        Record::Schema { header, data } => Item::Schema {
            id: header.id,
            name: header.name,
            encoding: header.encoding,
            data: data.into_owned(),
        },
        Record::Channel(c) => Item::Channel {
            id: c.id,
            schema_id: c.schema_id,
            topic: c.topic,
            message_encoding: c.message_encoding,
            metadata: c.metadata,
        },
        Record::Message { header, data } => Item::Message {
            header,
            data: data.into_owned(),
        },
        Record::Metadata(m) => Item::Metadata {
            name: m.name,
            metadata: m.metadata,
        },
        Record::Attachment { header, data, .. } => Item::Attachment {
            log_time: header.log_time,
            create_time: header.create_time,
            name: header.name,
            media_type: header.media_type,
            data: data.into_owned(),
        },
        _ => return None,
    })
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
