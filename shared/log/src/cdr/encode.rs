//! Encoders of every logged message, straight from the fixed-size records.
//!
//! Field order here must match the schema texts in [`super::schema`] exactly; the unit tests pin
//! each encoder against the `cdr` crate and the Python test decodes them with the schema.

use super::writer::CdrWriter;
use crate::record::CycleRecord;

/// The `header` of every stamped message: the stamp and an empty `frame_id`.
fn header(w: &mut CdrWriter, stamp_ns: u64) {
    w.time(stamp_ns);
    w.str("");
}

/// `sensor_msgs/msg/JointState`: names and the encoder-measured position, rounded to the nearest
/// float32 in the message's float64 (the count stays exact: |counts| < 2²³, see docs/logging.md,
/// "What each field is stored as"; the zeroed low mantissa bits cost next to nothing compressed).
/// Velocity and effort are left empty, as the message allows: `/rtmaster/controller_state`
/// carries them (`qd_meas_rad_s`, `torque_actual_nm`), and one copy is what the log can afford.
pub fn joint_state<S: AsRef<str>>(
    w: &mut CdrWriter,
    stamp_ns: u64,
    joint_names: &[S],
    rec: &CycleRecord,
) {
    let joints = rec.joints();
    w.begin();
    header(w, stamp_ns);
    w.seq_len(joints.len());
    for i in 0..joints.len() {
        w.str(joint_names.get(i).map_or("", |s| s.as_ref()));
    }
    w.seq_f64(joints.len(), |i| f64::from(joints[i].q_meas_rad as f32));
    w.seq_len(0);
    w.seq_len(0);
}

/// The controller's name in the log, from the record's code (`ControllerKind::code()`).
pub fn controller_name(code: u8) -> &'static str {
    crate::config::ControllerKind::from_code(code).map_or("unknown", |k| k.as_str())
}

/// `rtmaster_msgs/msg/ControllerState`.
pub fn controller_state(w: &mut CdrWriter, stamp_ns: u64, controller: &str, rec: &CycleRecord) {
    let j = rec.joints();
    let n = j.len();
    w.begin();
    header(w, stamp_ns);
    w.u64(rec.cycle);
    w.f64(rec.scheduled_ns as f64 * 1e-9);
    w.str(controller);
    // float32: docs/logging.md, "What each field is stored as".
    w.seq_f32(n, |i| j[i].q_des_rad);
    w.seq_f32(n, |i| j[i].qd_des_rad_s);
    w.seq_f32(n, |i| j[i].qdd_des_rad_s2);
    w.seq_f32(n, |i| j[i].qd_meas_rad_s);
    w.seq_f32(n, |i| j[i].qdd_meas_rad_s2);
    w.seq_f32(n, |i| j[i].error_rad);
    w.seq_f32(n, |i| j[i].error_rate_rad_s);
    w.seq_f32(n, |i| j[i].torque_cmd_nm);
    w.seq_f32(n, |i| j[i].torque_actual_nm);
    w.seq_f32(n, |i| j[i].sliding);
    w.seq_f32(n, |i| j[i].gain_kgm2);
    w.seq_f32(n, |i| j[i].tde_nm);
    w.seq_len(n);
    for x in j {
        w.i32(x.position_counts);
    }
    w.seq_len(n);
    for x in j {
        w.u16(x.statusword);
    }
    w.seq_len(n);
    for x in j {
        w.u16(x.al_status_code);
    }
    w.seq_len(n);
    for x in j {
        w.u8(x.al_state);
    }
    w.seq_len(n);
    for x in j {
        w.u8(x.reply_ok);
    }
    w.seq_len(n);
    for x in j {
        w.u16(x.consecutive_misses);
    }
}

/// Nanoseconds as float32 microseconds: what viewers plot without BigInt, exact to the
/// nanosecond below 2²⁴ ns (16.7 ms).
pub fn ns_to_us(ns: f64) -> f32 {
    (ns / 1000.0) as f32
}

/// `rtmaster_msgs/msg/CycleTiming`.
pub fn cycle_timing(w: &mut CdrWriter, stamp_ns: u64, rec: &CycleRecord) {
    w.begin();
    header(w, stamp_ns);
    w.u64(rec.cycle);
    w.f64(rec.scheduled_ns as f64 * 1e-9);
    w.f32(ns_to_us(rec.wake_latency_ns as f64));
    w.f32(ns_to_us(rec.compute_ns as f64));
    w.f32(ns_to_us(rec.round_trip_ns as f64));
    w.u16(rec.wkc_answered);
    w.u16(rec.wkc_expected);
    w.u8(rec.wkc_verdict);
    w.u32(saturate_u32(rec.missed_deadlines_total));
    w.u32(saturate_u32(rec.log_drops_total));
}

pub fn saturate_u32(v: u64) -> u32 {
    v.min(u32::MAX as u64) as u32
}

/// `rcl_interfaces/msg/Log` (what Foxglove's Log panel shows).
pub struct LogEntry<'a> {
    pub level: u8,
    pub name: &'a str,
    pub msg: &'a str,
    pub file: &'a str,
    pub function: &'a str,
    pub line: u32,
}

pub fn log(w: &mut CdrWriter, stamp_ns: u64, e: &LogEntry<'_>) {
    w.begin();
    w.time(stamp_ns);
    w.u8(e.level);
    w.str(e.name);
    w.str(e.msg);
    w.str(e.file);
    w.str(e.function);
    w.u32(e.line);
}

/// One `diagnostic_msgs/msg/DiagnosticStatus`.
pub struct DiagnosticStatus<'a> {
    pub level: u8,
    pub name: &'a str,
    pub message: &'a str,
    pub hardware_id: &'a str,
    pub values: &'a [(String, String)],
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
pub fn diagnostic_array(w: &mut CdrWriter, stamp_ns: u64, statuses: &[DiagnosticStatus<'_>]) {
    w.begin();
    header(w, stamp_ns);
    w.seq_len(statuses.len());
    for s in statuses {
        w.u8(s.level);
        w.str(s.name);
        w.str(s.message);
        w.str(s.hardware_id);
        w.seq_len(s.values.len());
        for (k, v) in s.values {
            w.str(k);
            w.str(v);
        }
    }
}
