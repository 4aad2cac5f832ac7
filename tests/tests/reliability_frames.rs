//! Issue 6, bad frames at a joint: from another master, stale cycle numbers, out-of-range torque,
//! unknown controlword, unsupported mode, malformed. The test itself is the master of one real
//! `joint-emulator` process (it creates the services, walks the joint to operation enabled, then
//! injects). Each bad frame must be rejected and counted by kind in the joint's reply counters, and
//! never applied: the next good frame's reply shows that frame's torque and an unchanged state.
//! A second test floods a running daemon's bus with another publisher's frames.

use rtmaster_shared::bus::doorbell::Doorbell;
use rtmaster_shared::bus::services::{self, Role};
use rtmaster_shared::bus::{
    AL_ACK_FLAG, AlState, Cia402State, ClockMode, FrameHeader, JointReply, LegFrame,
    MODE_CYCLIC_SYNC_TORQUE, RejectCounters, RxPdo, ServiceNames, controlword as cw,
};
use rtmaster_system_tests::*;
use std::process::Command;
use std::time::{Duration, Instant};

const M: u64 = 0x5eed_0001;

/// The process is in state T (stopped).
fn stopped(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit(')')
                .next()
                .map(|r| r.trim_start().starts_with('T'))
        })
        .unwrap_or(false)
}

