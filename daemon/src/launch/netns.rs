//! `rtmaster launch --transport ethercat` (docs/ethercat.md, "One command"): the wire on one
//! machine. Two private network namespaces, `rtmaster-P-master` and `rtmaster-P-segment` (P: the
//! service prefix), joined by a veth pair (`m0` in the first, `s0` in the second), then the
//! software segment on `s0`, one joint emulator per joint behind it, and the master's socket on
//! `m0`; at the end, everything is stopped and both namespaces are deleted (the veth pair
//! vanishes with them).
//!
//! Only the two sockets live in the namespaces: the segment opens its own inside
//! `rtmaster-P-segment` (`esc-segment --netns`), the master's RT thread enters
//! `rtmaster-P-master` for its `socket` call only (`RawSocket::open_in`). Everything else (the
//! iceoryx2 services, `rtmaster status`, the Foxglove server) stays in the caller's namespace.
//! The host's interfaces are never touched: the veth ends are created inside the namespaces.
//!
//! Clean-up happens in `Drop` (a normal end, Ctrl-C, which ends the loop, an error or a panic
//! half-way through). A `launch` killed outright leaves its namespaces behind (its segment and
//! joints stop with it: `PR_SET_PDEATHSIG`); the next `launch` deletes them. Each run holds an
//! `flock` on `/run/rtmaster/netns-P.lock` for its whole life: a namespace of this naming is stale
//! only when nobody holds its lock *and* no process lives in it, and only then is it deleted.

use super::children::{Children, EmulatorProgram};
use crate::master::{self, board::Board};
use joint_emulator::LAUNCH_PID_ENV;
use rtmaster_shared::bus::ClockMode;
use rtmaster_shared::config::Config;
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::time::{Duration, Instant};

/// The master's end of the veth pair (in `rtmaster-P-master`).
pub const MASTER_IFACE: &str = "m0";
/// The segment's end (in `rtmaster-P-segment`).
const SEGMENT_IFACE: &str = "s0";
/// Where `ip netns` keeps named namespaces.
const NETNS_DIR: &str = "/run/netns";
/// Where each run's lock lives.
const LOCK_DIR: &str = "/run/rtmaster";
const NAME_HEAD: &str = "rtmaster-";
const MASTER_TAIL: &str = "-master";
const SEGMENT_TAIL: &str = "-segment";
/// The segment's iceoryx2 prefix towards the joints: the master's plus this (docs/ethercat.md:
/// the segment owns the joints' services, the master only its status service).
const SEGMENT_PREFIX_TAIL: &str = "-seg";
/// Longest wait for the segment's and the joints' start.
const START_TIMEOUT: Duration = Duration::from_secs(20);

/// Capabilities (capabilities(7) bit numbers) the namespaces, the veth pair and the packet
/// sockets need.
const NEEDED_CAPS: [(u32, &str); 3] = [
    (12, "CAP_NET_ADMIN"),
    (13, "CAP_NET_RAW"),
    (21, "CAP_SYS_ADMIN"),
];

/// The names of one run's namespaces, derived from the service prefix (itself unique per running
/// master: iceoryx2 refuses a second master on the same prefix).
#[derive(Debug, Clone)]
pub struct Names {
    pub prefix: String,
    pub master: String,
    pub segment: String,
}

impl Names {
    pub fn new(prefix: &str) -> Names {
        Names {
            prefix: prefix.to_string(),
            master: format!("{NAME_HEAD}{prefix}{MASTER_TAIL}"),
            segment: format!("{NAME_HEAD}{prefix}{SEGMENT_TAIL}"),
        }
    }

    fn path(name: &str) -> PathBuf {
        Path::new(NETNS_DIR).join(name)
    }

    pub fn segment_prefix(&self) -> String {
        format!("{}{SEGMENT_PREFIX_TAIL}", self.prefix)
    }
}

/// The prefix a namespace name of ours was made for (None: not one of ours).
fn owner_prefix(name: &str) -> Option<&str> {
    let rest = name.strip_prefix(NAME_HEAD)?;
    rest.strip_suffix(MASTER_TAIL)
        .or_else(|| rest.strip_suffix(SEGMENT_TAIL))
        .filter(|p| !p.is_empty())
}

