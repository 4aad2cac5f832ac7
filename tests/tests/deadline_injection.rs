//! Deadlines under injected faults, judged from the MCAP log of a real `rtmaster launch` (daemon
//! plus one emulator process per joint, realtime clock): an injected stall skips exactly the
//! deadlines it covers, counted once, and the schedule stays on its absolute grid; joints hold
//! their torque through a stall shorter than their watchdog and trip it through a longer one; a
//! slow reply makes exactly its cycles INCOMPLETE; a NaN torque never reaches the bus.
//!
//! Nothing here compares wall-clock durations with a threshold. The injected faults are exact;
//! what a loaded 2-core VM adds on its own (a late wake-up, a late reply) is either tolerated
//! (checked only where the injection acts) or, when it lands exactly on the injected cycles and
//! would change the expected count, recognised from the log and the run repeated once.

use rtmaster_shared::bus::{AL_ERROR_FLAG, AlState, Cia402State, al_code};
use rtmaster_shared::config::Config;
use rtmaster_system_tests::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

const PERIOD_NS: u64 = 1_000_000;
/// Launches of this file run one at a time: two masters on the RT CPU would disturb each other.
static SERIAL: Mutex<()> = Mutex::new(());

/// One topic exported by `rtmaster inspect --csv`.
struct Table {
    cols: HashMap<String, usize>,
    rows: Vec<Vec<String>>,
    /// Row index by cycle.
    by_cycle: HashMap<u64, usize>,
}

impl Table {
    fn load(session: &Path, topic: &str, dir: &Path) -> Table {
        let out = dir.join(format!("{}.csv", topic.replace('/', "_")));
        let st = Command::new(rtmaster_bin())
            .arg("inspect")
            .arg(session)
            .arg("--csv")
            .arg(&out)
            .args(["--topic", topic])
            .output()
            .expect("inspect --csv");
        assert!(
            st.status.success(),
            "inspect --csv {topic}: {}",
            String::from_utf8_lossy(&st.stderr)
        );
        let text = std::fs::read_to_string(&out).expect("csv");
        let mut lines = text.lines();
        let cols: HashMap<String, usize> = lines
            .next()
            .expect("header")
            .split(',')
            .enumerate()
            .map(|(i, c)| (c.to_string(), i))
            .collect();
        let rows: Vec<Vec<String>> = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        let ci = cols["cycle"];
        let by_cycle = rows
            .iter()
            .enumerate()
            .map(|(i, r)| (r[ci].parse().expect("cycle"), i))
            .collect();
        Table {
            cols,
            rows,
            by_cycle,
        }
    }
    fn has(&self, cycle: u64) -> bool {
        self.by_cycle.contains_key(&cycle)
    }
    fn get(&self, cycle: u64, col: &str) -> f64 {
        let r = &self.rows[*self
            .by_cycle
            .get(&cycle)
            .unwrap_or_else(|| panic!("cycle {cycle} not logged"))];
        r[*self
            .cols
            .get(col)
            .unwrap_or_else(|| panic!("no column {col}"))]
        .parse()
        .unwrap_or_else(|_| panic!("{col} at {cycle}"))
    }
    fn cycles(&self) -> Vec<u64> {
        let mut c: Vec<u64> = self.by_cycle.keys().copied().collect();
        c.sort_unstable();
        c
    }
}

struct Event {
    cycle: u64,
    kind: String,
    text: String,
}

struct Run {
    stdout: String,
    stderr: String,
    ok: bool,
    code: Option<i32>,
    session: PathBuf,
    dir: PathBuf,
    events: Vec<Event>,
}

impl Run {
    fn events(&self, kind: &str) -> Vec<&Event> {
        self.events.iter().filter(|e| e.kind == kind).collect()
    }
    fn run_started(&self) -> u64 {
        self.events("RunStarted")
            .first()
            .unwrap_or_else(|| panic!("no RunStarted: {}\n{}", self.stdout, self.stderr))
            .cycle
    }
    fn table(&self, topic: &str) -> Table {
        Table::load(&self.session, topic, &self.dir)
    }
}

