//! Opening the bus services with one set of settings for both sides.
//!
//! The master creates (or, after a crash, re-opens the leftovers); joints and tools only open. Both go
//! through these functions, so sizes, buffers and overflow policy cannot disagree.

use super::shm_access;
use crate::config::MAX_JOINTS;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe, request_response};
use rtmaster_protocol::{
    JointReply, LegFrame, MailboxRequest, MailboxResponse, PhysicsState, StatusReply, StatusRequest,
};

pub type Pubsub<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
pub type Event = event::PortFactory<ipc::Service>;
pub type ReqRes<Q, R> = request_response::PortFactory<ipc::Service, Q, (), R, ()>;

/// Who opens a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The master: creates the service or opens what a crashed predecessor left.
    Owner,
    /// A joint or a tool: the service must exist already.
    User,
}

/// Spare port slots: a restarted process can connect before its dead predecessor is cleaned up.
const SPARE: usize = 2;

fn service_name(name: &str) -> Result<ServiceName, String> {
    ServiceName::new(name).map_err(|e| format!("invalid service name {name:?}: {e:?}"))
}

/// A node with our signal policy (signals belong to the process), quiet iceoryx2 logging and
/// rtmaster's own iceoryx2 file prefix, whose one world-writable file is made owner-only
/// ([`shm_access`](super::shm_access)).
pub fn node(name: &str) -> Result<Node<ipc::Service>, String> {
    set_log_level(LogLevel::Error);
    let node_name =
        NodeName::new(name).map_err(|e| format!("invalid node name {name:?}: {e:?}"))?;
    let shm = std::path::Path::new(shm_access::SHM_DIR);
    shm_access::refuse_foreign_segments(shm)?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&shm_access::iceoryx2_config()?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("cannot create iceoryx2 node {name}: {e:?}"))?;
    shm_access::make_segments_owner_only(shm)?;
    // Ports of processes that died (SIGKILL) would otherwise occupy the slots below.
    node.try_cleanup_dead_nodes();
    Ok(node)
}

/// True if opening a service failed only because the master has not created it yet, is creating
/// or removing it, or left it corrupted in a crash (its next start re-creates it), or a signal
/// interrupted the call: worth retrying. Anything else (permissions, incompatible types from another
/// build, an internal failure such as a descriptor limit) will not go away by waiting.
pub fn is_not_created_yet(open_error: &str) -> bool {
    [
        "DoesNotExist",
        "HangsInCreation",
        "IsMarkedForDestruction",
        "ServiceInCorruptedState",
        "Interrupt",
    ]
    .iter()
    .any(|k| open_error.ends_with(k))
}

macro_rules! finish {
    ($builder:expr, $role:expr, $name:expr) => {
        match $role {
            Role::Owner => $builder
                .open_or_create()
                .map_err(|e| format!("cannot create service {}: {e:?}", $name)),
            Role::User => $builder
                .open()
                .map_err(|e| format!("cannot open service {}: {e:?}", $name)),
        }
    };
}

/// The master's frame for one leg: one publisher, the leg's joints subscribe.
pub fn leg_frame(
    node: &Node<ipc::Service>,
    name: &str,
    role: Role,
) -> Result<Pubsub<LegFrame>, String> {
    let b = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<LegFrame>()
        .max_publishers(1 + SPARE)
        .max_subscribers(3 + SPARE)
        .history_size(0)
        .subscriber_max_buffer_size(2)
        .enable_safe_overflow(true);
    finish!(b, role, name)
}

/// One joint's reply: the joint publishes, the master subscribes.
pub fn joint_reply(
    node: &Node<ipc::Service>,
    name: &str,
    role: Role,
) -> Result<Pubsub<JointReply>, String> {
    let b = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<JointReply>()
        .max_publishers(1 + SPARE)
        .max_subscribers(1 + SPARE)
        .history_size(0)
        .subscriber_max_buffer_size(2)
        .enable_safe_overflow(true);
    finish!(b, role, name)
}

/// The leg's physics exchange: every joint of the leg publishes its own state and reads the others'.
pub fn leg_physics(
    node: &Node<ipc::Service>,
    name: &str,
    role: Role,
) -> Result<Pubsub<PhysicsState>, String> {
    let b = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<PhysicsState>()
        .max_publishers(3 + SPARE)
        .max_subscribers(3 + SPARE)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .enable_safe_overflow(true);
    finish!(b, role, name)
}

/// Wake-up events (frame → joints of a leg, reply → master).
pub fn wake_event(node: &Node<ipc::Service>, name: &str, role: Role) -> Result<Event, String> {
    let b = node
        .service_builder(&service_name(name)?)
        .event()
        .max_notifiers(MAX_JOINTS + SPARE)
        .max_listeners(3 + SPARE)
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event();
    finish!(b, role, name)
}

pub fn mailbox(
    node: &Node<ipc::Service>,
    name: &str,
    role: Role,
) -> Result<ReqRes<MailboxRequest, MailboxResponse>, String> {
    let b = node
        .service_builder(&service_name(name)?)
        .request_response::<MailboxRequest, MailboxResponse>()
        .max_servers(1 + SPARE)
        .max_clients(1 + SPARE)
        .max_active_requests_per_client(2);
    finish!(b, role, name)
}

/// The daemon's status service. `exclusive` (the daemon itself) fails if another daemon holds it:
/// that is the lock against two masters on one prefix.
pub fn master_status(
    node: &Node<ipc::Service>,
    name: &str,
    exclusive: bool,
) -> Result<ReqRes<StatusRequest, StatusReply>, String> {
    let b = node
        .service_builder(&service_name(name)?)
        .request_response::<StatusRequest, StatusReply>()
        .max_servers(1)
        .max_clients(8)
        .max_active_requests_per_client(2);
    if exclusive {
        b.create()
            .map_err(|e| format!("cannot create service {name}: {e:?}"))
    } else {
        b.open()
            .map_err(|e| format!("cannot open service {name}: {e:?}"))
    }
}
