//! The supervisor thread (a normal thread, never the RT one): holds the daemon's lock (the
//! exclusively created status service), answers `rtmaster status` / `stop`, and performs the
//! mailbox identity checks the RT thread asks for through the board. Under systemd it is also the
//! one that talks to the notification socket: `READY=1` once the bus exists, `STATUS=` on phase
//! changes, `WATCHDOG=1` only while the RT loop's heartbeat advances, `STOPPING=1` at the end.

use super::board::{Board, identity, phase};
use crate::sdnotify::{Notifier, Watchdog};
use rtmaster_shared::bus::services::{self, Role};
use rtmaster_shared::bus::{
    Cia402State, Identity, JointStatus, MailboxRequest, ServiceNames, StatusCommand, StatusReply,
    fixed_str, mailbox_abort,
};
use rtmaster_shared::config::Config;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Fixed facts of this run for the status reply.
#[derive(Clone)]
pub struct RunInfo {
    pub clock: u8,
    pub controller: u8,
    pub period_ns: u64,
    pub log_path: String,
    /// The RT thread's `RtReport` line.
    pub rt_settings: String,
    pub joint_count: usize,
}

/// The systemd side: the watchdog (if `WATCHDOG_USEC` asks for one) or a plain notifier.
struct Systemd {
    watchdog: Option<Watchdog>,
    plain: Option<Notifier>,
    /// One warning per kind of failure, not one per message.
    warned: bool,
    ready: bool,
    phase_told: Option<u8>,
    stopping: bool,
}

impl Systemd {
    fn from_env(board: &Board) -> Systemd {
        let mut warned = false;
        let watchdog = match Watchdog::from_env(board.heartbeat.clone(), Instant::now()) {
            Ok(w) => w,
            Err(e) => {
                eprintln!("rtmaster: warning: systemd watchdog not set up: {e}");
                warned = true;
                None
            }
        };
        if let Some(w) = &watchdog {
            eprintln!(
                "rtmaster: systemd watchdog: WATCHDOG=1 every {} ms while the RT loop beats",
                w.feed_interval().as_millis()
            );
        }
        let plain = if watchdog.is_some() {
            None
        } else {
            Notifier::from_env().unwrap_or_else(|e| {
                eprintln!("rtmaster: warning: NOTIFY_SOCKET unusable: {e}");
                warned = true;
                None
            })
        };
        Systemd {
            watchdog,
            plain,
            warned,
            ready: false,
            phase_told: None,
            stopping: false,
        }
    }

    fn send(&mut self, f: impl Fn(&Notifier) -> std::io::Result<()>) {
        let n = match (&self.watchdog, &self.plain) {
            (Some(w), _) => w.notifier(),
            (None, Some(n)) => n,
            (None, None) => return,
        };
        if let Err(e) = f(n)
            && !self.warned
        {
            self.warned = true;
            eprintln!("rtmaster: warning: sd_notify failed (further failures not reported): {e}");
        }
    }

    /// Called every supervisor pass: readiness, phase lines, the watchdog.
    fn poll(&mut self, board: &Board, info: &RunInfo) {
        if !self.ready && board.bus_ready.load(Relaxed) {
            self.ready = true;
            // The joint units are ordered after this one: they start only after READY=1.
            self.send(|n| n.ready());
            // The loop starts now: set-up time before it is no stall.
            if let Some(w) = self.watchdog.as_mut() {
                w.restart(Instant::now());
            }
            let text = format!(
                "bus up, waiting for {} joints; rt: {}",
                info.joint_count, info.rt_settings
            );
            self.send(|n| n.status(&text));
        }
        let ph = board.phase.load(Relaxed);
        if self.ready && self.phase_told != Some(ph) {
            self.phase_told = Some(ph);
            match ph {
                phase::RUNNING => {
                    let text = format!(
                        "running: control phase, {} joints, period {} us",
                        info.joint_count,
                        info.period_ns / 1000
                    );
                    self.send(|n| n.status(&text));
                }
                phase::STOPPING => self.stopping(),
                _ => {}
            }
        }
        let tick = match self.watchdog.as_mut() {
            Some(w) if self.ready => w.tick(Instant::now()),
            _ => return,
        };
        if let Err(e) = tick
            && !self.warned
        {
            self.warned = true;
            eprintln!("rtmaster: warning: sd_notify watchdog failed: {e}");
        }
    }

