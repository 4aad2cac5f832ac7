//! The live view: the log's own topics, ros2msg schemas and CDR bytes served over the Foxglove
//! WebSocket protocol while the run goes on (docs/live.md), so the Foxglove app (Open connection
//! → Foxglove WebSocket) plots a running daemon with the layout it uses for the files.
//!
//! Fed by the logger thread after it has taken the records off the RT queue and encoded them for
//! the file ([`Feed::publish`] gets the very bytes the file gets): the RT thread does nothing more
//! with a client connected than without. Each client has its own bounded queue; a slow or stalled
//! client loses its oldest messages, counted per client and shown in `/diagnostics`
//! (`rtmaster: live`), and never holds up the logger or another client.
//!
//! Why not the `foxglove` crate: its WebSocket server drops a slow client's oldest messages
//! without counting them anywhere a caller can read (its per-client outbox reports only a
//! throttled log line), and counted losses are a requirement here. The protocol subset a
//! read-only feed needs is small ([`protocol`]), so it is served with `tokio-tungstenite`.

mod hub;
pub mod protocol;
mod server;

pub use hub::{ClientStats, Feed, LiveTotals};

use hub::Hub;
use rtmaster_shared::config::LiveConfig;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::thread::JoinHandle;

/// The server thread; stopping it closes every connection.
#[derive(Debug)]
pub struct LiveServer {
    hub: Arc<Hub>,
    thread: Option<JoinHandle<()>>,
    pub local_addr: SocketAddr,
}

impl LiveServer {
    /// Sends every client a close frame (waiting at most a second for them) and ends the thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.hub.stop.store(true, Relaxed);
        self.hub.stopped.notify_one();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Binds `cfg.listen` now (so a taken port fails the start, naming the key) and starts the
/// server thread. `metadata` is the run's `rtmaster` record, sent in `serverInfo`.
pub fn start(
    cfg: &LiveConfig,
    session: &str,
    metadata: &BTreeMap<String, String>,
    period_ns: u64,
) -> Result<(LiveServer, Feed), String> {
    let listener = std::net::TcpListener::bind(&cfg.listen)
        .map_err(|e| format!("live.listen = {:?}: cannot listen: {e}", cfg.listen))?;
    let local_addr = listener
        .local_addr()
        .map_err(|e| format!("live.listen = {:?}: {e}", cfg.listen))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| format!("live.listen = {:?}: {e}", cfg.listen))?;
    let hub = Arc::new(Hub::default());
    let ctx = Arc::new(server::Context {
        hub: hub.clone(),
        server_info: protocol::server_info(&format!("rtmaster {session}"), session, metadata),
        advertise: protocol::advertise(),
        queue_capacity: cfg.client_queue_messages,
        rate_hz: if period_ns > 0 {
            1e9 / period_ns as f64
        } else {
            1000.0
        },
    });
    let thread = std::thread::Builder::new()
        .name("rtmaster-live".into())
        .spawn(move || {
            // Normal priority on the housekeeping CPU even if started from an RT thread.
            let request = rtmaster_shared::rt::RtRequest::housekeeping(0);
            for w in rtmaster_shared::rt::apply(&request).warnings {
                eprintln!("rtmaster: warning: live view thread setting refused: {w}");
            }
            match tokio::runtime::Builder::new_current_thread()
                .enable_io()
                .enable_time()
                .build()
            {
                Ok(rt) => rt.block_on(server::serve(listener, ctx)),
                Err(e) => eprintln!("rtmaster: live view stopped: no runtime: {e}"),
            }
        })
        .map_err(|e| format!("live view: spawn thread: {e}"))?;
    Ok((
        LiveServer {
            hub: hub.clone(),
            thread: Some(thread),
            local_addr,
        },
        Feed::new(hub),
    ))
}

/// The `rtmaster: live` status's level, message and key/values (docs/logging.md).
pub fn diagnostics(
    addr: SocketAddr,
    clients: &[ClientStats],
    totals: &LiveTotals,
    lost_before: u64,
    out: &mut Vec<(String, String)>,
) -> (u8, String) {
    out.clear();
    let mut kv = |k: &str, v: String| out.push((k.to_string(), v));
    kv("listen", format!("ws://{addr}"));
    kv("clients", totals.clients_now.to_string());
    kv("clients_total", totals.clients_total.to_string());
    kv("messages_sent_total", totals.sent.to_string());
    kv("messages_lost_total", totals.lost.to_string());
    for c in clients {
        kv(
            &format!("client_{}", c.id),
            format!(
                "{} sent {} lost {} queued {}/{}{}",
                c.addr,
                c.sent,
                c.lost,
                c.queued,
                c.capacity,
                if c.decimation > 1 {
                    format!(" every {}th cycle", c.decimation)
                } else {
                    String::new()
                }
            ),
        );
    }
    let new_losses = totals.lost.saturating_sub(lost_before);
    if new_losses > 0 {
        (
            1,
            format!("{new_losses} messages lost in the last second by clients reading too slowly"),
        )
    } else {
        (0, format!("{} clients", totals.clients_now))
    }
}
