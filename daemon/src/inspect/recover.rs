//! `rtmaster recover IN OUT`: a finished, compressed, indexed copy of everything readable in a
//! (possibly crashed) log, so indexed readers (Foxglove, rosbag2, Python `make_reader`) open it.

use super::read::{self, Item};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Writer};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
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
}

pub fn recover(input: &Path, output: &Path) -> Result<Recovered, String> {
    let files = read::log_files(input)?;
    let e =
        |what: &str, err: &dyn std::fmt::Display| format!("{}: {what}: {err}", output.display());
    let file = File::create(output).map_err(|x| e("create", &x))?;
    // Like every writer of ours: held while writing, so a salvage never takes the half-written
    // output for a crashed log.
    let _ = crate::logger::salvage::lock_for_writing(&file);
    let mut writer: Writer<BufWriter<File>> = crate::logger::write_options(3)
        .create(BufWriter::new(file))
        .map_err(|x| e("start MCAP", &x))?;
    let mut out = Recovered::default();
    let mut first_error: Option<String> = None;
    for path in &files {
        let mut schemas: HashMap<u16, u16> = HashMap::new();
        let mut channels: HashMap<u16, u16> = HashMap::new();
        let report = read::read_file(path, |item| {
            if first_error.is_some() {
                return;
            }
            let r: Result<(), String> = (|| {
                match item {
                    Item::Schema {
                        id,
                        name,
                        encoding,
                        data,
                    } => {
                        let new = writer
                            .add_schema(&name, &encoding, &data)
                            .map_err(|x| e("schema", &x))?;
                        schemas.insert(id, new);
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
                            *schemas.get(&schema_id).ok_or("channel before its schema")?
                        };
                        let new = writer
                            .add_channel(sid, &topic, &message_encoding, &metadata)
                            .map_err(|x| e("channel", &x))?;
                        channels.insert(id, new);
                    }
                    Item::Message { header, data } => {
                        let Some(&ch) = channels.get(&header.channel_id) else {
                            return Ok(());
                        };
                        writer
                            .write_to_known_channel(
                                &MessageHeader {
                                    channel_id: ch,
                                    ..header
                                },
                                &data,
                            )
                            .map_err(|x| e("write", &x))?;
                        out.messages += 1;
                    }
                    Item::Metadata { name, metadata } => {
                        writer
                            .write_metadata(&Metadata { name, metadata })
                            .map_err(|x| e("metadata", &x))?;
                        out.metadata += 1;
                    }
                    Item::Attachment {
                        log_time,
                        create_time,
                        name,
                        media_type,
                        data,
                    } => {
                        writer
                            .attach(&Attachment {
                                log_time,
                                create_time,
                                name,
                                media_type,
                                data: Cow::Owned(data),
                            })
                            .map_err(|x| e("attachment", &x))?;
                        out.attachments += 1;
                    }
                }
                Ok(())
            })();
            if let Err(msg) = r {
                first_error = Some(msg);
            }
        })?;
        if let Some(msg) = first_error.take() {
            return Err(msg);
        }
        if !report.complete {
            out.incomplete_inputs.push(path.clone());
        }
    }
    writer
        .write_metadata(&Metadata {
            name: "rtmaster_recovered".into(),
            metadata: BTreeMap::from([
                (
                    "sources".to_string(),
                    files
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(","),
                ),
                ("messages".to_string(), out.messages.to_string()),
                (
                    "incomplete_sources".to_string(),
                    out.incomplete_inputs.len().to_string(),
                ),
            ]),
        })
        .map_err(|x| e("metadata", &x))?;
    writer.finish().map_err(|x| e("finish", &x))?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|x| e("flush", &x.error()))?;
    file.sync_all().map_err(|x| e("fsync", &x))?;
    Ok(out)
}

pub fn main(args: RecoverArgs) -> Result<(), String> {
    let r = recover(&args.input, &args.output)?;
    for p in &r.incomplete_inputs {
        println!(
            "{}: incomplete (no footer); copied every readable message",
            p.display()
        );
    }
    println!(
        "{}: {} messages, {} metadata, {} attachments; finished and indexed",
        args.output.display(),
        r.messages,
        r.metadata,
        r.attachments
    );
    Ok(())
}
