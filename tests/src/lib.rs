//! Helpers for the system tests: locate (or build) the binaries, unique service prefixes, child
//! processes that are always reaped, polling with a bound.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The cargo target folder of the running test binary (…/target/<profile>).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    // …/target/<profile>/deps/<test-binary>
    exe.parent()
        .and_then(Path::parent)
        .expect("target profile dir")
        .to_path_buf()
}

/// Build `rtmaster` and `joint-emulator` once per test process (cheap when up to date).
fn ensure_built() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let release = profile_dir().ends_with("release");
        let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        cmd.args(["build", "-q", "-p", "rtmaster", "-p", "joint-emulator"]);
        if release {
            cmd.arg("--release");
        }
        let st = cmd.status().expect("run cargo build");
        assert!(st.success(), "building the binaries failed");
    });
}

/// Path of a workspace binary (`rtmaster`, `joint-emulator`).
pub fn binary(name: &str) -> PathBuf {
    ensure_built();
    let p = profile_dir().join(name);
    assert!(p.is_file(), "{} not found", p.display());
    p
}

pub fn rtmaster_bin() -> PathBuf {
    binary("rtmaster")
}

pub fn emulator_bin() -> PathBuf {
    binary("joint-emulator")
}

/// `rtmaster` started in the tests' scratch folder (`target/tmp/system-tests`), so a run with the
/// default `log.dir = "runs"` (relative) logs there and never into the repository, which is where
/// the tests' working directory (`tests/`) is.
pub fn rtmaster() -> Command {
    let scratch = profile_dir()
        .parent()
        .expect("target folder")
        .join("tmp/system-tests");
    std::fs::create_dir_all(&scratch).expect("scratch folder");
    let mut cmd = Command::new(rtmaster_bin());
    cmd.current_dir(scratch);
    cmd
}

/// A service prefix no other test (or run) uses.
pub fn unique_prefix(test: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("t{}_{}_{nanos:x}", std::process::id(), test)
}

/// A temporary folder for one test.
pub fn temp_dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(unique_prefix(test));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A child that is killed and reaped when dropped (a zombie would count as alive for iceoryx2).
pub struct Proc {
    pub name: String,
    child: Option<Child>,
}

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> Proc {
        let child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        Proc {
            name: name.into(),
            child: Some(child),
        }
    }
    pub fn pid(&self) -> i32 {
        self.child.as_ref().expect("child").id() as i32
    }
    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.pid(), sig) };
    }
    /// SIGKILL and reap.
    pub fn kill(&mut self) -> Output {
        self.signal(libc::SIGKILL);
        self.wait()
    }
    /// Wait for exit and collect the output.
    pub fn wait(&mut self) -> Output {
        self.child
            .take()
            .expect("child")
            .wait_with_output()
            .expect("wait")
    }
    /// Wait at most `timeout`, then SIGKILL.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Output {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Ok(Some(_)) = self.child.as_mut().expect("child").try_wait() {
                return self.wait();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.kill()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One emulator process per joint of the default configuration, on `prefix`.
pub fn joint_names() -> Vec<String> {
    rtmaster_shared::config::Config::default_config()
        .joint_names()
        .map(String::from)
        .collect()
}

pub fn spawn_emulator(joint: &str, prefix: &str) -> Proc {
    Proc::spawn(
        joint,
        Command::new(emulator_bin()).args(["--joint", joint, "--prefix", prefix]),
    )
}

/// Poll `f` every 20 ms until it returns Some or `timeout` passes.
pub fn poll<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if start.elapsed() > timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `rtmaster status --raw` on `prefix`: the per-joint `key=value` lines, or None if no daemon answers.
pub fn status_raw(prefix: &str) -> Option<String> {
    let out = Command::new(rtmaster_bin())
        .args(["status", "--raw", "--prefix", prefix])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The value of `key` on the status line of `joint`.
pub fn joint_field(status: &str, joint: &str, key: &str) -> Option<String> {
    let line = status
        .lines()
        .find(|l| l.starts_with(&format!("joint={joint} ")))?;
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(&format!("{key}=")).map(String::from))
}

