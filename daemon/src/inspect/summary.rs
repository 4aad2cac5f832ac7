//! The numbers `rtmaster inspect` prints (and `--json` emits with these keys).

use super::load::{Log, LogInfo, Msg, Window, scan};
use super::wkc::WkcSplit;
use rtmaster_shared::cdr::decode::ControllerStateMsg;
use rtmaster_shared::cdr::decode::{CycleTimingMsg, LogMsg};
use rtmaster_shared::cdr::schema::topic;
use rtmaster_shared::config::Config;
use rtmaster_shared::metrics::{TrackingAccumulator, TrackingTable};
use rtmaster_shared::record::{JointCycle, WkcVerdict};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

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

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct WindowBounds {
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub files: Vec<FileSummary>,
    /// False if any file lacks its footer (crashed writer): read with the linear reader.
    pub complete: bool,
    pub metadata: BTreeMap<String, String>,
    /// Joint → the emulator's real-time settings (`rtmaster_emulators`; empty if not recorded).
    pub emulator_rt: BTreeMap<String, String>,
    pub duration_s: f64,
    pub cycles_logged: u64,
    pub first_cycle: Option<u64>,
    pub last_cycle: Option<u64>,
    /// Cycles between the first and the last one that have no message (queue drops, lost chunk).
    pub cycles_missing: u64,
    /// Up to 20 gaps as [first missing, last missing].
    pub gaps: Vec<[u64; 2]>,
    /// Messages per topic in the whole log: the time window does not apply to these counts.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// The `--from`/`--to` window the other numbers are for, s since the run's start (null: none).
    pub window_s: Option<WindowBounds>,
    /// The largest `log_drops_total` any logged cycle (or the end record) carries.
    pub log_drops_total: u64,
    pub wkc_complete: u64,
    pub wkc_incomplete: u64,
    pub wkc_zero: u64,
    /// The same cycles, start-up counted apart: the rule of `launch`'s summary (`inspect/wkc.rs`).
    #[serde(serialize_with = "wkc_json")]
    pub wkc_steady: WkcSplit,
    pub missed_deadlines_total: u64,
    pub wake_latency_us: Percentiles,
    pub compute_us: Percentiles,
    pub round_trip_us: Percentiles,
    pub events: Vec<EventLine>,
    pub decode_errors: Vec<String>,
    pub tracking: TrackingTable,
}