fn lock_path(prefix: &str) -> PathBuf {
    Path::new(LOCK_DIR).join(format!("netns-{prefix}.lock"))
}

/// The capabilities of [`NEEDED_CAPS`] this process lacks (effective set, /proc/self/status).
fn missing_caps() -> Vec<&'static str> {
    let eff = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        })
        .unwrap_or(0);
    NEEDED_CAPS
        .iter()
        .filter(|(bit, _)| eff & (1 << bit) == 0)
        .map(|&(_, name)| name)
        .collect()
}

/// What to run instead when this process may not build the wire itself.
pub fn hint(names: &Names, cfg: &Config, config: Option<&Path>, why: &str) -> String {
    let (m, s) = (&names.master, &names.segment);
    let seg = names.segment_prefix();
    let conf = config.map_or(String::new(), |c| format!(" --config {}", c.display()));
    let joints: Vec<&str> = cfg.joint_names().collect();
    format!(
        "launch --transport ethercat: {why}. It creates two network namespaces joined by a veth \
         pair, which needs CAP_NET_ADMIN, CAP_NET_RAW and CAP_SYS_ADMIN: run it as root (`sudo \
         rtmaster launch --transport ethercat ...`), or let root build the wire and run the parts \
         (docs/ethercat.md, \"Running it on one machine\"):\n  \
         ip netns add {m}; ip netns add {s}\n  \
         ip -n {m} link add {MASTER_IFACE} type veth peer name {SEGMENT_IFACE} netns {s}\n  \
         ip -n {m} link set {MASTER_IFACE} up; ip -n {s} link set {SEGMENT_IFACE} up\n  \
         ip netns exec {s} rtmaster esc-segment --interface {SEGMENT_IFACE} --prefix {seg}{conf} &\n  \
         for j in {}; do rtmaster joint-emulator --joint $j --prefix {seg}{conf} & done\n  \
         ip netns exec {m} rtmaster run --transport ethercat --interface {MASTER_IFACE} --prefix \
         {}{conf}\n  \
         ip netns del {m}; ip netns del {s}\n\
         (`ip netns exec` needs root; a packet socket needs CAP_NET_RAW: `sudo setcap \
         cap_net_raw=pe $(which rtmaster)` lets `run` open one without root)",
        joints.join(" "),
        names.prefix,
    )
}

/// `ip ARGS`, its stderr in the error.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run `ip` (iproute2): {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The run's lock for `prefix`, taken without waiting (None: another live process holds it).
/// A lock file is removed by its holder only: after the lock is taken, the path must still name
/// the file locked, else a holder removed it meanwhile and the lock is taken again on the new one.
fn try_lock(prefix: &str) -> Result<Option<File>, String> {
    std::fs::create_dir_all(LOCK_DIR).map_err(|e| format!("{LOCK_DIR}: {e}"))?;
    let path = lock_path(prefix);
    loop {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        // SAFETY: flock on a descriptor we own.
        if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                return Ok(None);
            }
            return Err(format!("flock {}: {e}", path.display()));
        }
        let same = match (f.metadata(), std::fs::metadata(&path)) {
            (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
            _ => false,
        };
        if same {
            return Ok(Some(f));
        }
    }
}

/// Threads (as `pid/tid`) whose network namespace is the one `ns` names (compared by the nsfs
/// inode, as `ip netns identify` does).
fn threads_in(ns: &Path) -> Vec<String> {
    let Ok(target) = std::fs::metadata(ns) else {
        return Vec::new();
    };
    let mut found = Vec::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return found;
    };
    for p in procs.flatten() {
        let pid = p.file_name();
        let Some(pid) = pid
            .to_str()
            .filter(|s| s.bytes().all(|b| b.is_ascii_digit()))
        else {
            continue;
        };
        let Ok(tasks) = std::fs::read_dir(p.path().join("task")) else {
            continue;
        };
        for t in tasks.flatten() {
            if let Ok(m) = std::fs::metadata(t.path().join("ns/net"))
                && m.ino() == target.ino()
                && m.dev() == target.dev()
            {
                found.push(format!("{pid}/{}", t.file_name().to_string_lossy()));
            }
        }
    }
    found
}

