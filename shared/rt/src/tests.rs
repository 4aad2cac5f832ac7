//! Behaviour of the RT setup. The tests run as root on CI, where SCHED_FIFO works; where a setting
//! is refused they check that exactly the promised warning appears instead.

use super::memory::parse_vm_lck_kib;
use super::*;
use crate::config::Config;

/// Run `f` on a fresh thread so scheduling and affinity changes do not leak into the test harness.
fn on_thread<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    std::thread::Builder::new()
        .stack_size(4 * 1024 * 1024)
        .spawn(f)
        .expect("spawn")
        .join()
        .expect("thread panicked")
}

fn online_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn warned(report: &RtReport, needle: &str) -> bool {
    report.warnings.iter().any(|w| w.contains(needle))
}

#[test]
fn master_request_is_in_force_or_warned() {
    let rt = Config::default_config().realtime;
    let request = RtRequest::master(&rt);
    let report = on_thread(move || apply(&request));
    eprintln!("master thread: {report}");
    if warned(&report, "SCHED_FIFO") {
        assert_ne!(report.policy, SchedPolicy::Fifo, "{report}");
    } else {
        assert_eq!(report.policy, SchedPolicy::Fifo, "{report}");
        assert_eq!(report.priority, i32::from(rt.master_priority), "{report}");
    }
    if warned(&report, "CPU") {
        assert_ne!(report.cpus, [rt.master_cpu], "{report}");
    } else {
        assert_eq!(report.cpus, [rt.master_cpu], "{report}");
    }
    if !warned(&report, "mlockall") {
        assert!(report.memory_locked_kib > 0, "{report}");
    }
    if !warned(&report, "timer slack") {
        assert!(report.timer_slack_ns <= 1, "{report}");
    }
}

#[test]
fn cpu_pinning_is_refused_only_when_the_cpu_is_missing() {
    let rt = Config::default_config().realtime;
    let request = RtRequest::master(&rt);
    let report = on_thread(move || apply(&request));
    assert_eq!(
        warned(&report, "pinning to CPU"),
        online_cpus() <= rt.master_cpu,
        "{report}"
    );
}

#[test]
fn housekeeping_steps_down_from_fifo() {
    let report = on_thread(|| {
        let mut rt = RtRequest::housekeeping(0);
        rt.fifo_priority = Some(10);
        let first = apply(&rt);
        let second = apply(&RtRequest::housekeeping(0));
        (first, second)
    });
    let (_, after) = report;
    assert_eq!(after.policy, SchedPolicy::Other, "{after}");
    assert_eq!(after.priority, 0, "{after}");
    assert_eq!(after.cpus, [0], "{after}");
    assert!(after.warnings.is_empty(), "{after}");
}

#[test]
fn a_refused_setting_is_one_warning_and_the_rest_still_applies() {
    let request = RtRequest {
        fifo_priority: Some(100), // outside 1..=99: always refused
        cpu: Some(1000),          // fits a cpu_set_t, exists on no CI machine
        lock_memory: false,
        prefault_stack_kib: 64,
        prefault_heap_kib: 0,
        timer_slack_ns: Some(1),
    };
    let report = on_thread(move || apply(&request));
    let fifo: Vec<_> = report
        .warnings
        .iter()
        .filter(|w| w.contains("SCHED_FIFO"))
        .collect();
    let cpu: Vec<_> = report
        .warnings
        .iter()
        .filter(|w| w.contains("CPU 1000"))
        .collect();
    assert_eq!(fifo.len(), 1, "{report}");
    assert_eq!(cpu.len(), 1, "{report}");
    assert_eq!(report.policy, SchedPolicy::Other, "{report}");
    assert!(
        report.timer_slack_ns <= 1,
        "timer slack still applied: {report}"
    );
}

#[test]
fn oversized_stack_prefault_is_clamped_with_a_warning() {
    let request = RtRequest {
        fifo_priority: None,
        cpu: None,
        lock_memory: false,
        prefault_stack_kib: 64 * 1024, // 64 MiB on a 4 MiB thread stack
        prefault_heap_kib: 0,
        timer_slack_ns: None,
    };
    let report = on_thread(move || apply(&request));
    assert!(warned(&report, "stack prefault clamped"), "{report}");
}

#[inline(never)]
/// Recurse `kib` frames of at least 1 KiB each.
fn use_stack_kib(kib: usize) -> u8 {
    let buf = std::hint::black_box([kib as u8; 1024]);
    let below = if kib > 1 { use_stack_kib(kib - 1) } else { 0 };
    below.wrapping_add(std::hint::black_box(&buf)[3])
}

#[test]
fn prefaulted_stack_takes_no_faults_when_used() {
    let faults_while_using = on_thread(|| {
        let report = apply(&RtRequest {
            fifo_priority: None,
            cpu: None,
            lock_memory: true,
            prefault_stack_kib: 512,
            prefault_heap_kib: 1024,
            timer_slack_ns: None,
        });
        assert!(!warned(&report, "stack"), "{report}");
        let before = page_faults();
        std::hint::black_box(use_stack_kib(256));
        page_faults() - before
    });
    // 256 KiB are 64 pages: without the prefault each would fault once. Allow a few for code pages.
    assert!(faults_while_using.total() < 16, "{faults_while_using:?}");
}

#[test]
fn page_faults_count_first_touches_of_fresh_memory() {
    const PAGES: usize = 64;
    let delta = on_thread(|| {
        let len = PAGES * 4096;
        let before = page_faults();
        // SAFETY: a private anonymous mapping, touched within bounds, unmapped before returning.
        unsafe {
            let p = libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            );
            assert_ne!(p, libc::MAP_FAILED);
            for i in (0..len).step_by(4096) {
                std::ptr::write_volatile((p as *mut u8).add(i), 1);
            }
            libc::munmap(p, len);
        }
        page_faults() - before
    });
    assert!(delta.minor >= PAGES as u64, "{delta:?}");
    assert_eq!(delta.total(), delta.minor + delta.major);
}