    fn stopping(&mut self) {
        if !self.stopping {
            self.stopping = true;
            self.send(|n| n.stopping());
            self.send(|n| n.status("stopping: joints to SAFE-OP, log closing"));
        }
    }
}

pub struct Supervisor {
    thread: std::thread::JoinHandle<()>,
}

impl Supervisor {
    pub fn join(self) {
        let _ = self.thread.join();
    }
}

/// Ask a running daemon who it is (used to name it when refusing a second one).
pub fn ask_running(names: &ServiceNames) -> Option<StatusReply> {
    super::client::request(names, StatusCommand::Status, Duration::from_millis(1000)).ok()
}

/// Keep the first bus error seen for `joint` (a start-up timeout names it as the cause).
fn note_port_error(board: &Board, joint: &str, what: &str) {
    let mut v = board.port_errors.lock().unwrap_or_else(|p| p.into_inner());
    let tag = format!("{joint}: ");
    if !v.iter().any(|e| e.starts_with(&tag)) {
        v.push(format!("{tag}{what}"));
    }
}

pub fn start(cfg: &Config, board: Arc<Board>, info: RunInfo) -> Result<Supervisor, String> {
    let cfg = cfg.clone();
    let (tx, rx) = mpsc::channel::<Result<(), String>>();
    let thread = std::thread::Builder::new()
        .name("rtmaster-supervisor".into())
        .spawn(move || {
            // Under systemd the whole process starts FIFO on the RT CPU: this thread steps down.
            for w in rtmaster_shared::rt::apply(&rtmaster_shared::rt::RtRequest::housekeeping(0))
                .warnings
            {
                eprintln!("rtmaster: warning: supervisor thread setting refused: {w}");
            }
            let setup = || -> Result<_, String> {
                let names = ServiceNames::from_config(&cfg);
                let node = services::node(&format!("{}-supervisor", names.master_node()))?;
                let status = services::master_status(&node, &names.master_status(), true).map_err(|e| {
                    match ask_running(&names) {
                        Some(r) => format!(
                            "another rtmaster daemon is running on prefix {:?} (pid {}, session {:016x}, {} at cycle {}): stop it with `rtmaster stop --prefix {}`",
                            names.prefix, r.pid, r.master_id, r.phase_str(), r.cycle, names.prefix
                        ),
                        None => format!("{e} (another daemon may be starting on prefix {:?})", names.prefix),
                    }
                })?;
                let server = status.server_builder().create().map_err(|e| format!("status server: {e:?}"))?;
                let mut clients = Vec::new();
                let mut mboxes = Vec::new();
                for j in cfg.joint_names() {
                    let m = services::mailbox(&node, &names.joint_mailbox(j), Role::Owner)?;
                    clients.push(m.client_builder().create().map_err(|e| format!("mailbox client: {e:?}"))?);
                    mboxes.push(m);
                }
                Ok((node, status, server, mboxes, clients))
            };
            let (_node, _status, server, _mboxes, clients) = match setup() {
                Ok(v) => {
                    let _ = tx.send(Ok(()));
                    v
                }
                Err(e) => {
                    let _ = tx.send(Err(e));
                    return;
                }
            };
            let names: Vec<String> = cfg.joint_names().map(String::from).collect();
            let expected: Vec<Identity> = names.iter().map(|n| Identity::expected(&cfg, n).expect("joint")).collect();
            let mut pending: Vec<Option<(Instant, _)>> = (0..names.len()).map(|_| None).collect();
            let mut systemd = Systemd::from_env(&board);
            let mut fds_checked = Instant::now();
            loop {
                systemd.poll(&board, &info);
                // A process at its descriptor limit fails to connect ports without saying EMFILE;
                // the RT thread's ports are gone by the time a timeout is reported, so look now.
                if fds_checked.elapsed() > Duration::from_millis(250) {
                    fds_checked = Instant::now();
                    if let Some(p) = rtmaster_shared::rt::limits::descriptor_pressure() {
                        note_port_error(&board, "this process", &p);
                    }
                }
                for j in 0..names.len() {
                    let jb = &board.joints[j];
                    if jb.identity.load(Relaxed) == identity::REQUESTED && pending[j].is_none() {
                        match clients[j].send_copy(MailboxRequest::read_identity()) {
                            Ok(p) => pending[j] = Some((Instant::now(), p)),
                            // Retried every pass; the first failure is kept for a timeout to name.
                            Err(e) => note_port_error(&board, &names[j], &format!("mailbox request: {e:?}")),
                        }
                    }
                    let Some((since, p)) = &pending[j] else { continue };
                    match p.receive() {
                        Ok(Some(resp)) => {
                            let r = *resp.payload();
                            let verdict = if r.abort_code != mailbox_abort::NONE {
                                identity::UNKNOWN
                            } else {
                                match r.identity.check(&expected[j]) {
                                    Ok(()) => identity::OK,
                                    Err(m) => {
                                        let msg = m.to_string();
                                        eprintln!("rtmaster: refusing joint: {msg}");
                                        board.identity_errors.lock().expect("identity errors").push(msg);
                                        identity::MISMATCH
                                    }
                                }
                            };
                            jb.identity.store(verdict, Relaxed);
                            pending[j] = None;
                        }
                        _ if since.elapsed() > Duration::from_millis(500) => {
                            jb.identity.store(identity::UNKNOWN, Relaxed);
                            pending[j] = None;
                        }
                        _ => {}
                    }
                }
                while let Ok(Some(req)) = server.receive() {
                    if req.payload().command == StatusCommand::Stop as u8 {
                        board.stop.store(true, Relaxed);
                    }
                    let _ = req.send_copy(snapshot(&board, &info, &names));
                }
                if board.phase.load(Relaxed) == phase::FINISHED {
                    systemd.stopping();
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        })
        .map_err(|e| format!("spawn supervisor: {e}"))?;
    match rx.recv() {
        Ok(Ok(())) => Ok(Supervisor { thread }),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(e)
        }
        Err(_) => Err("supervisor thread died during set-up".into()),
    }
}

pub fn snapshot(board: &Board, info: &RunInfo, names: &[String]) -> StatusReply {
    let mut r = StatusReply {
        pid: std::process::id(),
        joint_count: names.len() as u8,
        clock: info.clock,
        controller: info.controller,
        phase: board.phase.load(Relaxed),
        master_id: board.master_id.load(Relaxed),
        cycle: board.cycle.load(Relaxed),
        control_cycle: board.control_cycle.load(Relaxed),
        period_ns: info.period_ns,
        wkc_complete: board.wkc_complete.load(Relaxed),
        wkc_incomplete: board.wkc_incomplete.load(Relaxed),
        wkc_zero: board.wkc_zero.load(Relaxed),
        missed_deadlines: board.missed_deadlines.load(Relaxed),
        latency_p50_ns: board.latency.quantile_ns(0.5),
        latency_p99_ns: board.latency.quantile_ns(0.99),
        latency_max_ns: board.latency.max_ns(),
        round_trip_p50_ns: board.round_trip.quantile_ns(0.5),
        round_trip_p99_ns: board.round_trip.quantile_ns(0.99),
        round_trip_max_ns: board.round_trip.max_ns(),
        log_drops: board.log_drops.load(Relaxed),
        log_path: fixed_str(&info.log_path),
        rt_settings: fixed_str(&info.rt_settings),
        ..Default::default()
    };
    let (minor, major) = super::board::steady_state_faults(board).unwrap_or((
        rtmaster_shared::bus::NOT_IN_STEADY_STATE,
        rtmaster_shared::bus::NOT_IN_STEADY_STATE,
    ));
    r.rt_page_faults_minor = minor;
    r.rt_page_faults_major = major;
    let emulator_rt = board
        .emulator_rt
        .lock()
        .map(|v| v.clone())
        .unwrap_or_default();
    for (j, name) in names.iter().enumerate() {
        let b = &board.joints[j];
        let sw = b.statusword.load(Relaxed);
        r.joints[j] = JointStatus {
            name: fixed_str(name),
            al_state: b.al_state.load(Relaxed),
            cia402_state: Cia402State::from_statusword(sw) as u8,
            lost: b.lost.load(Relaxed) as u8,
            statusword: sw,
            al_status_code: b.al_status_code.load(Relaxed),
            error_code: b.error_code.load(Relaxed),
            consecutive_misses: b.consecutive_misses.load(Relaxed),
            misses_total: b.misses_total.load(Relaxed),
            lost_events: b.lost_events.load(Relaxed),
            recoveries: b.recoveries.load(Relaxed),
            rejected_frames: b.rejected_frames.load(Relaxed),
            position_actual_inc: b.position_counts.load(Relaxed) as u32 as i32,
            rt_settings: fixed_str(emulator_rt.get(j).map_or("", String::as_str)),
            ..Default::default()
        };
    }
    r
}
