//! Turns `EventRecord` codes into `/rosout` text, with a rate limit on deadline-miss floods.

use rtmaster_shared::record::{EventKind, EventLevel, EventRecord, NO_JOINT};

/// EtherCAT AL state name of a state code (low nibble; 0x10 is the error flag).
pub fn al_state_name(code: u8) -> String {
    let base = match code & 0x0f {
        1 => "INIT",
        2 => "PRE-OP",
        3 => "BOOT",
        4 => "SAFE-OP",
        8 => "OP",
        _ => return format!("state 0x{code:02x}"),
    };
    if code & 0x10 != 0 {
        format!("{base}+ERR")
    } else {
        base.to_string()
    }
}

/// The sentence shown in the Log panel; `joint_names` resolves the joint index.
pub fn render(ev: &EventRecord, joint_names: &[String]) -> String {
    let joint = if ev.joint == NO_JOINT {
        String::new()
    } else {
        joint_names
            .get(ev.joint as usize)
            .cloned()
            .unwrap_or_else(|| format!("joint#{}", ev.joint))
    };
    match ev.kind {
        EventKind::RunStarted => format!("run started, period {} ns", ev.value),
        EventKind::RunFinished => format!("run finished after {} cycles", ev.value),
        EventKind::JointStateChanged => format!(
            "{joint}: AL state {} -> {}",
            al_state_name(ev.value2 as u8),
            al_state_name(ev.value as u8)
        ),
        EventKind::JointLost if ev.value2 == 1.0 => format!(
            "{joint}: lost: another emulator instance answers for its slot; re-walked from INIT"
        ),
        EventKind::JointLost => format!("{joint}: lost after {} ms of silence", ev.value),
        EventKind::JointRecovered => {
            format!(
                "{joint}: answered again, back in OP after {} cycles lost",
                ev.value
            )
        }
        EventKind::QuickStop if ev.value == 1.0 => {
            format!("quick stop of the other joints ({joint}'s drive faulted)")
        }
        EventKind::QuickStop if ev.value == 2.0 => {
            format!("quick stop of the other joints ({joint} held by an operator command)")
        }
        EventKind::QuickStop => format!("quick stop of the other joints ({joint} lost)"),
        EventKind::BusStall if ev.value2 == 1.0 => format!(
            "bus or host stall: every joint silent for {} cycles, all lost",
            ev.value
        ),
        EventKind::BusStall => format!(
            "bus or host stall: every joint silent for {} cycles, ridden through with torques held",
            ev.value
        ),
        EventKind::DriveFault => format!(
            "{joint}: drive fault, AL status code 0x{:04X}, CiA 402 error code 0x{:04X}",
            ev.value as u16, ev.value2 as u16
        ),
        EventKind::DeadlineMissed => format!(
            "deadline missed: {} cycle(s) skipped, woke {:.1} µs late",
            ev.value,
            ev.value2 / 1000.0
        ),
        EventKind::Suppressed => format!("{} similar warnings suppressed", ev.value),
        EventKind::ControllerFault => {
            format!("{joint}: controller output out of bounds ({})", ev.value)
        }
        EventKind::Diverged => format!("{joint}: simulation diverged ({})", ev.value),
        EventKind::RtSettingRefused => {
            format!("real-time setting {} refused by the system", ev.value)
        }
        EventKind::LogWriteFailed => format!("log write failed (errno {})", ev.value),
        EventKind::OperatorCommand => {
            let what = rtmaster_shared::bus::describe_operator(ev.value as u8, ev.value2);
            if joint.is_empty() {
                what
            } else {
                format!("{joint}: {what}")
            }
        }
        EventKind::OperatorRefused => {
            let why = rtmaster_shared::bus::Refusal::from_u8(ev.value2 as u8)
                .map_or("refused", |r| r.text());
            let name = rtmaster_shared::bus::operator_name(ev.value as u8);
            if joint.is_empty() {
                format!("operator {name} refused: {why}")
            } else {
                format!("{joint}: operator {name} refused: {why}")
            }
        }
    }
}

/// Function name stored in the Log message: a stable key to filter on.
pub fn kind_name(kind: EventKind) -> &'static str {
    match kind {
        EventKind::RunStarted => "RunStarted",
        EventKind::RunFinished => "RunFinished",
        EventKind::JointStateChanged => "JointStateChanged",
        EventKind::JointLost => "JointLost",
        EventKind::JointRecovered => "JointRecovered",
        EventKind::QuickStop => "QuickStop",
        EventKind::BusStall => "BusStall",
        EventKind::DriveFault => "DriveFault",
        EventKind::DeadlineMissed => "DeadlineMissed",
        EventKind::Suppressed => "Suppressed",
        EventKind::ControllerFault => "ControllerFault",
        EventKind::Diverged => "Diverged",
        EventKind::RtSettingRefused => "RtSettingRefused",
        EventKind::LogWriteFailed => "LogWriteFailed",
        EventKind::OperatorCommand => "OperatorCommand",
        EventKind::OperatorRefused => "OperatorRefused",
    }
}

/// Every event kind, for turning a stored code back into its kind.
const ALL_KINDS: [EventKind; 16] = [
    EventKind::RunStarted,
    EventKind::RunFinished,
    EventKind::JointStateChanged,
    EventKind::JointLost,
    EventKind::JointRecovered,
    EventKind::QuickStop,
    EventKind::BusStall,
    EventKind::DriveFault,
    EventKind::DeadlineMissed,
    EventKind::Suppressed,
    EventKind::ControllerFault,
    EventKind::Diverged,
    EventKind::RtSettingRefused,
    EventKind::LogWriteFailed,
    EventKind::OperatorCommand,
    EventKind::OperatorRefused,
];

