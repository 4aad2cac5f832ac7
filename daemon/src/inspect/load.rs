//! A log (one file or a session) decoded into typed messages: streamed one message at a time
//! ([`scan`], constant memory, for summaries and CSV of hour-long logs) or collected ([`load`]).

use super::read::{self, FileReport, Item};
pub use rtmaster_shared::cdr::decode::Msg;
use rtmaster_shared::cdr::decode::{
    ControllerStateMsg, CycleTimingMsg, DiagnosticArrayMsg, JointStateMsg, LogMsg,
};
use rtmaster_shared::topics;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Seconds since the run's start, inclusive bounds.
#[derive(Debug, Clone, Copy, Default)]
pub struct Window {
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
}

impl Window {
    fn contains(&self, t_s: f64) -> bool {
        self.from_s.is_none_or(|f| t_s >= f) && self.to_s.is_none_or(|t| t_s <= t)
    }
}

/// Everything about a log except its per-message data.
#[derive(Debug, Default, Clone)]
pub struct LogInfo {
    pub files: Vec<FileReport>,
    /// The `rtmaster` metadata record of the first file.
    pub metadata: BTreeMap<String, String>,
    /// The `rtmaster_end` record of the last finished file.
    pub end_metadata: Option<BTreeMap<String, String>>,
    /// The `rtmaster_emulators` record (joint → its real-time settings), when `launch` knew them.
    pub emulator_rt: BTreeMap<String, String>,
    pub config_toml: Option<String>,
    pub period_ns: u64,
    pub start_wall_ns: u64,
    pub joint_names: Vec<String>,
    /// Messages per topic as stored (before the time window).
    pub topic_counts: BTreeMap<String, u64>,
    pub decode_errors: Vec<String>,
}

impl LogInfo {
    pub fn complete(&self) -> bool {
        self.files.iter().all(|f| f.complete)
    }

    /// Seconds since the run's start of a stamp.
    pub fn time_s(&self, stamp_ns: u64) -> f64 {
        stamp_ns.saturating_sub(self.start_wall_ns) as f64 * 1e-9
    }