#[test]
fn bad_frames_are_rejected_counted_and_never_applied() {
    let _serial = serial();
    let prefix = unique_prefix("rel_frames");
    let names = ServiceNames::new(&prefix);
    let (leg, joint) = ("right", "r_hip_pitch");
    let node = services::node(&format!("{prefix}-fake-master")).unwrap();
    let frames = services::leg_frame(&node, &names.leg_frame(leg), Role::Owner).unwrap();
    let bell = Doorbell::create(&prefix).unwrap();
    let _phys = services::leg_physics(&node, &names.leg_physics(leg), Role::Owner).unwrap();
    let replies = services::joint_reply(&node, &names.joint_reply(joint), Role::Owner).unwrap();
    let _reply_ev = services::wake_event(&node, &names.reply_event(), Role::Owner).unwrap();
    let _mbox = services::mailbox(&node, &names.joint_mailbox(joint), Role::Owner).unwrap();
    let publisher = frames.publisher_builder().create().unwrap();
    let sub = replies.subscriber_builder().create().unwrap();
    let mut emu = spawn_emulator_watched(joint, &prefix, None);
    poll(Duration::from_secs(10), || emu.line_with("ready"))
        .unwrap_or_else(|| panic!("emulator ready: {}", emu.stderr_text()));

    let frame = |master: u64, k: u64, cword: u16, al: u8, torque: i32| {
        let header = FrameHeader {
            master_id: master,
            cycle: k,
            sync_time_ns: k * 1_000_000,
            period_ns: 1_000_000,
            clock: ClockMode::Lockstep as u8,
            leg_index: 0,
            _pad: [0; 6],
        };
        let slot = RxPdo {
            cycle: k,
            sync_time_ns: header.sync_time_ns,
            controlword: cword,
            modes_of_operation: MODE_CYCLIC_SYNC_TORQUE,
            requested_al_state: al,
            target_torque_inc: torque,
        };
        LegFrame {
            header,
            joints: [
                slot,
                RxPdo {
                    target_torque_inc: 0,
                    ..slot
                },
                RxPdo {
                    target_torque_inc: 0,
                    ..slot
                },
            ],
        }
    };
    let send = |f: &LegFrame| {
        publisher.send_copy(*f).unwrap();
        bell.ring(0);
    };
    // Wait for the reply to a good frame (re-sending the wake-up until it comes).
    let wait_reply = |f: &LegFrame| -> JointReply {
        let start = Instant::now();
        let mut last_notify = Instant::now();
        loop {
            while let Ok(Some(r)) = sub.receive() {
                if r.payload().tx.cycle == f.header.cycle
                    && r.payload().master_id == f.header.master_id
                {
                    return *r.payload();
                }
            }
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "no reply to frame {}: {}",
                f.header.cycle,
                emu.stderr_text()
            );
            if last_notify.elapsed() > Duration::from_millis(5) {
                bell.ring(0);
                last_notify = Instant::now();
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    let exchange = |f: &LegFrame| -> JointReply {
        send(f);
        wait_reply(f)
    };
    let op = AlState::Op as u8;
    let walk = [
        (cw::DISABLE_VOLTAGE, AlState::Init as u8 | AL_ACK_FLAG),
        (cw::DISABLE_VOLTAGE, AlState::PreOp as u8),
        (cw::DISABLE_VOLTAGE, AlState::SafeOp as u8),
        (cw::DISABLE_VOLTAGE, op),
        (cw::SHUTDOWN, op),
        (cw::SWITCH_ON_CMD, op),
        (cw::ENABLE_OPERATION_CMD, op),
    ];
    let mut k = 0u64;
    let mut r = JointReply::default();
    for (c, al) in walk {
        r = exchange(&frame(M, k, c, al, 0));
        k += 1;
    }
    assert_eq!(
        Cia402State::from_statusword(r.tx.statusword),
        Cia402State::OperationEnabled,
        "{r:?}"
    );
    assert_eq!(r.tx.al_state, op);
    assert_eq!(r.rejects, RejectCounters::default());

    // (name, bad frame builder given the next good cycle k and the last accepted one, field)
    type Build = Box<dyn Fn(u64) -> LegFrame>;
    type Case = (&'static str, Build, fn(&RejectCounters) -> u32);
    let enable = cw::ENABLE_OPERATION_CMD;
    let cases: Vec<Case> = vec![
        (
            "foreign master",
            Box::new(move |k| frame(M + 1, k + 1000, enable, op, 1000)),
            |c| c.foreign_master,
        ),
        (
            "stale cycle",
            Box::new(move |k| frame(M, k - 1, enable, op, 1000)),
            |c| c.stale_cycle,
        ),
        (
            "torque out of range (i32::MAX)",
            Box::new(move |k| frame(M, k + 1000, enable, op, i32::MAX)),
            |c| c.torque_out_of_range,
        ),
        (
            "torque out of range (limit + 1)",
            Box::new(move |k| frame(M, k + 1000, enable, op, -4_000_001)),
            |c| c.torque_out_of_range,
        ),
        (
            "unknown controlword 0x400F",
            Box::new(move |k| frame(M, k + 1000, 0x4000 | enable, op, 1000)),
            |c| c.unknown_controlword,
        ),
        (
            "unsupported mode 8",
            Box::new(move |k| {
                let mut f = frame(M, k + 1000, enable, op, 1000);
                f.joints[0].modes_of_operation = 8;
                f
            }),
            |c| c.unsupported_mode,
        ),
        (
            "malformed (slot cycle ≠ header)",
            Box::new(move |k| {
                let mut f = frame(M, k + 1000, enable, op, 1000);
                f.joints[0].cycle += 1;
                f
            }),
            |c| c.malformed,
        ),
        (
            "master id 0",
            Box::new(move |k| frame(0, k + 1000, enable, op, 1000)),
            |c| c.malformed,
        ),
    ];
    let mut report = Vec::new();
    for (name, build, field) in &cases {
        let before = r.rejects;
        let mut tries = 0;
        loop {
            tries += 1;
            send(&build(k));
            // The joint takes only the newest frame per wake-up: give it the chance to see the bad
            // one alone, then a good frame whose reply carries the counters.
            std::thread::sleep(Duration::from_millis(3));
            let good_torque = 100 + k as i32;
            r = exchange(&frame(M, k, enable, op, good_torque));
            k += 1;
            assert_eq!(
                r.tx.torque_actual_inc, good_torque,
                "{name}: the good frame's torque applies, not the bad one's"
            );
            assert_eq!(
                Cia402State::from_statusword(r.tx.statusword),
                Cia402State::OperationEnabled,
                "{name}: state unchanged"
            );
            assert_eq!(r.tx.al_state, op, "{name}");
            let delta = r.rejects.total() - before.total();
            assert!(
                delta <= 1,
                "{name}: one bad frame counted once: {:?} → {:?}",
                before,
                r.rejects
            );
            if delta == 1 {
                assert_eq!(
                    field(&r.rejects),
                    field(&before) + 1,
                    "{name}: counted under its own kind: {:?}",
                    r.rejects
                );
                break;
            }
            assert!(tries < 50, "{name}: never counted");
        }
        report.push(format!("{name}: rejected and counted (tries {tries})"));
    }
    // A good frame followed at once by a bad one (both read in one wake-up): the bad one must not
    // hide the good one (joint-emulator/src/bus_io.rs keeps the newest *acceptable* frame).
    for i in 0..20 {
        let before = r.rejects;
        let good = frame(M, k, enable, op, 200 + i);
        // Stopped, the joint cannot read the first before the second is in: one drain holds both.
        emu.signal(libc::SIGSTOP);
        poll(Duration::from_secs(5), || stopped(emu.pid()).then_some(())).expect("stopped");
        send(&good);
        send(&frame(M + 7, k + 5000, enable, op, 0));
        emu.signal(libc::SIGCONT);
        r = wait_reply(&good);
        k += 1;
        assert_eq!(r.tx.torque_actual_inc, 200 + i);
        // counted now or with the next frame
        let _ = before;
    }
    r = exchange(&frame(M, k, enable, op, 0));
    k += 1;
    let _ = k;
    assert_eq!(
        r.rejects.foreign_master,
        1 + 20,
        "every shadow attempt counted: {:?}",
        r.rejects
    );
    report.push("good+bad in one wake-up ×20: good answered, bad counted".into());
    let c = r.rejects;
    eprintln!(
        "MEASURED bad frames: {}\nfinal counters {c:?}",
        report.join("; ")
    );
    assert_eq!(
        (
            c.foreign_master,
            c.stale_cycle,
            c.torque_out_of_range,
            c.unknown_controlword,
            c.unsupported_mode,
            c.malformed
        ),
        (21, 1, 2, 1, 1, 2)
    );
    assert_eq!(c.watchdog_trips, 0);
    emu.signal(libc::SIGTERM);
    let (st, _) = emu.wait_timeout(Duration::from_secs(5));
    assert!(st.success(), "{}", emu.stderr_text());
}

/// Another publisher floods a running daemon's right-leg frame service with frames of a foreign
/// session for 300 ms. The joints reject and count them (status "rejected" column); the left leg
/// is untouched. Measured: how many genuine cycles the flood cost.
#[test]
fn foreign_publisher_on_a_running_bus_is_rejected_and_counted() {
    let _serial = serial();
    let prefix = unique_prefix("rel_foreign");
    let names = ServiceNames::new(&prefix);
    let mut d = Watched::spawn(
        "rtmaster",
        rtmaster().args([
            "run",
            "--duration",
            "30",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ]),
    );
    let joints = joint_names();
    let _emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, &prefix, None))
        .collect();
    let s = wait_all_enabled(&prefix, &joints);
    let lost_before: u64 = joints
        .iter()
        .map(|j| {
            joint_field(&s, j, "lost_events")
                .unwrap()
                .parse::<u64>()
                .unwrap()
        })
        .sum();
    // Baseline: the same 500 ms window without an intruder.
    let base0 = wkc_counts(&status_table(&prefix).unwrap()).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let before = wkc_counts(&status_table(&prefix).unwrap()).unwrap();
    let node = services::node(&format!("{prefix}-intruder")).unwrap();
    let frames = services::leg_frame(&node, &names.leg_frame("right"), Role::User).unwrap();
    let bell = Doorbell::open(&prefix).unwrap();
    let publisher = frames
        .publisher_builder()
        .create()
        .expect("a second publisher is admitted (max 3)");
    let start = Instant::now();
    let mut sent = 0u64;
    let mut k = 1u64 << 40;
    while start.elapsed() < Duration::from_millis(300) {
        let slot = RxPdo {
            cycle: k,
            controlword: cw::ENABLE_OPERATION_CMD,
            modes_of_operation: MODE_CYCLIC_SYNC_TORQUE,
            requested_al_state: AlState::Op as u8,
            target_torque_inc: 3_000_000,
            ..Default::default()
        };
        let f = LegFrame {
            header: FrameHeader {
                master_id: 0xbad,
                cycle: k,
                period_ns: 1_000_000,
                ..Default::default()
            },
            joints: [slot; 3],
        };
        let _ = publisher.send_copy(f);
        bell.ring(0);
        sent += 1;
        k += 1;
        std::thread::sleep(Duration::from_micros(700));
    }
    drop(publisher);
    std::thread::sleep(Duration::from_millis(200));
    let tab = status_table(&prefix).unwrap();
    let after = wkc_counts(&tab).unwrap();
    let rejected: Vec<u64> = joints
        .iter()
        .map(|j| rejected_frames(&tab, j).unwrap())
        .collect();
    let s = status_raw(&prefix).unwrap();
    let lost_after: u64 = joints
        .iter()
        .map(|j| {
            joint_field(&s, j, "lost_events")
                .unwrap()
                .parse::<u64>()
                .unwrap()
        })
        .sum();
    eprintln!(
        "MEASURED foreign publisher: {sent} frames sent in 300 ms; rejected per joint {rejected:?}; INCOMPLETE cycles in the 500 ms with the flood {} (the 500 ms before: {}), ZERO {}, lost events {}",
        after[1] - before[1],
        before[1] - base0[1],
        after[2] - before[2],
        lost_after - lost_before
    );
    assert!(
        rejected[..3].iter().all(|&r| r > 0),
        "right-leg joints reject and count: {tab}"
    );
    assert!(
        rejected[3..].iter().all(|&r| r == 0),
        "left leg untouched: {tab}"
    );
    assert!(all_enabled(&s, &joints), "still enabled: {s}");
    let _ = Command::new(rtmaster_bin())
        .args(["stop", "--prefix", &prefix])
        .output();
    let (st, _) = d.wait_timeout(Duration::from_secs(10));
    assert_eq!(
        st.code(),
        Some(3),
        "stopped on request: {}",
        d.stderr_text()
    );
}
