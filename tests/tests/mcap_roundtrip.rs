//! Records written through the real logger thread come back from inspect's reader unchanged:
//! one message per cycle per per-cycle topic, stamps strictly increasing, every field equal.

use rtmaster::inspect::{self, Window};
use rtmaster::logger::{self, RunInfo, selftest::synthetic_record};
use rtmaster_shared::config::Config;
use rtmaster_shared::record::{EventKind, EventLevel, EventRecord, JointCycle, NO_JOINT};
use rtmaster_shared::topics;
use rtmaster_system_tests::temp_dir;

fn info(cfg: &Config, session: &str) -> RunInfo {
    let mut info = RunInfo::from_config(cfg, session, "lockstep", "test: none");
    info.start_wall_ns = 1_765_000_000_000_000_000;
    info
}

/// The joints as the log holds what Table 1 reads: e, ė and M̄ as float32.
fn as_logged(joints: &[JointCycle]) -> Vec<JointCycle> {
    joints
        .iter()
        .map(|x| JointCycle {
            error_rad: f64::from(x.error_rad as f32),
            error_rate_rad_s: f64::from(x.error_rate_rad_s as f32),
            gain_kgm2: f64::from(x.gain_kgm2 as f32),
            ..*x
        })
        .collect()
}

#[test]
fn every_cycle_comes_back_equal_and_in_order() {
    let cfg = Config::default_config();
    let dir = temp_dir("roundtrip");
    let n = 2_345u64;
    let joints = cfg.joint_count();
    let info = info(&cfg, "rt");
    let (producer, handle) = logger::start(&cfg, &dir, info.clone()).unwrap();
    let records: Vec<_> = (0..n)
        .map(|k| synthetic_record(k, cfg.cycle.period_ns, joints))
        .collect();
    for r in &records {
        // The queue holds 8 s; the logger drains every 5 ms, so nothing may drop here.
        assert!(producer.push_cycle(r));
    }
    let summary = handle.finish().unwrap();
    assert_eq!(summary.cycles_written, n);
    assert_eq!(summary.cycle_drops, 0);
    assert_eq!(summary.files, vec![dir.join("rt").join("rt_0.mcap")]);

    let log = inspect::load(&dir.join("rt"), Window::default()).unwrap();
    assert!(log.complete());
    for (_, t) in topics::per_cycle() {
        assert_eq!(log.topic_counts[t.name], n, "{}", t.name);
    }
    assert_eq!(log.controller.len() as u64, n);
    assert_eq!(log.timing.len() as u64, n);
    assert_eq!(log.joint_states.len() as u64, n);
    assert_eq!(log.joint_names, info.joint_names);
    assert_eq!(log.period_ns, cfg.cycle.period_ns);
    assert!(log.config_toml.as_deref() == Some(cfg.to_toml_string().as_str()));
    assert!(log.decode_errors.is_empty(), "{:?}", log.decode_errors);

    for (i, r) in records.iter().enumerate() {
        let stamp = info.start_wall_ns + r.scheduled_ns;
        let c = &log.controller[i];
        assert_eq!(c.cycle, r.cycle);
        assert_eq!(c.stamp_ns, stamp);
        assert_eq!(c.controller, "st-tdc");
        let j = r.joints();
        let fields = c.float_fields();
        // Logged as float32 (docs/logging.md, "What each field is stored as"): each value comes
        // back as the nearest f32, widened.
        let f32s = |g: fn(&JointCycle) -> f64| -> Vec<f64> {
            j.iter().map(|x| f64::from(g(x) as f32)).collect()
        };
        let expected: [Vec<f64>; 12] = [
            f32s(|x| x.q_des_rad),
            f32s(|x| x.qd_des_rad_s),
            f32s(|x| x.qdd_des_rad_s2),
            f32s(|x| x.qd_meas_rad_s),
            f32s(|x| x.qdd_meas_rad_s2),
            f32s(|x| x.error_rad),
            f32s(|x| x.error_rate_rad_s),
            f32s(|x| x.torque_cmd_nm),
            f32s(|x| x.torque_actual_nm),
            f32s(|x| x.sliding),
            f32s(|x| x.gain_kgm2),
            f32s(|x| x.tde_nm),
        ];
        for ((name, got), want) in fields.iter().zip(&expected) {
            assert_eq!(*got, want.as_slice(), "cycle {i} {name}");
        }
        assert_eq!(
            c.position_counts,
            j.iter().map(|x| x.position_counts).collect::<Vec<_>>()
        );
        assert_eq!(
            c.statusword,
            j.iter().map(|x| x.statusword).collect::<Vec<_>>()
        );
        assert_eq!(c.al_state, j.iter().map(|x| x.al_state).collect::<Vec<_>>());

        let t = &log.timing[i];
        assert_eq!((t.cycle, t.stamp_ns), (r.cycle, stamp));
        assert_eq!(
            (t.wake_latency_us * 1000.0).round() as i64,
            r.wake_latency_ns
        );
        assert_eq!((t.compute_us * 1000.0).round() as u32, r.compute_ns);
        assert_eq!((t.round_trip_us * 1000.0).round() as u32, r.round_trip_ns);
        assert_eq!(
            (t.wkc_answered, t.wkc_expected, t.wkc_verdict),
            (r.wkc_answered, r.wkc_expected, r.wkc_verdict)
        );

        let js = &log.joint_states[i];
        assert_eq!(js.stamp_ns, stamp);
        assert_eq!(js.name, info.joint_names);
        // The measured angle to float32; velocity and effort are controller_state's.
        assert_eq!(js.position, f32s(|x| x.q_meas_rad));
        assert!(js.velocity.is_empty() && js.effort.is_empty());
    }
    for w in log.controller.windows(2) {
        assert!(w[1].stamp_ns > w[0].stamp_ns);
    }
    // 1 Hz diagnostics in record time: t = 0, 1, 2 s.
    assert_eq!(log.diagnostics.len(), 3);

    // The summary finds neither gaps nor drops, and the table is the shared computation's.
    let s = inspect::summarise(&log);
    // The streaming two-pass summary `rtmaster inspect` prints is the same.
    let streamed = inspect::summarise_path(&dir.join("rt"), Window::default()).unwrap();
    assert_eq!(
        serde_json::to_value(&streamed).unwrap(),
        serde_json::to_value(&s).unwrap()
    );
    assert_eq!(
        (s.cycles_logged, s.cycles_missing, s.log_drops_total),
        (n, 0, 0)
    );
    assert_eq!(s.tracking.joints.len(), joints);
    // The same computation over what the log holds: e, ė and M̄ as float32.
    let mut acc = rtmaster_shared::metrics::TrackingAccumulator::new(cfg.period_s(), joints);
    for r in &records {
        acc.push(r.cycle, &as_logged(r.joints()));
    }
    let names: Vec<String> = cfg.joint_names().map(String::from).collect();
    assert_eq!(s.tracking, acc.finish(&names));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn rotation_by_time_splits_into_self_contained_files() {
    let mut cfg = Config::default_config();
    cfg.log.rotate_interval_s = 1;
    let dir = temp_dir("rotate");
    let n = 3_500u64;
    let (producer, handle) = logger::start(&cfg, &dir, info(&cfg, "rot")).unwrap();
    for k in 0..n {
        assert!(producer.push_cycle(&synthetic_record(k, cfg.cycle.period_ns, 6)));
    }
    let summary = handle.finish().unwrap();
    assert_eq!(summary.files.len(), 4, "{:?}", summary.files);
    let mut total = 0;
    for (i, f) in summary.files.iter().enumerate() {
        assert_eq!(f, &dir.join("rot").join(format!("rot_{i}.mcap")));
        let one = inspect::load(f, Window::default()).unwrap();
        assert!(one.complete());
        assert_eq!(one.metadata["session"], "rot");
        assert!(
            one.config_toml.is_some(),
            "file {i} has its config attachment"
        );
        assert_eq!(one.controller.len(), one.joint_states.len());
        assert_eq!(one.joint_names.len(), 6, "file {i} has its own metadata");
        total += one.controller.len() as u64;
    }
    assert_eq!(total, n);
    let whole = inspect::summarise(&inspect::load(&dir.join("rot"), Window::default()).unwrap());
    assert_eq!((whole.cycles_logged, whole.cycles_missing), (n, 0));
    let window = inspect::load(
        &dir.join("rot"),
        Window {
            from_s: Some(1.0),
            to_s: Some(1.999),
        },
    )
    .unwrap();
    assert_eq!(window.controller.len(), 1000);
    assert_eq!(window.controller[0].cycle, 1000);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn deadline_miss_floods_are_summarised_in_rosout() {
    let cfg = Config::default_config();
    let dir = temp_dir("flood");
    let (producer, handle) = logger::start(&cfg, &dir, info(&cfg, "flood")).unwrap();
    let miss = |k: u64| EventRecord {
        cycle: k,
        scheduled_ns: k * 1_000_000,
        level: EventLevel::Warn,
        kind: EventKind::DeadlineMissed,
        joint: NO_JOINT,
        value: 1.0,
        value2: 2.0e6,
    };
    for k in 0..100 {
        assert!(producer.push_event(&miss(k)));
    }
    // The next window: the suppressed count is reported, then this one is shown.
    assert!(producer.push_event(&miss(1500)));
    let lost = EventRecord {
        joint: 1,
        kind: EventKind::JointLost,
        level: EventLevel::Error,
        value: 50.0,
        ..miss(1600)
    };
    assert!(producer.push_event(&lost));
    // A flood at the very end is summarised when the file closes.
    for k in 3_000..3_050 {
        assert!(producer.push_event(&miss(k)));
    }
    handle.finish().unwrap();
    let log = inspect::load(&dir.join("flood"), Window::default()).unwrap();
    let kinds: Vec<&str> = log.rosout.iter().map(|l| l.function.as_str()).collect();
    assert_eq!(kinds.iter().filter(|k| **k == "DeadlineMissed").count(), 21);
    let suppressed: Vec<_> = log
        .rosout
        .iter()
        .filter(|l| l.function == "Suppressed")
        .collect();
    assert_eq!(suppressed.len(), 2);
    assert!(
        suppressed[0].msg.starts_with("90 "),
        "{}",
        suppressed[0].msg
    );
    assert_eq!(
        suppressed[0].line, 99,
        "stamped at the last suppressed miss"
    );
    assert!(
        suppressed[1].msg.starts_with("40 "),
        "{}",
        suppressed[1].msg
    );
    assert_eq!(suppressed[1].line, 3_049);
    let lost = log
        .rosout
        .iter()
        .find(|l| l.function == "JointLost")
        .unwrap();
    assert_eq!(lost.msg, "r_knee_pitch: lost after 50 ms of silence");
    assert_eq!(lost.level, 40);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn plots_are_written_as_png() {
    let cfg = Config::default_config();
    let dir = temp_dir("plot");
    let (producer, handle) = logger::start(&cfg, &dir, info(&cfg, "plot")).unwrap();
    for k in 0..800 {
        assert!(producer.push_cycle(&synthetic_record(k, cfg.cycle.period_ns, 6)));
    }
    handle.finish().unwrap();
    let log = inspect::load(&dir.join("plot"), Window::default()).unwrap();
    let written = inspect::plot::plot(&log, &dir.join("png")).unwrap();
    assert_eq!(written.len(), 7, "{written:?}");
    assert!(written.last().unwrap().ends_with("latency_histogram.png"));
    for p in &written {
        let bytes = std::fs::read(p).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
        assert!(
            bytes.len() > 10_000,
            "{} is suspiciously small",
            p.display()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn waiting_push_loses_nothing_even_with_a_tiny_queue() {
    let mut cfg = Config::default_config();
    cfg.log.queue_capacity_cycles = 16;
    let dir = temp_dir("waiting");
    let (producer, handle) = logger::start(&cfg, &dir, info(&cfg, "wait")).unwrap();
    let n = 3_000u64;
    for k in 0..n {
        assert!(producer.push_cycle_waiting(&synthetic_record(k, cfg.cycle.period_ns, 6)));
    }
    let summary = handle.finish().unwrap();
    assert_eq!((summary.cycles_written, summary.cycle_drops), (n, 0));
    let s = inspect::summarise(&inspect::load(&dir.join("wait"), Window::default()).unwrap());
    assert_eq!((s.cycles_logged, s.cycles_missing), (n, 0));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tracking_table_covers_the_control_phase_like_the_daemon() {
    // Bus start-up cycles come first; RunStarted marks control cycle 0; the configuration's
    // duration bounds the table. inspect must number cycles exactly as the daemon's drain does.
    let mut cfg = Config::default_config();
    cfg.cycle.duration_s = 1.0;
    let dir = temp_dir("window");
    let (producer, handle) = logger::start(&cfg, &dir, info(&cfg, "win")).unwrap();
    let k0 = 300u64;
    let period = cfg.cycle.period_ns;
    let records: Vec<_> = (0..2_000).map(|k| synthetic_record(k, period, 6)).collect();
    for r in &records {
        if r.cycle == k0 {
            assert!(producer.push_event(&EventRecord {
                cycle: k0,
                scheduled_ns: k0 * period,
                level: EventLevel::Info,
                kind: EventKind::RunStarted,
                joint: NO_JOINT,
                value: period as f64,
                value2: 0.0,
            }));
        }
        assert!(producer.push_cycle_waiting(r));
    }
    handle.finish().unwrap();
    let log = inspect::load(&dir.join("win"), Window::default()).unwrap();
    assert_eq!(
        inspect::summary::control_window(&log, &log.rosout),
        (k0, Some(1_000))
    );
    let mut acc = rtmaster_shared::metrics::TrackingAccumulator::new(cfg.period_s(), 6);
    for r in &records[k0 as usize..(k0 + 1_000) as usize] {
        acc.push(r.cycle - k0, &as_logged(r.joints()));
    }
    let names: Vec<String> = cfg.joint_names().map(String::from).collect();
    let expected = acc.finish(&names);
    let got = inspect::summarise(&log).tracking;
    assert_eq!(got, expected);
    assert_eq!(
        got.render("t"),
        expected.render("t"),
        "same digits as the daemon/sim print"
    );
    let started = log
        .rosout
        .iter()
        .find(|l| l.function == "RunStarted")
        .unwrap();
    assert_eq!(started.line as u64, k0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn observers_see_every_record_in_order() {
    use std::sync::{Arc, Mutex};
    let cfg = Config::default_config();
    let dir = temp_dir("observe");
    let seen = Arc::new(Mutex::new(Vec::new()));
    let events = Arc::new(Mutex::new(Vec::new()));
    let (s, e) = (seen.clone(), events.clone());
    let hooks = logger::Hooks {
        on_cycle: Box::new(move |r| s.lock().unwrap().push(r.cycle)),
        on_event: Box::new(move |ev| e.lock().unwrap().push(ev.kind)),
        ..logger::Hooks::default()
    };
    let (producer, handle) = logger::start_with(&cfg, &dir, info(&cfg, "obs"), hooks).unwrap();
    for k in 0..1_234 {
        assert!(producer.push_cycle_waiting(&synthetic_record(k, cfg.cycle.period_ns, 6)));
    }
    let lost = EventRecord {
        cycle: 5,
        scheduled_ns: 5_000_000,
        level: EventLevel::Error,
        kind: EventKind::JointLost,
        joint: 0,
        value: 3.0,
        value2: 0.0,
    };
    assert!(producer.push_event(&lost));
    handle.finish().unwrap();
    assert_eq!(*seen.lock().unwrap(), (0..1_234).collect::<Vec<u64>>());
    assert_eq!(*events.lock().unwrap(), vec![EventKind::JointLost]);
    std::fs::remove_dir_all(&dir).ok();
}
