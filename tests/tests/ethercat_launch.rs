//! `rtmaster launch --transport ethercat`: the one command that builds the wire (two network
//! namespaces joined by veth), starts the segment, the joints and the master, and removes
//! everything at exit: after a normal run, after Ctrl-C, after a failure half-way, and it deletes
//! what a killed run left (but not a namespace still in use). Needs root (CI runs as root);
//! elsewhere the namespace tests say so and pass without running. Each takes a few seconds.

use rtmaster_system_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// True if this process may create network namespaces and veth pairs.
fn netns_available() -> bool {
    is_root()
        && Command::new("ip")
            .args(["-V"])
            .output()
            .is_ok_and(|o| o.status.success())
        && Command::new("unshare")
            .args(["--net", "true"])
            .status()
            .is_ok_and(|s| s.success())
}

/// The named namespaces (`ip netns`) of this naming still present.
fn namespaces_of(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/run/netns")
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().to_str().map(String::from))
                .filter(|n| n.starts_with(&format!("rtmaster-{prefix}-")))
                .collect()
        })
        .unwrap_or_default()
}

fn assert_nothing_left(prefix: &str) {
    assert!(
        namespaces_of(prefix).is_empty(),
        "namespaces left: {:?}",
        namespaces_of(prefix)
    );
    let lock = format!("/run/rtmaster/netns-{prefix}.lock");
    assert!(!Path::new(&lock).exists(), "{lock} left");
    // The veth ends only ever existed inside the namespaces; none may have reached the host.
    let links = Command::new("ip").args(["-o", "link"]).output().unwrap();
    let links = String::from_utf8_lossy(&links.stdout);
    assert!(
        !links.contains(" m0@") && !links.contains(" s0@"),
        "a veth end in the host's namespace:\n{links}"
    );
}

fn launch(prefix: &str, dir: &Path, extra: &[&str]) -> Command {
    let mut c = rtmaster();
    c.args(["launch", "--transport", "ethercat", "--prefix", prefix])
        .arg("--log-dir")
        .arg(dir.join("runs"))
        .args(extra);
    c
}

