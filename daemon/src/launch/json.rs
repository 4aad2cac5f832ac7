//! `rtmaster launch --json`: the final summary as one JSON object on stdout (progress and start-up
//! lines stay on stderr). Keys are stable and documented in docs/live.md ("launch --json"): the
//! same figures `launch` prints as text, in the units their names say.

use crate::master::{Exit, RunSummary};
use rtmaster_shared::record::{EventLevel, NO_JOINT};
use serde_json::{Value, json};

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn quantiles(ns: &[u64]) -> Value {
    match ns {
        [p50, p99, p99_9, max] => {
            json!({"p50": us(*p50), "p99": us(*p99), "p99_9": us(*p99_9), "max": us(*max)})
        }
        [p50, p99, max] => json!({"p50": us(*p50), "p99": us(*p99), "max": us(*max)}),
        _ => Value::Null,
    }
}

fn level_name(l: EventLevel) -> &'static str {
    match l {
        EventLevel::Debug => "debug",
        EventLevel::Info => "info",
        EventLevel::Warn => "warn",
        EventLevel::Error => "error",
        EventLevel::Fatal => "fatal",
    }
}

/// The summary of a finished `launch`; `exit` is what it exits with (`Ok`: status 0).
pub fn summary(
    s: &RunSummary,
    joints: &[String],
    emulator_rt: &[String],
    exit: &Result<(), Exit>,
) -> Value {
    let tracking = if s.reached_control()
        && s.count(rtmaster_shared::record::EventKind::ControllerFault) == 0
    {
        serde_json::to_value(&s.table).unwrap_or(Value::Null)
    } else {
        Value::Null
    };
    let events: Vec<Value> = s
        .events
        .kept
        .iter()
        .map(|e| {
            json!({
                "cycle": e.cycle,
                "time_s": e.scheduled_ns as f64 * 1e-9,
                "level": level_name(e.level),
                "kind": crate::logger::kind_name(e.kind),
                "joint": (e.joint != NO_JOINT).then(|| joints.get(e.joint as usize).cloned()).flatten(),
                "value": e.value,
                "value2": e.value2,
                "text": crate::logger::event_text(e, joints),
            })
        })
        .collect();
    let event_counts: serde_json::Map<String, Value> = s
        .events
        .counts
        .iter()
        .filter_map(|(k, n)| {
            crate::logger::kind_from_code(*k)
                .map(|kind| (crate::logger::kind_name(kind).to_string(), json!(n)))
        })
        .collect();
    let log = s.log.as_ref().map(|l| {
        let cycles = l.cycles_written.max(1) as f64;
        json!({
            "files": l.files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "cycles_written": l.cycles_written,
            "bytes_written": l.bytes_written,
            "logger_cpu_us_per_cycle": l.logger_cpu_ns as f64 / 1e3 / cycles,
            "queue_high_water": l.queue_high_water,
            "drops": l.cycle_drops + l.event_drops,
        })
    });
    let rt: serde_json::Map<String, Value> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let line = emulator_rt.get(i).filter(|l| !l.is_empty());
            (j.clone(), line.map_or(Value::Null, |l| json!(l)))
        })
        .collect();
    let (code, reason) = match exit {
        Ok(()) => (0, Value::Null),
        Err(e) => (e.code, json!(e.reason)),
    };
    json!({
        "controller": s.kind.as_str(),
        "clock": s.clock.as_str(),
        "period_ns": s.period_ns,
        "cycles": s.cycles,
        "control_cycles": s.control_cycles_done,
        "control_cycles_planned": s.control_cycles_planned,
        "wall_s": s.wall_s,
        "timing": {
            "wake_latency_us": quantiles(&s.latency_ns),
            "round_trip_us": quantiles(&s.round_trip_ns),
            "compute_us": quantiles(&s.compute_ns),
            "missed_deadlines": s.missed_deadlines,
            "wkc": {"complete": s.wkc[0], "incomplete": s.wkc[1], "zero": s.wkc[2]},
            "wkc_steady": s.wkc_split.json(),
            "page_faults_steady": {"minor": s.faults_steady.minor, "major": s.faults_steady.major},
            "page_faults_loop": {"minor": s.faults_loop.minor, "major": s.faults_loop.major},
            "allocator_calls_steady": s.alloc_system_calls,
        },
        "tracking": tracking,
        "events": events,
        "events_not_kept": s.events.not_kept,
        "event_counts": event_counts,
        "log_path": s.log_path,
        "log": log,
        "rt": s.rt_settings,
        "emulator_rt": rt,
        "exit": {"code": code, "reason": reason},
    })
}
