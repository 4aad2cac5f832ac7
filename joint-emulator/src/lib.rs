//! `joint-emulator`: one emulated joint controller on the bus.
//!
//! A library with a thin binary (`src/main.rs`): `rtmaster launch` runs this same code in child
//! processes of its own executable (`rtmaster joint-emulator --joint …`, one process per joint), so
//! the README's first command needs no second binary; the standalone `joint-emulator` stays for
//! `rtmaster run` set-ups, systemd units and the system tests. See docs/design.md.
//!
//! It sleeps until the master rings its leg's doorbell (a futex wait bounded by the watchdog),
//! takes the newest frame of its leg, runs its drive's state machines, integrates its replica of the
//! leg to the next sync instant and publishes its physics state and its reply. Nothing else runs
//! on the cyclic path; the mailbox is only answered between frames.

mod bus_io;
mod claim;
pub mod drive;
pub mod hold;
mod joint;
mod replica;
mod wake;
pub use wake::LEG_CPUS_ENV;

use rtmaster_shared::config::{Config, JOINTS_PER_LEG};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Parser)]
#[command(
    name = "joint-emulator",
    version,
    about = "One emulated joint: drive state machines, watchdog, encoder and a replica of its leg"
)]
pub struct Args {
    /// Joint name as in the configuration (e.g. r_knee_pitch).
    #[arg(long)]
    joint: String,
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Service prefix (overrides bus.service_prefix).
    #[arg(long)]
    prefix: Option<String>,
    /// Fault injection: `CYCLE:COUNT:DELAY_US` delays the replies to frames CYCLE..CYCLE+COUNT−1
    /// (bus cycle numbers, as in the frame) until DELAY_US after the frame's sync time, so the
    /// master sees them late (use more than one period). See docs/performance.md.
    #[arg(long, value_name = "CYCLE:COUNT:DELAY_US", hide = true, value_parser = SlowReply::parse)]
    inject_slow_reply: Option<SlowReply>,
    /// Fault injection: at the first frame of bus cycle CYCLE or later, behave as a new process
    /// taking over the slot would (a new instance id, drive and leg state from power-on), without
    /// the gap a real restart leaves. See docs/reliability.md (issue 13).
    #[arg(long, value_name = "CYCLE", hide = true)]
    inject_restart: Option<u64>,
}

/// `--inject-slow-reply`: which frames get a late reply, and how late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlowReply {
    pub first_cycle: u64,
    pub count: u64,
    pub delay_ns: u64,
}

impl SlowReply {
    fn parse(s: &str) -> Result<SlowReply, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let [c, n, d] = parts[..] else {
            return Err(format!("{s:?}: expected CYCLE:COUNT:DELAY_US"));
        };
        let num = |what: &str, v: &str| {
            v.parse::<u64>()
                .map_err(|_| format!("{s:?}: {what} {v:?} is not a whole number"))
        };
        Ok(SlowReply {
            first_cycle: num("CYCLE", c)?,
            count: num("COUNT", n)?,
            delay_ns: num("DELAY_US", d)?.saturating_mul(1000),
        })
    }

    /// True if the reply to frame `cycle` is to be delayed.
    pub fn covers(&self, cycle: u64) -> bool {
        cycle >= self.first_cycle && cycle - self.first_cycle < self.count
    }
}

/// Who this process is on the bus.
pub struct JointSpec {
    pub name: String,
    pub leg: usize,
    pub in_leg: usize,
    pub bus_index: usize,
    /// Random per process start: sent in every reply and in the identity.
    pub instance_id: u64,
}

/// A random, non-zero id for this process start (`getrandom`; pid and clock if that fails), so a
/// restarted or second emulator for one slot is told apart from the one that passed the check.
pub(crate) fn new_instance_id() -> u64 {
    let mut buf = [0u8; 8];
    // SAFETY: writes at most buf.len() bytes into buf.
    let n = unsafe { libc::getrandom(buf.as_mut_ptr().cast(), buf.len(), 0) };
    let id = if n == buf.len() as isize {
        u64::from_ne_bytes(buf)
    } else {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        t ^ (u64::from(std::process::id()) << 32)
    };
    id.max(1)
}

/// Set by `rtmaster launch` to its pid for the emulators it starts (`daemon/src/launch/children.rs`).
pub const LAUNCH_PID_ENV: &str = "RTMASTER_LAUNCH_PID";

