//! Per-joint `/diagnostics` (IgH `ethercat slaves`-style health, one `DiagnosticStatus` per joint),
//! computed on the logger thread from what already reaches it: the per-cycle records (AL and
//! CiA 402 state, codes, misses, rejected frames) and the events (losses, recoveries). Nothing of
//! it runs on the RT thread.
//!
//! Totals count the records the logger saw: a record dropped by a full log queue is not counted
//! (the drop total is in the logger's own status next to these).

use super::events::al_state_name;
use rtmaster_shared::bus::{AL_ERROR_FLAG, AlState, Cia402State};
use rtmaster_shared::config::MAX_JOINTS;
use rtmaster_shared::record::{CycleRecord, EventKind, EventRecord, JointCycle};

/// `DiagnosticStatus.level` values (diagnostic_msgs).
pub mod level {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
}

/// One joint's counters since the run started, and those of the current 1-s window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointHealth {
    /// The joint's share of the newest record.
    pub last: JointCycle,
    pub cycles: u64,
    pub answered: u64,
    pub misses_total: u64,
    pub losses: u32,
    pub recoveries: u32,
    /// Lost (a `JointLost` not yet followed by a `JointRecovered`).
    pub lost: bool,
    pub window_cycles: u64,
    pub window_answered: u64,
    /// `rejected_frames` at the start of the window.
    pub window_rejected_from: u32,
}

impl JointHealth {
    /// Percent of the records in which this joint answered the previous frame: its share of the
    /// working counter (100 = it never missed). 0 before any record.
    pub fn wkc_share_pct(&self) -> f64 {
        percent(self.answered, self.cycles)
    }
    pub fn wkc_share_window_pct(&self) -> f64 {
        percent(self.window_answered, self.window_cycles)
    }
    pub fn window_misses(&self) -> u64 {
        self.window_cycles - self.window_answered
    }
    pub fn window_rejected(&self) -> u32 {
        self.last
            .rejected_frames
            .saturating_sub(self.window_rejected_from)
    }

    /// Level and a one-line reason, the worst first: ERROR for a lost joint or an active fault,
    /// WARN for misses or refused frames in the last window or a joint not in OP / operation
    /// enabled (normal while the bus starts and stops), else OK.
    pub fn verdict(&self) -> (u8, String) {
        let j = &self.last;
        let cia = Cia402State::from_statusword(j.statusword);
        if self.lost {
            return (level::ERROR, "lost: no reply within the loss budget".into());
        }
        if j.al_state & AL_ERROR_FLAG != 0 || j.al_status_code != 0 {
            return (
                level::ERROR,
                format!(
                    "AL error {}, status code 0x{:04X}",
                    al_state_name(j.al_state),
                    j.al_status_code
                ),
            );
        }
        if matches!(cia, Cia402State::Fault | Cia402State::FaultReactionActive) {
            return (
                level::ERROR,
                format!("drive {}, error code 0x{:04X}", cia.as_str(), j.error_code),
            );
        }
        if self.window_misses() > 0 {
            return (
                level::WARN,
                format!(
                    "{} missed replies in the last second ({:.1} % answered)",
                    self.window_misses(),
                    self.wkc_share_window_pct()
                ),
            );
        }
        if self.window_rejected() > 0 {
            return (
                level::WARN,
                format!(
                    "{} frames refused in the last second",
                    self.window_rejected()
                ),
            );
        }
        if j.error_code != 0 {
            return (
                level::WARN,
                format!("error code 0x{:04X} not yet reset", j.error_code),
            );
        }
        if AlState::from_u8(j.al_state) != Some(AlState::Op) || cia != Cia402State::OperationEnabled
        {
            return (
                level::WARN,
                format!("{}, {}", al_state_name(j.al_state), cia.as_str()),
            );
        }
        (level::OK, "OP, operation enabled".into())
    }

