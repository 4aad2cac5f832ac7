//! The WebSocket server: one thread ("rtmaster-live", normal priority, on the housekeeping CPU
//! like the logger) running a single-threaded tokio runtime, one task per client.
//!
//! A client task sends `serverInfo` and `advertise`, applies the client's subscriptions, and on
//! every wake from the logger's feed sends what its queue holds as `messageData` frames. A client
//! that reads slower than the feed blocks only its own task; meanwhile its queue overflows and
//! the feed drops its oldest messages, counted as lost, which the task reports to that client as
//! a `status` warning (at most once per second) and the logger in `/diagnostics`.

use super::hub::{Client, Hub};
use super::protocol::{self, Request as ClientRequest};
use futures_util::{SinkExt, StreamExt};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};

/// A client that has not finished its WebSocket handshake by then is dropped.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a stop waits for the clients to receive their close frame.
const CLOSE_GRACE: Duration = Duration::from_secs(1);
/// At most this many clients at once; further connections are refused (each costs a queue).
pub const MAX_CLIENTS: usize = 16;

/// What every client task needs to know.
pub struct Context {
    pub hub: Arc<Hub>,
    pub server_info: String,
    pub advertise: String,
    pub queue_capacity: usize,
    /// The run's cycle rate, for `?max_rate_hz=`.
    pub rate_hz: f64,
}

/// Runs until [`Hub::stop`] is set and [`Hub::stopped`] notified.
pub async fn serve(listener: std::net::TcpListener, ctx: Arc<Context>) {
    let listener = match tokio::net::TcpListener::from_std(listener) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("rtmaster: live view stopped: {e}");
            return;
        }
    };
    let mut tasks = tokio::task::JoinSet::new();
    loop {
        tokio::select! {
            _ = ctx.hub.stopped.notified() => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, addr)) => {
                    tasks.spawn(client_task(stream, addr, ctx.clone()));
                }
                // EMFILE and the like: the next accept may succeed; do not spin.
                Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
            },
            // Reap finished tasks so the set does not grow with every visit.
            Some(_) = tasks.join_next(), if !tasks.is_empty() => {}
        }
    }
    for c in ctx.hub.clients() {
        c.wake.notify_one();
    }
    let _ = tokio::time::timeout(CLOSE_GRACE, async {
        while tasks.join_next().await.is_some() {}
    })
    .await;
}

/// The cycles to skip per cycle kept for a client that asked for at most `max_rate_hz`
/// (`ws://HOST:PORT/?max_rate_hz=50`); 1 (full rate) without, or for a bad value.
pub fn decimation(query: Option<&str>, rate_hz: f64) -> u64 {
    let Some(max) = query
        .into_iter()
        .flat_map(|q| q.split('&'))
        .find_map(|kv| kv.strip_prefix("max_rate_hz="))
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
    else {
        return 1;
    };
    (rate_hz / max).ceil().max(1.0) as u64
}

fn refuse(status: StatusCode, why: String) -> ErrorResponse {
    let mut r = ErrorResponse::new(Some(why));
    *r.status_mut() = status;
    r
}

async fn client_task(stream: TcpStream, addr: SocketAddr, ctx: Arc<Context>) {
    let _ = stream.set_nodelay(true);
    let full = ctx.hub.clients().len() >= MAX_CLIENTS;
    let mut query = None;
    let callback = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        if full {
            return Err(refuse(
                StatusCode::SERVICE_UNAVAILABLE,
                format!("rtmaster live view: already {MAX_CLIENTS} clients"),
            ));
        }
        let offered = req
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .any(|p| p.trim() == protocol::SUBPROTOCOL);
        if !offered {
            return Err(refuse(
                StatusCode::BAD_REQUEST,
                format!(
                    "rtmaster live view: the client must offer the WebSocket subprotocol {}",
                    protocol::SUBPROTOCOL
                ),
            ));
        }
        resp.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static(protocol::SUBPROTOCOL),
        );
        query = req.uri().query().map(str::to_string);
        Ok(resp)
    };
    let ws = match tokio::time::timeout(
        HANDSHAKE_TIMEOUT,
        tokio_tungstenite::accept_hdr_async(stream, callback),
    )
    .await
    {
        Ok(Ok(ws)) => ws,
        _ => return,
    };
    let client = Arc::new(Client::new(
        ctx.hub.next_client_id(),
        addr,
        ctx.queue_capacity,
        decimation(query.as_deref(), ctx.rate_hz),
    ));
    ctx.hub.add(client.clone());
    let _ = run_client(ws, &client, &ctx).await;
    ctx.hub.remove(client.id);
}

