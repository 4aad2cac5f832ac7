//! Issue 13.5 and 13.6: every stop is orderly (SIGHUP and SIGQUIT like SIGTERM, a closed stdout, a
//! wrapper that ignores SIGTERM), a start-up stalled by a descriptor limit names EMFILE, and an
//! unprivileged user runs rtmaster on a prefix of their own after root has.

use rtmaster_shared::bus::AlState;
use rtmaster_system_tests::*;
use std::io::BufRead;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// SIGHUP (terminal gone) and SIGQUIT stop the daemon as SIGTERM does: the last frames request
/// SAFE-OP, the log is finished, exit 3 (stopped on request). Both killed it on the spot before.
#[test]
fn sighup_and_sigquit_stop_the_daemon_in_order() {
    let _serial = serial();
    for (sig, name) in [(libc::SIGHUP, "hup"), (libc::SIGQUIT, "quit")] {
        let prefix = unique_prefix(&format!("rel_sig{name}"));
        let logs = temp_dir(&format!("rel_sig{name}"));
        let mon = BusMonitor::start(&prefix);
        let mut cmd = rtmaster();
        cmd.args([
            "run",
            "--duration",
            "30",
            "--controller",
            "tdc",
            "--prefix",
            &prefix,
        ])
        .arg("--log-dir")
        .arg(&logs);
        let mut d = Watched::spawn("rtmaster", &mut cmd);
        let _emus: Vec<Watched> = joint_names()
            .iter()
            .map(|j| spawn_emulator_watched(j, &prefix, None))
            .collect();
        wait_all_enabled(&prefix, &joint_names());
        d.signal(sig);
        let (st, out) = d.wait_timeout(Duration::from_secs(10));
        let last_requests = mon.with(|log| {
            let last = log.frames.iter().map(|(_, _, f)| f.header.cycle).max();
            log.frames
                .iter()
                .filter(|(_, _, f)| Some(f.header.cycle) == last)
                .flat_map(|(_, _, f)| f.joints.iter().map(|x| x.requested_al_state & 0x0F))
                .collect::<Vec<u8>>()
        });
        let file = mcap_files(&logs).into_iter().next().expect("a log file");
        let complete = inspect_json(&file).map(|j| j["complete"] == true);
        eprintln!(
            "MEASURED SIG{}: exit {:?}; last frame requests AL {last_requests:?}; log complete {complete:?}",
            name.to_uppercase(),
            st.code()
        );
        assert_eq!(
            st.code(),
            Some(3),
            "as SIGTERM: stopped on request (exit 3): {}",
            d.stderr_text()
        );
        assert!(
            !last_requests.is_empty() && last_requests.iter().all(|&a| a == AlState::SafeOp as u8),
            "{last_requests:?}"
        );
        assert_eq!(complete, Ok(true), "the log is finished");
        assert!(out.contains("events:"), "summary printed: {out}");
        let _ = std::fs::remove_dir_all(logs);
    }
}

fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            let rest = &s[s.rfind(')')? + 1..];
            rest.split_whitespace()
                .next()
                .map(|st| st != "Z" && st != "X")
        })
        .unwrap_or(false)
}

