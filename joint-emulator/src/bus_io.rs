//! The emulator's ports and its loop: sleep on the leg's doorbell, answer, repeat.

use crate::joint::Joint;
use crate::wake::{FrameWait, WakeMode};
use crate::{JointSpec, SlowReply};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rtmaster_shared::bus::doorbell::{Doorbell, Rung};
use rtmaster_shared::bus::services::{self, Event, Pubsub, ReqRes, Role};
use rtmaster_shared::bus::wait;
use rtmaster_shared::bus::{
    ClockMode, Identity, JointReply, LegFrame, MailboxRequest, MailboxResponse, PhysicsState,
    ServiceNames, mailbox_abort,
};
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

/// The master's services this joint uses, as the master created them.
struct Services {
    frame: Pubsub<LegFrame>,
    reply: Pubsub<JointReply>,
    reply_event: Event,
    physics: Pubsub<PhysicsState>,
    mailbox: ReqRes<MailboxRequest, MailboxResponse>,
}

impl Services {
    /// Waits for each service (and the doorbell) until the master has created it.
    fn wait(
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        cfg: &Config,
        spec: &JointSpec,
    ) -> Result<(Services, Doorbell), String> {
        let leg = &cfg.legs[spec.leg].name;
        let frame = wait_for("the leg frame service", || {
            services::leg_frame(node, &names.leg_frame(leg), Role::User)
        })?;
        let bell = wait_for("the frame doorbell", || {
            Doorbell::open(&cfg.bus.service_prefix)
        })?;
        let reply = wait_for("the reply service", || {
            services::joint_reply(node, &names.joint_reply(&spec.name), Role::User)
        })?;
        let reply_event = wait_for("the reply event", || {
            services::wake_event(node, &names.reply_event(), Role::User)
        })?;
        let physics = wait_for("the physics service", || {
            services::leg_physics(node, &names.leg_physics(leg), Role::User)
        })?;
        let mailbox = wait_for("the mailbox", || {
            services::mailbox(node, &names.joint_mailbox(&spec.name), Role::User)
        })?;
        let found = Services {
            frame,
            reply,
            reply_event,
            physics,
            mailbox,
        };
        Ok((found, bell))
    }
}

/// A port the builder made, or why not.
fn created<T>(what: &str, made: Result<T, impl std::fmt::Debug>) -> Result<T, String> {
    made.map_err(|e| format!("cannot create {what}: {e:?}"))
}

/// The joint's ports and the leg's doorbell; the services and the node they live by are dropped
/// after them (the fields' order).
struct Ports {
    mailbox: Server<ipc::Service, MailboxRequest, (), MailboxResponse, ()>,
    phys_sub: Subscriber<ipc::Service, PhysicsState, ()>,
    phys_pub: Publisher<ipc::Service, PhysicsState, ()>,
    reply_notifier: Notifier<ipc::Service>,
    replies: Publisher<ipc::Service, JointReply, ()>,
    frames: Subscriber<ipc::Service, LegFrame, ()>,
    bell: Doorbell,
    _services: Services,
    _node: Node<ipc::Service>,
}

impl Ports {
    fn open(cfg: &Config, spec: &JointSpec) -> Result<Ports, String> {
        let names = ServiceNames::from_config(cfg);
        let node = services::node(&names.joint_node(&spec.name))?;
        let (svc, bell) = Services::wait(&node, &names, cfg, spec)?;
        let frames = created("frame subscriber", svc.frame.subscriber_builder().create())?;
        let replies = created("reply publisher", svc.reply.publisher_builder().create())?;
        let reply_notifier = created(
            "reply notifier",
            svc.reply_event.notifier_builder().create(),
        )?;
        let phys_pub = created(
            "physics publisher",
            svc.physics.publisher_builder().create(),
        )?;
        let phys_sub = created(
            "physics subscriber",
            svc.physics.subscriber_builder().create(),
        )?;
        let mailbox = created("mailbox server", svc.mailbox.server_builder().create())?;
        Ok(Ports {
            mailbox,
            phys_sub,
            phys_pub,
            reply_notifier,
            replies,
            frames,
            bell,
            _services: svc,
            _node: node,
        })
    }
}

