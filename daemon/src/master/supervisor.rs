//! The supervisor thread (a normal thread, never the RT one): holds the daemon's lock (the
//! exclusively created status service), answers `rtmaster status` / `stop`, and performs the
//! mailbox identity checks the RT thread asks for through the board. Under systemd it is also the
//! one that talks to the notification socket: `READY=1` once the bus exists, `STATUS=` on phase
//! changes, `WATCHDOG=1` only while the RT loop's heartbeat advances, `STOPPING=1` at the end.

use super::board::{Board, Command, identity, phase};
use crate::sdnotify::{Notifier, Watchdog};
use rtmaster_shared::bus::services::{self, Role};
use rtmaster_shared::bus::{
    ALL, AlState, Cia402State, Identity, IdentityMismatch, JointStatus, MailboxRequest, Refusal,
    ServiceNames, StatusCommand, StatusReply, StatusRequest, Tunable, fixed_str, mailbox_abort,
    outcome,
};
use rtmaster_shared::config::{Config, DriveFaultReaction, JOINTS_PER_LEG};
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

/// The daemon's lock, taken: the supervisor thread holds the status service but answers nothing
/// until it is told the run's facts (`serve`). The lock comes first so that a second daemon is
/// refused before its RT thread exists: that thread's set-up (SCHED_FIFO on the RT CPU,
/// `mlockall` of the whole process) would otherwise run, at the RT priority, beside the first
/// daemon's joints and starve them (docs/design.md item 17).
pub struct Claimed {
    thread: std::thread::JoinHandle<()>,
    info_tx: mpsc::Sender<RunInfo>,
}

impl Claimed {
    /// Start answering `status`/`stop` and the mailbox checks with these facts.
    pub fn serve(self, info: RunInfo) -> Supervisor {
        // A send fails only if the thread is gone (its set-up already reported): nothing to tell.
        // Until this point the lock is held but nobody answers: `rtmaster status`/`stop` during
        // the RT thread's set-up wait for their timeout and say the daemon did not answer.
        let _ = self.info_tx.send(info);
        Supervisor {
            thread: self.thread,
        }
    }

    /// Give the lock back without serving (the daemon failed to start after taking it).
    pub fn release(self) {
        drop(self.info_tx);
        let _ = self.thread.join();
    }
}

impl Supervisor {
    pub fn join(self) {
        let _ = self.thread.join();
    }
}

/// Ask a running daemon who it is (used to name it when refusing a second one).
pub fn ask_running(names: &ServiceNames) -> Option<StatusReply> {
    super::client::status(names, Duration::from_millis(1000)).ok()
}

/// Keep the first bus error seen for `joint` (a start-up timeout names it as the cause).
fn note_port_error(board: &Board, joint: &str, what: &str) {
    let mut v = board.port_errors.lock().unwrap_or_else(|p| p.into_inner());
    let tag = format!("{joint}: ");
    if !v.iter().any(|e| e.starts_with(&tag)) {
        v.push(format!("{tag}{what}"));
    }
}

/// The refusal of `joint` whose cyclic replies name bus index `device_index`: the process was
/// configured for that slot and acts on its commands, whatever its mailbox would say later.
fn wrong_slot(cfg: &Config, joint: &str, device_index: usize) -> String {
    let (leg, slot) = cfg.find_joint(joint).expect("a joint of the configuration");
    let (device_leg, device_slot) = (device_index / JOINTS_PER_LEG, device_index % JOINTS_PER_LEG);
    let (field, device, config) = if device_leg != leg {
        ("leg_index", device_leg, leg)
    } else {
        ("slot_in_leg", device_slot, slot)
    };
    let whose = cfg
        .legs
        .get(device_leg)
        .and_then(|l| l.joints.get(device_slot))
        .map_or("a slot this configuration does not have".to_string(), |n| {
            format!("{n}'s slot")
        });
    let m = IdentityMismatch {
        joint: joint.to_string(),
        field,
        device: device.to_string(),
        config: config.to_string(),
    };
    format!(
        "{m} (its cyclic replies name bus index {device_index}, {whose}: it acts on that slot's commands)"
    )
}

