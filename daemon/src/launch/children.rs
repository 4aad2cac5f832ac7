//! The emulator child processes: started after the bus exists, reaped, stopped on exit.
//! Their stderr is passed through line by line; the `rt: ` line each prints after its real-time
//! setup is kept on the board for the summary and `rtmaster status`.
//!
//! Each child leads a process group of its own, and every stop signals the whole group: an
//! `--emulator` wrapper that ignores SIGTERM (or forks the real emulator) cannot leave the real
//! emulator running on the bus. The group id stays reserved while its leader is unreaped, so the
//! leader is reaped only after the group is empty (or killed). An emulator also stops if `launch`
//! itself dies without stopping it: it is told launch's pid ([`LAUNCH_PID_ENV`]) and sets
//! `PR_SET_PDEATHSIG` on itself (`joint-emulator/src/lib.rs`).
//!
//! Children are started with `posix_spawn` (what `Command` uses when no `pre_exec` closure is
//! given; the process group is a spawn attribute), never `fork`: this process's RT thread runs
//! its loop by then, and a fork write-protects every private page of the process for
//! copy-on-write, so each page the loop wrote first after the fork (the log queue's slots, as the
//! ring advanced) cost it a page fault: ≈ 300 in the first steady-state second (issue 13).

use crate::master::board::Board;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Gives an emulator launch's pid, so that it stops when launch dies.
use joint_emulator::LAUNCH_PID_ENV;

/// What an emulator prints before its `RtReport` line.
const RT_MARK: &str = ": rt: ";

/// The program that runs one joint: `exe leading_args… --joint J --prefix P [--config C] extra…`.
pub struct EmulatorProgram {
    pub exe: PathBuf,
    pub leading_args: Vec<String>,
}

pub struct Children {
    procs: Vec<(String, Child)>,
    board: Arc<Board>,
    /// Environment given to every emulator started (e.g. `RTMASTER_JOINT_LEG_CPUS`).
    env: Vec<(String, String)>,
}

impl Children {
    pub fn new(board: Arc<Board>) -> Children {
        Children {
            procs: Vec::new(),
            board,
            env: Vec::new(),
        }
    }

    /// Every emulator started from now on gets `key=value` in its environment.
    pub fn set_env(&mut self, key: &str, value: &str) {
        self.env.push((key.to_string(), value.to_string()));
    }

    /// Start the emulator for `joint` (bus index `index`) with `extra` arguments.
    pub fn spawn(
        &mut self,
        program: &EmulatorProgram,
        joint: &str,
        index: usize,
        config: Option<&Path>,
        prefix: &str,
        extra: &[String],
    ) -> Result<(), String> {
        let exe = &program.exe;
        let mut cmd = Command::new(exe);
        cmd.args(&program.leading_args)
            .arg("--joint")
            .arg(joint)
            .arg("--prefix")
            .arg(prefix);
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        // No `pre_exec` here: it would make `Command` fork (see the module doc).
        cmd.args(extra)
            .stderr(Stdio::piped())
            .process_group(0)
            .env(LAUNCH_PID_ENV, std::process::id().to_string())
            .envs(self.env.iter().map(|(k, v)| (k, v)));
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("cannot start {} for {joint}: {e}", exe.display()))?;
        if let Some(err) = child.stderr.take() {
            let board = self.board.clone();
            // A normal thread per child (never the RT one); it ends when the child's stderr closes.
            let _ = std::thread::Builder::new()
                .name(format!("emu-err-{index}"))
                .spawn(move || {
                    for line in BufReader::new(err).lines() {
                        let Ok(line) = line else { break };
                        if let Some(pos) = line.find(RT_MARK) {
                            let mut v = board.emulator_rt.lock().unwrap_or_else(|p| p.into_inner());
                            if v.len() <= index {
                                v.resize(index + 1, String::new());
                            }
                            v[index] = line[pos + RT_MARK.len()..].to_string();
                        }
                        let _ = writeln!(std::io::stderr(), "{line}");
                    }
                });
        }
        self.procs.push((joint.to_string(), child));
        Ok(())
    }

    /// Reap children that exited on their own (a killed emulator must not linger as a zombie:
    /// iceoryx2 would count it alive), after asking what is left of their group to stop.
    pub fn check_exits(&mut self) -> Option<String> {
        let mut msg = None;
        self.procs.retain_mut(|(name, c)| {
            if !has_exited(c) {
                return true;
            }
            signal_group(c, libc::SIGTERM);
            if let Ok(Some(status)) = c.try_wait() {
                msg = Some(format!("joint-emulator {name} exited ({status})"));
            }
            false
        });
        msg
    }

    /// SIGTERM to every group, wait up to 2 s for each to empty, SIGKILL what is left, reap.
    pub fn stop_all(&mut self) {
        for (_, c) in &self.procs {
            signal_group(c, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        while Instant::now() < deadline && self.procs.iter().any(|(_, c)| group_alive(c)) {
            std::thread::sleep(Duration::from_millis(10));
        }
        for (_, c) in &mut self.procs {
            if group_alive(c) {
                signal_group(c, libc::SIGKILL);
            }
            let _ = c.wait();
        }
        self.procs.clear();
    }
}

/// True if `c` has exited, without reaping it (`WNOWAIT`): its pid, and so its group id, stays
/// reserved until [`Child::wait`].
fn has_exited(c: &Child) -> bool {
    // SAFETY: waitid writes only into `info`.
    unsafe {
        let mut info: libc::siginfo_t = std::mem::zeroed();
        let r = libc::waitid(
            libc::P_PID,
            c.id(),
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        );
        r == 0 && info.si_pid() != 0
    }
}

/// Signal the process group `c` leads. Only called before `c` is reaped.
fn signal_group(c: &Child, sig: libc::c_int) {
    // SAFETY: signalling the group of our own unreaped child.
    unsafe { libc::kill(-(c.id() as libc::pid_t), sig) };
}

/// True while any process of `c`'s group is still running (zombies do not count: they are dead,
/// waiting for their parent).
fn group_alive(c: &Child) -> bool {
    let pgid = c.id() as u64;
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return false;
    };
    procs.flatten().any(|e| {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u64>().ok()) else {
            return false;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            return false;
        };
        // "pid (comm) state ppid pgrp …": comm may hold spaces and parentheses, so split after
        // the last ')'.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
            return false;
        };
        let mut f = rest.split_whitespace();
        let state = f.next().unwrap_or("Z");
        let pgrp = f.nth(1).and_then(|v| v.parse::<u64>().ok());
        pgrp == Some(pgid) && state != "Z" && state != "X"
    })
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all();
    }
}