/// A short lockstep run: exit 0, the summary, the trace equal to `sim`'s, every LRW complete,
/// and no namespace, lock or veth left.
#[test]
fn launch_over_ethercat_runs_and_removes_its_wire() {
    if !netns_available() {
        eprintln!("skipped: no network namespaces here (needs root and iproute2)");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_launch");
    let prefix = unique_prefix("el");
    let csv = dir.join("trace.csv");
    let out = launch(
        &prefix,
        &dir,
        &[
            "--clock",
            "lockstep",
            "--duration",
            "0.3",
            "--controller",
            "st-tdc",
        ],
    )
    .arg("--csv")
    .arg(&csv)
    .output()
    .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("Tracking (st-tdc, lockstep clock)"),
        "{stdout}"
    );
    assert!(
        stderr.contains(&format!("network namespaces rtmaster-{prefix}-master")),
        "{stderr}"
    );
    let ecat = stderr
        .lines()
        .find(|l| l.contains("ethercat on m0:"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(ecat.contains("(100.000 %)"), "{ecat}");
    // Every joint's rt line reached the summary (the joints start before the master).
    assert!(!stdout.contains("not reported"), "{stdout}");
    let sim = dir.join("sim.csv");
    run_ok(
        rtmaster()
            .args([
                "sim",
                "--controller",
                "st-tdc",
                "--duration",
                "0.3",
                "--no-log",
            ])
            .arg("--csv")
            .arg(&sim),
    );
    assert!(
        std::fs::read_to_string(&csv).unwrap() == std::fs::read_to_string(&sim).unwrap(),
        "launch over EtherCAT differs from sim"
    );
    assert_nothing_left(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run killed outright left its namespace: the next one deletes it. A namespace of the same
/// naming with a process in it is left alone. A failure half-way (every joint emulator exits at
/// once) removes everything this run made, with exit status 1 and the reason.
#[test]
fn launch_over_ethercat_deletes_stale_namespaces_and_cleans_up_after_a_failure() {
    if !netns_available() {
        eprintln!("skipped: no network namespaces here (needs root and iproute2)");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_launch_stale");
    let prefix = unique_prefix("es");
    let busy = unique_prefix("eb");
    let stale = format!("rtmaster-{prefix}-segment");
    let in_use = format!("rtmaster-{busy}-master");
    for ns in [&stale, &in_use] {
        run_ok(Command::new("ip").args(["netns", "add", ns]));
    }
    // Built before the sleeper starts (the first test to ask may build the binaries), and the
    // sleeper outlives any launch: it is killed below.
    let _ = rtmaster_bin();
    let mut sleeper = Proc::spawn(
        "sleeper",
        Command::new("ip").args(["netns", "exec", &in_use, "sleep", "600"]),
    );
    let inside = || {
        Command::new("ip")
            .args(["netns", "pids", &in_use])
            .output()
            .ok()
            .filter(|o| !o.stdout.is_empty())
    };
    poll(Duration::from_secs(10), inside).expect("a process in the namespace in use");
    let out = launch(
        &prefix,
        &dir,
        &["--duration", "0.3", "--emulator", "/bin/false"],
    )
    .output()
    .unwrap();
    sleeper.kill();
    let in_use_left = namespaces_of(&busy);
    let _ = Command::new("ip").args(["netns", "del", &in_use]).status();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("deleted network namespace {stale}")),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("left network namespace {in_use}")),
        "{stderr}"
    );
    assert_eq!(
        in_use_left,
        std::slice::from_ref(&in_use),
        "a namespace in use was deleted"
    );
    assert!(
        stderr.contains("exited") && stderr.contains("before the master started"),
        "{stderr}"
    );
    assert_nothing_left(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C in the middle of a realtime run: exit status 3 (stopped on request), and the wire is
/// gone.
#[test]
fn launch_over_ethercat_stopped_by_ctrl_c_removes_its_wire() {
    if !netns_available() {
        eprintln!("skipped: no network namespaces here (needs root and iproute2)");
        return;
    }
    let _serial = serial();
    let dir = temp_dir("ecat_launch_int");
    let prefix = unique_prefix("ei");
    let mut w = Watched::spawn("launch", &mut launch(&prefix, &dir, &["--duration", "30"]));
    poll(Duration::from_secs(30), || w.line_with(" ESCs on ")).expect("the segment started");
    std::thread::sleep(Duration::from_millis(1500));
    w.signal(libc::SIGINT);
    let (st, stdout) = w.wait_timeout(Duration::from_secs(30));
    assert_eq!(st.code(), Some(3), "{stdout}\n{}", w.stderr_text());
    assert_nothing_left(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without the capabilities it says what to run instead, and builds nothing.
#[test]
fn launch_over_ethercat_without_the_rights_says_what_to_run() {
    let dir = temp_dir("ecat_launch_norights");
    let prefix = unique_prefix("en");
    let plain = launch(&prefix, &dir, &["--duration", "0.1"]);
    if is_root() && Command::new("setpriv").arg("--version").output().is_err() {
        eprintln!("skipped: root without setpriv (util-linux) cannot drop the capabilities");
        return;
    }
    let out = if is_root() {
        // Root without those three in its bounding set has none of them after exec.
        Command::new("setpriv")
            .args(["--bounding-set", "-net_admin,-net_raw,-sys_admin", "--"])
            .arg(plain.get_program())
            .args(plain.get_args())
            .current_dir(plain.get_current_dir().unwrap_or(&dir))
            .output()
    } else {
        { plain }.output()
    }
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    for needle in [
        "lacks CAP_NET_ADMIN, CAP_NET_RAW, CAP_SYS_ADMIN",
        &format!("ip netns add rtmaster-{prefix}-master"),
        "esc-segment --interface s0",
        "run --transport ethercat --interface m0",
    ] {
        assert!(stderr.contains(needle), "{needle:?} not in:\n{stderr}");
    }
    assert!(namespaces_of(&prefix).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
