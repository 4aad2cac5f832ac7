//! The EtherCAT wire for real: the software segment (`rtmaster esc-segment`, one ESC per joint),
//! the six joint-emulator processes behind it and the master (`run --transport ethercat`), on a
//! veth pair inside the test's own network namespace (`unshare --net`; needs root, else the test
//! says so and passes without running). Each run is one shell script, so every process, link and
//! namespace vanishes with it.

use rtmaster_system_tests::*;
use std::path::Path;
use std::process::Command;

/// True if this process may create a network namespace (root, or CAP_SYS_ADMIN).
fn netns_available() -> bool {
    Command::new("unshare")
        .args(["--net", "true"])
        .status()
        .is_ok_and(|s| s.success())
}

struct WireRun {
    stdout: String,
    stderr: String,
    ok: bool,
    /// The master's exit status (the script exits with it).
    code: Option<i32>,
}

/// One run: segment, joints, master on m0/s0. `before` is shell run before the master starts
/// (e.g. start a capture), `during` in the background while it runs (a fault), `after` once it
/// ended.
fn wire_run(dir: &Path, clock: &str, duration: &str, seg_args: &str, hooks: [&str; 3]) -> WireRun {
    wire_run_with(dir, clock, duration, "", seg_args, hooks)
}

/// [`wire_run`] with `run_args` added to the master's command line.
fn wire_run_with(
    dir: &Path,
    clock: &str,
    duration: &str,
    run_args: &str,
    seg_args: &str,
    [before, during, after]: [&str; 3],
) -> WireRun {
    let rt = rtmaster_bin();
    let prefix = unique_prefix("ecat");
    let joints = joint_names().join(" ");
    let lockstep = if clock == "lockstep" {
        "--lockstep"
    } else {
        ""
    };
    let script = format!(
        r#"set -u
cd {dir}
ip link add m0 type veth peer name s0 && ip link set m0 up && ip link set s0 up || exit 90
{rt} esc-segment --interface s0 --prefix {prefix}s {lockstep} {seg_args} 2> seg.err &
SEG=$!
for i in $(seq 200); do grep -q "ESCs on" seg.err && break; sleep 0.05; done
PIDS=""
for j in {joints}; do {rt} joint-emulator --joint $j --prefix {prefix}s 2> $j.err & PIDS="$PIDS $!"; done
for i in $(seq 400); do [ "$(cat *_pitch.err | grep -c ': ready')" = 6 ] && break; sleep 0.05; done
{before}
( {during} ) &
DURING=$!
{rt} run --transport ethercat --interface m0 --prefix {prefix}m --clock {clock} --duration {duration} \
    --controller st-tdc --csv trace.csv --log-dir runs {run_args} > run.out 2> run.err
RC=$?
wait $DURING
{after}
kill -TERM $SEG $PIDS; wait $SEG $PIDS
exit $RC
"#,
        dir = dir.display(),
        rt = rt.display(),
    );
    std::fs::write(dir.join("run.sh"), script).unwrap();
    let out = Command::new("unshare")
        .args(["--net", "bash"])
        .arg(dir.join("run.sh"))
        .output()
        .expect("unshare");
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    WireRun {
        stdout: read("run.out"),
        stderr: format!(
            "{}\n--- segment:\n{}\n--- script:\n{}",
            read("run.err"),
            read("seg.err"),
            String::from_utf8_lossy(&out.stderr)
        ),
        ok: out.status.success(),
        code: out.status.code(),
    }
}

fn sim_trace(dir: &Path, duration: &str) -> String {
    sim_trace_with(dir, duration, &[])
}

/// [`sim_trace`] with `args` added to `sim`'s command line.
fn sim_trace_with(dir: &Path, duration: &str, args: &[&str]) -> String {
    let csv = dir.join("sim.csv");
    let st = Command::new(rtmaster_bin())
        .args([
            "sim",
            "--controller",
            "st-tdc",
            "--duration",
            duration,
            "--no-log",
            "--csv",
        ])
        .arg(&csv)
        .args(args)
        .output()
        .expect("sim");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    std::fs::read_to_string(csv).unwrap()
}