type Ws = tokio_tungstenite::WebSocketStream<TcpStream>;
type WsError = tokio_tungstenite::tungstenite::Error;

async fn run_client(ws: Ws, client: &Client, ctx: &Context) -> Result<(), WsError> {
    let (mut tx, mut rx) = ws.split();
    tx.send(Message::text(ctx.server_info.clone())).await?;
    tx.send(Message::text(ctx.advertise.clone())).await?;
    let mut reported_lost = 0;
    let mut last_report: Option<Instant> = None;
    loop {
        if ctx.hub.stop.load(Relaxed) {
            // The logger's last drain is in the queue: send it, then close.
            send_queued(&mut tx, client).await?;
            let _ = tx.send(Message::Close(None)).await;
            return Ok(());
        }
        tokio::select! {
            incoming = rx.next() => match incoming {
                Some(Ok(Message::Text(text))) => {
                    if let Some(reply) = apply(client, text.as_str()) {
                        tx.send(Message::text(reply)).await?;
                    }
                }
                Some(Ok(Message::Close(_))) | Some(Err(_)) | None => return Ok(()),
                // Pings are answered by tungstenite; binary (client publishing) is not offered.
                Some(Ok(_)) => {}
            },
            _ = client.wake.notified() => {
                send_queued(&mut tx, client).await?;
                let lost = client.lost.load(Relaxed);
                if lost > reported_lost && last_report.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                    reported_lost = lost;
                    last_report = Some(Instant::now());
                    let text = format!(
                        "rtmaster: this connection has lost {lost} messages so far: it reads \
                         slower than the feed and its queue of {} messages overflowed",
                        client.queue.capacity()
                    );
                    tx.send(Message::text(protocol::status(1, &text, "rtmaster-live-lost")))
                        .await?;
                }
            }
        }
    }
}

/// Sends everything the client's queue holds for its current subscriptions.
async fn send_queued(
    tx: &mut futures_util::stream::SplitSink<Ws, Message>,
    client: &Client,
) -> Result<(), WsError> {
    while let Some(m) = client.queue.pop() {
        let Some(subscription) = client.subscription(m.topic) else {
            continue;
        };
        let mut frame = Vec::new();
        protocol::message_data(&mut frame, subscription, m.stamp_ns, &m.data);
        tx.feed(Message::binary(frame)).await?;
        client.sent.fetch_add(1, Relaxed);
    }
    tx.flush().await
}

/// Applies a client's request; returns a `status` to send back, if any.
fn apply(client: &Client, text: &str) -> Option<String> {
    match protocol::parse_request(text) {
        Ok(ClientRequest::Subscribe {
            subscriptions,
            rejected,
        }) => {
            for (id, topic) in subscriptions {
                client.subscribe(topic, id);
            }
            (!rejected.is_empty()).then(|| {
                protocol::status(
                    2,
                    &format!("rtmaster: no channel with id {rejected:?}"),
                    "rtmaster-live-request",
                )
            })
        }
        Ok(ClientRequest::Unsubscribe(ids)) => {
            for id in ids {
                client.unsubscribe(id);
            }
            None
        }
        Ok(ClientRequest::Unsupported(op)) => Some(protocol::status(
            1,
            &format!("rtmaster: {op:?} is not supported: this live view only publishes"),
            "rtmaster-live-request",
        )),
        Err(e) => Some(protocol::status(
            2,
            &format!("rtmaster: bad request: {e}"),
            "rtmaster-live-request",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_rate_hz_sets_a_whole_decimation() {
        assert_eq!(decimation(None, 1000.0), 1);
        assert_eq!(decimation(Some("max_rate_hz=50"), 1000.0), 20);
        assert_eq!(decimation(Some("a=1&max_rate_hz=300"), 1000.0), 4);
        assert_eq!(decimation(Some("max_rate_hz=5000"), 1000.0), 1);
        assert_eq!(decimation(Some("max_rate_hz=-3"), 1000.0), 1);
        assert_eq!(decimation(Some("max_rate_hz=x"), 1000.0), 1);
    }
}