    /// The key/value pairs of the status (keys documented in docs/logging.md).
    pub fn values(&self, out: &mut Vec<(String, String)>) {
        let j = &self.last;
        let kv = [
            ("al_state", al_state_name(j.al_state)),
            ("al_status_code", format!("0x{:04X}", j.al_status_code)),
            (
                "cia402_state",
                Cia402State::from_statusword(j.statusword)
                    .as_str()
                    .to_string(),
            ),
            ("statusword", format!("0x{:04X}", j.statusword)),
            ("error_code", format!("0x{:04X}", j.error_code)),
            ("consecutive_misses", j.consecutive_misses.to_string()),
            ("misses_total", self.misses_total.to_string()),
            ("misses_last_s", self.window_misses().to_string()),
            ("losses", self.losses.to_string()),
            ("recoveries", self.recoveries.to_string()),
            ("lost", if self.lost { "yes" } else { "no" }.to_string()),
            ("rejected_frames", j.rejected_frames.to_string()),
            ("wkc_share_pct", format!("{:.3}", self.wkc_share_pct())),
            (
                "wkc_share_last_s_pct",
                format!("{:.3}", self.wkc_share_window_pct()),
            ),
            ("cycles", self.cycles.to_string()),
        ];
        out.clear();
        out.extend(kv.into_iter().map(|(k, v)| (k.to_string(), v)));
    }
}

