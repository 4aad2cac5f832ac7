//! A whole log (one file or a session) decoded into typed messages.

use super::read::{self, FileReport, Item};
use rtmaster_shared::cdr::decode::{
    self, ControllerStateMsg, CycleTimingMsg, DiagnosticArrayMsg, JointStateMsg, LogMsg,
};
use rtmaster_shared::cdr::schema::topic;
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

#[derive(Debug, Default)]
pub struct Log {
    pub files: Vec<FileReport>,
    /// The `rtmaster` metadata record of the first file.
    pub metadata: BTreeMap<String, String>,
    /// The `rtmaster_end` record of the last finished file.
    pub end_metadata: Option<BTreeMap<String, String>>,
    pub config_toml: Option<String>,
    pub period_ns: u64,
    pub start_wall_ns: u64,
    pub joint_names: Vec<String>,
    pub joint_states: Vec<JointStateMsg>,
    pub controller: Vec<ControllerStateMsg>,
    pub timing: Vec<CycleTimingMsg>,
    pub rosout: Vec<LogMsg>,
    pub diagnostics: Vec<DiagnosticArrayMsg>,
    /// Messages per topic as stored (before the time window).
    pub topic_counts: BTreeMap<String, u64>,
    pub decode_errors: Vec<String>,
}

impl Log {
    pub fn complete(&self) -> bool {
        self.files.iter().all(|f| f.complete)
    }

    /// Seconds since the run's start of a stamp.
    pub fn time_s(&self, stamp_ns: u64) -> f64 {
        stamp_ns.saturating_sub(self.start_wall_ns) as f64 * 1e-9
    }
}

pub fn load(path: &Path, window: Window) -> Result<Log, String> {
    let mut log = Log::default();
    for file in read::log_files(path)? {
        let mut topics: HashMap<u16, String> = HashMap::new();
        let mut first_meta = log.metadata.is_empty();
        let report = read::read_file(&file, |item| match item {
            Item::Channel { id, topic, .. } => {
                topics.insert(id, topic);
            }
            Item::Metadata { name, metadata } if name == "rtmaster" && first_meta => {
                log.metadata = metadata;
                first_meta = false;
            }
            Item::Metadata { name, metadata } if name == "rtmaster_end" => {
                log.end_metadata = Some(metadata);
            }
            Item::Attachment { name, data, .. } if name == "config.toml" => {
                log.config_toml
                    .get_or_insert_with(|| String::from_utf8_lossy(&data).into_owned());
            }
            Item::Message { header, data } => {
                if log.period_ns == 0 {
                    apply_metadata(&mut log);
                }
                let Some(t) = topics.get(&header.channel_id) else {
                    log.decode_errors
                        .push(format!("message on unknown channel {}", header.channel_id));
                    return;
                };
                *log.topic_counts.entry(t.clone()).or_default() += 1;
                if !window.contains(log.time_s(header.log_time)) {
                    return;
                }
                if let Err(e) = decode_into(&mut log, t, &data) {
                    log.decode_errors.push(format!("{t}: {e}"));
                }
            }
            _ => {}
        })?;
        log.files.push(report);
    }
    if log.period_ns == 0 {
        apply_metadata(&mut log);
    }
    Ok(log)
}

fn apply_metadata(log: &mut Log) {
    let m = &log.metadata;
    log.period_ns = m.get("period_ns").and_then(|v| v.parse().ok()).unwrap_or(0);
    log.start_wall_ns = m
        .get("start_wall_ns")
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    log.joint_names = m
        .get("joints")
        .map(|j| {
            j.split(',')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default();
}

fn decode_into(log: &mut Log, t: &str, data: &[u8]) -> Result<(), String> {
    let e = |e: rtmaster_shared::cdr::CdrError| e.to_string();
    match t {
        topic::JOINT_STATES => log.joint_states.push(decode::joint_state(data).map_err(e)?),
        topic::CONTROLLER_STATE => log
            .controller
            .push(decode::controller_state(data).map_err(e)?),
        topic::CYCLE_TIMING => log.timing.push(decode::cycle_timing(data).map_err(e)?),
        topic::ROSOUT => log.rosout.push(decode::log(data).map_err(e)?),
        topic::DIAGNOSTICS => log
            .diagnostics
            .push(decode::diagnostic_array(data).map_err(e)?),
        _ => {}
    }
    Ok(())
}
