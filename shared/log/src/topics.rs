//! The one table of logged topics: for each, its name, its message type (schema name and text),
//! its encodings, the encoder the logger calls and the decoder `inspect` calls.
//!
//! Everything that lists topics iterates [`TOPICS`]: the logger (which messages it writes per
//! cycle, per event and per diagnostics period, and the MCAP channels it declares), the live view
//! (what it advertises), the rosbag2 `metadata.yaml` writer, `inspect` (decoding, CSV) and
//! `recover` (rebuilding a lost channel definition). Adding a topic is one entry here plus its
//! message type: a schema in [`schema`], an encoder in [`encode`], a decoder and a [`Msg`] variant
//! in [`decode`].

use crate::cdr::decode::{self, Msg};
use crate::cdr::encode::{self, DiagnosticStatus, LogEntry};
use crate::cdr::schema::{self, MessageType, topic};
use crate::cdr::{CdrError, CdrWriter};
use crate::record::CycleRecord;

/// What a per-cycle encoder needs besides the record: facts fixed for the whole run.
#[derive(Debug, Clone, Copy)]
pub struct CycleContext<'a> {
    /// Joint names in bus order (the `joints` metadata key).
    pub joint_names: &'a [String],
}

/// How the logger produces a topic's messages, with the encoder it calls.
#[derive(Debug, Clone, Copy)]
pub enum Encoder {
    /// One message per cycle record, stamped with the cycle's scheduled time; the message's
    /// `sequence` is the cycle number.
    Cycle(fn(&mut CdrWriter, u64, &CycleContext<'_>, &CycleRecord)),
    /// One message per event the logger renders as text (`/rosout`).
    Event(fn(&mut CdrWriter, u64, &LogEntry<'_>)),
    /// One message per diagnostics period, from the statuses the logger computes.
    Diagnostics(fn(&mut CdrWriter, u64, &[DiagnosticStatus<'_>])),
}

/// One logged topic.
#[derive(Debug, Clone, Copy)]
pub struct Topic {
    pub name: &'static str,
    pub message_type: &'static MessageType,
    /// MCAP schema encoding of [`MessageType::schema_text`].
    pub schema_encoding: &'static str,
    /// MCAP message encoding of the encoded bytes.
    pub message_encoding: &'static str,
    pub encoder: Encoder,
    pub decoder: fn(&[u8]) -> Result<Msg, CdrError>,
}

impl Topic {
    /// The schema's name, e.g. `sensor_msgs/msg/JointState`.
    pub fn schema_name(&self) -> &'static str {
        self.message_type.name
    }

    /// The schema record's data.
    pub fn schema_text(&self) -> String {
        self.message_type.schema_text()
    }

    /// One message per cycle.
    pub fn per_cycle(&self) -> bool {
        matches!(self.encoder, Encoder::Cycle(_))
    }

    pub fn decode(&self, data: &[u8]) -> Result<Msg, CdrError> {
        (self.decoder)(data)
    }
}

/// Every logged topic, in the order the logger declares their channels (MCAP channel id = index
/// + 1, which `recover` relies on to rebuild a lost definition).
pub const TOPICS: [Topic; 5] = [
    Topic {
        name: topic::JOINT_STATES,
        message_type: &schema::JOINT_STATE,
        schema_encoding: schema::ENCODING,
        message_encoding: schema::MESSAGE_ENCODING,
        encoder: Encoder::Cycle(|w, stamp, c, rec| {
            encode::joint_state(w, stamp, c.joint_names, rec)
        }),
        decoder: |d| decode::joint_state(d).map(Msg::JointState),
    },
    Topic {
        name: topic::CONTROLLER_STATE,
        message_type: &schema::CONTROLLER_STATE,
        schema_encoding: schema::ENCODING,
        message_encoding: schema::MESSAGE_ENCODING,
        encoder: Encoder::Cycle(|w, stamp, _, rec| {
            encode::controller_state(w, stamp, encode::controller_name(rec.controller), rec)
        }),
        decoder: |d| decode::controller_state(d).map(|m| Msg::ControllerState(Box::new(m))),
    },
    Topic {
        name: topic::CYCLE_TIMING,
        message_type: &schema::CYCLE_TIMING,
        schema_encoding: schema::ENCODING,
        message_encoding: schema::MESSAGE_ENCODING,
        encoder: Encoder::Cycle(|w, stamp, _, rec| encode::cycle_timing(w, stamp, rec)),
        decoder: |d| decode::cycle_timing(d).map(Msg::CycleTiming),
    },
    Topic {
        name: topic::DIAGNOSTICS,
        message_type: &schema::DIAGNOSTIC_ARRAY,
        schema_encoding: schema::ENCODING,
        message_encoding: schema::MESSAGE_ENCODING,
        encoder: Encoder::Diagnostics(encode::diagnostic_array),
        decoder: |d| decode::diagnostic_array(d).map(Msg::Diagnostics),
    },
    Topic {
        name: topic::ROSOUT,
        message_type: &schema::LOG,
        schema_encoding: schema::ENCODING,
        message_encoding: schema::MESSAGE_ENCODING,
        encoder: Encoder::Event(encode::log),
        decoder: |d| decode::log(d).map(Msg::Rosout),
    },
];

/// Number of logged topics (sizes per-topic arrays).
pub const COUNT: usize = TOPICS.len();

/// Position in [`TOPICS`] of the topic named `name`; a compile error if there is none.
pub const fn position(name: &str) -> usize {
    let mut i = 0;
    while i < TOPICS.len() {
        if str_eq(TOPICS[i].name, name) {
            return i;
        }
        i += 1;
    }
    panic!("not a logged topic");
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Position of each topic in [`TOPICS`], found in the table at compile time.
pub mod index {
    use super::{position, topic};
    pub const JOINT_STATES: usize = position(topic::JOINT_STATES);
    pub const CONTROLLER_STATE: usize = position(topic::CONTROLLER_STATE);
    pub const CYCLE_TIMING: usize = position(topic::CYCLE_TIMING);
    pub const DIAGNOSTICS: usize = position(topic::DIAGNOSTICS);
    pub const ROSOUT: usize = position(topic::ROSOUT);
}

/// The topic named `name` and its index.
pub fn find(name: &str) -> Option<(usize, &'static Topic)> {
    TOPICS.iter().enumerate().find(|(_, t)| t.name == name)
}

/// `data` decoded as a message of topic `name`; `None` for a topic rtmaster does not log.
pub fn decode(name: &str, data: &[u8]) -> Option<Result<Msg, CdrError>> {
    find(name).map(|(_, t)| t.decode(data))
}

/// The topics with one message per cycle, with their indexes.
pub fn per_cycle() -> impl Iterator<Item = (usize, &'static Topic)> {
    TOPICS.iter().enumerate().filter(|(_, t)| t.per_cycle())
}

/// Names of every logged topic, in table order.
pub fn names() -> impl Iterator<Item = &'static str> {
    TOPICS.iter().map(|t| t.name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::JointCycle;

    #[test]
    fn every_encoder_round_trips_through_its_own_decoder() {
        let names: Vec<String> = (0..3).map(|i| format!("j{i}")).collect();
        let mut rec = CycleRecord {
            cycle: 7,
            scheduled_ns: 7_000_000,
            joint_count: 3,
            controller: 1,
            ..CycleRecord::default()
        };
        rec.joints[..3].fill(JointCycle {
            q_des_rad: 0.25,
            ..JointCycle::default()
        });
        let ctx = CycleContext {
            joint_names: &names,
        };
        let mut w = CdrWriter::default();
        for t in &TOPICS {
            match t.encoder {
                Encoder::Cycle(f) => f(&mut w, 5, &ctx, &rec),
                Encoder::Event(f) => f(
                    &mut w,
                    5,
                    &LogEntry {
                        level: 20,
                        name: "n",
                        msg: "m",
                        file: "",
                        function: "f",
                        line: 7,
                    },
                ),
                Encoder::Diagnostics(f) => f(&mut w, 5, &[]),
            }
            let m = t
                .decode(w.bytes())
                .unwrap_or_else(|e| panic!("{}: {e}", t.name));
            assert_eq!(m.stamp_ns(), 5, "{}", t.name);
            assert!(decode(t.name, w.bytes()).is_some_and(|m| m.is_ok()));
        }
        assert!(decode("/not_logged", &[]).is_none());
    }

    #[test]
    fn indexes_name_their_topics() {
        assert_eq!(TOPICS[index::JOINT_STATES].name, topic::JOINT_STATES);
        assert_eq!(
            TOPICS[index::CONTROLLER_STATE].name,
            topic::CONTROLLER_STATE
        );
        assert_eq!(TOPICS[index::CYCLE_TIMING].name, topic::CYCLE_TIMING);
        assert_eq!(TOPICS[index::DIAGNOSTICS].name, topic::DIAGNOSTICS);
        assert_eq!(TOPICS[index::ROSOUT].name, topic::ROSOUT);
        let per_cycle: Vec<&str> = per_cycle().map(|(_, t)| t.name).collect();
        assert_eq!(
            per_cycle,
            [
                topic::JOINT_STATES,
                topic::CONTROLLER_STATE,
                topic::CYCLE_TIMING
            ]
        );
        let mut seen: Vec<&str> = names().collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), COUNT, "topic names are unique");
    }
}