/// A joint's `cia` in `status --raw` when it is in operation enabled (`Cia402State`, code 4).
pub const OPERATION_ENABLED: &str = "4";

/// Every one of `joints` is in operation enabled in the `status --raw` text `status`.
pub fn all_enabled(status: &str, joints: &[String]) -> bool {
    joints
        .iter()
        .all(|j| joint_field(status, j, "cia").as_deref() == Some(OPERATION_ENABLED))
}

/// `status --raw` on `prefix` once every one of `joints` is in operation enabled, polled for up
/// to 20 s; None if they do not all get there.
pub fn poll_all_enabled(prefix: &str, joints: &[String]) -> Option<String> {
    poll(Duration::from_secs(20), || {
        status_raw(prefix).filter(|s| all_enabled(s, joints))
    })
}

/// `poll_all_enabled`, panicking with the last status when the joints do not all get there.
pub fn wait_all_enabled(prefix: &str, joints: &[String]) -> String {
    poll_all_enabled(prefix, joints).unwrap_or_else(|| {
        panic!(
            "every joint reaches operation enabled: {:?}",
            status_raw(prefix)
        )
    })
}

// ---------------------------------------------------------------------------------------------
// Reliability helpers (issue 6): a passive bus monitor, live stderr, the status table, /proc.

use rtmaster_shared::bus::services::{self, Role};
use rtmaster_shared::bus::{JointReply, LegFrame, ServiceNames};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Monotonic nanoseconds (CLOCK_MONOTONIC, the clock the daemon and emulators use).
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// What the monitor saw: every leg frame and every joint reply it could read, with the time it
/// read them (`mono_ns`).
#[derive(Default)]
pub struct BusLog {
    /// (seen_ns, leg index, frame)
    pub frames: Vec<(u64, usize, LegFrame)>,
    /// (seen_ns, bus index of the joint, reply)
    pub replies: Vec<(u64, usize, JointReply)>,
}

