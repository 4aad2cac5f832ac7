//! The emulator child processes: started after the bus exists, reaped, stopped on exit.
//! Their stderr is passed through line by line; the `rt: ` line each prints after its real-time
//! setup is kept on the board for the summary and `rtmaster status`.

use crate::master::board::Board;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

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
}

impl Children {
    pub fn new(board: Arc<Board>) -> Children {
        Children {
            procs: Vec::new(),
            board,
        }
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
        cmd.args(extra).stderr(Stdio::piped());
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
    /// iceoryx2 would count it alive).
    pub fn check_exits(&mut self) -> Option<String> {
        let mut msg = None;
        for (name, c) in &mut self.procs {
            if let Ok(Some(status)) = c.try_wait() {
                msg = Some(format!("joint-emulator {name} exited ({status})"));
            }
        }
        self.procs
            .retain_mut(|(_, c)| !matches!(c.try_wait(), Ok(Some(_))));
        msg
    }

    /// SIGTERM, wait up to 2 s, then SIGKILL.
    pub fn stop_all(&mut self) {
        for (_, c) in &self.procs {
            // SAFETY: signalling our own child by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        for (_, c) in &mut self.procs {
            while Instant::now() < deadline {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            if !matches!(c.try_wait(), Ok(Some(_))) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        self.procs.clear();
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all();
    }
}