#[test]
fn report_is_one_line_with_every_field() {
    let report = on_thread(read_report);
    let line = report.to_string();
    assert!(!line.contains('\n'));
    for key in [
        "policy=",
        "priority=",
        "cpus=",
        "memory_locked_kib=",
        "timer_slack_ns=",
        "cpu_latency_limit_us=",
        "warnings=",
    ] {
        assert!(line.contains(key), "{line}");
    }
    let with_warnings = RtReport {
        warnings: vec!["a".into(), "b".into()],
        ..report
    };
    assert!(with_warnings.to_string().ends_with("warnings=[a; b]"));
    assert!(
        !line.contains("idle_poll_cpus"),
        "only where pollers run: {line}"
    );
    let polled = RtReport {
        idle_poll_cpus: vec![0, 1],
        ..with_warnings
    };
    assert!(
        polled
            .to_string()
            .ends_with(" idle_poll_cpus=0,1 warnings=[a; b]"),
        "{polled}"
    );
}

#[test]
fn vm_lck_is_parsed_from_proc_status() {
    let status = "Name:\tx\nVmPeak:\t  100 kB\nVmLck:\t    2048 kB\nVmPin:\t0 kB\n";
    assert_eq!(parse_vm_lck_kib(status), Some(2048));
    assert_eq!(parse_vm_lck_kib("Name:\tx\n"), None);
}

#[test]
fn requests_follow_the_realtime_config() {
    let rt = Config::default_config().realtime;
    let m = RtRequest::master(&rt);
    assert_eq!(
        (m.fifo_priority, m.cpu),
        (Some(rt.master_priority), Some(rt.master_cpu))
    );
    let e = RtRequest::emulator(&rt);
    assert_eq!(
        (e.fifo_priority, e.cpu),
        (Some(rt.emulator_priority), Some(rt.emulator_cpu))
    );
    assert_eq!(m.lock_memory, rt.lock_memory);
}

/// The limit is in force while held and withdrawn when dropped (the kernel keeps the smallest
/// request of the open files). Needs root; elsewhere opening the device must fail, not pretend.
#[test]
fn a_cpu_latency_limit_lasts_as_long_as_it_is_held() {
    use crate::pm_qos;
    match pm_qos::hold(0) {
        Ok(held) => {
            assert_eq!(held.requested_us, 0);
            assert_eq!(pm_qos::in_force_us(), Some(0));
            // Another process's (or test's) 0-µs request may outlive ours: only check that ours
            // is gone when we are the only holder, i.e. when a larger request can be seen.
            let wider = pm_qos::hold(123).expect("a second request on the same device");
            assert_eq!(pm_qos::in_force_us(), Some(0), "the smallest request wins");
            drop(held);
            let now = pm_qos::in_force_us().expect("readable while we hold it");
            assert!(
                now == 0 || now == 123,
                "after dropping the 0-µs request: {now}"
            );
            drop(wider);
        }
        Err(e) => {
            // Not root: the device is 0600. The error must be the kernel's, not an invented one.
            assert!(
                matches!(
                    e.kind(),
                    std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::NotFound
                ),
                "{e}"
            );
        }
    }
}

/// The threads of this process named `name`, with their scheduling policy.
fn threads_named(name: &str) -> Vec<(i32, i32)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        let comm = std::fs::read_to_string(entry.path().join("comm")).unwrap_or_default();
        if comm.trim() == name {
            let tid: i32 = entry.file_name().to_string_lossy().parse().unwrap();
            // SAFETY: sched_getscheduler only reads the policy of the thread `tid`.
            found.push((tid, unsafe { libc::sched_getscheduler(tid) }));
        }
    }
    found
}

/// A poller runs SCHED_IDLE, pinned to its CPU, one per CPU asked for, and is gone once dropped
/// (SCHED_IDLE needs no privilege, so this runs anywhere).
#[test]
fn idle_pollers_run_sched_idle_on_their_cpu_until_dropped() {
    use crate::idle_poll;
    // The first CPU this test may use (a runner may be restricted to others).
    let cpu = crate::affinity::get()[0];
    let pollers = idle_poll::start(&[cpu, cpu]).expect("SCHED_IDLE needs no privilege");
    assert_eq!(pollers.cpus, [cpu], "one poller per CPU");
    let found = threads_named("rtmaster-idle-p");
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].1, libc::SCHED_IDLE);
    let affinity = std::fs::read_to_string(format!("/proc/self/task/{}/status", found[0].0))
        .unwrap()
        .lines()
        .find(|l| l.starts_with("Cpus_allowed_list:"))
        .map(|l| l.split(':').nth(1).unwrap().trim().to_string());
    assert_eq!(affinity.as_deref(), Some(cpu.to_string().as_str()));
    drop(pollers);
    assert!(no_poller_within_1_s(), "ended once dropped");
    let bad = idle_poll::start(&[usize::MAX]).expect_err("no such CPU");
    assert!(bad.to_string().contains("idle poller for CPU"), "{bad}");
    assert!(
        no_poller_within_1_s(),
        "nothing left spinning after a failure"
    );
}

/// A stopped poller ends the next time it runs, and leaves /proc/self/task a moment after.
fn no_poller_within_1_s() -> bool {
    let until = std::time::Instant::now() + std::time::Duration::from_secs(1);
    loop {
        if threads_named("rtmaster-idle-p").is_empty() {
            return true;
        }
        if std::time::Instant::now() > until {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}