/// Take the daemon's lock (the exclusively created status service) and the joints' mailbox
/// clients on the supervisor thread; fails at once, naming the running daemon, if another holds
/// the prefix.
pub fn claim(cfg: &Config, board: Arc<Board>) -> Result<Claimed, String> {
    let cfg = cfg.clone();
    let (tx, rx) = mpsc::channel::<Result<(), String>>();
    let (info_tx, info_rx) = mpsc::channel::<RunInfo>();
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
            // The daemon gave up after taking the lock: release it (drop the ports) and end.
            let Ok(info) = info_rx.recv() else {
                return;
            };
            let names: Vec<String> = cfg.joint_names().map(String::from).collect();
            let expected: Vec<Identity> = names.iter().map(|n| Identity::expected(&cfg, n).expect("joint")).collect();
            let mut pending: Vec<Option<(Instant, _)>> = (0..names.len()).map(|_| None).collect();
            // Told once per joint while its replies keep naming another slot.
            let mut slot_refused = vec![false; names.len()];
            let mut systemd = Systemd::from_env(&board);
            let mut fds_checked = Instant::now();
            // What each device said over the mailbox (for `rtmaster slaves`), and the operator
            // commands waiting for the RT thread's verdict.
            let mut device_ids = vec![Identity::default(); names.len()];
            let mut waiting = Vec::new();
            let mut seq = 0u64;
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
                    let foreign = jb.foreign_bus_index.load(Relaxed);
                    if foreign != 0 {
                        if !slot_refused[j] {
                            slot_refused[j] = true;
                            let msg = wrong_slot(&cfg, &names[j], usize::from(foreign - 1));
                            eprintln!("rtmaster: refusing joint: {msg}");
                            board.identity_errors.lock().expect("identity errors").push(msg);
                        }
                        // Kept refused, whatever a mailbox answer in flight says.
                        jb.identity.store(identity::MISMATCH, Relaxed);
                        pending[j] = None;
                        continue;
                    }
                    slot_refused[j] = false;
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
                                device_ids[j] = r.identity;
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
                    let q = *req.payload();
                    match StatusCommand::from_u8(q.command) {
                        Some(StatusCommand::Status) | None => {
                            let _ = req.send_copy(snapshot(&board, &info, &cfg, &device_ids));
                        }
                        Some(StatusCommand::Stop) => {
                            board.stop.store(true, Relaxed);
                            let _ = req.send_copy(snapshot(&board, &info, &cfg, &device_ids));
                        }
                        Some(_) => {
                            seq += 1;
                            let refused = prejudge(&cfg, &info, &board, &q);
                            let c = Command {
                                seq,
                                command: q.command,
                                joint: q.joint,
                                arg: q.arg,
                                role: q.role,
                                value: q.value,
                                refused: refused.as_ref().map(|r| r.0),
                            };
                            if board.commands.inbox.push(c).is_err() {
                                let mut r = snapshot(&board, &info, &cfg, &device_ids);
                                answer(&mut r, &cfg, &q, Some((Refusal::NotTaken, "the command queue is full".into())), None);
                                let _ = req.send_copy(r);
                            } else {
                                waiting.push((seq, Instant::now(), q, refused.map(|r| r.1), req));
                            }
                        }
                    }
                }
                // Verdicts of the RT thread: the command took effect (or was refused) at a cycle.
                while let Some(v) = board.commands.verdicts.pop() {
                    if let Some(i) = waiting.iter().position(|w| w.0 == v.seq) {
                        let (_, _, q, detail, req) = waiting.swap_remove(i);
                        let mut r = snapshot(&board, &info, &cfg, &device_ids);
                        let why = v.refused.map(|x| (x, detail.unwrap_or_default()));
                        answer(&mut r, &cfg, &q, why, Some(v.cycle));
                        let _ = req.send_copy(r);
                    }
                }
                let mut i = 0;
                while i < waiting.len() {
                    if waiting[i].1.elapsed() > COMMAND_TIMEOUT {
                        let (_, _, q, _, req) = waiting.swap_remove(i);
                        let mut r = snapshot(&board, &info, &cfg, &device_ids);
                        let detail = format!("no verdict within {} ms", COMMAND_TIMEOUT.as_millis());
                        answer(&mut r, &cfg, &q, Some((Refusal::NotTaken, detail)), None);
                        let _ = req.send_copy(r);
                    } else {
                        i += 1;
                    }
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
        Ok(Ok(())) => Ok(Claimed { thread, info_tx }),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(e)
        }
        Err(_) => Err("supervisor thread died during set-up".into()),
    }
}

/// Longest wait for the RT thread's verdict on a command (it takes one per cycle boundary).
const COMMAND_TIMEOUT: Duration = Duration::from_millis(1000);

/// The joints a `gains --set` request touches, by bus index.
fn gain_joints(cfg: &Config, role: u8) -> Vec<usize> {
    (0..cfg.joint_count())
        .filter(|j| role == ALL || j % JOINTS_PER_LEG == role as usize)
        .collect()
}