fn wkc_json<S: serde::Serializer>(w: &WkcSplit, s: S) -> Result<S::Ok, S::Error> {
    w.json().serialize(s)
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
/// (whose cycle is the Log message's `line`) marks cycle k0, and its Table 1 covers control
/// cycles kc = k − k0 < `cycle_count()` of the configuration in force. A log without
/// `RunStarted` (e.g. `sim`) starts control at cycle 0.
pub fn control_window(info: &LogInfo, rosout: &[LogMsg]) -> (u64, Option<u64>) {
    let k0 = rosout
        .iter()
        .find(|l| l.function == "RunStarted")
        .map_or(0, |l| l.line as u64);
    let total = info
        .config_toml
        .as_deref()
        .and_then(|t| Config::from_toml_str(t, "config.toml attachment").ok())
        .map(|c| c.cycle_count());
    (k0, total)
}

/// Accumulates the summary one message at a time, so hour-long logs need no more memory than
/// a few f64 per cycle (the percentiles need every value).
pub struct Builder {
    k0: u64,
    total: Option<u64>,
    period_s: f64,
    names: Vec<String>,
    acc: Option<TrackingAccumulator>,
    acc_joints: usize,
    cycles: Vec<u64>,
    stamps: Option<(u64, u64)>,
    wkc: [u64; 3],
    /// (cycle, verdict) of every timing record: split at the first COMPLETE one at the end.
    verdicts: Vec<(u64, WkcVerdict)>,
    drops_max: u64,
    deadlines_max: u64,
    wake_us: Vec<f64>,
    compute_us: Vec<f64>,
    round_trip_us: Vec<f64>,
    events: Vec<EventLine>,
}

impl Builder {
    /// `rosout`: the log's events, needed first to number the control cycles.
    pub fn new(info: &LogInfo, rosout: &[LogMsg]) -> Builder {
        let (k0, total) = control_window(info, rosout);
        Builder {
            k0,
            total,
            period_s: info.period_ns.max(1) as f64 * 1e-9,
            names: info.joint_names.clone(),
            acc: None,
            acc_joints: 0,
            cycles: Vec::new(),
            stamps: None,
            wkc: [0; 3],
            verdicts: Vec::new(),
            drops_max: 0,
            deadlines_max: 0,
            wake_us: Vec::new(),
            compute_us: Vec::new(),
            round_trip_us: Vec::new(),
            events: rosout
                .iter()
                .map(|l| EventLine {
                    time_s: info.time_s(l.stamp_ns),
                    cycle: l.line as u64,
                    level: l.level,
                    kind: l.function.clone(),
                    text: l.msg.clone(),
                })
                .collect(),
        }
    }

    /// Table 1 from the logged encoder-measured error: the same `TrackingAccumulator` the
    /// daemon and `sim` use, fed the same f64 values with the same control-cycle numbering, in
    /// cycle order, so all print the same digits.
    pub fn controller(&mut self, m: &ControllerStateMsg) {
        self.cycles.push(m.cycle);
        let (lo, hi) = self.stamps.unwrap_or((m.stamp_ns, m.stamp_ns));
        self.stamps = Some((lo.min(m.stamp_ns), hi.max(m.stamp_ns)));
        if self.acc.is_none() {
            self.acc_joints = self.names.len().max(m.error_rad.len());
        }
        let (joints, period_s) = (self.acc_joints, self.period_s);
        let acc = self
            .acc
            .get_or_insert_with(|| TrackingAccumulator::new(period_s, joints));
        let Some(kc) = m.cycle.checked_sub(self.k0) else {
            return;
        };
        if self.total.is_some_and(|t| kc >= t) {
            return;
        }
        acc.push(kc, &joint_cycles(m));
    }

    pub fn timing(&mut self, t: &CycleTimingMsg) {
        if let Some(n) = self.wkc.get_mut(t.wkc_verdict as usize) {
            *n += 1;
        }
        self.verdicts
            .push((t.cycle, WkcVerdict::from_u8(t.wkc_verdict)));
        self.drops_max = self.drops_max.max(t.log_drops_total as u64);
        self.deadlines_max = self.deadlines_max.max(t.missed_deadlines_total as u64);
        self.wake_us.push(t.wake_latency_us);
        self.compute_us.push(t.compute_us);
        self.round_trip_us.push(t.round_trip_us);
    }

    pub fn finish(mut self, info: &LogInfo) -> Summary {
        self.cycles.sort_unstable();
        self.cycles.dedup();
        let mut gaps = Vec::new();
        let mut missing = 0;
        for w in self.cycles.windows(2) {
            if w[1] > w[0] + 1 {
                missing += w[1] - w[0] - 1;
                if gaps.len() < 20 {
                    gaps.push([w[0] + 1, w[1] - 1]);
                }
            }
        }
        let end_drops = info
            .end_metadata
            .as_ref()
            .and_then(|m| m.get("log_drops_total")?.parse().ok())
            .unwrap_or(0);
        let duration_s = self.stamps.map_or(0.0, |(a, b)| {
            (b - a) as f64 * 1e-9 + info.period_ns as f64 * 1e-9
        });
        let joints = self.acc_joints.max(self.names.len());
        let acc = self
            .acc
            .unwrap_or_else(|| TrackingAccumulator::new(self.period_s, joints));
        let mut names = self.names.clone();
        names.extend((names.len()..joints).map(|i| format!("joint{i}")));
        Summary {
            files: info
                .files
                .iter()
                .map(|f| FileSummary {
                    path: f.path.display().to_string(),
                    complete: f.complete,
                    messages: f.messages,
                    error: f.error.clone(),
                })
                .collect(),
            complete: info.complete(),
            metadata: info.metadata.clone(),
            emulator_rt: info.emulator_rt.clone(),
            duration_s,
            cycles_logged: self.cycles.len() as u64,
            first_cycle: self.cycles.first().copied(),
            last_cycle: self.cycles.last().copied(),
            cycles_missing: missing,
            gaps,
            messages_per_topic: info.topic_counts.clone(),
            window_s: None,
            log_drops_total: self.drops_max.max(end_drops),
            wkc_complete: self.wkc[2],
            wkc_incomplete: self.wkc[1],
            wkc_zero: self.wkc[0],
            wkc_steady: WkcSplit::of(self.verdicts),
            missed_deadlines_total: self.deadlines_max,
            wake_latency_us: percentiles(self.wake_us.into_iter()),
            compute_us: percentiles(self.compute_us.into_iter()),
            round_trip_us: percentiles(self.round_trip_us.into_iter()),
            events: self.events,
            decode_errors: info.decode_errors.clone(),
            tracking: acc.finish(&names),
        }
    }
}

pub fn summarise(log: &Log) -> Summary {
    let mut b = Builder::new(log, &log.rosout);
    for m in &log.controller {
        b.controller(m);
    }
    for t in &log.timing {
        b.timing(t);
    }
    b.finish(log)
}

/// The summary of a log on disk in two streaming passes (events first: they number the
/// control cycles), without holding its messages in memory.
pub fn summarise_path(path: &Path, window: Window) -> Result<Summary, String> {
    let mut rosout = Vec::new();
    let info = scan(path, window, Some(&[topic::ROSOUT]), |_, m| {
        if let Msg::Rosout(l) = m {
            rosout.push(l);
        }
    })?;
    let mut b = Builder::new(&info, &rosout);
    let topics = [topic::CONTROLLER_STATE, topic::CYCLE_TIMING];
    let info = scan(path, window, Some(&topics), |_, m| match m {
        Msg::ControllerState(m) => b.controller(&m),
        Msg::CycleTiming(t) => b.timing(&t),
        _ => {}
    })?;
    let mut summary = b.finish(&info);
    if window.from_s.is_some() || window.to_s.is_some() {
        summary.window_s = Some(WindowBounds {
            from_s: window.from_s,
            to_s: window.to_s,
        });
    }
    Ok(summary)
}

/// The steady-state split, as `launch` prints it.
fn out_wkc(line: &mut impl FnMut(String), w: &WkcSplit) {
    for l in w.render().lines() {
        line(l.to_string());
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
        "p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1} µs",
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
    line(format!("joints    {}", m("joints").replace(',', ", ")));
    line(format!("rt        {}", m("rt_settings")));
    for (joint, rt) in &s.emulator_rt {
        line(format!("rt joint  {joint}: {rt}"));
    }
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
    if s.cycles_missing > 0 {
        // A skipped deadline has no record by design; only the rest is data lost on the way to disk.
        let skipped = s.missed_deadlines_total.min(s.cycles_missing);
        line(format!(
            "          of which {} skipped deadlines (no cycle ran: counted, never recorded) and {} lost records",
            skipped,
            s.cycles_missing - skipped
        ));
    }
    if let Some(w) = &s.window_s {
        let bound = |b: Option<f64>| b.map_or("-".to_string(), |v| format!("{v} s"));
        line(format!(
            "window    {} .. {} (every number below but the topic counts)",
            bound(w.from_s),
            bound(w.to_s)
        ));
    }
    let scope = if s.window_s.is_some() {
        " in the whole log"
    } else {
        ""
    };
    for (t, n) in &s.messages_per_topic {
        line(format!("topic     {t:<28} {n} messages{scope}"));
    }
    line(format!(
        "log drops {}   WKC complete {} incomplete {} zero {}   deadline misses {}",
        s.log_drops_total, s.wkc_complete, s.wkc_incomplete, s.wkc_zero, s.missed_deadlines_total
    ));
    out_wkc(&mut line, &s.wkc_steady);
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
