//! The RT thread's iceoryx2 ports and the frame doorbell. Created on the RT thread itself (ipc
//! ports are !Send), all before the first cycle; the publishers' connections are established
//! before the loop too.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use rtmaster_shared::bus::doorbell::Doorbell;
use rtmaster_shared::bus::services::{self, Event, Pubsub, Role};
use rtmaster_shared::bus::{JointReply, LegFrame, PhysicsState, ServiceNames};
use rtmaster_shared::config::Config;

pub struct Ports {
    pub frame_pubs: Vec<Publisher<ipc::Service, LegFrame, ()>>,
    /// Wakes a leg's joints after its frame: one futex word per leg, a system call only when a
    /// joint sleeps (iceoryx2's event sent one datagram per joint; docs/performance.md).
    pub doorbell: Doorbell,
    pub reply_subs: Vec<Subscriber<ipc::Service, JointReply, ()>>,
    pub reply_listener: Listener<ipc::Service>,
    pub reply_fd: i32,
    // The services live as long as these factories (the physics one only for the joints).
    _frames: Vec<Pubsub<LegFrame>>,
    _replies: Vec<Pubsub<JointReply>>,
    _reply_event: Event,
    _physics: Vec<Pubsub<PhysicsState>>,
    _node: Node<ipc::Service>,
}

fn err(what: &str, e: &dyn std::fmt::Debug) -> String {
    format!("cannot create {what}: {e:?}")
}

impl Ports {
    pub fn create(cfg: &Config) -> Result<Ports, String> {
        let names = ServiceNames::from_config(cfg);
        let node = services::node(&names.master_node())?;
        let doorbell = Doorbell::create(&cfg.bus.service_prefix)?;
        let mut frames = Vec::new();
        let mut physics = Vec::new();
        let mut frame_pubs = Vec::new();
        for leg in &cfg.legs {
            let f = services::leg_frame(&node, &names.leg_frame(&leg.name), Role::Owner)?;
            physics.push(services::leg_physics(
                &node,
                &names.leg_physics(&leg.name),
                Role::Owner,
            )?);
            frame_pubs.push(
                f.publisher_builder()
                    .create()
                    .map_err(|x| err("frame publisher", &x))?,
            );
            frames.push(f);
        }
        let mut replies = Vec::new();
        let mut reply_subs = Vec::new();
        for joint in cfg.joint_names() {
            let r = services::joint_reply(&node, &names.joint_reply(joint), Role::Owner)?;
            reply_subs.push(
                r.subscriber_builder()
                    .create()
                    .map_err(|x| err("reply subscriber", &x))?,
            );
            replies.push(r);
        }
        let reply_event = services::wake_event(&node, &names.reply_event(), Role::Owner)?;
        let reply_listener = reply_event
            .listener_builder()
            .create()
            .map_err(|x| err("reply listener", &x))?;
        // SAFETY: only polled; the listener lives as long as `Ports`.
        let reply_fd = unsafe { reply_listener.file_descriptor().native_handle() };
        Ok(Ports {
            frame_pubs,
            doorbell,
            reply_subs,
            reply_listener,
            reply_fd,
            _frames: frames,
            _replies: replies,
            _reply_event: reply_event,
            _physics: physics,
            _node: node,
        })
    }

    /// Connect to every subscriber present now, so the first send does not map segments mid-cycle.
    pub fn update_connections(&self) {
        for p in &self.frame_pubs {
            let _ = p.update_connections();
        }
    }

    /// Publish one leg's frame and wake its joints.
    pub fn send_frame(&self, leg: usize, frame: &LegFrame) -> bool {
        let sent = match self.frame_pubs[leg].loan_uninit() {
            Ok(s) => s.write_payload(*frame).send().is_ok(),
            Err(_) => false,
        };
        self.doorbell.ring(leg);
        sent
    }
}
