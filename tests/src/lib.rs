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
