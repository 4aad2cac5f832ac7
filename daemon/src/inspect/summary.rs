//! The numbers `rtmaster inspect` prints (and `--json` emits with these keys).

use super::load::Log;
use rtmaster_shared::cdr::decode::ControllerStateMsg;
use rtmaster_shared::config::Config;
use rtmaster_shared::metrics::{TrackingAccumulator, TrackingTable};
use rtmaster_shared::record::JointCycle;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p99_9: f64,
    pub max: f64,
}

/// Nearest-rank percentiles; NaN for no data.
pub fn percentiles(values: impl Iterator<Item = f64>) -> Percentiles {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    let at = |p: f64| {
        if v.is_empty() {
            return f64::NAN;
        }
        let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
        v[rank.clamp(1, v.len()) - 1]
    };
    Percentiles {
        p50: at(50.0),
        p99: at(99.0),
        p99_9: at(99.9),
        max: v.last().copied().unwrap_or(f64::NAN),
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct FileSummary {
    pub path: String,
    pub complete: bool,
    pub messages: u64,
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EventLine {
    pub time_s: f64,
    /// Cycle of the event (the Log message's `line` field, mod 2³²).
    pub cycle: u64,
    pub level: u8,
    pub kind: String,
    pub text: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub files: Vec<FileSummary>,
    /// False if any file lacks its footer (crashed writer): read with the linear reader.
    pub complete: bool,
    pub metadata: BTreeMap<String, String>,
    pub duration_s: f64,
    pub cycles_logged: u64,
    pub first_cycle: Option<u64>,
    pub last_cycle: Option<u64>,
    /// Cycles between the first and the last one that have no message (queue drops, lost chunk).
    pub cycles_missing: u64,
    /// Up to 20 gaps as [first missing, last missing].
    pub gaps: Vec<[u64; 2]>,
    pub messages_per_topic: BTreeMap<String, u64>,
    /// The largest `log_drops_total` any logged cycle (or the end record) carries.
    pub log_drops_total: u64,
    pub wkc_complete: u64,
    pub wkc_incomplete: u64,
    pub wkc_zero: u64,
    pub missed_deadlines_total: u64,
    pub wake_latency_us: Percentiles,
    pub compute_us: Percentiles,
    pub round_trip_us: Percentiles,
    pub events: Vec<EventLine>,
    pub decode_errors: Vec<String>,
    pub tracking: TrackingTable,
}

/// Joint records rebuilt from the logged state, for the shared tracking computation.
pub fn joint_cycles(msg: &ControllerStateMsg) -> Vec<JointCycle> {
    (0..msg.error_rad.len())
        .map(|i| JointCycle {
            error_rad: msg.error_rad[i],
            error_rate_rad_s: msg.error_rate_rad_s.get(i).copied().unwrap_or(f64::NAN),
            gain_kgm2: msg.gain_kgm2.get(i).copied().unwrap_or(f64::NAN),
            ..JointCycle::default()
        })
        .collect()
}

/// The control phase in cycle numbers: (first control cycle, number of control cycles).
///
/// The daemon logs bus start-up cycles before the trajectory starts; its `RunStarted` event
/// marks cycle k0 and its Table 1 covers control cycles kc = k − k0 < `cycle_count()` of the
/// configuration in force. A log without `RunStarted` (e.g. `sim`) starts control at cycle 0.
pub fn control_window(log: &Log) -> (u64, Option<u64>) {
    let k0 = log
        .rosout
        .iter()
        .find(|l| l.function == "RunStarted")
        .map(|l| {
            log.controller
                .iter()
                .find(|m| m.stamp_ns == l.stamp_ns)
                .map_or(l.line as u64, |m| m.cycle)
        })
        .unwrap_or(0);
    let total = log
        .config_toml
        .as_deref()
        .and_then(|t| Config::from_toml_str(t, "config.toml attachment").ok())
        .map(|c| c.cycle_count());
    (k0, total)
}

/// Table 1 from the logged encoder-measured error: the same `TrackingAccumulator` the daemon
/// and `sim` use, fed the same f64 values with the same control-cycle numbering, in cycle order,
/// so all print the same digits.
pub fn tracking(log: &Log) -> TrackingTable {
    let joints = log
        .joint_names
        .len()
        .max(log.controller.first().map_or(0, |m| m.error_rad.len()));
    let period_s = log.period_ns.max(1) as f64 * 1e-9;
    let (k0, total) = control_window(log);
    let mut acc = TrackingAccumulator::new(period_s, joints);
    for m in &log.controller {
        let Some(kc) = m.cycle.checked_sub(k0) else {
            continue;
        };
        if total.is_some_and(|t| kc >= t) {
            continue;
        }
        acc.push(kc, &joint_cycles(m));
    }
    let mut names = log.joint_names.clone();
    names.extend((names.len()..joints).map(|i| format!("joint{i}")));
    acc.finish(&names)
}

pub fn summarise(log: &Log) -> Summary {
    let mut cycles: Vec<u64> = log.controller.iter().map(|m| m.cycle).collect();
    cycles.sort_unstable();
    cycles.dedup();
    let mut gaps = Vec::new();
    let mut missing = 0;
    for w in cycles.windows(2) {
        if w[1] > w[0] + 1 {
            missing += w[1] - w[0] - 1;
            if gaps.len() < 20 {
                gaps.push([w[0] + 1, w[1] - 1]);
            }
        }
    }
    let count = |v: u8| log.timing.iter().filter(|t| t.wkc_verdict == v).count() as u64;
    let end_drops = log
        .end_metadata
        .as_ref()
        .and_then(|m| m.get("log_drops_total")?.parse().ok())
        .unwrap_or(0);
    let stamps = log.controller.iter().map(|m| m.stamp_ns);
    let duration_s = match (stamps.clone().min(), stamps.max()) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9 + log.period_ns as f64 * 1e-9,
        _ => 0.0,
    };
    Summary {
        files: log
            .files
            .iter()
            .map(|f| FileSummary {
                path: f.path.display().to_string(),
                complete: f.complete,
                messages: f.messages,
                error: f.error.clone(),
            })
            .collect(),
        complete: log.complete(),
        metadata: log.metadata.clone(),
        duration_s,
        cycles_logged: cycles.len() as u64,
        first_cycle: cycles.first().copied(),
        last_cycle: cycles.last().copied(),
        cycles_missing: missing,
        gaps,
        messages_per_topic: log.topic_counts.clone(),
        log_drops_total: log
            .timing
            .iter()
            .map(|t| t.log_drops_total as u64)
            .max()
            .unwrap_or(0)
            .max(end_drops),
        wkc_complete: count(2),
        wkc_incomplete: count(1),
        wkc_zero: count(0),
        missed_deadlines_total: log
            .timing
            .iter()
            .map(|t| t.missed_deadlines_total as u64)
            .max()
            .unwrap_or(0),
        wake_latency_us: percentiles(log.timing.iter().map(|t| t.wake_latency_us)),
        compute_us: percentiles(log.timing.iter().map(|t| t.compute_us)),
        round_trip_us: percentiles(log.timing.iter().map(|t| t.round_trip_us)),
        events: log
            .rosout
            .iter()
            .map(|l| EventLine {
                time_s: log.time_s(l.stamp_ns),
                cycle: l.line as u64,
                level: l.level,
                kind: l.function.clone(),
                text: l.msg.clone(),
            })
            .collect(),
        decode_errors: log.decode_errors.clone(),
        tracking: tracking(log),
    }
}

fn level_name(level: u8) -> &'static str {
    match level {
        10 => "DEBUG",
        20 => "INFO",
        30 => "WARN",
        40 => "ERROR",
        50 => "FATAL",
        _ => "?",
    }
}

fn pct(p: &Percentiles) -> String {
    format!(
        "p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1} us",
        p.p50, p.p99, p.p99_9, p.max
    )
}

pub fn render(s: &Summary) -> String {
    let mut out = String::new();
    let mut line = |l: String| {
        out.push_str(&l);
        out.push('\n');
    };
    for f in &s.files {
        let state = if f.complete {
            "complete".to_string()
        } else {
            format!(
                "INCOMPLETE (no footer: writer did not finish{}) - `rtmaster recover` makes a finished copy",
                f.error
                    .as_deref()
                    .map(|e| format!("; stopped at: {e}"))
                    .unwrap_or_default()
            )
        };
        line(format!(
            "file      {}  {} messages  {state}",
            f.path, f.messages
        ));
    }
    let m = |k: &str| s.metadata.get(k).cloned().unwrap_or_default();
    line(format!(
        "run       session {}  robot {}  controller {}  scenario {}  clock {}  rate {} Hz  version {}",
        m("session"),
        m("robot"),
        m("controller"),
        m("scenario"),
        m("clock"),
        m("rate_hz"),
        m("version")
    ));
    line(format!("joints    {}", m("joints")));
    line(format!("rt        {}", m("rt_settings")));
    line(format!(
        "duration  {:.3} s   cycles logged {} ({}..{})   missing from log {}{}",
        s.duration_s,
        s.cycles_logged,
        s.first_cycle.map_or("-".into(), |c| c.to_string()),
        s.last_cycle.map_or("-".into(), |c| c.to_string()),
        s.cycles_missing,
        if s.gaps.is_empty() {
            String::new()
        } else {
            format!(" in gaps {:?}", s.gaps)
        }
    ));
    for (t, n) in &s.messages_per_topic {
        line(format!("topic     {t:<28} {n} messages"));
    }
    line(format!(
        "log drops {}   WKC complete {} incomplete {} zero {}   deadline misses {}",
        s.log_drops_total, s.wkc_complete, s.wkc_incomplete, s.wkc_zero, s.missed_deadlines_total
    ));
    line(format!("wake-up latency  {}", pct(&s.wake_latency_us)));
    line(format!("compute time     {}", pct(&s.compute_us)));
    line(format!("round trip       {}", pct(&s.round_trip_us)));
    for e in &s.events {
        line(format!(
            "event {:>9.3} s  cycle {:<8} {:<5} {:<18} {}",
            e.time_s,
            e.cycle,
            level_name(e.level),
            e.kind,
            e.text
        ));
    }
    for e in s.decode_errors.iter().take(10) {
        line(format!("decode error: {e}"));
    }
    out.push_str(&s.tracking.render("tracking (encoder-measured error)"));
    out
}