/// The smallest 2·J_eff of `role`'s joints over the trajectory and where the legs stand now: the
/// stability bound of a constant M̄ (docs/control-notes.md; `sim`'s divergence check uses it).
fn stability_bound_kgm2(cfg: &Config, board: &Board, role: usize) -> f64 {
    use rtmaster_shared::model::{Encoder, LegModel};
    let model = LegModel::from_config(cfg);
    let amplitude = rtmaster_shared::units::deg_to_rad(cfg.trajectory.amplitude_deg);
    let mut qs: Vec<nalgebra::Vector3<f64>> = (0..=20)
        .map(|i| nalgebra::Vector3::repeat(amplitude * f64::from(i) / 20.0))
        .collect();
    for leg in 0..cfg.legs.len() {
        qs.push(nalgebra::Vector3::from_fn(|i, _| {
            let j = leg * JOINTS_PER_LEG + i;
            let counts = board.joints[j].position_counts.load(Relaxed) as u32 as i32;
            Encoder::for_joint(cfg, j).angle_rad(counts)
        }));
    }
    qs.iter()
        .map(|q| 2.0 * model.effective_inertia_kgm2(q, role))
        .filter(|b| b.is_finite())
        .fold(f64::INFINITY, f64::min)
}

/// What the supervisor can judge itself before the RT thread sees a command: the request's form,
/// the configuration's ranges (the same validation as a file), the stability bound. The refusal
/// still goes to the RT thread, which logs it.
fn prejudge(
    cfg: &Config,
    info: &RunInfo,
    board: &Board,
    q: &StatusRequest,
) -> Option<(Refusal, String)> {
    let command = StatusCommand::from_u8(q.command)?;
    if command != StatusCommand::SetGain {
        return (q.joint as usize >= cfg.joint_count()).then(|| {
            (
                Refusal::BadRequest,
                format!("no joint at bus index {}", q.joint),
            )
        });
    }
    let Some(t) = Tunable::from_u8(q.arg) else {
        return Some((Refusal::BadRequest, format!("no parameter {}", q.arg)));
    };
    if q.role != ALL && (!t.per_role() || q.role as usize >= JOINTS_PER_LEG) {
        return Some((
            Refusal::BadRequest,
            format!("no role {} for {}", q.role, t.key()),
        ));
    }
    let name = |code: u8| {
        rtmaster_shared::config::ControllerKind::from_code(code).map_or("unknown", |k| k.as_str())
    };
    let theirs = match t.controller() {
        Some(k) => k == info.controller,
        None => info.controller <= 1,
    };
    if !theirs {
        let owner = t.controller().map_or("tdc and st-tdc", name);
        return Some((
            Refusal::OtherController,
            format!(
                "{} belongs to {owner}; the daemon runs {}",
                t.key(),
                name(info.controller)
            ),
        ));
    }
    let v = q.value;
    let roles: Vec<usize> = if q.role == ALL {
        (0..JOINTS_PER_LEG).collect()
    } else {
        vec![q.role as usize]
    };
    let mut trial = cfg.clone();
    for &r in &roles {
        match t {
            Tunable::LambdaPerS => trial.controller.lambda_per_s = v,
            Tunable::TdcGainKgm2 => trial.controller.tdc.gain_kgm2[r] = v,
            Tunable::Kappa => trial.controller.st_tdc.kappa[r] = v,
            Tunable::Delta => trial.controller.st_tdc.delta[r] = v,
            Tunable::GainCeilingKgm2 => trial.controller.st_tdc.gain_ceiling_kgm2[r] = v,
        }
    }
    if let Err(e) = trial.validate("gains --set") {
        return Some((Refusal::OutOfRange, e.to_string()));
    }
    if t == Tunable::GainCeilingKgm2 && v == 0.0 {
        return Some((
            Refusal::RemovesCeiling,
            "0 means no ceiling, and the law without one ratchets its gain past the stability \
             bound (docs/design.md item 2); set it in the configuration to run that way"
                .into(),
        ));
    }
    if matches!(t, Tunable::TdcGainKgm2 | Tunable::GainCeilingKgm2) {
        for &r in &roles {
            let bound = stability_bound_kgm2(cfg, board, r);
            if v >= bound {
                let role = ["hip", "knee", "ankle"][r];
                return Some((
                    Refusal::AboveStabilityBound,
                    format!(
                        "{v} kg m² is at or above the {role}'s 2 J_eff = {bound:.4} kg m² \
                         (smallest over the trajectory and the legs' positions now)"
                    ),
                ));
            }
        }
    }
    None
}