    fn apply_metadata(&mut self) {
        let m = &self.metadata;
        self.period_ns = m.get("period_ns").and_then(|v| v.parse().ok()).unwrap_or(0);
        self.start_wall_ns = m
            .get("start_wall_ns")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        self.joint_names = m
            .get("joints")
            .map(|j| {
                j.split(',')
                    .filter(|s| !s.is_empty())
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default();
    }
}

/// `data` decoded as a message of topic `t` by the topic table's decoder; `None` for a topic
/// rtmaster does not log.
pub(super) fn decode_msg(t: &str, data: &[u8]) -> Result<Option<Msg>, String> {
    topics::decode(t, data)
        .transpose()
        .map_err(|e| format!("{t}: {e}"))
}

/// True unless `topic` is one this build logs and `schema_text` is not its schema.
fn current_schema(topic: &str, schema_text: &[u8]) -> bool {
    topics::find(topic).is_none_or(|(_, t)| t.schema_text().as_bytes() == schema_text)
}

/// Reads every file of the log in order and hands each message of `topics` (all if `None`)
/// inside `window` to `on_msg`, decoded, with the log's metadata known so far.
pub fn scan(
    path: &Path,
    window: Window,
    topics: Option<&[&str]>,
    mut on_msg: impl FnMut(&LogInfo, Msg),
) -> Result<LogInfo, String> {
    let mut info = LogInfo::default();
    for file in read::log_files(path)? {
        let mut channels: HashMap<u16, String> = HashMap::new();
        let mut unknown_channel = 0u64;
        let mut schemas: HashMap<u16, Vec<u8>> = HashMap::new();
        // Channels of a logged topic whose schema text is not this build's: an older log
        // format, whose bytes this build's decoders would misread.
        let mut foreign: HashMap<u16, u64> = HashMap::new();
        let report = read::read_file(&file, |item| match item {
            Item::Schema { id, data, .. } => {
                schemas.insert(id, data);
            }
            Item::Channel {
                id,
                schema_id,
                topic,
                ..
            } => {
                if schemas
                    .get(&schema_id)
                    .is_some_and(|text| !current_schema(&topic, text))
                {
                    // A finished file repeats its definitions in the summary: keep the count.
                    foreign.entry(id).or_insert(0);
                }
                channels.insert(id, topic);
            }
            Item::Metadata { name, metadata } if name == "rtmaster" && info.metadata.is_empty() => {
                info.metadata = metadata;
                info.apply_metadata();
            }
            Item::Metadata { name, metadata } if name == "rtmaster_end" => {
                info.end_metadata = Some(metadata);
            }
            Item::Metadata { name, metadata } if name == "rtmaster_emulators" => {
                info.emulator_rt = metadata;
            }
            Item::Attachment { name, data, .. } if name == "config.toml" => {
                info.config_toml
                    .get_or_insert_with(|| String::from_utf8_lossy(&data).into_owned());
            }
            Item::Message { header, data } => {
                let Some(t) = channels.get(&header.channel_id) else {
                    // Every message of a channel whose definition was in a damaged stretch
                    // would repeat this: counted, listed once per file.
                    unknown_channel += 1;
                    return;
                };
                *info.topic_counts.entry(t.clone()).or_default() += 1;
                if let Some(n) = foreign.get_mut(&header.channel_id) {
                    *n += 1;
                    return;
                }
                if topics.is_some_and(|ts| !ts.contains(&t.as_str()))
                    || !window.contains(info.time_s(header.log_time))
                {
                    return;
                }
                match decode_msg(t, &data) {
                    Ok(Some(m)) => on_msg(&info, m),
                    Ok(None) => {}
                    Err(e) => info.decode_errors.push(e),
                }
            }
            _ => {}
        })?;
        for (id, n) in foreign.iter().filter(|(_, n)| **n > 0) {
            info.decode_errors.push(format!(
                "{}: {n} messages on {} not decoded: the file's schema for it differs from this \
                 build's (a log format of another rtmaster version; the mcap and rosbags readers \
                 decode it with the schema the file carries)",
                file.display(),
                channels.get(id).map_or("?", String::as_str)
            ));
        }
        if unknown_channel > 0 {
            info.decode_errors.push(format!(
                "{}: {unknown_channel} messages on channels never defined (their definition was \
                 lost with a damaged stretch)",
                file.display()
            ));
        }
        info.files.push(report);
    }
    Ok(info)
}

/// A whole log in memory (plots, tests). Prefer [`scan`] for long logs.
#[derive(Debug, Default)]
pub struct Log {
    pub info: LogInfo,
    pub joint_states: Vec<JointStateMsg>,
    pub controller: Vec<ControllerStateMsg>,
    pub timing: Vec<CycleTimingMsg>,
    pub rosout: Vec<LogMsg>,
    pub diagnostics: Vec<DiagnosticArrayMsg>,
}

impl std::ops::Deref for Log {
    type Target = LogInfo;
    fn deref(&self) -> &LogInfo {
        &self.info
    }
}

impl Log {
    /// The encoder-measured positions (`/joint_states.position`, rad) of each message of `msgs`
    /// (a stretch of [`Log::controller`]), matched by stamp: `None` where the log lost it.
    pub fn positions_of(&self, msgs: &[ControllerStateMsg]) -> Vec<Option<&[f64]>> {
        let mut js = self.joint_states.iter().peekable();
        msgs.iter()
            .map(|m| {
                while js.next_if(|j| j.stamp_ns < m.stamp_ns).is_some() {}
                js.peek()
                    .filter(|j| j.stamp_ns == m.stamp_ns)
                    .map(|j| j.position.as_slice())
            })
            .collect()
    }
}

pub fn load(path: &Path, window: Window) -> Result<Log, String> {
    let mut log = Log::default();
    log.info = scan(path, window, None, |_, m| match m {
        Msg::JointState(m) => log.joint_states.push(m),
        Msg::ControllerState(m) => log.controller.push(*m),
        Msg::CycleTiming(m) => log.timing.push(m),
        Msg::Rosout(m) => log.rosout.push(m),
        Msg::Diagnostics(m) => log.diagnostics.push(m),
    })?;
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::MessageHeader;
    use rtmaster_shared::cdr::schema::topic;
    use std::collections::BTreeMap;

    /// One message on `/rtmaster/cycle_timing`, under the schema `text`.
    fn file_with_schema(path: &Path, text: &str) {
        let mut w = mcap::Writer::new(std::fs::File::create(path).unwrap()).unwrap();
        let sid = w
            .add_schema("rtmaster_msgs/msg/CycleTiming", "ros2msg", text.as_bytes())
            .unwrap();
        let ch = w
            .add_channel(sid, topic::CYCLE_TIMING, "cdr", &BTreeMap::new())
            .unwrap();
        let mut cdr = rtmaster_shared::cdr::CdrWriter::default();
        let (_, t) = topics::find(topic::CYCLE_TIMING).unwrap();
        if let topics::Encoder::Cycle(encode) = t.encoder {
            let ctx = topics::CycleContext { joint_names: &[] };
            encode(&mut cdr, 5, &ctx, &Default::default());
        }
        let header = MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 5,
            publish_time: 5,
        };
        w.write_to_known_channel(&header, cdr.bytes()).unwrap();
        w.finish().unwrap();
    }

    #[test]
    fn a_logged_topic_under_another_schema_is_reported_not_misread() {
        let dir = std::env::temp_dir().join(format!("rtmaster-load-schema-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (current, old) = (dir.join("current.mcap"), dir.join("old.mcap"));
        let (_, t) = topics::find(topic::CYCLE_TIMING).unwrap();
        file_with_schema(&current, &t.schema_text());
        file_with_schema(&old, "float64 wake_latency_us\n");
        let log = load(&current, Window::default()).unwrap();
        assert_eq!((log.timing.len(), log.decode_errors.len()), (1, 0));
        let log = load(&old, Window::default()).unwrap();
        assert!(log.timing.is_empty());
        assert_eq!(log.topic_counts[topic::CYCLE_TIMING], 1);
        assert_eq!(log.decode_errors.len(), 1, "{:?}", log.decode_errors);
        assert!(
            log.decode_errors[0].contains("schema for it differs"),
            "{:?}",
            log.decode_errors
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
