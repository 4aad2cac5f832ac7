//! Byte-for-byte checks against the `cdr` crate, through serde structs that mirror the schemas.

use super::encode::{self, DiagnosticStatus, LogEntry};
use super::{CdrWriter, decode, schema};
use crate::record::{CycleRecord, JointCycle};
use serde::Serialize;

#[derive(Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Serialize)]
struct JointState {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

#[derive(Serialize)]
struct ControllerState {
    header: Header,
    cycle: u64,
    time_s: f64,
    controller: String,
    q_des_rad: Vec<f32>,
    qd_des_rad_s: Vec<f32>,
    qdd_des_rad_s2: Vec<f32>,
    qd_meas_rad_s: Vec<f32>,
    qdd_meas_rad_s2: Vec<f32>,
    error_rad: Vec<f32>,
    error_rate_rad_s: Vec<f32>,
    torque_cmd_nm: Vec<f32>,
    torque_actual_nm: Vec<f32>,
    sliding: Vec<f32>,
    gain_kgm2: Vec<f32>,
    tde_nm: Vec<f32>,
    position_counts: Vec<i32>,
    statusword: Vec<u16>,
    al_status_code: Vec<u16>,
    al_state: Vec<u8>,
    reply_ok: Vec<u8>,
    consecutive_misses: Vec<u16>,
}

#[derive(Serialize)]
struct CycleTiming {
    header: Header,
    cycle: u64,
    time_s: f64,
    wake_latency_us: f32,
    compute_us: f32,
    round_trip_us: f32,
    wkc_answered: u16,
    wkc_expected: u16,
    wkc_verdict: u8,
    missed_deadlines_total: u32,
    log_drops_total: u32,
}

#[derive(Serialize)]
struct Log {
    stamp: Time,
    level: u8,
    name: String,
    msg: String,
    file: String,
    function: String,
    line: u32,
}

#[derive(Serialize)]
struct KeyValue {
    key: String,
    value: String,
}

#[derive(Serialize)]
struct Status {
    level: u8,
    name: String,
    message: String,
    hardware_id: String,
    values: Vec<KeyValue>,
}

#[derive(Serialize)]
struct DiagnosticArray {
    header: Header,
    status: Vec<Status>,
}

fn reference<T: Serialize>(v: &T) -> Vec<u8> {
    cdr::serialize::<_, _, cdr::CdrLe>(v, cdr::Infinite).expect("cdr serialises")
}

const STAMP_NS: u64 = 1_765_000_000_123_456_789;

fn time() -> Time {
    Time {
        sec: 1_765_000_000,
        nanosec: 123_456_789,
    }
}

fn header() -> Header {
    Header {
        stamp: time(),
        frame_id: String::new(),
    }
}

/// A record whose every field differs, with an odd joint count so alignment padding is exercised.
fn record(joint_count: u8) -> CycleRecord {
    let mut rec = CycleRecord {
        cycle: 123_457,
        scheduled_ns: 123_457_000_000,
        wake_latency_ns: -1_234,
        compute_ns: 17_321,
        round_trip_ns: 250_777,
        missed_deadlines_total: 3,
        log_drops_total: 5_000_000_000,
        wkc_answered: 4,
        wkc_expected: 5,
        wkc_verdict: 1,
        controller: 1,
        joint_count,
        ..CycleRecord::default()
    };
    for (i, j) in rec.joints.iter_mut().enumerate() {
        let f = i as f64 + 1.0;
        *j = JointCycle {
            q_des_rad: 0.1 * f,
            qd_des_rad_s: 0.2 * f,
            qdd_des_rad_s2: 0.3 * f,
            q_meas_rad: 0.4 * f,
            qd_meas_rad_s: -0.5 * f,
            qdd_meas_rad_s2: 0.6 * f,
            error_rad: 1e-5 * f,
            error_rate_rad_s: -2e-4 * f,
            torque_cmd_nm: 1.5 * f,
            torque_actual_nm: 1.49 * f,
            sliding: 0.07 * f,
            gain_kgm2: 5e-5 * f,
            tde_nm: -0.3 * f,
            position_counts: -12_345 * i as i32 - 7,
            statusword: 0x0237 + i as u16,
            al_status_code: 0x0010 * i as u16,
            al_state: 8,
            reply_ok: (i % 2) as u8,
            consecutive_misses: i as u16,
            error_code: 0,
            rejected_frames: 0,
        };
    }
    rec
}

fn names(n: usize) -> Vec<String> {
    [
        "r_hip_pitch",
        "r_knee",
        "ra",
        "l_hip_pitch",
        "l_knee_pitch",
        "l_ankle_pitch",
    ]
    .iter()
    .take(n)
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn joint_state_matches_cdr_crate() {
    for n in [0u8, 1, 3, 6] {
        let rec = record(n);
        let j = rec.joints();
        let expected = reference(&JointState {
            header: header(),
            name: names(n as usize),
            position: j.iter().map(|x| f64::from(x.q_meas_rad as f32)).collect(),
            velocity: vec![],
            effort: vec![],
        });
        let mut w = CdrWriter::default();
        encode::joint_state(&mut w, STAMP_NS, &names(n as usize), &rec);
        assert_eq!(w.bytes(), expected.as_slice(), "{n} joints");
        let d = decode::joint_state(w.bytes()).unwrap();
        assert_eq!(d.stamp_ns, STAMP_NS);
        assert_eq!(d.name, names(n as usize));
        assert_eq!(
            d.position,
            j.iter()
                .map(|x| f64::from(x.q_meas_rad as f32))
                .collect::<Vec<_>>()
        );
        assert!(d.velocity.is_empty() && d.effort.is_empty());
    }
}

#[test]
fn controller_state_matches_cdr_crate() {
    for n in [0u8, 1, 3, 5, 6] {
        let rec = record(n);
        let j = rec.joints();
        let f = |g: fn(&JointCycle) -> f64| j.iter().map(|x| g(x) as f32).collect::<Vec<_>>();
        let expected = reference(&ControllerState {
            header: header(),
            cycle: rec.cycle,
            time_s: rec.scheduled_ns as f64 * 1e-9,
            controller: "st-tdc".into(),
            q_des_rad: f(|x| x.q_des_rad),
            qd_des_rad_s: f(|x| x.qd_des_rad_s),
            qdd_des_rad_s2: f(|x| x.qdd_des_rad_s2),
            qd_meas_rad_s: f(|x| x.qd_meas_rad_s),
            qdd_meas_rad_s2: f(|x| x.qdd_meas_rad_s2),
            error_rad: f(|x| x.error_rad),
            error_rate_rad_s: f(|x| x.error_rate_rad_s),
            torque_cmd_nm: f(|x| x.torque_cmd_nm),
            torque_actual_nm: f(|x| x.torque_actual_nm),
            sliding: f(|x| x.sliding),
            gain_kgm2: f(|x| x.gain_kgm2),
            tde_nm: f(|x| x.tde_nm),
            position_counts: j.iter().map(|x| x.position_counts).collect(),
            statusword: j.iter().map(|x| x.statusword).collect(),
            al_status_code: j.iter().map(|x| x.al_status_code).collect(),
            al_state: j.iter().map(|x| x.al_state).collect(),
            reply_ok: j.iter().map(|x| x.reply_ok).collect(),
            consecutive_misses: j.iter().map(|x| x.consecutive_misses).collect(),
        });
        let mut w = CdrWriter::default();
        encode::controller_state(&mut w, STAMP_NS, "st-tdc", &rec);
        assert_eq!(w.bytes(), expected.as_slice(), "{n} joints");
        let d = decode::controller_state(w.bytes()).unwrap();
        assert_eq!(d.cycle, rec.cycle);
        let widened = |v: Vec<f32>| v.into_iter().map(f64::from).collect::<Vec<_>>();
        assert_eq!(d.error_rad, widened(f(|x| x.error_rad)));
        assert_eq!(d.tde_nm, widened(f(|x| x.tde_nm)));
        assert_eq!(d.consecutive_misses.len(), n as usize);
        assert_eq!(
            d.position_counts,
            j.iter().map(|x| x.position_counts).collect::<Vec<_>>()
        );
    }
}

#[test]
fn cycle_timing_matches_cdr_crate() {
    let rec = record(6);
    let expected = reference(&CycleTiming {
        header: header(),
        cycle: rec.cycle,
        time_s: rec.scheduled_ns as f64 * 1e-9,
        wake_latency_us: -1.234,
        compute_us: 17.321,
        round_trip_us: 250.777,
        wkc_answered: 4,
        wkc_expected: 5,
        wkc_verdict: 1,
        missed_deadlines_total: 3,
        log_drops_total: u32::MAX,
    });
    let mut w = CdrWriter::default();
    encode::cycle_timing(&mut w, STAMP_NS, &rec);
    assert_eq!(w.bytes(), expected.as_slice());
    let d = decode::cycle_timing(w.bytes()).unwrap();
    assert_eq!(d.compute_us, f64::from(17.321f32));
    assert_eq!(d.log_drops_total, u32::MAX);
}

#[test]
fn log_matches_cdr_crate() {
    let expected = reference(&Log {
        stamp: time(),
        level: 30,
        name: "rtmaster".into(),
        msg: "joint r_knee_pitch lost after 3 missed replies".into(),
        file: "".into(),
        function: "joint_lost".into(),
        line: 42,
    });
    let mut w = CdrWriter::default();
    encode::log(
        &mut w,
        STAMP_NS,
        &LogEntry {
            level: 30,
            name: "rtmaster",
            msg: "joint r_knee_pitch lost after 3 missed replies",
            file: "",
            function: "joint_lost",
            line: 42,
        },
    );
    assert_eq!(w.bytes(), expected.as_slice());
    let d = decode::log(w.bytes()).unwrap();
    assert_eq!(d.function, "joint_lost");
    assert_eq!(d.line, 42);
}

#[test]
fn diagnostic_array_matches_cdr_crate() {
    let values = vec![
        ("queue_high_water".to_string(), "17".to_string()),
        ("file".to_string(), "runs/s/s_0.mcap".to_string()),
    ];
    let expected = reference(&DiagnosticArray {
        header: header(),
        status: vec![
            Status {
                level: 0,
                name: "rtmaster: logger".into(),
                message: "ok".into(),
                hardware_id: "".into(),
                values: values
                    .iter()
                    .map(|(k, v)| KeyValue {
                        key: k.clone(),
                        value: v.clone(),
                    })
                    .collect(),
            },
            Status {
                level: 1,
                name: "x".into(),
                message: "odd".into(),
                hardware_id: "h1".into(),
                values: vec![],
            },
        ],
    });
    let mut w = CdrWriter::default();
    encode::diagnostic_array(
        &mut w,
        STAMP_NS,
        &[
            DiagnosticStatus {
                level: 0,
                name: "rtmaster: logger",
                message: "ok",
                hardware_id: "",
                values: &values,
            },
            DiagnosticStatus {
                level: 1,
                name: "x",
                message: "odd",
                hardware_id: "h1",
                values: &[],
            },
        ],
    );
    assert_eq!(w.bytes(), expected.as_slice());
    let d = decode::diagnostic_array(w.bytes()).unwrap();
    assert_eq!(d.status[0].values, values);
    assert_eq!(d.status[1].hardware_id, "h1");
}

#[test]
fn writer_stops_allocating_after_warm_up() {
    let rec = record(6);
    let mut w = CdrWriter::default();
    encode::controller_state(&mut w, STAMP_NS, "st-tdc", &rec);
    let capacity = w.capacity();
    for _ in 0..1000 {
        encode::controller_state(&mut w, STAMP_NS, "st-tdc", &rec);
        encode::joint_state(&mut w, STAMP_NS, &names(6), &rec);
        encode::cycle_timing(&mut w, STAMP_NS, &rec);
    }
    assert_eq!(w.capacity(), capacity);
}

#[test]
fn truncated_message_is_an_error_not_a_panic() {
    let rec = record(6);
    let mut w = CdrWriter::default();
    encode::controller_state(&mut w, STAMP_NS, "st-tdc", &rec);
    for cut in 0..w.bytes().len() {
        assert!(
            decode::controller_state(&w.bytes()[..cut]).is_err(),
            "cut at {cut}"
        );
    }
}

/// Field names of a ros2msg definition, constants and comments skipped.
fn fields(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .map(|l| l.split_whitespace().nth(1).unwrap().to_string())
        .collect()
}

#[test]
fn schema_fields_are_in_encoder_order() {
    let cs = decode::ControllerStateMsg::default();
    let mut expected: Vec<String> = ["header", "cycle", "time_s", "controller"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    expected.extend(cs.float_fields().iter().map(|(n, _)| n.to_string()));
    expected.extend(
        [
            "position_counts",
            "statusword",
            "al_status_code",
            "al_state",
            "reply_ok",
            "consecutive_misses",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    assert_eq!(fields(schema::CONTROLLER_STATE_MSG), expected);
    assert_eq!(
        fields(schema::CYCLE_TIMING_MSG),
        [
            "header",
            "cycle",
            "time_s",
            "wake_latency_us",
            "compute_us",
            "round_trip_us",
            "wkc_answered",
            "wkc_expected",
            "wkc_verdict",
            "missed_deadlines_total",
            "log_drops_total"
        ]
    );
}

#[test]
fn schema_text_has_every_nested_type() {
    let text = schema::DIAGNOSTIC_ARRAY.schema_text();
    let sep = "=".repeat(80);
    assert_eq!(text.matches(&sep).count(), 4);
    for t in [
        "MSG: std_msgs/Header\n",
        "MSG: builtin_interfaces/Time\n",
        "MSG: diagnostic_msgs/DiagnosticStatus\n",
        "MSG: diagnostic_msgs/KeyValue\n",
    ] {
        assert!(text.contains(&format!("{sep}\n{t}")), "{t}");
    }
}