/// The default configuration with `edits` (exact `from` → `to` line replacements) in a file.
fn config_with(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = rtmaster_shared::config::DEFAULT_TOML.to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "default config has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join("config.toml");
    std::fs::write(&p, &text).expect("write config");
    Config::load(&p).expect("edited config valid");
    p
}

fn launch(test: &str, config: Option<&Path>, args: &[&str]) -> Run {
    let dir = temp_dir(test);
    let logs = dir.join("runs");
    let mut cmd = Command::new(rtmaster_bin());
    cmd.args(["launch", "--clock", "realtime", "--prefix"])
        .arg(unique_prefix(test))
        .arg("--log-dir")
        .arg(&logs)
        .args(args);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    let out = cmd.output().expect("launch");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let session = stdout
        .lines()
        .find_map(|l| l.strip_prefix("log: "))
        // `log: PATH (N files, …)`
        .map(|l| PathBuf::from(l.split(" (").next().unwrap_or(l)))
        .unwrap_or_else(|| panic!("no log line: {stdout}\n{stderr}"));
    assert!(
        session.is_dir(),
        "{} is no session folder",
        session.display()
    );
    let js = Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(&session)
        .arg("--json")
        .output()
        .expect("inspect --json");
    assert!(
        js.status.success(),
        "{}",
        String::from_utf8_lossy(&js.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&js.stdout).expect("json");
    let events = doc["events"]
        .as_array()
        .expect("events")
        .iter()
        .map(|e| Event {
            cycle: e["cycle"].as_u64().expect("cycle"),
            kind: e["kind"].as_str().expect("kind").to_string(),
            text: e["text"].as_str().expect("text").to_string(),
        })
        .collect();
    Run {
        stdout,
        stderr,
        ok: out.status.success(),
        code: out.status.code(),
        session,
        dir,
        events,
    }
}

/// The injected stall's DeadlineMissed: (cycle it was reported at, cycles skipped, lateness ns)
/// from the daemon's own event line (`event: cycle=.. kind=DeadlineMissed .. value=.. value2=..`),
/// the first at or after `from_cycle` at least `min_late_ns` late (a short miss of the VM's own
/// near the injection is not it).
fn stall_event(run: &Run, from_cycle: u64, min_late_ns: u64) -> (u64, u64, u64) {
    run.stdout
        .lines()
        .filter(|l| l.contains("kind=DeadlineMissed"))
        .map(|l| {
            let kv = |k: &str| {
                l.split_whitespace()
                    .find_map(|t| t.strip_prefix(k))
                    .and_then(|v| v.parse::<f64>().ok())
                    .unwrap_or_else(|| panic!("{k} in {l}"))
            };
            (
                kv("cycle=") as u64,
                kv("value=") as u64,
                kv("value2=") as u64,
            )
        })
        .find(|e| e.0 >= from_cycle && e.2 >= min_late_ns)
        .unwrap_or_else(|| panic!("no DeadlineMissed from {from_cycle}: {}", run.stdout))
}

/// Run `launch` with a stall of `periods` at control cycle `at`; repeat once if the machine added
/// a whole period of its own lateness on top of the injected one (visible in the event's
/// lateness), which would legitimately skip one deadline more.
fn launch_stall(test: &str, config: Option<&Path>, at: u64, periods: f64) -> (Run, u64) {
    let expected = periods.floor() as u64;
    let stall = format!("{at}:{periods}");
    let mut last = None;
    for _attempt in 0..2 {
        let run = launch(
            test,
            config,
            // TDC: its torque chatter (one encoder count of velocity × M̄/L) is half ST-TDC's, so
            // which value the drives hold through the stall hardly matters (docs/design.md, "Known
            // limit"); the bound below is then a test of the timing, not of the law's chatter.
            &[
                "--duration",
                "0.8",
                "--controller",
                "tdc",
                "--inject-stall",
                &stall,
            ],
        );
        let k0 = run.run_started();
        let (cycle, skipped, late_ns) =
            stall_event(&run, k0 + at, (periods * PERIOD_NS as f64) as u64);
        if late_ns < (expected + 1) * PERIOD_NS {
            assert_eq!(
                skipped, expected,
                "{periods} periods late skip {expected} deadlines"
            );
            return (run, cycle);
        }
        eprintln!(
            "the machine added its own lateness to the stall ({late_ns} ns): running once more"
        );
        last = Some(run);
    }
    let run = last.expect("a run");
    panic!(
        "two runs in a row woke a whole period later than the injected stall:\n{}",
        run.stdout
    );
}

#[test]
fn stall_of_5_5_periods_skips_5_deadlines_once_and_stays_on_the_grid_joints_hold() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let (run, resumed) = launch_stall("stall55", None, 300, 5.5);
    assert!(run.ok, "run failed: {}\n{}", run.stdout, run.stderr);
    let k0 = run.run_started();
    // The stall began at the wake-up of control cycle 300 (no spontaneous skip just before it:
    // the event's count says exactly 5 deadlines passed during it).
    let stalled = resumed - 5;
    assert!(
        stalled >= k0 + 300,
        "stall at control cycle 300 (or the first after it)"
    );
    let timing = run.table("/rtmaster/cycle_timing");

    // Skipped: exactly cycles stalled..stalled+4 are absent, the neighbours present.
    assert!(timing.has(stalled - 1) && timing.has(resumed));
    for k in stalled..resumed {
        assert!(!timing.has(k), "cycle {k} was skipped, yet logged");
    }
    // Counted once: one DeadlineMissed for this stall, the running total steps by exactly 5.
    let at_stall = run
        .events("DeadlineMissed")
        .into_iter()
        .filter(|e| e.cycle == resumed)
        .count();
    assert_eq!(at_stall, 1, "one event for the stall");
    let ev = run
        .events("DeadlineMissed")
        .into_iter()
        .find(|e| e.cycle == resumed)
        .unwrap();
    assert!(
        ev.text.starts_with("deadline missed: 5 cycle(s) skipped"),
        "{}",
        ev.text
    );
    assert_eq!(
        timing.get(resumed, "missed_deadlines_total")
            - timing.get(stalled - 1, "missed_deadlines_total"),
        5.0
    );

    // The absolute grid: every logged stamp is start + offset + k·T with one offset for the whole
    // run (a schedule re-anchored at the late wake-up would shift it). The wake-up that came 5.5
    // periods late is logged as 5.5 periods late (true lateness, as cyclictest counts it: measured
    // against the deadline slept for), not as the half period it was past the slot it resumed at.
    let cycles = timing.cycles();
    let offset = |k: u64| {
        timing.rows[timing.by_cycle[&k]][timing.cols["stamp_ns"]]
            .parse::<u64>()
            .unwrap()
            - k * PERIOD_NS
    };
    let first = offset(cycles[0]);
    for &k in &cycles {
        assert_eq!(offset(k), first, "cycle {k} off the grid t0 + k·T");
    }
    let late_us = timing.get(resumed, "wake_latency_us");
    assert!(
        (5500.0..6000.0).contains(&late_us),
        "woke {late_us} µs after t0 + {stalled}·T, the deadline slept for"
    );
    // Every later wake-up a whole period late or more skipped deadlines of its own (and the total
    // says so); every other one was less than a period late.
    for w in cycles.windows(2).filter(|w| w[0] >= resumed) {
        let skipped =
            timing.get(w[1], "missed_deadlines_total") - timing.get(w[0], "missed_deadlines_total");
        let late_us = timing.get(w[1], "wake_latency_us");
        assert_eq!(
            late_us >= 1000.0,
            skipped > 0.0,
            "cycle {}: {late_us} µs late, {skipped} deadline(s) skipped",
            w[1]
        );
    }

    // Joints hold their torque through a stall shorter than their watchdog (100 ms): still OP,
    // enabled, answering, and the torque they report at `resumed` (reply to frame stalled−1) is the
    // one that frame commanded.
    let state = run.table("/rtmaster/controller_state");
    for j in 0..joint_names().len() {
        // The logged cycles just after the stall (one the VM skipped on its own is simply absent).
        for k in state
            .cycles()
            .into_iter()
            .filter(|&k| (resumed..=resumed + 5).contains(&k))
        {
            let al = state.get(k, &format!("al_state[{j}]")) as u8;
            let sw = state.get(k, &format!("statusword[{j}]")) as u16;
            assert_eq!(al, AlState::Op as u8, "joint {j} AL at {k}");
            assert_eq!(
                Cia402State::from_statusword(sw),
                Cia402State::OperationEnabled,
                "joint {j} at {k}"
            );
        }
        assert_eq!(state.get(resumed, &format!("reply_ok[{j}]")), 1.0);
        assert_eq!(
            state.get(resumed, &format!("torque_actual_nm[{j}]")),
            state.get(stalled - 1, &format!("torque_cmd_nm[{j}]")),
            "joint {j} holds the last commanded torque"
        );
    }
    // Tracking (issue 11): the stall costs no more than the physics of holding the torque for
    // 5.5 ms. The first sample after it is the one latched before it, judged at its latch instant;
    // the next spans the gap. Over the 100 cycles after the stall the peak |e| stays within
    // 25 ×10⁻³ deg of the undisturbed simulation's over the same cycles (the law timed by the
    // master's cycle index reached 237 ×10⁻³ deg after such a stall, with a −12.9 N·m kick).
    let sim_csv = run.dir.join("sim.csv");
    let sim = Command::new(rtmaster_bin())
        .args([
            "sim",
            "--controller",
            "tdc",
            "--duration",
            "0.8",
            "--no-log",
            "--csv",
        ])
        .arg(&sim_csv)
        .output()
        .expect("sim");
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let sim_text = std::fs::read_to_string(&sim_csv).unwrap();
    let header: Vec<&str> = sim_text.lines().next().unwrap().split(',').collect();
    let sim_rows: Vec<Vec<f64>> = sim_text
        .lines()
        .skip(1)
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    let control = |k: u64| k - k0;
    for (j, name) in joint_names().iter().enumerate() {
        let col = header
            .iter()
            .position(|h| *h == format!("{name}.e_rad"))
            .unwrap()
            - 1;
        let window = control(resumed)..control(resumed) + 100;
        let sim_peak = sim_rows
            .iter()
            .filter(|r| window.contains(&(r[0] as u64)))
            .map(|r| r[col].abs().to_degrees() * 1e3)
            .fold(0.0f64, f64::max);
        let rt_peak = state
            .cycles()
            .into_iter()
            .filter(|&k| (resumed..resumed + 100).contains(&k))
            .map(|k| state.get(k, &format!("error_rad[{j}]")).abs().to_degrees() * 1e3)
            .fold(0.0f64, f64::max);
        eprintln!(
            "MEASURED stall 5.5: {name} peak |e| over 100 cycles after it {rt_peak:.2}, sim without a stall {sim_peak:.2} (10⁻³ deg)"
        );
        // Loosely enough for this VM: the realtime clock adds the frames' arrival delay and the
        // host's own late cycles to the stall (CI measured +10.7 at TDC's ankle once).
        assert!(
            rt_peak < sim_peak + 25.0,
            "{name}: peak |e| {rt_peak} ×10⁻³ deg after the stall, undisturbed sim {sim_peak}"
        );
    }
    // No joint was lost over the stall (elsewhere in the run the VM may lose one on its own).
    assert!(
        run.events("JointLost")
            .iter()
            .all(|e| e.cycle < stalled || e.cycle > resumed + 10),
        "{}",
        run.stdout
    );
    // The stall path is as clean as the rest of the steady-state loop.
    assert!(
        run.stdout
            .contains("page faults of the RT thread: 0 minor / 0 major in the steady-state loop"),
        "{}",
        run.stdout
    );
    assert!(
        run.stdout.contains(": 0 allocator calls;"),
        "{}",
        run.stdout
    );
    assert!(
        !run.stderr.contains("watchdog expired"),
        "5.5 ms is shorter than the 100 ms watchdog: {}",
        run.stderr
    );
}

