//! The emulator child processes: started after the bus exists, reaped, stopped on exit.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

#[derive(Default)]
pub struct Children {
    procs: Vec<(String, Child)>,
}

impl Children {
    pub fn spawn(
        &mut self,
        exe: &PathBuf,
        joint: &str,
        config: Option<&Path>,
        prefix: &str,
    ) -> Result<(), String> {
        let mut cmd = Command::new(exe);
        cmd.arg("--joint").arg(joint).arg("--prefix").arg(prefix);
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        let child = cmd
            .spawn()
            .map_err(|e| format!("cannot start {} for {joint}: {e}", exe.display()))?;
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