/// Started by `launch`: stop (SIGTERM, handled like any stop) when the parent process dies, so a
/// killed `launch` leaves no emulator on the bus. Set here, after exec, rather than between fork
/// and exec in `launch`: that would need a `pre_exec` closure, which makes `launch` fork while its
/// RT thread runs (see `children.rs`). If `launch` died before this point, nobody would stop us:
/// refuse to start. (Behind an `--emulator` wrapper, the parent is the wrapper; `launch` signals
/// the wrapper's whole process group.) `what` names the process in the refusal; `rtmaster
/// esc-segment` uses this too.
pub fn stop_with_launch(what: &str) -> Result<(), String> {
    let Ok(v) = std::env::var(LAUNCH_PID_ENV) else {
        return Ok(());
    };
    let pid: libc::pid_t = v
        .parse()
        .map_err(|_| format!("environment {LAUNCH_PID_ENV}={v:?}: not a process id"))?;
    // SAFETY: prctl with PR_SET_PDEATHSIG takes a signal number only.
    if unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) } != 0 {
        return Err(format!(
            "prctl(PR_SET_PDEATHSIG): {}",
            std::io::Error::last_os_error()
        ));
    }
    // SAFETY: signal 0 only checks that the process exists.
    let alive = unsafe { libc::kill(pid, 0) } == 0
        || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH);
    if !alive {
        return Err(format!(
            "rtmaster launch (pid {pid}, {LAUNCH_PID_ENV}) is gone: nobody would stop this {what}"
        ));
    }
    Ok(())
}

fn run(args: Args) -> Result<(), String> {
    stop_with_launch("emulator")?;
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(p) = &args.prefix {
        // The rule of `bus.service_prefix`, naming `--prefix` and the value.
        cfg.override_service_prefix(p).map_err(|e| e.to_string())?;
    }
    let (leg, in_leg) = cfg.find_joint(&args.joint).ok_or_else(|| {
        let known: Vec<&str> = cfg.joint_names().collect();
        format!(
            "joint {:?} is not in the configuration (known: {})",
            args.joint,
            known.join(", ")
        )
    })?;
    let spec = JointSpec {
        name: args.joint.clone(),
        leg,
        in_leg,
        bus_index: leg * JOINTS_PER_LEG + in_leg,
        instance_id: new_instance_id(),
    };
    // Before any port exists: a second process for this slot never reaches the bus.
    let claim = claim::claim(&cfg.bus.service_prefix, &spec.name)?;
    rtmaster_shared::rt::signals::install_signal_handlers();
    // The whole emulator is one thread: its loop is the thread that asks for FIFO and pinning.
    let report =
        rtmaster_shared::rt::apply(&rtmaster_shared::rt::RtRequest::emulator(&cfg.realtime));
    for w in &report.warnings {
        eprintln!(
            "joint-emulator {}: warning: real-time setting refused, carrying on: {w}",
            spec.name
        );
    }
    // One line `launch` collects (prefix `rt: `) for its summary and `rtmaster status`.
    eprintln!("joint-emulator {}: rt: {report}", spec.name);
    if let Some(cpu) = wake::leg_cpu_from_env(spec.leg)? {
        eprintln!(
            "joint-emulator {}: pinned to CPU {cpu} ({})",
            spec.name,
            wake::LEG_CPUS_ENV
        );
    }
    let inject = bus_io::Injections {
        slow: args.inject_slow_reply,
        restart_at: args.inject_restart,
    };
    let served = bus_io::serve(&cfg, &spec, inject);
    drop(claim);
    served
}

/// The whole process: parse done, run, report. Both the `joint-emulator` binary and
/// `rtmaster joint-emulator` end here, so the two print and exit alike.
pub fn main(args: Args) -> ExitCode {
    let name = args.joint.clone();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("joint-emulator {name}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::SlowReply;

    #[test]
    fn slow_reply_covers_count_frames_from_cycle() {
        let s = SlowReply::parse("600:4:1500").unwrap();
        assert_eq!(
            s,
            SlowReply {
                first_cycle: 600,
                count: 4,
                delay_ns: 1_500_000
            }
        );
        let covered: Vec<u64> = (590..610).filter(|&k| s.covers(k)).collect();
        assert_eq!(covered, [600, 601, 602, 603]);
        assert!(SlowReply::parse("600:4").is_err());
        assert!(SlowReply::parse("600:4:1.5").is_err());
        assert!(SlowReply::parse("a:4:1500").is_err());
    }
}