#[test]
fn stall_longer_than_the_drive_watchdog_trips_every_joint_and_they_come_back() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let dir = temp_dir("stallwd_cfg");
    let cfg = config_with(
        &dir,
        &[
            ("watchdog_ms = 100 ", "watchdog_ms = 20 "),
            ("lost_after_silence_ms = 50", "lost_after_silence_ms = 10"),
        ],
    );
    let (run, resumed) = launch_stall("stallwd", Some(&cfg), 200, 30.5);
    let ev = run
        .events("DeadlineMissed")
        .into_iter()
        .find(|e| e.cycle == resumed)
        .expect("event in the log");
    assert!(
        ev.text.starts_with("deadline missed: 30 cycle(s) skipped"),
        "{}",
        ev.text
    );
    let n = joint_names().len();
    for name in joint_names() {
        assert!(
            run.stderr
                .contains(&format!("joint-emulator {name}: watchdog expired")),
            "{name}'s 20 ms watchdog fired: {}",
            run.stderr
        );
    }
    // The log shows it: after the stall each joint reports SAFE-OP+ERR with the sync-manager
    // watchdog code (its first reply to a new frame), then the master walks it back to OP.
    let state = run.table("/rtmaster/controller_state");
    let after: Vec<u64> = state
        .cycles()
        .into_iter()
        .filter(|&k| k >= resumed)
        .collect();
    for j in 0..n {
        let tripped = after.iter().take(20).find(|&&k| {
            let al = state.get(k, &format!("al_state[{j}]")) as u8;
            al & AL_ERROR_FLAG != 0
                && state.get(k, &format!("al_status_code[{j}]")) as u16 == al_code::SM_WATCHDOG
        });
        let tripped =
            *tripped.unwrap_or_else(|| panic!("joint {j}: no SAFE-OP+ERR 0x001B after the stall"));
        let back = after.iter().find(|&&k| {
            k > tripped
                && state.get(k, &format!("al_state[{j}]")) as u8 == AlState::Op as u8
                && Cia402State::from_statusword(state.get(k, &format!("statusword[{j}]")) as u16)
                    == Cia402State::OperationEnabled
        });
        assert!(
            back.is_some(),
            "joint {j} back to OP, enabled, after the trip"
        );
    }
    // Each trip is logged as a DriveFault before the master acknowledges it (the event's cycle is
    // at or before the first cycle that shows the joint out of error again).
    let faults = run.events("DriveFault");
    assert!(faults.len() >= n, "a DriveFault per joint: {}", run.stdout);
    // The run completes after the recovery, and says control was interrupted (exit status 5).
    assert_eq!(
        run.code,
        Some(5),
        "completed but interrupted: {}\n{}",
        run.stdout,
        run.stderr
    );
    assert!(
        run.stderr.contains("control was interrupted"),
        "{}",
        run.stderr
    );
}