fn percent(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

/// Every joint's health, fed record by record and event by event.
#[derive(Debug, Clone)]
pub struct JointsHealth {
    pub joints: [JointHealth; MAX_JOINTS],
    pub count: usize,
}

impl Default for JointsHealth {
    fn default() -> Self {
        JointsHealth {
            joints: [JointHealth::default(); MAX_JOINTS],
            count: 0,
        }
    }
}

impl JointsHealth {
    pub fn on_cycle(&mut self, rec: &CycleRecord) {
        self.count = self.count.max(rec.joint_count as usize);
        for (h, j) in self.joints.iter_mut().zip(rec.joints()) {
            h.last = *j;
            h.cycles += 1;
            h.window_cycles += 1;
            if j.reply_ok != 0 {
                h.answered += 1;
                h.window_answered += 1;
            } else {
                h.misses_total += 1;
            }
        }
    }

    pub fn on_event(&mut self, ev: &EventRecord) {
        let Some(h) = self.joints[..].get_mut(ev.joint as usize) else {
            return;
        };
        match ev.kind {
            EventKind::JointLost => {
                h.losses += 1;
                h.lost = true;
            }
            EventKind::JointRecovered => {
                h.recoveries += 1;
                h.lost = false;
            }
            _ => {}
        }
    }

    /// Starts the next 1-s window (after the statuses of this one were written).
    pub fn next_window(&mut self) {
        for h in &mut self.joints {
            h.window_cycles = 0;
            h.window_answered = 0;
            h.window_rejected_from = h.last.rejected_frames;
        }
    }

    pub fn joints(&self) -> &[JointHealth] {
        &self.joints[..self.count]
    }
}

/// The status name of a joint: `rtmaster/joint/<name>`.
pub fn status_name(joint: &str) -> String {
    format!("rtmaster/joint/{joint}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::record::{EventLevel, NO_JOINT};

    /// Statusword of "operation enabled" (CiA 402: bits 0, 1, 2, 5 set, 3 and 6 clear).
    const OPERATION_ENABLED: u16 = 0x0027;
    /// Statusword of "fault" (bit 3 set, bits 0-2 and 6 clear).
    const FAULT: u16 = 0x0008;

    fn record(joints: &[JointCycle]) -> CycleRecord {
        let mut r = CycleRecord {
            joint_count: joints.len() as u8,
            ..Default::default()
        };
        r.joints[..joints.len()].copy_from_slice(joints);
        r
    }

    fn healthy() -> JointCycle {
        JointCycle {
            al_state: AlState::Op as u8,
            statusword: OPERATION_ENABLED,
            reply_ok: 1,
            ..Default::default()
        }
    }

    fn event(kind: EventKind, joint: u8) -> EventRecord {
        EventRecord {
            cycle: 1,
            scheduled_ns: 0,
            level: EventLevel::Warn,
            kind,
            joint,
            value: 0.0,
            value2: 0.0,
        }
    }

    #[test]
    fn counts_misses_and_the_working_counter_share() {
        let mut h = JointsHealth::default();
        let missed = JointCycle {
            reply_ok: 0,
            consecutive_misses: 1,
            ..healthy()
        };
        for k in 0..10 {
            let second = if k == 3 || k == 4 { missed } else { healthy() };
            h.on_cycle(&record(&[healthy(), second]));
        }
        let [a, b] = [h.joints()[0], h.joints()[1]];
        assert_eq!(
            (a.cycles, a.misses_total, a.wkc_share_pct()),
            (10, 0, 100.0)
        );
        assert_eq!((b.misses_total, b.wkc_share_pct()), (2, 80.0));
        assert_eq!(a.verdict().0, level::OK);
        assert_eq!(b.verdict().0, level::WARN, "{:?}", b.verdict());
        h.next_window();
        h.on_cycle(&record(&[healthy(), healthy()]));
        let b = h.joints()[1];
        assert_eq!(b.verdict().0, level::OK, "a clean window is OK again");
        assert_eq!(b.misses_total, 2, "totals survive the window");
    }

    #[test]
    fn losses_and_recoveries_come_from_the_events() {
        let mut h = JointsHealth::default();
        h.on_cycle(&record(&[healthy(), healthy()]));
        h.on_event(&event(EventKind::JointLost, 1));
        h.on_event(&event(EventKind::DeadlineMissed, NO_JOINT));
        assert_eq!(h.joints()[1].verdict().0, level::ERROR);
        h.on_event(&event(EventKind::JointRecovered, 1));
        let b = h.joints()[1];
        assert_eq!((b.losses, b.recoveries, b.lost), (1, 1, false));
        assert_eq!(b.verdict().0, level::OK);
    }

    #[test]
    fn faults_are_errors_and_name_their_codes() {
        let mut h = JointsHealth::default();
        let faulted = JointCycle {
            statusword: FAULT,
            error_code: 0x8130,
            ..healthy()
        };
        let al_error = JointCycle {
            al_state: AlState::SafeOp as u8 | AL_ERROR_FLAG,
            al_status_code: 0x001B,
            ..healthy()
        };
        h.on_cycle(&record(&[faulted, al_error]));
        let (l, text) = h.joints()[0].verdict();
        assert_eq!(l, level::ERROR);
        assert!(text.contains("0x8130"), "{text}");
        let (l, text) = h.joints()[1].verdict();
        assert_eq!(l, level::ERROR);
        assert!(
            text.contains("0x001B") && text.contains("SAFE-OP+ERR"),
            "{text}"
        );
        let mut kv = Vec::new();
        h.joints()[0].values(&mut kv);
        let get = |k: &str| kv.iter().find(|(key, _)| key == k).unwrap().1.clone();
        assert_eq!(get("error_code"), "0x8130");
        assert_eq!(get("cia402_state"), Cia402State::Fault.as_str());
    }

    #[test]
    fn refused_frames_warn_only_while_they_grow() {
        let mut h = JointsHealth::default();
        let refused = |n| JointCycle {
            rejected_frames: n,
            ..healthy()
        };
        h.on_cycle(&record(&[refused(0)]));
        h.next_window();
        h.on_cycle(&record(&[refused(5)]));
        assert_eq!(h.joints()[0].verdict().0, level::WARN);
        h.next_window();
        h.on_cycle(&record(&[refused(5)]));
        assert_eq!(h.joints()[0].verdict().0, level::OK);
        assert_eq!(h.joints()[0].last.rejected_frames, 5);
    }
}