/// Fill the reply's verdict: accepted at `cycle`, or refused with the reason and its detail.
fn answer(
    r: &mut StatusReply,
    cfg: &Config,
    q: &StatusRequest,
    refused: Option<(Refusal, String)>,
    cycle: Option<u64>,
) {
    let names: Vec<&str> = cfg.joint_names().collect();
    let joint = names.get(q.joint as usize).copied().unwrap_or("?");
    let command = StatusCommand::from_u8(q.command).unwrap_or(StatusCommand::Status);
    let what = match command {
        StatusCommand::Reset => format!("reset {joint}"),
        StatusCommand::State => format!(
            "state {joint} {}",
            AlState::from_u8(q.arg).map_or("?", |s| s.as_str())
        ),
        _ => match Tunable::from_u8(q.arg) {
            Some(t) if q.role == ALL || !t.per_role() => format!("{} = {}", t.key(), q.value),
            Some(t) => format!("{}[{}] = {}", t.key(), q.role, q.value),
            None => "gains --set ?".into(),
        },
    };
    let at = cycle.map_or(String::new(), |c| format!(" at cycle {c}"));
    let text = match refused {
        Some((why, detail)) => {
            r.outcome = outcome::REFUSED;
            r.refusal = why as u8;
            if detail.is_empty() {
                format!("refused{at}: {what}: {}", why.text())
            } else {
                format!("refused{at}: {what}: {}: {detail}", why.text())
            }
        }
        None => {
            r.outcome = outcome::ACCEPTED;
            let done = match command {
                StatusCommand::Reset => format!(
                    "{joint}'s error acknowledged and hold ended: back to OP, re-entering control"
                ),
                StatusCommand::State if q.arg == AlState::Op as u8 => {
                    format!("{joint}'s hold ended: back to OP, re-entering control")
                }
                StatusCommand::State => format!(
                    "{joint} held in {} with torque off; `rtmaster reset {joint}` ends the hold",
                    AlState::from_u8(q.arg).map_or("?", |s| s.as_str())
                ),
                _ => {
                    let js: Vec<&str> =
                        gain_joints(cfg, q.role).iter().map(|&j| names[j]).collect();
                    format!("{what} for {}", js.join(", "))
                }
            };
            format!("accepted{at}: {done}")
        }
    };
    r.message = fixed_str(&text);
}

pub fn snapshot(board: &Board, info: &RunInfo, cfg: &Config, ids: &[Identity]) -> StatusReply {
    let names: Vec<&str> = cfg.joint_names().collect();
    let mut r = StatusReply {
        pid: std::process::id(),
        joint_count: names.len() as u8,
        clock: info.clock,
        controller: info.controller,
        phase: board.phase.load(Relaxed),
        master_id: board.master_id.load(Relaxed),
        on_drive_fault: (cfg.bus.on_drive_fault == DriveFaultReaction::Hold) as u8,
        control_cycles_planned: cfg.cycle_count(),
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
        let (rx, tx) = b.pdo.load();
        let leg = j / JOINTS_PER_LEG;
        r.joints[j] = JointStatus {
            name: fixed_str(name),
            leg_name: fixed_str(cfg.legs.get(leg).map_or("", |l| l.name.as_str())),
            leg_index: leg as u8,
            seen: b.seen.load(Relaxed) as u8,
            identity_state: b.identity.load(Relaxed),
            hold: b.hold.load(Relaxed),
            hold_al_state: b.hold_al_state.load(Relaxed),
            rx,
            tx,
            lambda_per_s: b.param(Tunable::LambdaPerS),
            gain_kgm2: b.param(Tunable::TdcGainKgm2),
            kappa: b.param(Tunable::Kappa),
            delta: b.param(Tunable::Delta),
            gain_ceiling_kgm2: b.param(Tunable::GainCeilingKgm2),
            identity: ids.get(j).copied().unwrap_or_default(),
            al_state: b.al_state.load(Relaxed),
            cia402_state: Cia402State::from_statusword(sw) as u8,
            // A joint never seen is "not seen", never lost (its silence is no loss: issue 16).
            lost: (b.lost.load(Relaxed) && b.seen.load(Relaxed)) as u8,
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

#[cfg(test)]
mod tests {
    use super::wrong_slot;
    use rtmaster_shared::config::Config;

    #[test]
    fn a_reply_naming_another_slot_is_refused_with_both_slots_and_the_owner() {
        let cfg = Config::default_config();
        let names: Vec<&str> = cfg.joint_names().collect();
        // Bus order is leg by leg: index 4 is the second leg's second joint.
        let m = wrong_slot(&cfg, names[3], 4);
        assert!(
            m.contains(&format!("joint {}:", names[3]))
                && m.contains("slot_in_leg is 1 on the device but 0 in the configuration")
                && m.contains(&format!("{}'s slot", names[4])),
            "{m}"
        );
        let m = wrong_slot(&cfg, names[0], 3);
        assert!(
            m.contains("leg_index is 1 on the device but 0 in the configuration"),
            "{m}"
        );
        let m = wrong_slot(&cfg, names[0], 9);
        assert!(m.contains("a slot this configuration does not have"), "{m}");
    }
}