/// The kind whose `as u16` code is `code`.
pub fn kind_from_code(code: u16) -> Option<EventKind> {
    ALL_KINDS.into_iter().find(|k| *k as u16 == code)
}

/// At most `limit` deadline-miss messages per window of record time; the rest are counted and
/// reported as one `Suppressed` line (stamped at the last suppressed one) when the window closes.
#[derive(Debug)]
pub struct RateLimit {
    pub limit: u32,
    pub window_ns: u64,
    window_start_ns: u64,
    in_window: u32,
    suppressed: u64,
    last_suppressed: Option<EventRecord>,
}

pub enum Verdict {
    Emit,
    Suppress,
}

impl RateLimit {
    pub fn new(limit: u32, window_ns: u64) -> RateLimit {
        RateLimit {
            limit,
            window_ns,
            window_start_ns: 0,
            in_window: 0,
            suppressed: 0,
            last_suppressed: None,
        }
    }

    /// Closes the window if `now_ns` (record time) is past it; returns the summary to write.
    pub fn roll(&mut self, now_ns: u64) -> Option<EventRecord> {
        if now_ns < self.window_start_ns + self.window_ns {
            return None;
        }
        self.window_start_ns = now_ns;
        self.in_window = 0;
        self.take_summary()
    }

    /// The `Suppressed` summary of what was held back so far, if anything was.
    pub fn take_summary(&mut self) -> Option<EventRecord> {
        let count = std::mem::take(&mut self.suppressed);
        let at = self.last_suppressed.take()?;
        Some(EventRecord {
            level: EventLevel::Warn,
            kind: EventKind::Suppressed,
            joint: NO_JOINT,
            value: count as f64,
            value2: 0.0,
            ..at
        })
    }

    pub fn judge(&mut self, ev: &EventRecord) -> Verdict {
        // Only single-period misses are rate-limited: a stall of several periods is rare and is
        // what an engineer looks for next to a tracking spike.
        if ev.kind != EventKind::DeadlineMissed || ev.value >= 2.0 {
            return Verdict::Emit;
        }
        if self.in_window < self.limit {
            self.in_window += 1;
            Verdict::Emit
        } else {
            self.suppressed += 1;
            self.last_suppressed = Some(*ev);
            Verdict::Suppress
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(kind: EventKind, joint: u8, value: f64, value2: f64) -> EventRecord {
        EventRecord {
            cycle: 1,
            scheduled_ns: 1_000_000,
            level: EventLevel::Warn,
            kind,
            joint,
            value,
            value2,
        }
    }

    #[test]
    fn texts_name_the_joint_and_the_states() {
        let names = vec!["hip".to_string(), "knee".to_string()];
        let t = render(
            &ev(EventKind::JointStateChanged, 1, 0x14 as f64, 8.0),
            &names,
        );
        assert_eq!(t, "knee: AL state OP -> SAFE-OP+ERR");
        let t = render(&ev(EventKind::JointLost, 7, 50.0, 0.0), &names);
        assert_eq!(t, "joint#7: lost after 50 ms of silence");
        let t = render(&ev(EventKind::JointLost, 1, 0.0, 1.0), &names);
        assert_eq!(
            t,
            "knee: lost: another emulator instance answers for its slot; re-walked from INIT"
        );
        let t = render(&ev(EventKind::BusStall, NO_JOINT, 4.0, 0.0), &names);
        assert_eq!(
            t,
            "bus or host stall: every joint silent for 4 cycles, ridden through with torques held"
        );
        let t = render(&ev(EventKind::DriveFault, 1, 27.0, 0x8130 as f64), &names);
        assert_eq!(
            t,
            "knee: drive fault, AL status code 0x001B, CiA 402 error code 0x8130"
        );
        let t = render(
            &ev(EventKind::DeadlineMissed, NO_JOINT, 2.0, 1500.0),
            &names,
        );
        assert_eq!(t, "deadline missed: 2 cycle(s) skipped, woke 1.5 µs late");
    }

    #[test]
    fn every_kind_comes_back_from_its_code() {
        for k in ALL_KINDS {
            assert_eq!(kind_from_code(k as u16), Some(k), "{}", kind_name(k));
        }
        assert_eq!(kind_from_code(0), None);
    }

    #[test]
    fn rate_limit_holds_back_only_deadline_misses_beyond_the_limit() {
        let mut rl = RateLimit::new(2, 1_000);
        let miss = ev(EventKind::DeadlineMissed, NO_JOINT, 1.0, 0.0);
        let lost = ev(EventKind::JointLost, 0, 3.0, 0.0);
        assert!(rl.roll(0).is_none());
        assert!(matches!(rl.judge(&miss), Verdict::Emit));
        assert!(matches!(rl.judge(&miss), Verdict::Emit));
        assert!(matches!(rl.judge(&miss), Verdict::Suppress));
        assert!(matches!(rl.judge(&lost), Verdict::Emit));
        assert!(rl.roll(999).is_none(), "window still open");
        let summary = rl.roll(1_000).expect("window closed with one suppressed");
        assert_eq!((summary.kind, summary.value), (EventKind::Suppressed, 1.0));
        assert!(rl.take_summary().is_none());
    }
}