/// An `--emulator` wrapper that ignores SIGTERM and runs the real emulator as its own child: when
/// `launch` ends, no real emulator is left running (they were orphaned and kept running before).
#[test]
fn launch_leaves_no_emulator_behind_a_wrapper_that_ignores_sigterm() {
    let dir = temp_dir("rel_wrap");
    let wrapper = dir.join("wrap.sh");
    let pids = dir.join("pids");
    std::fs::write(
        &wrapper,
        "#!/bin/sh\ntrap '' TERM\n\"$RTM_REAL\" \"$@\" &\necho $! >> \"$RTM_PIDS\"\nwait\nwhile :; do sleep 1; done\n",
    )
    .unwrap();
    std::fs::set_permissions(
        &wrapper,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    let prefix = unique_prefix("rel_wrap");
    let out = rtmaster()
        .args([
            "launch",
            "--duration",
            "0.5",
            "--clock",
            "lockstep",
            "--prefix",
            &prefix,
        ])
        .arg("--emulator")
        .arg(&wrapper)
        .arg("--log-dir")
        .arg(dir.join("logs"))
        .env("RTM_REAL", emulator_bin())
        .env("RTM_PIDS", &pids)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let real: Vec<i32> = std::fs::read_to_string(&pids)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect();
    let left: Vec<i32> = real.iter().copied().filter(|&p| alive(p)).collect();
    eprintln!(
        "MEASURED wrapper: {} real emulators started, {} left running after launch",
        real.len(),
        left.len()
    );
    for &p in &left {
        // SAFETY: cleaning up what the test started.
        unsafe { libc::kill(p, libc::SIGKILL) };
    }
    assert_eq!(
        real.len(),
        joint_names().len(),
        "the wrapper ran every joint"
    );
    assert!(left.is_empty(), "real emulators still running: {left:?}");
    let _ = std::fs::remove_dir_all(dir);
}

/// `rtmaster launch | head -1`: the reader goes away after one line; launch ends quietly (no
/// "Broken pipe" panic) with the run's own exit status.
#[test]
fn launch_with_stdout_closed_early_ends_quietly() {
    let dir = temp_dir("rel_pipe");
    let prefix = unique_prefix("rel_pipe");
    let mut child = rtmaster()
        .args([
            "launch",
            "--duration",
            "0.5",
            "--clock",
            "lockstep",
            "--prefix",
            &prefix,
        ])
        .arg("--log-dir")
        .arg(dir.join("logs"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    {
        let mut r = std::io::BufReader::new(child.stdout.take().unwrap());
        r.read_line(&mut first).unwrap();
    } // the read end closes here, as `head -1` exits
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!(
        "MEASURED closed stdout: exit {:?}, first line {first:?}",
        out.status.code()
    );
    assert!(!first.is_empty(), "one line was read");
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
    assert_eq!(out.status.code(), Some(0), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

/// With `ulimit -n 100` the daemon runs out of descriptors while the joints connect. The start-up
/// timeout names the cause (EMFILE, RLIMIT_NOFILE) instead of only "identity requested". (The limit
/// follows the daemon's descriptor count: 120 sufficed once the doorbell replaced six event
/// listeners; 90–110 all fail in start-up and name EMFILE, 80 fails spawning a joint.)
#[test]
fn start_up_out_of_descriptors_names_emfile() {
    let _serial = serial();
    let dir = temp_dir("rel_emfile");
    let prefix = unique_prefix("rel_emfile");
    let mut cmd = rtmaster();
    cmd.args([
        "launch",
        "--duration",
        "0.5",
        "--clock",
        "lockstep",
        "--prefix",
        &prefix,
    ])
    .arg("--log-dir")
    .arg(dir.join("logs"));
    // SAFETY: setrlimit in the forked child before exec.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 100,
                rlim_max: 100,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("rtmaster: error:"))
        .unwrap_or("")
        .to_string();
    eprintln!(
        "MEASURED ulimit -n 100: exit {:?}; {line}",
        out.status.code()
    );
    assert!(!out.status.success(), "{err}");
    assert!(
        line.contains("EMFILE") && line.contains("RLIMIT_NOFILE"),
        "the error names the real cause: {err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

fn is_root() -> bool {
    // SAFETY: getuid has no preconditions.
    unsafe { libc::getuid() == 0 }
}

/// Root runs first (its iceoryx2 management segment outlives the run), then user `nobody` runs the
/// main job on a prefix of its own, with the RT settings it is allowed: it completes. Before, it
/// was refused because of root's segment.
#[test]
fn an_unprivileged_user_runs_after_root_on_a_prefix_of_its_own() {
    if !is_root() || Command::new("setpriv").arg("--version").output().is_err() {
        eprintln!("needs root and setpriv: skipped");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("rel_nobody");
    let root_prefix = unique_prefix("rel_root");
    run_ok(
        rtmaster()
            .args([
                "launch",
                "--duration",
                "0.3",
                "--clock",
                "lockstep",
                "--prefix",
                &root_prefix,
            ])
            .arg("--log-dir")
            .arg(dir.join("root")),
    );
    // nobody needs a binary it may execute and a folder it may write: copy both out of reach of
    // root-only paths.
    let bin = dir.join("rtmaster");
    std::fs::copy(rtmaster_bin(), &bin).unwrap();
    for (p, mode) in [(dir.as_path(), 0o777), (bin.as_path(), 0o755)] {
        std::fs::set_permissions(p, std::os::unix::fs::PermissionsExt::from_mode(mode)).unwrap();
    }
    let prefix = unique_prefix("rel_nobody");
    let out = Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .arg(&bin)
        .args([
            "launch",
            "--duration",
            "0.5",
            "--clock",
            "lockstep",
            "--prefix",
            &prefix,
        ])
        .arg("--log-dir")
        .arg(dir.join("nobody"))
        .current_dir(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    let rt = stdout.lines().find(|l| l.starts_with("rt ")).unwrap_or("");
    eprintln!(
        "MEASURED nobody after root: exit {:?}; {rt}",
        out.status.code()
    );
    assert!(out.status.success(), "nobody's run: {err}");
    assert!(stdout.contains("Tracking ("), "results printed: {stdout}");
    let own = Path::new("/tmp/rtmaster-65534");
    assert!(own.is_dir(), "nobody's bus lives in its own runtime folder");
    let _ = std::fs::remove_dir_all(dir);
}

/// The processes whose parent is `pid` (from /proc, as `ps` reads them).
fn children_of(pid: i32) -> Vec<i32> {
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    procs
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
        .filter(|&p| {
            std::fs::read_to_string(format!("/proc/{p}/stat"))
                .ok()
                .and_then(|s| {
                    let rest = &s[s.rfind(')')? + 1..];
                    rest.split_whitespace().nth(1)?.parse::<i32>().ok()
                })
                == Some(pid)
        })
        .filter(|&p| alive(p))
        .collect()
}

/// `launch` SIGKILLed mid-run (no chance to stop anything): its emulators stop by themselves
/// (each set `PR_SET_PDEATHSIG` on itself, told launch's pid; launch starts them with
/// `posix_spawn`, never `fork`, so it cannot set it for them).
#[test]
fn a_killed_launch_leaves_no_emulator_running() {
    let dir = temp_dir("rel_killed_launch");
    let prefix = unique_prefix("rel_killed_launch");
    let mut launch = Watched::spawn(
        "launch",
        rtmaster()
            .args(["launch", "--duration", "30", "--prefix", &prefix])
            .arg("--log-dir")
            .arg(dir.join("logs")),
    );
    let emulators = poll(Duration::from_secs(20), || {
        let c = children_of(launch.pid());
        (c.len() == joint_names().len()).then_some(c)
    })
    .unwrap_or_else(|| panic!("6 emulators started: {}", launch.stderr_text()));
    assert!(
        poll_all_enabled(&prefix, &joint_names()).is_some(),
        "running: {}",
        launch.stderr_text()
    );
    launch.signal(libc::SIGKILL);
    let _ = launch.wait_timeout(Duration::from_secs(5));
    let left = poll(Duration::from_secs(5), || {
        emulators.iter().all(|&p| !alive(p)).then_some(())
    });
    let running: Vec<i32> = emulators.iter().copied().filter(|&p| alive(p)).collect();
    for &p in &running {
        // SAFETY: cleaning up what the test started.
        unsafe { libc::kill(p, libc::SIGKILL) };
    }
    eprintln!(
        "MEASURED killed launch: {} emulators, {} still running 5 s after",
        emulators.len(),
        running.len()
    );
    assert!(left.is_some(), "emulators still running: {running:?}");
    let _ = std::fs::remove_dir_all(dir);
}
