//! A small sd_notify client and a watchdog that systemd only hears from while the RT loop is healthy.
//!
//! Under `Type=notify` systemd waits for `READY=1` before it starts the units ordered after the
//! master (the joint emulators), and with `WatchdogSec=` it restarts the master when `WATCHDOG=1`
//! stops arriving. The pings come from the non-RT supervisor thread, never from the RT loop (a
//! syscall per cycle would cost jitter), so the supervisor must not ping blindly: the RT loop bumps a
//! [`Heartbeat`] (one relaxed atomic store per cycle) and [`Watchdog::tick`] feeds systemd only if the
//! heartbeat advanced since the previous feed. A stalled loop thus starves the watchdog and systemd
//! restarts the service, while a live supervisor thread alone cannot keep a dead loop "healthy".
//!
//! The protocol is datagrams of `KEY=VALUE` lines to the socket named by `NOTIFY_SOCKET` (a path, or
//! `@name` for an abstract socket). Without `NOTIFY_SOCKET` (not started by systemd) every function
//! here is a no-op, so `rtmaster run` behaves the same from a shell.

use std::io;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Environment variable naming systemd's notification socket.
pub const NOTIFY_SOCKET_ENV: &str = "NOTIFY_SOCKET";
/// Environment variable holding the watchdog timeout in microseconds (set with `WatchdogSec=`).
pub const WATCHDOG_USEC_ENV: &str = "WATCHDOG_USEC";
/// Environment variable naming the process the watchdog timeout is meant for.
pub const WATCHDOG_PID_ENV: &str = "WATCHDOG_PID";

/// A connection to systemd's notification socket.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    addr: SocketAddr,
}

impl Notifier {
    /// The notifier for `$NOTIFY_SOCKET`, `Ok(None)` if the variable is unset or empty (not under
    /// systemd). The variable is left in place: unsetting the environment is unsound once threads
    /// run, and `NotifyAccess=main` already makes systemd ignore messages from child processes.
    pub fn from_env() -> io::Result<Option<Notifier>> {
        match std::env::var(NOTIFY_SOCKET_ENV) {
            Ok(s) if !s.is_empty() => Notifier::connect(&s).map(Some),
            _ => Ok(None),
        }
    }

    /// A notifier for `socket`: a filesystem path, or `@name` for an abstract socket.
    pub fn connect(socket: &str) -> io::Result<Notifier> {
        let addr = match socket.strip_prefix('@') {
            Some(name) => SocketAddr::from_abstract_name(name.as_bytes())?,
            None => SocketAddr::from_pathname(socket)?,
        };
        let socket = UnixDatagram::unbound()?;
        // A full socket queue must not hang the supervisor: report the error and carry on.
        socket.set_nonblocking(true)?;
        Ok(Notifier { socket, addr })
    }

    /// Send one notification (newline-separated `KEY=VALUE` assignments).
    pub fn notify(&self, state: &str) -> io::Result<()> {
        let sent = self.socket.send_to_addr(state.as_bytes(), &self.addr)?;
        if sent == state.len() {
            Ok(())
        } else {
            Err(io::Error::new(
                io::ErrorKind::WriteZero,
                "notification truncated",
            ))
        }
    }

    /// `READY=1`: start-up is complete. Send it once the master's iceoryx2 services exist, before
    /// waiting for joints: the joint units are ordered after this one and only start after it.
    pub fn ready(&self) -> io::Result<()> {
        self.notify("READY=1")
    }

    /// `STATUS=...`: one line shown by `systemctl status`.
    pub fn status(&self, text: &str) -> io::Result<()> {
        self.notify(&format!("STATUS={}", text.replace('\n', " ")))
    }

    /// `WATCHDOG=1`: the service is alive. Prefer [`Watchdog::tick`], which checks the loop first.
    pub fn watchdog(&self) -> io::Result<()> {
        self.notify("WATCHDOG=1")
    }

    /// `STOPPING=1`: an orderly shutdown has begun.
    pub fn stopping(&self) -> io::Result<()> {
        self.notify("STOPPING=1")
    }
}