/// Delete the namespaces a dead run left behind (`own`: this run's prefix, whose lock is held
/// already). Each deletion or refusal is one line of the returned list.
fn clean_stale(own: &str) -> Vec<String> {
    let mut said = Vec::new();
    let Ok(entries) = std::fs::read_dir(NETNS_DIR) else {
        return said;
    };
    let mut names: Vec<String> = entries
        .flatten()
        .filter_map(|e| e.file_name().to_str().map(String::from))
        .filter(|n| owner_prefix(n).is_some())
        .collect();
    names.sort();
    for name in names {
        let prefix = owner_prefix(&name).unwrap_or_default().to_string();
        // Held while deciding and deleting: a run starting on that prefix waits for nothing, it
        // fails its own lock and says so.
        let lock = if prefix == own {
            None
        } else {
            match try_lock(&prefix) {
                Ok(Some(f)) => Some(f),
                Ok(None) => continue, // its run is alive
                Err(e) => {
                    said.push(format!("left network namespace {name}: {e}"));
                    continue;
                }
            }
        };
        let inside = threads_in(&Names::path(&name));
        if !inside.is_empty() {
            said.push(format!(
                "left network namespace {name} from an earlier run: threads still in it ({})",
                inside.join(", ")
            ));
        } else {
            match ip(&["netns", "del", &name]) {
                Ok(()) => said.push(format!(
                    "deleted network namespace {name}, left by an earlier run that did not end"
                )),
                Err(e) => said.push(format!("left network namespace {name}: {e}")),
            }
        }
        if lock.is_some() {
            // Removed while held (see `try_lock`).
            let _ = std::fs::remove_file(lock_path(&prefix));
        }
    }
    said
}

/// The two namespaces and the veth pair; deleted on drop.
struct Wire {
    names: Names,
    made: Vec<String>,
    lock: Option<File>,
}

impl Wire {
    fn create(names: &Names) -> Result<Wire, String> {
        let lock = try_lock(&names.prefix)?.ok_or_else(|| {
            format!(
                "another `rtmaster launch --transport ethercat` on prefix {:?} is running (it \
                 holds {}): choose another --prefix",
                names.prefix,
                lock_path(&names.prefix).display()
            )
        })?;
        for line in clean_stale(&names.prefix) {
            eprintln!("rtmaster launch: {line}");
        }
        let mut wire = Wire {
            names: names.clone(),
            made: Vec::new(),
            lock: Some(lock),
        };
        for ns in [&names.master, &names.segment] {
            ip(&["netns", "add", ns])?;
            wire.made.push(ns.clone());
        }
        let (m, s) = (names.master.as_str(), names.segment.as_str());
        ip(&[
            "-n",
            m,
            "link",
            "add",
            MASTER_IFACE,
            "type",
            "veth",
            "peer",
            "name",
            SEGMENT_IFACE,
            "netns",
            s,
        ])?;
        ip(&["-n", m, "link", "set", MASTER_IFACE, "up"])?;
        ip(&["-n", s, "link", "set", SEGMENT_IFACE, "up"])?;
        Ok(wire)
    }
}

impl Drop for Wire {
    fn drop(&mut self) {
        for ns in self.made.drain(..).rev() {
            if let Err(e) = ip(&["netns", "del", &ns]) {
                eprintln!("rtmaster launch: could not delete network namespace {ns}: {e}");
            }
        }
        if self.lock.take().is_some() {
            let _ = std::fs::remove_file(lock_path(&self.names.prefix));
        }
    }
}

/// The segment process (`rtmaster esc-segment` in the segment's namespace), in a process group
/// of its own; its stderr is passed through.
struct SegmentProc {
    child: Child,
    ready: Arc<AtomicBool>,
}