#[test]
fn slow_replies_make_exactly_their_cycles_incomplete() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let dir = temp_dir("slow_cfg");
    // Four late replies in a row are well inside the default 50-ms silence budget.
    let cfg = config_with(&dir, &[]);
    const FIRST: u64 = 600;
    const COUNT: u64 = 4;
    let joint = 1; // r_knee_pitch
    let name = &joint_names()[joint];
    let arg = format!("{name}:{FIRST}:{COUNT}:1500");
    for attempt in 0..2 {
        let run = launch(
            "slow",
            Some(&cfg),
            &["--duration", "0.8", "--inject-slow-reply", &arg],
        );
        assert!(run.ok, "run failed: {}\n{}", run.stdout, run.stderr);
        let timing = run.table("/rtmaster/cycle_timing");
        let state = run.table("/rtmaster/controller_state");
        // The master judges at k + 1 the replies to frame k: cycles FIRST+1 ..= FIRST+COUNT. A
        // deadline the master itself skipped there (the VM's) would change which frames were
        // answered late: recognised, and the run repeated.
        if (FIRST..=FIRST + COUNT + 1).any(|k| !timing.has(k)) {
            eprintln!("attempt {attempt}: the master skipped a deadline in the window; once more");
            continue;
        }
        for k in FIRST + 1..=FIRST + COUNT {
            assert_eq!(
                state.get(k, &format!("reply_ok[{joint}]")),
                0.0,
                "the reply to frame {} came 1.5 periods late",
                k - 1
            );
            assert_eq!(
                timing.get(k, "wkc_verdict"),
                1.0,
                "INCOMPLETE at {k}, not ZERO"
            );
        }
        // Exactly those: the joint answers the frames before and after on time. A spontaneous
        // miss right there (the VM's, not the injection's) is told apart and the run repeated.
        let edges = [FIRST, FIRST + COUNT + 1];
        let edge_ok = edges.iter().all(|&k| {
            timing.has(k)
                && timing.get(k, "wkc_verdict") == 2.0
                && state.get(k, &format!("reply_ok[{joint}]")) == 1.0
        });
        if edge_ok {
            let incomplete = (FIRST..=FIRST + COUNT + 1)
                .filter(|&k| timing.get(k, "wkc_verdict") == 1.0)
                .count() as u64;
            assert_eq!(incomplete, COUNT);
            return;
        }
        eprintln!("attempt {attempt}: a spontaneous miss at the window's edge; running once more");
    }
    panic!("the cycles around the injected slow replies were not COMPLETE in two runs");
}