/// The interval at which to feed the watchdog: half of `WATCHDOG_USEC`, as sd_watchdog_enabled(3)
/// recommends, so one late feed does not trip it. `Ok(None)`: no watchdog for this process (unset,
/// or `WATCHDOG_PID` names another process). `Err`: a value that is set but malformed.
pub fn watchdog_feed_interval(
    watchdog_usec: Option<&str>,
    watchdog_pid: Option<&str>,
    own_pid: u32,
) -> Result<Option<Duration>, String> {
    let Some(usec) = watchdog_usec.filter(|s| !s.is_empty()) else {
        return Ok(None);
    };
    if let Some(pid) = watchdog_pid.filter(|s| !s.is_empty()) {
        let pid: u32 = pid
            .trim()
            .parse()
            .map_err(|_| format!("{WATCHDOG_PID_ENV}={pid:?} is not a process id"))?;
        if pid != own_pid {
            return Ok(None);
        }
    }
    let usec: u64 = usec
        .trim()
        .parse()
        .map_err(|_| format!("{WATCHDOG_USEC_ENV}={usec:?} is not a number of microseconds"))?;
    if usec == 0 {
        return Err(format!(
            "{WATCHDOG_USEC_ENV}=0: a watchdog timeout must be positive"
        ));
    }
    Ok(Some(Duration::from_micros(usec) / 2))
}

/// [`watchdog_feed_interval`] read from this process's environment.
pub fn watchdog_feed_interval_from_env() -> Result<Option<Duration>, String> {
    let usec = std::env::var(WATCHDOG_USEC_ENV).ok();
    let pid = std::env::var(WATCHDOG_PID_ENV).ok();
    watchdog_feed_interval(usec.as_deref(), pid.as_deref(), std::process::id())
}

/// The RT loop's sign of life: a cycle counter the loop stores once per cycle, read by the supervisor.
///
/// One relaxed store per cycle costs the loop nothing measurable and never blocks; the supervisor
/// only needs to see that the value changed, not any ordering with other memory.
#[derive(Debug, Default)]
pub struct Heartbeat {
    cycle: AtomicU64,
}

impl Heartbeat {
    /// A heartbeat at cycle 0 (the daemon's board uses `Default`; the tests name it).
    #[cfg(test)]
    pub fn new() -> Heartbeat {
        Heartbeat::default()
    }

    /// Called by the RT loop once per cycle with its cycle counter.
    #[inline]
    pub fn beat(&self, cycle: u64) {
        self.cycle.store(cycle, Ordering::Relaxed);
    }

    /// The last cycle the loop reported.
    pub fn cycle(&self) -> u64 {
        self.cycle.load(Ordering::Relaxed)
    }
}

/// What one [`Watchdog::tick`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickOutcome {
    /// Not yet time to feed.
    NotDue,
    /// The heartbeat advanced to `cycle`: `WATCHDOG=1` sent.
    Fed { cycle: u64 },
    /// The heartbeat has not moved from `cycle` since the last feed: nothing sent, so systemd will
    /// restart the service unless the loop recovers before `WatchdogSec` runs out.
    Stalled { cycle: u64 },
}

/// Feeds systemd's watchdog from the supervisor thread while, and only while, the RT loop beats.
///
/// Time is passed in (`now`), never read here, so tests drive it deterministically and the
/// supervisor uses `Instant::now()`.
#[derive(Debug)]
pub struct Watchdog {
    notifier: Notifier,
    heartbeat: Arc<Heartbeat>,
    feed_interval: Duration,
    last_check: Instant,
    last_cycle: u64,
    stalled: bool,
}

impl Watchdog {
    /// A watchdog feeding `notifier` every `feed_interval` (half the systemd timeout) while
    /// `heartbeat` advances. The first feed is due one interval after `now`.
    pub fn new(
        notifier: Notifier,
        heartbeat: Arc<Heartbeat>,
        feed_interval: Duration,
        now: Instant,
    ) -> Watchdog {
        let last_cycle = heartbeat.cycle();
        Watchdog {
            notifier,
            heartbeat,
            feed_interval,
            last_check: now,
            last_cycle,
            stalled: false,
        }
    }

    /// The watchdog systemd asked for, `Ok(None)` when there is none (no `NOTIFY_SOCKET` or no
    /// `WATCHDOG_USEC` for this process).
    pub fn from_env(heartbeat: Arc<Heartbeat>, now: Instant) -> Result<Option<Watchdog>, String> {
        let Some(interval) = watchdog_feed_interval_from_env()? else {
            return Ok(None);
        };
        let notifier = Notifier::from_env().map_err(|e| format!("{NOTIFY_SOCKET_ENV}: {e}"))?;
        Ok(notifier.map(|n| Watchdog::new(n, heartbeat, interval, now)))
    }

    /// Start the feeding schedule over at `now` from the heartbeat's current value: the daemon
    /// calls it when the loop is about to run (READY=1), so the time spent setting up before the
    /// first cycle is not reported as a stalled loop.
    pub fn restart(&mut self, now: Instant) {
        self.last_check = now;
        self.last_cycle = self.heartbeat.cycle();
        self.stalled = false;
    }