impl SegmentProc {
    fn spawn(args: &[String]) -> Result<SegmentProc, String> {
        let exe =
            std::env::current_exe().map_err(|e| format!("cannot locate this executable: {e}"))?;
        // posix_spawn, never fork (no `pre_exec`): as `children.rs` explains.
        let mut child = Command::new(&exe)
            .arg("esc-segment")
            .args(args)
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .env(LAUNCH_PID_ENV, std::process::id().to_string())
            .spawn()
            .map_err(|e| format!("cannot start {} esc-segment: {e}", exe.display()))?;
        let ready = Arc::new(AtomicBool::new(false));
        if let Some(err) = child.stderr.take() {
            let r = ready.clone();
            let _ = std::thread::Builder::new()
                .name("segment-err".into())
                .spawn(move || {
                    for line in BufReader::new(err).lines() {
                        let Ok(line) = line else { break };
                        // The segment's line once its ESCs answer on the wire.
                        if line.contains(" ESCs on ") {
                            r.store(true, Relaxed);
                        }
                        let _ = writeln!(std::io::stderr(), "{line}");
                    }
                });
        }
        Ok(SegmentProc { child, ready })
    }

    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// SIGTERM to its group, up to 2 s, then SIGKILL; reaped.
    fn stop(&mut self) {
        let pgid = self.child.id() as libc::pid_t;
        if self.exited().is_some() {
            return;
        }
        // SAFETY: signalling the group of our own unreaped child.
        unsafe { libc::kill(-pgid, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(2);
        while Instant::now() < deadline && self.exited().is_none() {
            std::thread::sleep(Duration::from_millis(10));
        }
        if self.exited().is_none() {
            // SAFETY: as above.
            unsafe { libc::kill(-pgid, libc::SIGKILL) };
            let _ = self.child.wait();
        }
    }
}

impl Drop for SegmentProc {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Everything `launch --transport ethercat` starts before the master, in drop order: the joints,
/// then the segment, then the namespaces.
pub struct EthercatWire {
    joints: Children,
    /// Where the joints' `rt:` lines land until the master's board exists.
    early_board: Arc<Board>,
    segment: SegmentProc,
    segment_exit_told: bool,
    _wire: Wire,
}

/// An `Exit` for a stop signal during the set-up.
fn stopped() -> master::Exit {
    master::Exit {
        code: master::exit_code::STOPPED,
        reason: "stopped on request while setting up the EtherCAT wire".into(),
    }
}

impl EthercatWire {
    /// Build the wire and start what sits behind it; `cfg` then names the master's interface.
    /// Any failure on the way removes what was made (drop order of the locals).
    pub fn start(
        cfg: &mut Config,
        config: Option<&Path>,
        clock: ClockMode,
        emulator: &EmulatorProgram,
        extras: &HashMap<String, Vec<String>>,
    ) -> Result<EthercatWire, master::Exit> {
        rtmaster_shared::rt::signals::install_signal_handlers();
        let names = Names::new(&cfg.bus.service_prefix);
        let seg_prefix = names.segment_prefix();
        cfg.clone()
            .override_service_prefix(&seg_prefix)
            .map_err(|e| {
                format!("the segment's prefix {seg_prefix:?} (--prefix + \"-seg\"): {e}")
            })?;
        let missing = missing_caps();
        if !missing.is_empty() {
            let why = format!("this process lacks {}", missing.join(", "));
            return Err(hint(&names, cfg, config, &why).into());
        }
        let wire = Wire::create(&names)?;
        eprintln!(
            "rtmaster launch: network namespaces {} ({MASTER_IFACE}) and {} ({SEGMENT_IFACE}), \
             joined by veth",
            names.master, names.segment
        );
        let mut seg_args: Vec<String> = vec![
            "--interface".into(),
            SEGMENT_IFACE.into(),
            "--netns".into(),
            Names::path(&names.segment).display().to_string(),
            "--prefix".into(),
            seg_prefix.clone(),
        ];
        if let Some(c) = config {
            seg_args.extend(["--config".into(), c.display().to_string()]);
        }
        // Lockstep: each frame held until the joints answered it (virtual time, equal to `sim`).
        // Realtime: on the fly, as a real ESC; the master reads the inputs latched by each
        // cycle's start (docs/ethercat.md, "Timing").
        if clock == ClockMode::Lockstep {
            seg_args.push("--lockstep".into());
        } else {
            seg_args.extend(["--pdi-wait-us".into(), "0".into()]);
            // Beside the master rather than with the six joints: the segment answers while the
            // master waits for it (measured: LRW round trip p50 25 µs instead of 56, and far fewer
            // input reads past their deadline; docs/ethercat.md, "Figures").
            seg_args.extend(["--cpu".into(), cfg.realtime.master_cpu.to_string()]);
        }
        let mut segment = SegmentProc::spawn(&seg_args)?;
        let t0 = Instant::now();
        while !segment.ready.load(Relaxed) {
            if let Some(st) = segment.exited() {
                return Err(
                    format!("the EtherCAT segment exited before it answered ({st})").into(),
                );
            }
            if rtmaster_shared::rt::signals::stop_requested() {
                return Err(stopped());
            }
            if t0.elapsed() > START_TIMEOUT {
                return Err(format!(
                    "the EtherCAT segment did not come up within {} s",
                    START_TIMEOUT.as_secs()
                )
                .into());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let early_board = Arc::new(Board::default());
        let mut joints = Children::new(early_board.clone());
        // The segment runs on the master's CPU (below); the joints must not share it with both:
        // with `realtime.emulator_cpu` = `master_cpu` (the iceoryx2 bus's default) six FIFO
        // joints spinning for their frames beside the segment and the master made lockstep runs
        // fail now and then (a 24-s lockstep run: 2 of 3 ended in the drives' watchdogs) and
        // realtime runs miss 52–140 deadlines per 24 s (2026-12-16 22:18–22:27 UTC). Over the
        // wire they go to another CPU, as before that default.
        if cfg.realtime.emulator_cpu == cfg.realtime.master_cpu {
            let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
            if let Some(other) = (0..cpus).find(|&c| c != cfg.realtime.master_cpu) {
                joints.set_env(joint_emulator::LEG_CPUS_ENV, &other.to_string());
                eprintln!(
                    "rtmaster: EtherCAT segment on CPU {m} beside the master, joints on CPU {other} \
                     (realtime.emulator_cpu = {m} is the master's)",
                    m = cfg.realtime.master_cpu
                );
            }
        }
        let names_j: Vec<String> = cfg.joint_names().map(String::from).collect();
        for (index, j) in names_j.iter().enumerate() {
            let extra = extras.get(j).cloned().unwrap_or_default();
            joints.spawn(emulator, j, index, config, &seg_prefix, &extra)?;
        }
        // Every joint printed its `rt:` line (its real-time set-up is done; its ports follow at
        // once): the master's start-up (SII, then PRE-OP through each joint) can begin.
        let t0 = Instant::now();
        loop {
            let up = early_board
                .emulator_rt
                .lock()
                .map(|v| v.iter().filter(|l| !l.is_empty()).count())
                .unwrap_or(0);
            if up >= names_j.len() {
                break;
            }
            if let Some(msg) = joints.check_exits() {
                return Err(format!("{msg} before the master started").into());
            }
            if let Some(st) = segment.exited() {
                return Err(format!("the EtherCAT segment exited ({st})").into());
            }
            if rtmaster_shared::rt::signals::stop_requested() {
                return Err(stopped());
            }
            if t0.elapsed() > START_TIMEOUT {
                return Err(format!(
                    "{up} of {} joint emulators started within {} s",
                    names_j.len(),
                    START_TIMEOUT.as_secs()
                )
                .into());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        master::set_master_netns(Names::path(&names.master))?;
        cfg.bus.interface = MASTER_IFACE.to_string();
        Ok(EthercatWire {
            joints,
            early_board,
            segment,
            segment_exit_told: false,
            _wire: wire,
        })
    }

    /// The joints' `rt:` lines onto the master's board (the summary, `rtmaster status`, the log).
    pub fn share_rt_lines(&self, board: &Board) {
        let early = self
            .early_board
            .emulator_rt
            .lock()
            .map(|v| v.clone())
            .unwrap_or_default();
        if let Ok(mut v) = board.emulator_rt.lock()
            && v.iter().all(String::is_empty)
        {
            *v = early;
        }
    }

    /// A joint or the segment that exited on its own, in words.
    pub fn check_exits(&mut self) -> Option<String> {
        if let Some(msg) = self.joints.check_exits() {
            return Some(msg);
        }
        if self.segment_exit_told {
            return None;
        }
        let st = self.segment.exited()?;
        self.segment_exit_told = true;
        Some(format!("the EtherCAT segment exited ({st})"))
    }

    /// Stop the joints and the segment, delete the namespaces (as dropping does, but now).
    pub fn stop(mut self) {
        self.joints.stop_all();
        self.segment.stop();
    }
}
