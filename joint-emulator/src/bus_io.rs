//! The emulator's ports and its loop: sleep on the leg's doorbell, answer, repeat.

use crate::joint::Joint;
use crate::wake::{FrameWait, WakeMode};
use crate::{JointSpec, SlowReply};
use rtmaster_shared::bus::doorbell::{Doorbell, Rung};
use rtmaster_shared::bus::services::{self, Role};
use rtmaster_shared::bus::wait;
use rtmaster_shared::bus::{Identity, LegFrame, MailboxResponse, ServiceNames, mailbox_abort};
use rtmaster_shared::config::Config;
use rtmaster_shared::rt::signals;
use std::time::Duration;

/// Idle wake-up (no master yet, or between frames): serve the mailbox and see signals.
const IDLE_WAIT_NS: u64 = 20_000_000;

/// Retry `open` until the master has created the service (or we are told to stop). Any other
/// failure ends the wait at once with its own cause (a descriptor limit named if near it), instead
/// of waiting forever and leaving the master to time out.
fn wait_for<T>(what: &str, mut open: impl FnMut() -> Result<T, String>) -> Result<T, String> {
    let mut told = false;
    loop {
        match open() {
            Ok(v) => return Ok(v),
            Err(e) if !services::is_not_created_yet(&e) => {
                return Err(match rtmaster_shared::rt::limits::descriptor_pressure() {
                    Some(p) => format!("{what}: {e} ({p})"),
                    None => format!("{what}: {e}"),
                });
            }
            Err(e) => {
                if signals::stop_requested() {
                    return Err(format!("stopped while waiting for {what}: {e}"));
                }
                if !told {
                    eprintln!("joint-emulator: waiting for the master to create {what}");
                    told = true;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// Fault injection of this process (hidden flags of `joint-emulator`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Injections {
    pub slow: Option<SlowReply>,
    /// Bus cycle from which this process acts as a new one for its slot (once).
    pub restart_at: Option<u64>,
}

pub fn serve(cfg: &Config, spec: &JointSpec, inject: Injections) -> Result<(), String> {
    let Injections {
        slow,
        mut restart_at,
    } = inject;
    let names = ServiceNames::from_config(cfg);
    let leg = &cfg.legs[spec.leg].name;
    let node = services::node(&names.joint_node(&spec.name))?;
    let frame_svc = wait_for("the leg frame service", || {
        services::leg_frame(&node, &names.leg_frame(leg), Role::User)
    })?;
    let mut bell = wait_for("the frame doorbell", || {
        Doorbell::open(&cfg.bus.service_prefix)
    })?;
    let reply_svc = wait_for("the reply service", || {
        services::joint_reply(&node, &names.joint_reply(&spec.name), Role::User)
    })?;
    let reply_ev = wait_for("the reply event", || {
        services::wake_event(&node, &names.reply_event(), Role::User)
    })?;
    let phys_svc = wait_for("the physics service", || {
        services::leg_physics(&node, &names.leg_physics(leg), Role::User)
    })?;
    let mbox_svc = wait_for("the mailbox", || {
        services::mailbox(&node, &names.joint_mailbox(&spec.name), Role::User)
    })?;
    let e = |what: &str, err: &dyn std::fmt::Debug| format!("cannot create {what}: {err:?}");
    let frames = frame_svc
        .subscriber_builder()
        .create()
        .map_err(|x| e("frame subscriber", &x))?;
    let replies = reply_svc
        .publisher_builder()
        .create()
        .map_err(|x| e("reply publisher", &x))?;
    let reply_notifier = reply_ev
        .notifier_builder()
        .create()
        .map_err(|x| e("reply notifier", &x))?;
    let phys_pub = phys_svc
        .publisher_builder()
        .create()
        .map_err(|x| e("physics publisher", &x))?;
    let phys_sub = phys_svc
        .subscriber_builder()
        .create()
        .map_err(|x| e("physics subscriber", &x))?;
    let mailbox = mbox_svc
        .server_builder()
        .create()
        .map_err(|x| e("mailbox server", &x))?;
    let mut identity = Identity {
        instance_id: spec.instance_id,
        ..Identity::expected(cfg, &spec.name).ok_or("joint not in configuration")?
    };

    let mut joint = Joint::new(cfg, spec);
    let mut waiter = FrameWait::from_env()?;
    eprintln!(
        "joint-emulator {}: ready (leg {leg}, slot {}, bus index {}, wakes {})",
        spec.name,
        spec.in_leg,
        spec.bus_index,
        match waiter.mode() {
            WakeMode::Sync => "at each frame's sync instant, doorbell after a stall",
            WakeMode::Doorbell => "by the doorbell",
        }
    );
    // The ring count read before each look at the frames: a frame published after the look rings
    // past it, so the wait below returns at once instead of sleeping through it.
    let mut seen = bell.seq(spec.leg);
    while !signals::stop_requested() {
        let now = wait::monotonic_ns();
        let timeout = joint
            .drive
            .watchdog_remaining_ns(now)
            .map_or(IDLE_WAIT_NS, |r| r.clamp(1, IDLE_WAIT_NS));
        if waiter.wait(&bell, spec.leg, seen, timeout) == Rung::TimedOut && !bell.is_current() {
            // The master that made the page is gone; a new one rings another (it may not exist yet).
            if let Ok(b) = Doorbell::open(&cfg.bus.service_prefix) {
                bell = b;
            }
        }
        seen = bell.seq(spec.leg);
        let mut newest: Option<LegFrame> = None;
        while let Ok(Some(s)) = frames.receive() {
            let f = *s.payload();
            // A frame this drive refuses (another publisher's, stale, malformed, ...) must not hide
            // a valid one read in the same wake-up: count it now (no state change), keep the newest
            // acceptable one.
            if joint
                .drive
                .validate(&f.header, &f.joints[spec.in_leg])
                .is_err()
            {
                let _ = joint.on_frame(&f, wait::monotonic_ns());
                continue;
            }
            newest = Some(f);
        }
        if let Some(f) = newest
            && let Some(at) = restart_at
            && f.header.cycle >= at
        {
            // As a new process would be: power-on state, its own instance id.
            restart_at = None;
            let renewed = JointSpec {
                instance_id: crate::new_instance_id(),
                name: spec.name.clone(),
                ..*spec
            };
            joint = Joint::new(cfg, &renewed);
            identity.instance_id = renewed.instance_id;
            eprintln!(
                "joint-emulator {}: injected restart at cycle {}: instance id {:016x}",
                spec.name, f.header.cycle, renewed.instance_id
            );
        }
        if let Some(f) = newest {
            let arrived = wait::monotonic_ns();
            waiter.answered(&f.header);
            while let Ok(Some(p)) = phys_sub.receive() {
                joint.mate_state(p.payload());
            }
            if let Some((phys, mut reply)) = joint.on_frame(&f, arrived) {
                let _ = phys_pub.send_copy(phys);
                // Injected slow reply: the physics state (simulation channel) goes out on time,
                // only the bus reply is late, as with a drive whose answer misses the frame.
                if let Some(s) = slow
                    && s.covers(f.header.cycle)
                {
                    let base = if f.header.clock == rtmaster_shared::bus::ClockMode::Lockstep as u8
                    {
                        arrived
                    } else {
                        f.header.sync_time_ns
                    };
                    wait::sleep_until(base + s.delay_ns);
                }
                reply.reply_tx_ns = wait::monotonic_ns();
                let _ = replies.send_copy(reply);
                // Lockstep: the master waits for every reply; it needs the event only if it is not
                // polling its subscribers (docs/design.md, "Lockstep speed").
                if f.header.clock == rtmaster_shared::bus::ClockMode::Lockstep as u8
                    && bell.reply_needs_event()
                {
                    let _ = reply_notifier.notify();
                }
            }
        }
        if joint.drive.check_watchdog(wait::monotonic_ns()) {
            eprintln!(
                "joint-emulator {}: watchdog expired: torque off (SAFE-OP+ERR 0x001B)",
                spec.name
            );
        }
        while let Ok(Some(req)) = mailbox.receive() {
            let resp = if !joint.drive.al.mailbox_active() {
                MailboxResponse {
                    abort_code: mailbox_abort::DEVICE_STATE,
                    ..Default::default()
                }
            } else if req.payload().object == 1 {
                MailboxResponse {
                    abort_code: mailbox_abort::NONE,
                    _pad: 0,
                    identity,
                }
            } else {
                MailboxResponse {
                    abort_code: mailbox_abort::NO_OBJECT,
                    ..Default::default()
                }
            };
            let _ = req.send_copy(resp);
        }
    }
    eprintln!(
        "joint-emulator {}: stopping (frames found polling after the own timer: {}, woken by the \
         doorbell: {}, polling {:.1} µs per frame found)",
        spec.name,
        waiter.counts.polled,
        waiter.counts.rung,
        waiter.counts.polled_ns as f64 * 1e-3 / waiter.counts.polled.max(1) as f64
    );
    Ok(())
}
