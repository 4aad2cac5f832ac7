//! The subset of the Foxglove WebSocket protocol (`foxglove.websocket.v1`, as spoken by the
//! Foxglove app and `@foxglove/ws-protocol`) that a read-only live feed needs: the server's
//! `serverInfo`, `advertise` and `status` (JSON text), the clients' `subscribe` and `unsubscribe`,
//! and the binary `messageData` frame. Pure: no I/O, so it is unit-tested byte for byte.

use rtmaster_shared::topics::{self, TOPICS};
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// The WebSocket subprotocol a client must offer.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Binary opcode of a message frame (server → client).
pub const OP_MESSAGE_DATA: u8 = 0x01;
/// Bytes before the payload of a message frame: opcode, subscription id (u32), time (u64).
pub const MESSAGE_HEADER_BYTES: usize = 1 + 4 + 8;

/// Channel id of the topic at `index` in [`TOPICS`] (ids start at 1).
pub fn channel_id(index: usize) -> u32 {
    index as u32 + 1
}

/// The topic index of a channel id, if it is one of ours.
pub fn topic_of_channel(id: u64) -> Option<usize> {
    let i = usize::try_from(id).ok()?.checked_sub(1)?;
    (i < topics::COUNT).then_some(i)
}

pub fn server_info(name: &str, session_id: &str, metadata: &BTreeMap<String, String>) -> String {
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": metadata,
        "sessionId": session_id,
    })
    .to_string()
}

/// Every logged topic, with the same ros2msg schema text and `cdr` encoding as the MCAP files.
pub fn advertise() -> String {
    let channels: Vec<Value> = TOPICS
        .iter()
        .enumerate()
        .map(|(i, t)| {
            json!({
                "id": channel_id(i),
                "topic": t.name,
                "encoding": t.message_encoding,
                "schemaName": t.schema_name(),
                "schema": t.schema_text(),
                "schemaEncoding": t.schema_encoding,
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels }).to_string()
}

/// `level`: 0 info, 1 warning, 2 error.
pub fn status(level: u8, message: &str, id: &str) -> String {
    json!({ "op": "status", "level": level, "message": message, "id": id }).to_string()
}

/// The message frame: opcode, subscription id, receive time (the log's `log_time`), payload.
pub fn message_data(out: &mut Vec<u8>, subscription_id: u32, stamp_ns: u64, payload: &[u8]) {
    out.clear();
    out.reserve(MESSAGE_HEADER_BYTES + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription_id.to_le_bytes());
    out.extend_from_slice(&stamp_ns.to_le_bytes());
    out.extend_from_slice(payload);
}

/// What a client asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// (subscription id, topic index) pairs; unknown channels are reported in `rejected`.
    Subscribe {
        subscriptions: Vec<(u32, usize)>,
        rejected: Vec<u64>,
    },
    Unsubscribe(Vec<u32>),
    /// Another operation (client publishing, parameters, services): this server offers none.
    Unsupported(String),
}

/// Parses a client's text message; `Err` names what is wrong with it.
pub fn parse_request(text: &str) -> Result<Request, String> {
    let v: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let op = v["op"].as_str().ok_or("no \"op\" field")?;
    let u32_of = |x: &Value, what: &str| {
        x.as_u64()
            .and_then(|n| u32::try_from(n).ok())
            .ok_or(format!("{op}: {what} is not a 32-bit unsigned integer"))
    };
    match op {
        "subscribe" => {
            let list = v["subscriptions"]
                .as_array()
                .ok_or("subscribe: no \"subscriptions\" array")?;
            let (mut subscriptions, mut rejected) = (Vec::new(), Vec::new());
            for s in list {
                let id = u32_of(&s["id"], "id")?;
                let channel = s["channelId"]
                    .as_u64()
                    .ok_or("subscribe: channelId is not an integer")?;
                match topic_of_channel(channel) {
                    Some(t) => subscriptions.push((id, t)),
                    None => rejected.push(channel),
                }
            }
            Ok(Request::Subscribe {
                subscriptions,
                rejected,
            })
        }
        "unsubscribe" => {
            let list = v["subscriptionIds"]
                .as_array()
                .ok_or("unsubscribe: no \"subscriptionIds\" array")?;
            let ids = list
                .iter()
                .map(|x| u32_of(x, "a subscription id"))
                .collect::<Result<_, _>>()?;
            Ok(Request::Unsubscribe(ids))
        }
        other => Ok(Request::Unsupported(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::cdr::schema::{self, topic};
    use rtmaster_shared::topics::index;

    #[test]
    fn advertises_every_logged_topic_with_the_logs_schema() {
        let v: Value = serde_json::from_str(&advertise()).unwrap();
        assert_eq!(v["op"], "advertise");
        let ch = v["channels"].as_array().unwrap();
        assert_eq!(ch.len(), topics::COUNT);
        let c = &ch[index::CONTROLLER_STATE];
        assert_eq!(c["topic"], topic::CONTROLLER_STATE);
        assert_eq!(c["encoding"], "cdr");
        assert_eq!(c["schemaEncoding"], "ros2msg");
        assert_eq!(c["schemaName"], "rtmaster_msgs/msg/ControllerState");
        assert_eq!(c["schema"], schema::CONTROLLER_STATE.schema_text());
        assert_eq!(c["id"], channel_id(index::CONTROLLER_STATE));
    }

    #[test]
    fn message_frames_are_opcode_subscription_time_payload_little_endian() {
        let mut out = vec![9; 3];
        message_data(&mut out, 0x0102_0304, 0x1122_3344_5566_7788, &[0xAA, 0xBB]);
        assert_eq!(
            out,
            [
                0x01, 0x04, 0x03, 0x02, 0x01, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, 0xAA,
                0xBB
            ]
        );
    }

    #[test]
    fn parses_subscriptions_and_names_what_is_wrong() {
        let r = parse_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":2},{"id":8,"channelId":99}]}"#,
        )
        .unwrap();
        assert_eq!(
            r,
            Request::Subscribe {
                subscriptions: vec![(7, 1)],
                rejected: vec![99]
            }
        );
        assert_eq!(
            parse_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#).unwrap(),
            Request::Unsubscribe(vec![7])
        );
        assert_eq!(
            parse_request(r#"{"op":"getParameters","parameterNames":[]}"#).unwrap(),
            Request::Unsupported("getParameters".into())
        );
        let e = parse_request(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]}"#)
            .unwrap_err();
        assert!(e.contains("id"), "{e}");
        assert!(parse_request("{").unwrap_err().contains("not JSON"));
        assert_eq!(topic_of_channel(0), None);
    }
}