/// A passive extra subscriber on every leg frame and joint reply of a prefix (the services allow
/// spare subscribers). Polls every 100 µs on its own thread; stops and joins on drop.
pub struct BusMonitor {
    log: Arc<Mutex<BusLog>>,
    stop: Arc<AtomicBool>,
    ready: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BusMonitor {
    /// Start watching `prefix` (default configuration's legs and joints); the services are opened
    /// as soon as a daemon has created them.
    pub fn start(prefix: &str) -> BusMonitor {
        let cfg = rtmaster_shared::config::Config::default_config();
        let legs: Vec<String> = cfg.legs.iter().map(|l| l.name.clone()).collect();
        let joints = joint_names();
        let names = ServiceNames::new(prefix);
        let log = Arc::new(Mutex::new(BusLog::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let ready = Arc::new(AtomicBool::new(false));
        let (l, s, r) = (log.clone(), stop.clone(), ready.clone());
        let thread = std::thread::spawn(move || {
            let node = services::node(&format!("{}-monitor-{}", names.prefix, std::process::id()))
                .expect("monitor node");
            let mut frame_subs = Vec::new();
            for leg in &legs {
                loop {
                    if s.load(Ordering::Relaxed) {
                        return;
                    }
                    if let Ok(svc) = services::leg_frame(&node, &names.leg_frame(leg), Role::User) {
                        frame_subs.push(svc.subscriber_builder().create().expect("frame sub"));
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            let mut reply_subs = Vec::new();
            for j in &joints {
                loop {
                    if s.load(Ordering::Relaxed) {
                        return;
                    }
                    if let Ok(svc) = services::joint_reply(&node, &names.joint_reply(j), Role::User)
                    {
                        reply_subs.push(svc.subscriber_builder().create().expect("reply sub"));
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            r.store(true, Ordering::Relaxed);
            while !s.load(Ordering::Relaxed) {
                let now = mono_ns();
                let mut g = l.lock().unwrap();
                for (i, sub) in frame_subs.iter().enumerate() {
                    while let Ok(Some(x)) = sub.receive() {
                        g.frames.push((now, i, *x.payload()));
                    }
                }
                for (i, sub) in reply_subs.iter().enumerate() {
                    while let Ok(Some(x)) = sub.receive() {
                        g.replies.push((now, i, *x.payload()));
                    }
                }
                drop(g);
                std::thread::sleep(Duration::from_micros(100));
            }
        });
        BusMonitor {
            log,
            stop,
            ready,
            thread: Some(thread),
        }
    }
    pub fn is_ready(&self) -> bool {
        self.ready.load(Ordering::Relaxed)
    }
    /// Wait up to `timeout` until every service is open: on a loaded machine opening eight
    /// services may take longer than the joints need to reach operation enabled.
    pub fn wait_ready(&self, timeout: Duration) -> bool {
        let until = std::time::Instant::now() + timeout;
        while !self.is_ready() {
            if std::time::Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }
    /// Look at what was seen so far.
    pub fn with<T>(&self, f: impl FnOnce(&BusLog) -> T) -> T {
        f(&self.log.lock().unwrap())
    }
}

impl Drop for BusMonitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A child whose stderr lines are read live (with the `mono_ns` they arrived at); killed and reaped
/// on drop.
pub struct Watched {
    pub name: String,
    child: Option<Child>,
    lines: Arc<Mutex<Vec<(u64, String)>>>,
    stdout: Option<std::thread::JoinHandle<String>>,
}

impl Watched {
    pub fn spawn(name: &str, cmd: &mut Command) -> Watched {
        use std::io::{BufRead, Read};
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let l = lines.clone();
        let err = child.stderr.take().expect("stderr");
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                l.lock().unwrap().push((mono_ns(), line));
            }
        });
        let mut out = child.stdout.take().expect("stdout");
        let stdout = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = out.read_to_string(&mut s);
            s
        });
        Watched {
            name: name.into(),
            child: Some(child),
            lines,
            stdout: Some(stdout),
        }
    }
    pub fn pid(&self) -> i32 {
        self.child.as_ref().expect("child").id() as i32
    }
    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.pid(), sig) };
    }
    /// The first stderr line containing `needle`, with its arrival time.
    pub fn line_with(&self, needle: &str) -> Option<(u64, String)> {
        self.lines
            .lock()
            .unwrap()
            .iter()
            .find(|(_, l)| l.contains(needle))
            .cloned()
    }
    pub fn stderr_text(&self) -> String {
        let g = self.lines.lock().unwrap();
        g.iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }
    /// Wait at most `timeout` for exit (then SIGKILL); returns (exit status, stdout).
    pub fn wait_timeout(&mut self, timeout: Duration) -> (std::process::ExitStatus, String) {
        let start = Instant::now();
        let mut c = self.child.take().expect("child");
        let st = loop {
            if let Ok(Some(st)) = c.try_wait() {
                break st;
            }
            if start.elapsed() > timeout {
                let _ = c.kill();
                break c.wait().expect("wait");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let out = self.stdout.take().map(|h| h.join().unwrap_or_default());
        // Give the stderr reader a moment to see EOF.
        std::thread::sleep(Duration::from_millis(20));
        (st, out.unwrap_or_default())
    }
}

impl Drop for Watched {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `rtmaster status` (the table) on `prefix`.
pub fn status_table(prefix: &str) -> Option<String> {
    let out = Command::new(rtmaster_bin())
        .args(["status", "--prefix", prefix])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The numbers of the status table's "WKC complete A incomplete B zero C; missed deadlines D" line.
pub fn wkc_counts(table: &str) -> Option<[u64; 4]> {
    let line = table.lines().find(|l| l.starts_with("WKC complete"))?;
    let n: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|t| t.parse().ok())
        .collect();
    (n.len() >= 4).then(|| [n[0], n[1], n[2], n[3]])
}

/// The "rejected" column of `joint`'s row in the status table's counters (its second table:
/// joint, misses now, misses, lost, recovered, rejected).
pub fn rejected_frames(table: &str, joint: &str) -> Option<u64> {
    let row = table
        .lines()
        .rfind(|l| l.split_whitespace().next() == Some(joint))?;
    row.split_whitespace().last()?.parse().ok()
}

/// VmRSS in KiB and the number of open descriptors of `pid`.
pub fn rss_kib_and_fds(pid: i32) -> Option<(u64, usize)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count();
    Some((rss, fds))
}

/// A configuration file: the built-in default with `edits` (exact substring → replacement) applied.
/// Panics if an edit does not match, so a changed default cannot silently void a test.
pub fn config_with(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = rtmaster_shared::config::DEFAULT_TOML.to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "default config has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write config");
    p
}

/// Spawn `joint-emulator --joint J --prefix P [--config FILE]` with live stderr.
pub fn spawn_emulator_watched(joint: &str, prefix: &str, config: Option<&Path>) -> Watched {
    let mut cmd = Command::new(emulator_bin());
    cmd.args(["--joint", joint, "--prefix", prefix]);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    Watched::spawn(joint, &mut cmd)
}

/// Runs `cmd` to completion and returns its stdout; panics with both streams if it failed.
pub fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every `.mcap` file under `dir` (recursively), sorted.
pub fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "mcap") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// `rtmaster inspect --json PATH`: the summary, or the error text.
pub fn inspect_json(path: &Path) -> Result<serde_json::Value, String> {
    let out = Command::new(rtmaster_bin())
        .args(["inspect", "--json"])
        .arg(path)
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())
}

/// `rtmaster inspect PATH --csv FILE --topic TOPIC`: the header and the rows.
pub fn inspect_csv(path: &Path, topic: &str) -> Result<(Vec<String>, Vec<Vec<String>>), String> {
    let out_file = std::env::temp_dir().join(format!("{}.csv", unique_prefix("inspect")));
    let out = Command::new(rtmaster_bin())
        .arg("inspect")
        .arg(path)
        .arg("--csv")
        .arg(&out_file)
        .args(["--topic", topic])
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    let text = std::fs::read_to_string(&out_file).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(&out_file);
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    Ok((header, rows))
}

/// One bus test at a time within a test binary: six emulators and a daemon at SCHED_FIFO per test,
/// several at once on two cores, make every test measure the others' load instead of its fault.
/// Hold the guard for the whole test.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

/// The topics the Python reader test compares with `inspect --csv`.
pub const PYTHON_CHECKED_TOPICS: [&str; 4] = [
    "/joint_states",
    "/rtmaster/controller_state",
    "/rtmaster/cycle_timing",
    "/rosout",
];

/// Export every checked topic of `file` with `rtmaster inspect --csv` into `csv_dir`, then run
/// tests/python/test_mcap_python.py (pytest, `mcap` + `mcap-ros2-support`) on the file: every message
/// decodes, one per cycle on per-cycle topics, values equal rtmaster's own decoder's.
pub fn python_reader_check(file: &Path, csv_dir: &Path, cycles: u32, miss_flood: u32) {
    let run = |cmd: &mut Command| {
        run_ok(cmd);
    };
    std::fs::create_dir_all(csv_dir).unwrap();
    for topic in PYTHON_CHECKED_TOPICS {
        let name = format!("{}.csv", topic.trim_start_matches('/').replace('/', "_"));
        run(Command::new(rtmaster_bin())
            .arg("inspect")
            .arg(file)
            .arg("--csv")
            .arg(csv_dir.join(name))
            .args(["--topic", topic]));
    }
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/test_mcap_python.py");
    run(Command::new("python3")
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(&script)
        .env("RTMASTER_MCAP", file)
        .env("RTMASTER_CSV_DIR", csv_dir)
        .env("RTMASTER_CYCLES", cycles.to_string())
        .env("RTMASTER_MISS_FLOOD", miss_flood.to_string()));
}