    /// How often the watchdog is fed.
    pub fn feed_interval(&self) -> Duration {
        self.feed_interval
    }

    /// When the next [`tick`](Self::tick) will check the heartbeat: the supervisor sleeps until then.
    pub fn next_due(&self) -> Instant {
        self.last_check + self.feed_interval
    }

    /// The notifier, for `READY=1`, `STATUS=` and `STOPPING=1` on the same socket.
    pub fn notifier(&self) -> &Notifier {
        &self.notifier
    }

    /// Check the heartbeat if a feed is due and send `WATCHDOG=1` only if it advanced since the last
    /// check. On the first stalled check it also sends a `STATUS=` naming the cycle, so `systemctl
    /// status` says why the restart came; feeding resumes if the loop beats again.
    pub fn tick(&mut self, now: Instant) -> io::Result<TickOutcome> {
        if now < self.next_due() {
            return Ok(TickOutcome::NotDue);
        }
        self.last_check = now;
        let cycle = self.heartbeat.cycle();
        if cycle == self.last_cycle {
            if !self.stalled {
                self.stalled = true;
                self.notifier.status(&format!(
                    "RT loop stalled at cycle {cycle}: watchdog no longer fed"
                ))?;
            }
            return Ok(TickOutcome::Stalled { cycle });
        }
        self.last_cycle = cycle;
        self.stalled = false;
        self.notifier.watchdog()?;
        Ok(TickOutcome::Fed { cycle })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake systemd: a datagram socket bound in a fresh temporary directory.
    struct FakeSystemd {
        dir: std::path::PathBuf,
        socket: UnixDatagram,
    }

    impl FakeSystemd {
        fn new(tag: &str) -> FakeSystemd {
            let dir = std::env::temp_dir()
                .join(format!("rtmaster-sdnotify-{tag}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            let socket = UnixDatagram::bind(dir.join("notify")).unwrap();
            socket.set_nonblocking(true).unwrap();
            FakeSystemd { dir, socket }
        }

        fn path(&self) -> String {
            self.dir.join("notify").to_str().unwrap().to_string()
        }

        /// Every datagram received so far.
        fn drain(&self) -> Vec<String> {
            let mut out = Vec::new();
            let mut buf = [0u8; 4096];
            while let Ok(n) = self.socket.recv(&mut buf) {
                out.push(String::from_utf8_lossy(&buf[..n]).into_owned());
            }
            out
        }
    }

    impl Drop for FakeSystemd {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }

    fn watchdog_msgs(msgs: &[String]) -> usize {
        msgs.iter().filter(|m| *m == "WATCHDOG=1").count()
    }

    #[test]
    fn ready_then_watchdog_while_beating_and_silence_when_stalled() {
        let systemd = FakeSystemd::new("watchdog");
        let heartbeat = Arc::new(Heartbeat::new());
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        // WatchdogSec=2s as systemd passes it.
        let interval = watchdog_feed_interval(Some("2000000"), None, 1)
            .unwrap()
            .unwrap();
        assert_eq!(interval, ms(1000));
        let mut wd = Watchdog::new(
            Notifier::connect(&systemd.path()).unwrap(),
            heartbeat.clone(),
            interval,
            t0,
        );
        wd.notifier().ready().unwrap();
        assert_eq!(systemd.drain(), ["READY=1"]);

        // The loop beats every "millisecond"; the supervisor ticks every 100 ms.
        let mut cycle = 0;
        let mut now = t0;
        let mut outcomes = Vec::new();
        for _ in 0..30 {
            for _ in 0..100 {
                cycle += 1;
                heartbeat.beat(cycle);
            }
            now += ms(100);
            outcomes.push(wd.tick(now).unwrap());
        }
        assert_eq!(
            watchdog_msgs(&systemd.drain()),
            3,
            "one feed per interval over 3 s"
        );
        assert!(outcomes.contains(&TickOutcome::Fed { cycle: 1000 }));
        assert_eq!(
            outcomes
                .iter()
                .filter(|o| **o == TickOutcome::NotDue)
                .count(),
            27
        );

        // The loop stalls: no more beats. The supervisor keeps ticking but feeds nothing.
        for _ in 0..30 {
            now += ms(100);
            let outcome = wd.tick(now).unwrap();
            assert!(
                matches!(
                    outcome,
                    TickOutcome::NotDue | TickOutcome::Stalled { cycle: 3000 }
                ),
                "{outcome:?}"
            );
        }
        let msgs = systemd.drain();
        assert_eq!(watchdog_msgs(&msgs), 0, "{msgs:?}");
        assert_eq!(
            msgs,
            ["STATUS=RT loop stalled at cycle 3000: watchdog no longer fed"]
        );

        // Set-up time is not a stall: restarted, the schedule counts from now.
        let mut wd2 = Watchdog::new(
            Notifier::connect(&systemd.path()).unwrap(),
            heartbeat.clone(),
            interval,
            t0,
        );
        wd2.restart(now);
        assert_eq!(wd2.tick(now + ms(999)).unwrap(), TickOutcome::NotDue);

        // The loop recovers: feeding resumes.
        heartbeat.beat(cycle + 1);
        now += ms(1000);
        assert_eq!(wd.tick(now).unwrap(), TickOutcome::Fed { cycle: cycle + 1 });
        assert_eq!(systemd.drain(), ["WATCHDOG=1"]);
    }

    #[test]
    fn status_and_stopping_reach_the_socket() {
        let systemd = FakeSystemd::new("status");
        let n = Notifier::connect(&systemd.path()).unwrap();
        n.status("running\ncycle 5").unwrap();
        n.stopping().unwrap();
        assert_eq!(systemd.drain(), ["STATUS=running cycle 5", "STOPPING=1"]);
    }

    #[test]
    fn abstract_socket_names_start_with_at() {
        let name = format!("rtmaster-sdnotify-test-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let server = UnixDatagram::bind_addr(&addr).unwrap();
        server.set_nonblocking(true).unwrap();
        Notifier::connect(&format!("@{name}"))
            .unwrap()
            .ready()
            .unwrap();
        let mut buf = [0u8; 64];
        let n = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"READY=1");
    }

    #[test]
    fn watchdog_interval_is_half_the_timeout_for_this_process_only() {
        let half = Some(Duration::from_millis(500));
        assert_eq!(watchdog_feed_interval(Some("1000000"), None, 7), Ok(half));
        assert_eq!(
            watchdog_feed_interval(Some("1000000"), Some("7"), 7),
            Ok(half)
        );
        assert_eq!(
            watchdog_feed_interval(Some("1000000"), Some("8"), 7),
            Ok(None)
        );
        assert_eq!(watchdog_feed_interval(None, Some("7"), 7), Ok(None));
        assert_eq!(watchdog_feed_interval(Some(""), None, 7), Ok(None));
        assert!(watchdog_feed_interval(Some("abc"), None, 7).is_err());
        assert!(watchdog_feed_interval(Some("0"), None, 7).is_err());
        assert!(watchdog_feed_interval(Some("1000000"), Some("x"), 7).is_err());
    }

    #[test]
    fn a_missing_socket_is_an_error_not_a_hang() {
        let n = Notifier::connect("/nonexistent/rtmaster/notify").unwrap();
        assert!(n.ready().is_err());
    }

    /// Marks the re-executed test binary of `the_environment_configures_notifier_and_watchdog`.
    const CHILD_ENV: &str = "RTMASTER_SDNOTIFY_TEST_CHILD";

    /// Runs inside the child process only (a no-op in a normal test run): reads the environment the
    /// parent set, like `rtmaster run` does under systemd, and talks to the parent's fake socket.
    #[test]
    fn env_child_process() {
        if std::env::var_os(CHILD_ENV).is_none() {
            return;
        }
        let heartbeat = Arc::new(Heartbeat::new());
        let t0 = Instant::now();
        let mut wd = Watchdog::from_env(heartbeat.clone(), t0)
            .unwrap()
            .expect("watchdog from env");
        assert_eq!(wd.feed_interval(), Duration::from_secs(1));
        wd.notifier().ready().unwrap();
        heartbeat.beat(1);
        assert_eq!(
            wd.tick(wd.next_due()).unwrap(),
            TickOutcome::Fed { cycle: 1 }
        );
    }

    /// `from_env` needs a real environment; changing this process's environment is unsound with
    /// threads, so the test binary re-runs itself with the variables systemd would set.
    #[test]
    fn the_environment_configures_notifier_and_watchdog() {
        let systemd = FakeSystemd::new("env");
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "sdnotify::tests::env_child_process",
                "--test-threads=1",
            ])
            .env(CHILD_ENV, "1")
            .env(NOTIFY_SOCKET_ENV, systemd.path())
            .env(WATCHDOG_USEC_ENV, "2000000")
            .env_remove(WATCHDOG_PID_ENV)
            .stdout(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        assert_eq!(systemd.drain(), ["READY=1", "WATCHDOG=1"]);
    }
}