/// One joint on the bus: its ports, its state, and what is injected into it.
struct Emulator<'a> {
    cfg: &'a Config,
    spec: &'a JointSpec,
    ports: Ports,
    joint: Joint,
    identity: Identity,
    waiter: FrameWait,
    slow: Option<SlowReply>,
    restart_at: Option<u64>,
}

/// Opens the joint's ports (waiting for the master's services), then answers frames and the
/// mailbox until a stop is requested.
pub fn serve(cfg: &Config, spec: &JointSpec, inject: Injections) -> Result<(), String> {
    let ports = Ports::open(cfg, spec)?;
    let identity = Identity {
        instance_id: spec.instance_id,
        ..Identity::expected(cfg, &spec.name).ok_or("joint not in configuration")?
    };
    let joint = Joint::new(cfg, spec);
    let waiter = FrameWait::from_env()?;
    let mut em = Emulator {
        cfg,
        spec,
        ports,
        joint,
        identity,
        waiter,
        slow: inject.slow,
        restart_at: inject.restart_at,
    };
    em.say_ready();
    em.run();
    em.say_stopping();
    Ok(())
}

impl Emulator<'_> {
    fn say_ready(&self) {
        eprintln!(
            "joint-emulator {}: ready (leg {}, slot {}, bus index {}, wakes {})",
            self.spec.name,
            self.cfg.legs[self.spec.leg].name,
            self.spec.in_leg,
            self.spec.bus_index,
            match self.waiter.mode() {
                WakeMode::Sync => "at each frame's sync instant, doorbell after a stall",
                WakeMode::Doorbell => "by the doorbell",
            }
        );
    }

    /// The cyclic loop, until a stop is requested: wait, answer the newest frame, watch the
    /// watchdog, serve the mailbox.
    fn run(&mut self) {
        // The ring count read before each look at the frames: a frame published after the look
        // rings past it, so the wait returns at once instead of sleeping through it.
        let mut seen = self.ports.bell.seq(self.spec.leg);
        while !signals::stop_requested() {
            self.wait_for_frame(seen);
            seen = self.ports.bell.seq(self.spec.leg);
            if let Some(f) = self.newest_frame() {
                self.restart_if_due(&f);
                self.answer(&f);
            }
            self.check_watchdog();
            self.serve_mailbox();
        }
    }

    /// Sleeps until the leg's doorbell rings past `seen`, the watchdog is due, or at most
    /// [`IDLE_WAIT_NS`].
    fn wait_for_frame(&mut self, seen: u32) {
        let now = wait::monotonic_ns();
        let timeout = self
            .joint
            .drive
            .watchdog_remaining_ns(now)
            .map_or(IDLE_WAIT_NS, |r| r.clamp(1, IDLE_WAIT_NS));
        let bell = &mut self.ports.bell;
        if self.waiter.wait(bell, self.spec.leg, seen, timeout) == Rung::TimedOut
            && !bell.is_current()
        {
            // The master that made the page is gone; a new one rings another (it may not exist yet).
            if let Ok(b) = Doorbell::open(&self.cfg.bus.service_prefix) {
                *bell = b;
            }
        }
    }

    /// The newest waiting frame this drive accepts.
    fn newest_frame(&mut self) -> Option<LegFrame> {
        let mut newest = None;
        while let Ok(Some(s)) = self.ports.frames.receive() {
            let f = *s.payload();
            // A frame this drive refuses (another publisher's, stale, malformed, ...) must not hide
            // a valid one read in the same wake-up: count it now (no state change), keep the newest
            // acceptable one.
            if self
                .joint
                .drive
                .validate(&f.header, &f.joints[self.spec.in_leg])
                .is_err()
            {
                let _ = self.joint.on_frame(&f, wait::monotonic_ns());
                continue;
            }
            newest = Some(f);
        }
        newest
    }

    /// The injected restart, once, at the first frame of its cycle or later: as a new process
    /// would be, power-on state and its own instance id.
    fn restart_if_due(&mut self, f: &LegFrame) {
        let Some(at) = self.restart_at else {
            return;
        };
        if f.header.cycle < at {
            return;
        }
        self.restart_at = None;
        let renewed = JointSpec {
            instance_id: crate::new_instance_id(),
            name: self.spec.name.clone(),
            ..*self.spec
        };
        self.joint = Joint::new(self.cfg, &renewed);
        self.identity.instance_id = renewed.instance_id;
        eprintln!(
            "joint-emulator {}: injected restart at cycle {}: instance id {:016x}",
            self.spec.name, f.header.cycle, renewed.instance_id
        );
    }

    /// The mates' physics states taken in, then this joint's step on `f`: its own physics state
    /// published and its reply sent (late if a slow reply is injected for this cycle).
    fn answer(&mut self, f: &LegFrame) {
        let arrived = wait::monotonic_ns();
        self.waiter.answered(&f.header);
        while let Ok(Some(p)) = self.ports.phys_sub.receive() {
            self.joint.mate_state(p.payload());
        }
        let Some((phys, mut reply)) = self.joint.on_frame(f, arrived) else {
            return;
        };
        let _ = self.ports.phys_pub.send_copy(phys);
        let lockstep = f.header.clock == ClockMode::Lockstep as u8;
        // Injected slow reply: the physics state (simulation channel) goes out on time, only the
        // bus reply is late, as with a drive whose answer misses the frame.
        if let Some(s) = self.slow
            && s.covers(f.header.cycle)
        {
            let base = if lockstep {
                arrived
            } else {
                f.header.sync_time_ns
            };
            wait::sleep_until(base + s.delay_ns);
        }
        reply.reply_tx_ns = wait::monotonic_ns();
        let _ = self.ports.replies.send_copy(reply);
        // Lockstep: the master waits for every reply; it needs the event only if it is not
        // polling its subscribers (docs/design.md, "Lockstep speed").
        if lockstep && self.ports.bell.reply_needs_event() {
            let _ = self.ports.reply_notifier.notify();
        }
    }

    fn check_watchdog(&mut self) {
        if self.joint.drive.check_watchdog(wait::monotonic_ns()) {
            eprintln!(
                "joint-emulator {}: watchdog expired: torque off (SAFE-OP+ERR 0x001B)",
                self.spec.name
            );
        }
    }

    /// Answers every waiting mailbox request.
    fn serve_mailbox(&mut self) {
        while let Ok(Some(req)) = self.ports.mailbox.receive() {
            let active = self.joint.drive.al.mailbox_active();
            let resp = mailbox_response(active, req.payload(), self.identity);
            let _ = req.send_copy(resp);
        }
    }

    fn say_stopping(&self) {
        let c = &self.waiter.counts;
        eprintln!(
            "joint-emulator {}: stopping (frames found polling after the own timer: {}, woken by \
             the doorbell: {}, polling {:.1} µs per frame found)",
            self.spec.name,
            c.polled,
            c.rung,
            c.polled_ns as f64 * 1e-3 / c.polled.max(1) as f64
        );
    }
}

/// The identity (object 1, `MAILBOX_READ_IDENTITY`) while the mailbox is active (PRE-OP and
/// beyond), an abort for anything else.
fn mailbox_response(active: bool, req: &MailboxRequest, identity: Identity) -> MailboxResponse {
    if !active {
        MailboxResponse {
            abort_code: mailbox_abort::DEVICE_STATE,
            ..Default::default()
        }
    } else if req.object == 1 {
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
    }
}