#[test]
fn nan_torque_is_caught_before_the_bus_torque_off_fault_logged() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let run = launch("nan", None, &["--duration", "0.5", "--inject-nan", "100:2"]);
    assert!(!run.ok, "a controller fault fails the run");
    assert!(
        run.stderr
            .contains("controller fault: joint 2: torque_nm = NaN"),
        "{}",
        run.stderr
    );
    let k0 = run.run_started();
    let faults = run.events("ControllerFault");
    assert_eq!(faults.len(), 1, "one fault event");
    // Control cycle 100, or the first after it if the VM made the loop skip over it.
    let at = faults[0].cycle;
    assert!(
        (k0 + 100..k0 + 105).contains(&at),
        "fault at {at}, run started at {k0}"
    );
    assert_eq!(
        faults[0].text,
        format!(
            "{}: controller output out of bounds (NaN)",
            joint_names()[2]
        ),
        "the log names the joint and the value"
    );
    assert!(
        run.stdout.contains(&format!(
            "event: cycle={at} kind=ControllerFault joint=2 value=NaN"
        )),
        "{}",
        run.stdout
    );
    // Torque off: the frame of the fault cycle already carries zero torque, so the replies to it
    // (read one cycle later) report none applied, on every joint.
    // (A reply the VM delayed is skipped: the first reply to the fault frame or later counts.)
    let state = run.table("/rtmaster/controller_state");
    for j in 0..joint_names().len() {
        let k = state
            .cycles()
            .into_iter()
            .find(|&k| k > at && state.get(k, &format!("reply_ok[{j}]")) == 1.0)
            .unwrap_or_else(|| panic!("joint {j} answered after the fault"));
        assert_eq!(
            state.get(k, &format!("torque_actual_nm[{j}]")),
            0.0,
            "joint {j} torque off at {k}"
        );
    }
}