/// Lockstep over the wire equals `sim` bit for bit, with the RT loop's probes at 0 and every
/// LRW's working counter complete.
#[test]
fn lockstep_over_ethercat_equals_sim_bit_for_bit() {
    if !netns_available() {
        eprintln!("skipped: no network namespace (needs root: `unshare --net`)");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_lockstep");
    let r = wire_run(&dir, "lockstep", "0.6", "", ["true"; 3]);
    assert!(r.ok, "run failed:\n{}\n{}", r.stdout, r.stderr);
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 601, "header + 600 control cycles");
    assert!(
        trace == sim_trace(&dir, "0.6"),
        "lockstep over EtherCAT differs from sim"
    );
    let line = r
        .stdout
        .lines()
        .find(|l| l.starts_with("steady-state loop over"))
        .unwrap_or_else(|| panic!("{}", r.stdout));
    assert!(line.contains(": 0 allocator calls"), "{line}");
    assert!(
        r.stdout
            .contains("page faults of the RT thread: 0 minor / 0 major in the steady-state loop"),
        "{}",
        r.stdout
    );
    let ecat = r
        .stderr
        .lines()
        .find(|l| l.contains("ethercat on m0:"))
        .unwrap_or_else(|| panic!("{}", r.stderr));
    assert!(
        ecat.contains("(100.000 %)"),
        "every LRW WKC complete: {ecat}"
    );
    assert!(ecat.contains("late or unknown 0"), "{ecat}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stall of the master over the wire (lockstep `--inject-stall`: 8 deadlines skipped) equals
/// `sim --inject-gap` bit for bit: the segment hands the joints the master's cycle, read from
/// the cycle counter (0x2001), so their physics holds through the 8 periods the master skipped
/// instead of taking the next frame as the next period (which put every joint's time a period
/// behind the master's grid per skipped deadline, and cost realtime runs up to 2.6× their RMS).
#[test]
fn a_lockstep_stall_over_ethercat_equals_the_sim_gap() {
    if !netns_available() {
        eprintln!("skipped: no network namespace (needs root: `unshare --net`)");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_lockstep_gap");
    let r = wire_run_with(
        &dir,
        "lockstep",
        "0.6",
        "--inject-stall 300:8.5",
        "",
        ["true"; 3],
    );
    assert!(r.ok, "run failed:\n{}\n{}", r.stdout, r.stderr);
    assert!(r.stdout.contains("missed deadlines 8"), "{}", r.stdout);
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(
        trace.lines().count(),
        601 - 8,
        "header + 600 control cycles − the gap"
    );
    assert!(
        !trace.contains(",300,") && trace.contains(",308,"),
        "the gap is 300..=307"
    );
    assert!(
        trace == sim_trace_with(&dir, "0.6", &["--inject-gap", "300:8"]),
        "lockstep over EtherCAT with a stall differs from sim with the gap"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A realtime run over the wire as `launch --transport ethercat` runs it (segment on the fly),
/// with a fault: `seg_args` injects it in the segment, `during` runs beside the master (None:
/// no network namespace here, the test is skipped).
fn realtime_fault_run(name: &str, duration: &str, seg_args: &str, during: &str) -> Option<WireRun> {
    if !netns_available() {
        eprintln!("skipped: no network namespace (needs root: `unshare --net`)");
        return None;
    }
    let _serial = serial();
    let dir = temp_dir(name);
    let r = wire_run(
        &dir,
        "realtime",
        duration,
        &format!("--pdi-wait-us 0 {seg_args}"),
        ["true", during, "true"],
    );
    let _ = std::fs::remove_dir_all(&dir);
    Some(r)
}

/// The count of `kind` in the summary's `events:` line (`3 joint lost, 2 recovered, …`).
fn event_count(stdout: &str, kind: &str) -> u64 {
    let events = stdout
        .lines()
        .find(|l| l.starts_with("events:"))
        .unwrap_or_else(|| panic!("no events line:\n{stdout}"));
    events
        .trim_start_matches("events:")
        .split(',')
        .find_map(|part| part.trim().strip_suffix(kind)?.trim().parse().ok())
        .unwrap_or_else(|| panic!("no {kind:?} in {events:?}"))
}

/// Issue 18.6, an ESC that stops answering (`--inject-silent`: joint 2's ESC passes 100 frames
/// untouched): after `bus.lost_after_silence_ms` (50 ms) the joint is lost, the others
/// quick-stop, and it recovers when its ESC answers again; the run completes, exit 5 (control
/// interrupted), as for a silent joint on the iceoryx2 bus.
#[test]
fn an_esc_that_stops_answering_is_lost_the_others_quick_stop_and_it_recovers() {
    let Some(r) = realtime_fault_run("ecat_silent", "5", "--inject-silent 2:2500:100", "true")
    else {
        return;
    };
    let all = format!("{}\n{}", r.stdout, r.stderr);
    assert_eq!(r.code, Some(5), "{all}");
    assert!(event_count(&r.stdout, "joint lost") >= 1, "{all}");
    assert!(event_count(&r.stdout, "recovered") >= 1, "{all}");
    assert!(event_count(&r.stdout, "quick stops") >= 1, "{all}");
    assert!(
        r.stdout.contains("r_ankle_pitch"),
        "the lost joint is named: {all}"
    );
}

/// Issue 18.6, a frame corrupted in flight (`--inject-corrupt`: the reply to one process-data
/// frame leaves with a broken EtherCAT header): the master drops it, counts it, misses that
/// cycle's replies and rides through; no joint is lost and the run exits 0.
#[test]
fn a_frame_corrupted_in_flight_is_ridden_through() {
    let Some(r) = realtime_fault_run("ecat_corrupt", "3", "--inject-corrupt 1500", "true") else {
        return;
    };
    let all = format!("{}\n{}", r.stdout, r.stderr);
    assert_eq!(event_count(&r.stdout, "joint lost"), 0, "{all}");
    assert_eq!(event_count(&r.stdout, "quick stops"), 0, "{all}");
    assert_eq!(r.code, Some(0), "{all}");
}

/// Issue 18.6, the cable pulled for 50 ms (the segment's veth taken down and up again): every
/// joint falls silent together, which is one whole-bus `BusStall`, and all come back; exit 0 if
/// the silence stayed within the loss budget (50 ms), else 5 with every joint recovered, as a
/// stall of the iceoryx2 bus. Never a joint left lost, a drive fault or a failed run.
#[test]
fn pulling_the_cable_for_50_ms_is_a_bus_stall_ridden_through_or_recovered() {
    let Some(r) = realtime_fault_run(
        "ecat_cable",
        "5",
        "",
        "sleep 2.5; ip link set s0 down; sleep 0.05; ip link set s0 up",
    ) else {
        return;
    };
    let all = format!("{}\n{}", r.stdout, r.stderr);
    assert!(matches!(r.code, Some(0) | Some(5)), "{all}");
    assert!(
        all.contains("BusStall") || all.contains("bus stall"),
        "{all}"
    );
    // A silence past the budget is one whole-bus loss (`BusStall … all lost`), not six
    // `JointLost`s; every joint must then come back.
    let lost = event_count(&r.stdout, "joint lost")
        + r.stdout.matches("all lost").count() as u64 * joint_names().len() as u64;
    assert_eq!(
        event_count(&r.stdout, "recovered"),
        lost,
        "every joint lost came back: {all}"
    );
}

/// Issue 18.6, the cable pulled for 2 s: the whole bus is lost after the loss budget, every
/// drive's watchdog (`drive.watchdog_ms`) drops it to SAFE-OP with an error; on link-up the master
/// reads the AL status codes, acknowledges and walks every drive back to OP, and all six recover.
/// Exit 5: the trajectory completed, control interrupted.
#[test]
fn pulling_the_cable_for_2_s_is_a_loss_the_drives_fault_and_all_are_walked_back() {
    let Some(r) = realtime_fault_run(
        "ecat_cable_2s",
        "7",
        "",
        "sleep 2; ip link set s0 down; sleep 2; ip link set s0 up",
    ) else {
        return;
    };
    let all = format!("{}\n{}", r.stdout, r.stderr);
    assert_eq!(r.code, Some(5), "{all}");
    assert!(r.stdout.contains("all lost"), "one whole-bus loss: {all}");
    assert!(
        event_count(&r.stdout, "recovered") >= joint_names().len() as u64,
        "every joint came back: {all}"
    );
    // Each drive's watchdog fault carries its AL status code 0x001B (SM watchdog, `value`), its
    // CiA 402 error code 0x8130 (`value2`), or both: whatever the master had read at the fault.
    for j in 0..joint_names().len() {
        let watchdog = r
            .stdout
            .lines()
            .filter_map(|l| l.trim().strip_prefix("event: "))
            .filter(|l| l.contains(&format!("kind=DriveFault joint={j} ")))
            .any(|l| l.contains(" value=27 ") || l.ends_with(" value2=33072"));
        assert!(
            watchdog,
            "joint {j}'s drive reported its watchdog (AL code 0x001B or error code 0x8130): {all}"
        );
    }
}

/// Drives without the echo pair (their default PDOs are 0x1601/0x1A01, as a real CiA 402
/// drive's): the master reads that over CoE, labels inputs by the cycle contract, and lockstep
/// still equals `sim` bit for bit (the segment's hold mode makes the contract true).
#[test]
fn lockstep_without_the_echo_equals_sim_bit_for_bit() {
    if !netns_available() {
        eprintln!("skipped: no network namespace (needs root: `unshare --net`)");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_no_echo");
    let r = wire_run(&dir, "lockstep", "0.3", "--no-echo", ["true"; 3]);
    assert!(r.ok, "run failed:\n{}\n{}", r.stdout, r.stderr);
    let said = r
        .stderr
        .lines()
        .filter(|l| {
            l.contains("PDOs [1601] / [1A01], no echo 0x2001/0x2002: inputs labelled by the cycle contract")
        })
        .count();
    assert_eq!(said, joint_names().len(), "{}", r.stderr);
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert!(
        trace == sim_trace(&dir, "0.3"),
        "lockstep over EtherCAT without the echo differs from sim"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A namespace to run in and tshark to capture with; says why a capture test is skipped.
fn can_capture() -> bool {
    if !netns_available() {
        eprintln!("skipped: no network namespace (needs root: `unshare --net`)");
        return false;
    }
    if Command::new("tshark").arg("-v").output().is_err() {
        eprintln!("skipped: tshark not installed (.ci/run installs it)");
        return false;
    }
    true
}

/// Shell steps around a captured run: start tshark on the master's veth and wait until it
/// captures; after the run, let the last frames through and stop it.
const TSHARK_START: &str = "tshark -i m0 -w cap.pcapng -q 2> tshark.err & echo $! > tshark.pid; \
    for i in $(seq 200); do grep -q Capturing tshark.err && break; sleep 0.05; done";
const TSHARK_STOP: &str = "sleep 0.3; kill -INT $(cat tshark.pid); wait $(cat tshark.pid)";

/// Wireshark's own EtherCAT dissector reads the capture of a short run on the test's veth: no
/// malformed packet; the CoE start-up is well-formed and complete (`check_coe_start_up`); the
/// master sends exactly the commands ethercrab uses to reach OP and cycle;
/// the addresses and working counters are those of six devices; the LRW outputs carry the
/// commanded torques of the trace, cycle by cycle.
#[test]
fn tshark_decodes_the_wire_as_ethercat() {
    if !can_capture() {
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_tshark");
    let (before, after) = (TSHARK_START, TSHARK_STOP);
    let r = wire_run(&dir, "lockstep", "0.3", "", [before, "true", after]);
    assert!(r.ok, "run failed:\n{}\n{}", r.stdout, r.stderr);
    let cap = dir.join("cap.pcapng");
    let tshark = |args: &[&str]| {
        let o = Command::new("tshark")
            .arg("-r")
            .arg(&cap)
            .args(args)
            .output()
            .expect("tshark");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let malformed = tshark(&["-Y", "_ws.malformed"]);
    assert!(
        malformed.trim().is_empty(),
        "malformed packets:\n{malformed}"
    );
    check_coe_start_up(&tshark);
    let rows = tshark(&[
        "-Y",
        "ecat",
        "-T",
        "fields",
        "-E",
        "aggregator=;",
        "-e",
        "eth.src",
        "-e",
        "ecat.cmd",
        "-e",
        "ecat.adp",
        "-e",
        "ecat.ado",
        "-e",
        "ecat.cnt",
        "-e",
        "ecat.data",
    ]);
    let n = joint_names().len() as u64;
    let mut commands = std::collections::BTreeSet::new();
    let mut lrw_outputs: Vec<Vec<i32>> = Vec::new();
    let (mut replies, mut lrw_replies, mut echoes_matched) = (0, 0, 0);
    for line in rows.lines() {
        let f: Vec<&str> = line.split('\t').collect();
        let list = |i: usize| {
            f.get(i)
                .map_or(Vec::new(), |s| s.split(';').collect::<Vec<_>>())
        };
        let num = |s: &str| match s.strip_prefix("0x") {
            Some(h) => u64::from_str_radix(h, 16).unwrap_or(u64::MAX),
            None => s.parse().unwrap_or(u64::MAX),
        };
        let (cmds, adps, cnts) = (list(1), list(2), list(4));
        let from_master = f[0] == "10:10:10:10:10:10";
        // Wireshark gives logical datagrams a logical address instead of ADP: count ADPs apart.
        let mut ai = 0;
        for (i, c) in cmds.iter().enumerate() {
            let c = num(c);
            let adp = if matches!(c, 10..=12) {
                u64::MAX
            } else {
                ai += 1;
                adps.get(ai - 1).map_or(u64::MAX, |a| num(a))
            };
            let wkc = cnts.get(i).map_or(u64::MAX, |w| num(w));
            if from_master {
                commands.insert(c);
                assert_eq!(wkc, 0, "the master sends working counter 0: {line}");
                if matches!(c, 4 | 5) {
                    assert!((0x1000..0x1000 + n).contains(&adp), "FPxx station: {line}");
                }
                continue;
            }
            replies += 1;
            match c {
                // LRW: +1 input FMMU, +2 output FMMU, per device.
                12 => {
                    assert_eq!(wkc, 3 * n, "LRW working counter: {line}");
                    lrw_replies += 1;
                }
                // BRD answered by every device.
                7 => assert_eq!(wkc, n, "BRD working counter: {line}"),
                // FPRD/FPWR/APWR: exactly one device.
                2 | 4 | 5 => assert_eq!(wkc, 1, "single-device working counter: {line}"),
                _ => {}
            }
        }
        if cmds.first().is_some_and(|c| num(c) == 12) {
            let data = list(5)[0].replace(':', "");
            let bytes: Vec<u8> = (0..data.len() / 2)
                .map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16).unwrap())
                .collect();
            let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
            if !from_master {
                // Each drive's echo 0x2002 (input bytes 17..19) against the cycle counter 0x2001
                // (output bytes 7..9) of the same frame: held frames carry the answers to
                // themselves (0: that drive has answered nothing yet).
                let n = n as usize;
                for j in 0..n {
                    let (echo, counter) = (u16_at(19 * j + 17), u16_at(19 * n + 9 * j + 7));
                    assert!(
                        echo == 0 || echo == counter,
                        "echo {echo} in a frame of {counter}"
                    );
                    echoes_matched += usize::from(echo != 0);
                }
                continue;
            }
            // PDI layout: 6 x 19 input bytes, then 6 x 9 output bytes (controlword, mode,
            // torque, cycle counter: docs/ethercat.md, "PDO layout").
            let out = &bytes[19 * n as usize..];
            lrw_outputs.push(
                (0..n as usize)
                    .map(|j| i32::from_le_bytes(out[9 * j + 3..9 * j + 7].try_into().unwrap()))
                    .collect(),
            );
        }
    }
    // ethercrab's whole vocabulary without DC: BRD, BWR, APWR, FPRD, FPWR, LRW (and no other).
    assert_eq!(
        commands.into_iter().collect::<Vec<_>>(),
        [2, 4, 5, 7, 8, 12],
        "commands the master sent (APWR, FPRD, FPWR, BRD, BWR, LRW)"
    );
    assert!(
        lrw_replies >= 300 && replies > lrw_replies,
        "{lrw_replies} LRW replies"
    );
    assert!(
        echoes_matched >= 300 * n as usize,
        "{echoes_matched} echoes"
    );
    // The trace's commanded torques, in increments, appear as one contiguous run of LRWs.
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    let cols: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].ends_with(".torque_nm"))
        .collect();
    let want: Vec<Vec<i32>> = trace
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            cols.iter()
                .map(|&c| {
                    rtmaster_shared::units::torque_to_increments(v[c].parse().unwrap(), 1.0e-5)
                })
                .collect()
        })
        .collect();
    assert_eq!(want.len(), 300);
    assert!(
        lrw_outputs
            .windows(want.len())
            .any(|w| w == want.as_slice()),
        "the LRW frames do not carry the trace's torques ({} LRW frames)",
        lrw_outputs.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The CoE start-up as Wireshark's mailbox dissector reads it: no malformed CoE data and no
/// SDO abort; every SDO request the master wrote into a receive mailbox (FPWR) has its response
/// read from the send mailbox (FPRD, working counter 1) with the same index and subindex; each
/// device was asked for its identity 0x1018:01-04, its PDO assignment 0x1C12/0x1C13, the
/// mappings 0x1600/0x1A00 and its name 0x1008; and 0x1018:01 answers the configured vendor.
fn check_coe_start_up(tshark: &dyn Fn(&[&str]) -> String) {
    let invalid = tshark(&[
        "-Y",
        "ecat_mailbox.coe.invalid || ecat_mailbox.coe.abortcode",
    ]);
    assert!(
        invalid.trim().is_empty(),
        "malformed CoE or aborts:\n{invalid}"
    );
    let rows = tshark(&[
        "-Y",
        "ecat_mailbox.coe",
        "-T",
        "fields",
        "-E",
        "aggregator=;",
        "-e",
        "eth.src",
        "-e",
        "ecat.cmd",
        "-e",
        "ecat.adp",
        "-e",
        "ecat_mailbox.coe.sdoidx",
        "-e",
        "ecat_mailbox.coe.sdosub",
        "-e",
        "ecat_mailbox.coe.sdodata",
    ]);
    let num = |s: &str| match s.strip_prefix("0x") {
        Some(h) => u64::from_str_radix(h, 16).unwrap_or(u64::MAX),
        None => s.parse().unwrap_or(u64::MAX),
    };
    let n = joint_names().len() as u64;
    let mut requests = std::collections::BTreeMap::<(u64, u64, u64), u32>::new();
    let mut responses = std::collections::BTreeMap::<(u64, u64, u64), u32>::new();
    let mut vendors = 0;
    for line in rows.lines() {
        let f: Vec<&str> = line.split('\t').collect();
        let first = |i: usize| {
            f.get(i)
                .and_then(|s| s.split(';').next())
                .map_or(u64::MAX, num)
        };
        let (cmd, station, index, sub) = (first(1), first(2), first(3), first(4));
        let key = (station, index, sub);
        match (f[0] == "10:10:10:10:10:10", cmd) {
            (true, 5) => *requests.entry(key).or_default() += 1,
            (false, 4) => {
                *responses.entry(key).or_default() += 1;
                if (index, sub) == (0x1018, 1) {
                    assert_eq!(first(5), 0x0052_4D54, "0x1018:01 vendor: {line}");
                    vendors += 1;
                }
            }
            _ => {}
        }
    }
    assert_eq!(requests, responses, "every SDO request answered, in kind");
    assert_eq!(vendors, n, "one identity read per device");
    for station in 0x1000..0x1000 + n {
        for (index, sub) in [
            (0x1018, 1),
            (0x1018, 4),
            (0x1C12, 1),
            (0x1C13, 1),
            (0x1600, 1),
            (0x1A00, 7),
            (0x1008, 0),
        ] {
            assert!(
                requests.contains_key(&(station, index, sub)),
                "station 0x{station:04X} was not asked for 0x{index:04X}:{sub}: {requests:?}"
            );
        }
    }
}

/// Realtime, segment on the fly (as `launch` runs it): Wireshark reads the input reads (`LRD`) the
/// master sends at each cycle's start, each answered by every device's input FMMU, and no drive's
/// echo 0x2002 ever names a cycle counter 0x2001 the master has not sent yet: the labels are
/// never ahead of the truth, however late the joints answer.
#[test]
fn realtime_input_reads_echo_only_counters_already_sent() {
    if !can_capture() {
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_lrd");
    let (before, after) = (TSHARK_START, TSHARK_STOP);
    let r = wire_run(
        &dir,
        "realtime",
        "0.5",
        "--pdi-wait-us 0",
        [before, "true", after],
    );
    assert!(r.ok, "run failed:\n{}\n{}", r.stdout, r.stderr);
    let o = Command::new("tshark")
        .arg("-r")
        .arg(dir.join("cap.pcapng"))
        .args(["-Y", "ecat", "-T", "fields", "-E", "aggregator=;"])
        .args([
            "-e",
            "eth.src",
            "-e",
            "ecat.cmd",
            "-e",
            "ecat.cnt",
            "-e",
            "ecat.data",
        ])
        .output()
        .expect("tshark");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let n = joint_names().len();
    let mut sent = std::collections::HashSet::new();
    let (mut lrd_replies, mut echoes) = (0, 0);
    for line in String::from_utf8_lossy(&o.stdout).lines() {
        let f: Vec<&str> = line.split('\t').collect();
        let (Some(cmds), Some(cnts), Some(data)) = (f.get(1), f.get(2), f.get(3)) else {
            continue;
        };
        let first = |s: &str| s.split(';').next().unwrap_or("").to_string();
        let cmd = first(cmds);
        let hex = first(data).replace(':', "");
        let bytes: Vec<u8> = (0..hex.len() / 2)
            .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
            .collect();
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
        let from_master = f[0] == "10:10:10:10:10:10";
        match (cmd.as_str(), from_master) {
            // LRW from the master: the counters it sent (output bytes 7..9 of each drive).
            ("12" | "0x0c", true) => {
                for j in 0..n {
                    sent.insert(u16_at(19 * n + 9 * j + 7));
                }
            }
            // LRD answered: one input FMMU per device, and every echo already sent.
            ("10" | "0x0a", false) => {
                lrd_replies += 1;
                assert_eq!(first(cnts), n.to_string(), "LRD working counter: {line}");
                for j in 0..n {
                    let echo = u16_at(19 * j + 17);
                    assert!(
                        echo == 0 || sent.contains(&echo),
                        "drive {j} echoes counter {echo}, never sent"
                    );
                    echoes += usize::from(echo != 0);
                }
            }
            _ => {}
        }
    }
    assert!(lrd_replies >= 300, "{lrd_replies} LRD replies");
    assert!(echoes >= 300 * n, "{echoes} echoes");
    let _ = std::fs::remove_dir_all(&dir);
}
