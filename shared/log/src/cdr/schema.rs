//! ros2msg schema texts: the top-level definition, then every nested type after a line of 80 `=`
//! and a `MSG: pkg/Type` line, as rosbag2 writes them.

pub const ENCODING: &str = "ros2msg";
pub const MESSAGE_ENCODING: &str = "cdr";

/// The custom definitions, shipped as the ROS 2 interface package `rtmaster_msgs` (`msg/`) for ROS
/// users to build; embedded so the two can't drift.
pub const CONTROLLER_STATE_MSG: &str = include_str!("../../../../msg/msg/ControllerState.msg");
pub const CYCLE_TIMING_MSG: &str = include_str!("../../../../msg/msg/CycleTiming.msg");

const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";
const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const JOINT_STATE_MSG: &str = "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n";
const DIAGNOSTIC_ARRAY_MSG: &str = "std_msgs/Header header\nDiagnosticStatus[] status\n";
const DIAGNOSTIC_STATUS_MSG: &str = "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n";
const KEY_VALUE_MSG: &str = "string key\nstring value\n";
const LOG_MSG: &str = "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n\nbuiltin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n";

/// One logged message type: its ROS name and full schema text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageType {
    pub name: &'static str,
    top: &'static str,
    nested: &'static [(&'static str, &'static str)],
}

impl MessageType {
    /// The schema record's data: the definition followed by every dependency.
    pub fn schema_text(&self) -> String {
        let mut text = self.top.to_string();
        for (name, body) in self.nested {
            text.push_str(&"=".repeat(80));
            text.push_str("\nMSG: ");
            text.push_str(name);
            text.push('\n');
            text.push_str(body);
        }
        text
    }
}

const STAMPED: &[(&str, &str)] = &[
    ("std_msgs/Header", HEADER_MSG),
    ("builtin_interfaces/Time", TIME_MSG),
];

pub const JOINT_STATE: MessageType = MessageType {
    name: "sensor_msgs/msg/JointState",
    top: JOINT_STATE_MSG,
    nested: STAMPED,
};
pub const CONTROLLER_STATE: MessageType = MessageType {
    name: "rtmaster_msgs/msg/ControllerState",
    top: CONTROLLER_STATE_MSG,
    nested: STAMPED,
};
pub const CYCLE_TIMING: MessageType = MessageType {
    name: "rtmaster_msgs/msg/CycleTiming",
    top: CYCLE_TIMING_MSG,
    nested: STAMPED,
};
pub const DIAGNOSTIC_ARRAY: MessageType = MessageType {
    name: "diagnostic_msgs/msg/DiagnosticArray",
    top: DIAGNOSTIC_ARRAY_MSG,
    nested: &[
        ("std_msgs/Header", HEADER_MSG),
        ("builtin_interfaces/Time", TIME_MSG),
        ("diagnostic_msgs/DiagnosticStatus", DIAGNOSTIC_STATUS_MSG),
        ("diagnostic_msgs/KeyValue", KEY_VALUE_MSG),
    ],
};
pub const LOG: MessageType = MessageType {
    name: "rcl_interfaces/msg/Log",
    top: LOG_MSG,
    nested: &[("builtin_interfaces/Time", TIME_MSG)],
};

/// Topic names; the table of what each carries is [`crate::topics::TOPICS`].
pub mod topic {
    pub const JOINT_STATES: &str = "/joint_states";
    pub const CONTROLLER_STATE: &str = "/rtmaster/controller_state";
    pub const CYCLE_TIMING: &str = "/rtmaster/cycle_timing";
    pub const DIAGNOSTICS: &str = "/diagnostics";
    pub const ROSOUT: &str = "/rosout";
}
