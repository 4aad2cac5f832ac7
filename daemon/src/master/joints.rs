//! The master's view of one joint: freshness of its replies, misses and loss, and the command that
//! walks it through AL INIT → PRE-OP → SAFE-OP → OP and CiA 402 to "operation enabled" (or back).

use super::board::identity;
use rtmaster_shared::bus::{
    AL_ACK_FLAG, AL_ERROR_FLAG, AlState, Cia402State, JointReply, TxPdo, controlword as cw,
};

/// What the master wants from a joint this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Want {
    /// Start of a session: INIT with acknowledge (clears leftovers of a previous master).
    Init,
    /// Walk up to OP, CiA 402 "switched on", and wait there.
    Ready,
    /// Operation enabled: torque acts.
    Go,
    /// Quick stop (held by the brake), ready to resume.
    QuickStop,
    /// End of the run: SAFE-OP, voltage off.
    Shutdown,
    /// Operator hold (`rtmaster state`, a drive fault kept for `rtmaster reset`): voltage off, AL
    /// state walked to this one and kept, an error left unacknowledged (`commands.rs`).
    Hold(AlState),
}

/// Result of reading this cycle's reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    Answered,
    Missed,
    /// The silence that reached the loss budget (`bus.lost_after_silence_ms`).
    BecameLost,
    /// First answer after having been lost (value: cycles lost).
    Returned(u64),
    /// Another process answers for this slot (its reply names another `instance_id`) while the
    /// joint was not lost: the drive the master walked to OP is gone, whatever state the
    /// newcomer reports. The joint is treated as lost and re-walked from INIT ([`JointTrack::ready`]
    /// is false until then). `answered`: the reply answers the previous frame (working counter).
    Replaced {
        answered: bool,
    },
}

#[derive(Debug, Clone, Copy, Default)]
pub struct JointTrack {
    /// Newest reply of our session (the highest frame cycle answered).
    pub last: Option<TxPdo>,
    pub last_reply: Option<JointReply>,
    /// Cycles in a row without the reply to the previous frame (the working counter's view).
    pub consecutive_misses: u32,
    pub misses_total: u64,
    pub lost: bool,
    lost_at_cycle: u64,
    /// The oldest frame sent and not answered since the joint was last heard (None: not silent).
    silent_from: Option<u64>,
    last_cw: u16,
    /// The process answering for this slot (`JointReply::instance_id`; 0: none heard yet).
    pub instance_id: u64,
    /// Another instance has answered since this joint was last walked: it is commanded to INIT
    /// (and so through PRE-OP's identity check again) before it may count as ready.
    rewalk: bool,
    /// The last [`JointTrack::observe`] returned [`Seen::Replaced`] (the JointLost event says so).
    pub replaced_now: bool,
}

impl JointTrack {
    /// `reply`: the newest reply of our session, if any arrived since last cycle. It counts for the
    /// working counter only if it answers the previous frame, `expected` (k − 1, or older when the
    /// master itself overran and skipped deadlines: its own lateness is no joint's miss). Any reply
    /// newer than the last one ends the joint's silence up to the frame it answers; the joint is
    /// lost once the oldest frame it left unanswered is `lost_after_periods` periods old.
    pub fn observe(
        &mut self,
        reply: Option<&JointReply>,
        k: u64,
        expected: Option<u64>,
        lost_after_periods: u64,
    ) -> Seen {
        let reply = reply.filter(|r| self.last.is_none_or(|t| r.tx.cycle >= t.cycle));
        let mut replaced = false;
        if let Some(r) = reply {
            if r.instance_id != self.instance_id {
                // The first instance heard needs no walk of its own: the session's walk is it.
                replaced = self.instance_id != 0;
                self.rewalk |= replaced;
                self.instance_id = r.instance_id;
            }
            if self.rewalk && AlState::from_u8(r.tx.al_state) == Some(AlState::Init) {
                self.rewalk = false;
            }
        }
        let seen = self.observe_silence(reply, k, expected, lost_after_periods);
        // A joint lost already (or becoming lost now) is a loss anyway: its return is re-walked.
        self.replaced_now = replaced && matches!(seen, Seen::Answered | Seen::Missed);
        if self.replaced_now {
            return Seen::Replaced {
                answered: seen == Seen::Answered,
            };
        }
        seen
    }

    fn observe_silence(
        &mut self,
        reply: Option<&JointReply>,
        k: u64,
        expected: Option<u64>,
        lost_after_periods: u64,
    ) -> Seen {
        if let Some(r) = reply {
            self.last = Some(r.tx);
            self.last_reply = Some(*r);
        }
        let answered = reply.is_some_and(|r| Some(r.tx.cycle) == expected);
        if answered {
            self.consecutive_misses = 0;
            self.silent_from = None;
            if self.lost {
                self.lost = false;
                return Seen::Returned(k - self.lost_at_cycle);
            }
            return Seen::Answered;
        }
        if let (Some(r), Some(from)) = (reply, self.silent_from)
            && r.tx.cycle >= from
        {
            // A late answer: alive up to that frame, silent since the next.
            self.silent_from = Some(r.tx.cycle + 1);
        }
        if self.silent_from.is_none() {
            self.silent_from = Some(expected.unwrap_or(k));
        }
        self.consecutive_misses = self.consecutive_misses.saturating_add(1);
        self.misses_total += 1;
        if !self.lost && self.silence_periods(k) >= lost_after_periods {
            self.lost = true;
            self.lost_at_cycle = k;
            return Seen::BecameLost;
        }
        Seen::Missed
    }

    /// Periods since the oldest unanswered frame was due (0: the joint answered the last frame).
    pub fn silence_periods(&self, k: u64) -> u64 {
        self.silent_from.map_or(0, |from| k.saturating_sub(from))
    }

    /// The drive reports a fault: AL error, or CiA 402 fault (reaction).
    pub fn faulted(&self) -> bool {
        self.al_error()
            || matches!(
                self.cia(),
                Cia402State::Fault | Cia402State::FaultReactionActive
            )
    }

    pub fn al(&self) -> Option<AlState> {
        self.last.and_then(|t| AlState::from_u8(t.al_state))
    }
    pub fn al_error(&self) -> bool {
        self.last.is_some_and(|t| t.al_state & AL_ERROR_FLAG != 0)
    }
    pub fn cia(&self) -> Cia402State {
        self.last.map_or(Cia402State::NotReadyToSwitchOn, |t| {
            Cia402State::from_statusword(t.statusword)
        })
    }
    /// In OP without error and "switched on" or better: can be enabled this cycle.
    pub fn ready(&self) -> bool {
        !self.lost
            && !self.rewalk
            && self.al() == Some(AlState::Op)
            && !self.al_error()
            && matches!(
                self.cia(),
                Cia402State::SwitchedOn
                    | Cia402State::OperationEnabled
                    | Cia402State::QuickStopActive
            )
    }
    #[cfg(test)]
    pub fn enabled(&self) -> bool {
        !self.lost
            && self.al() == Some(AlState::Op)
            && !self.al_error()
            && self.cia() == Cia402State::OperationEnabled
    }

    /// (controlword, AL control) for this cycle. `identity_state`: the supervisor's mailbox check of
    /// this joint; `may_enter_op`: false while the bus is still being identified at start-up (or a
    /// joint's identity was refused), so no joint goes SAFE-OP → OP before every joint has passed.
    pub fn command(&mut self, want: Want, identity_state: u8, may_enter_op: bool) -> (u16, u8) {
        let (c, al) = self.command_inner(want, identity_state, may_enter_op);
        self.last_cw = c;
        (c, al)
    }

    fn command_inner(&self, want: Want, identity_state: u8, may_enter_op: bool) -> (u16, u8) {
        if want == Want::Init || self.last.is_none() || (self.rewalk && want != Want::Shutdown) {
            return (cw::DISABLE_VOLTAGE, AlState::Init as u8 | AL_ACK_FLAG);
        }
        if let Want::Hold(target) = want {
            return super::cycle::commands::hold_command(self, target, identity_state);
        }
        let al = self.al().unwrap_or(AlState::Init);
        if want == Want::Shutdown {
            return (
                cw::DISABLE_VOLTAGE,
                AlState::SafeOp.min(al).max(AlState::Init) as u8 | AL_ACK_FLAG,
            );
        }
        if self.al_error() {
            // Acknowledge, staying where the joint is; the walk continues next cycle.
            return (cw::DISABLE_VOLTAGE, al as u8 | AL_ACK_FLAG);
        }
        match al {
            AlState::Init => (cw::DISABLE_VOLTAGE, AlState::PreOp as u8),
            AlState::PreOp if identity_state == identity::OK => {
                (cw::DISABLE_VOLTAGE, AlState::SafeOp as u8)
            }
            AlState::PreOp => (cw::DISABLE_VOLTAGE, AlState::PreOp as u8),
            AlState::SafeOp if may_enter_op => (cw::DISABLE_VOLTAGE, AlState::Op as u8),
            AlState::SafeOp => (cw::DISABLE_VOLTAGE, AlState::SafeOp as u8),
            AlState::Op => (self.cia_command(want), AlState::Op as u8),
        }
    }

    fn cia_command(&self, want: Want) -> u16 {
        use Cia402State as S;
        match self.cia() {
            // A fault reset needs a rising edge: alternate with "disable voltage".
            S::Fault if self.last_cw == cw::FAULT_RESET_CMD => cw::DISABLE_VOLTAGE,
            S::Fault => cw::FAULT_RESET_CMD,
            S::FaultReactionActive | S::NotReadyToSwitchOn => cw::DISABLE_VOLTAGE,
            S::SwitchOnDisabled => cw::SHUTDOWN,
            S::ReadyToSwitchOn => cw::SWITCH_ON_CMD,
            S::SwitchedOn if want == Want::Go => cw::ENABLE_OPERATION_CMD,
            S::SwitchedOn => cw::SWITCH_ON_CMD,
            S::OperationEnabled | S::QuickStopActive => match want {
                Want::Go => cw::ENABLE_OPERATION_CMD,
                Want::QuickStop => cw::QUICK_STOP,
                _ => cw::SWITCH_ON_CMD,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::bus::{Cia402, FrameHeader, RxPdo};

    /// A drive and AL machine driven by the master's commands: the walk must reach "enabled".
    #[test]
    fn the_walk_reaches_operation_enabled_and_recovers_from_a_watchdog_fault() {
        use rtmaster_shared::bus::{AlMachine, al_code, error_code};
        let mut al = AlMachine::new();
        let mut cia = Cia402::new();
        let mut t = JointTrack::default();
        let reply = |al: &AlMachine, cia: &Cia402, k: u64| JointReply {
            master_id: 1,
            tx: TxPdo {
                cycle: k,
                statusword: cia.statusword(),
                al_state: al.register(),
                ..Default::default()
            },
            ..Default::default()
        };
        let _ = (FrameHeader::default(), RxPdo::default());
        let run = |t: &mut JointTrack,
                   al: &mut AlMachine,
                   cia: &mut Cia402,
                   want: Want,
                   k0: u64,
                   n: u64| {
            for k in k0..k0 + n {
                let (c, a) = t.command(want, identity::OK, true);
                al.request(a);
                if al.process_data_active() {
                    cia.apply(c);
                }
                cia.tick();
                let r = reply(al, cia, k);
                t.observe(Some(&r), k + 1, Some(k), 3);
            }
        };
        run(&mut t, &mut al, &mut cia, Want::Init, 0, 2);
        assert_eq!(al.state(), AlState::Init);
        run(&mut t, &mut al, &mut cia, Want::Ready, 2, 10);
        assert!(t.ready());
        assert!(!t.enabled(), "waits in switched on");
        run(&mut t, &mut al, &mut cia, Want::Go, 12, 1);
        assert!(t.enabled());
        al.fault(al_code::SM_WATCHDOG);
        cia.fault(error_code::COMMUNICATION_WATCHDOG);
        run(&mut t, &mut al, &mut cia, Want::Go, 13, 12);
        assert!(
            t.enabled(),
            "acknowledged, reset and re-enabled: {:?} {:?}",
            al,
            cia.state()
        );
        run(&mut t, &mut al, &mut cia, Want::QuickStop, 25, 1);
        assert_eq!(cia.state(), Cia402State::QuickStopActive);
        run(&mut t, &mut al, &mut cia, Want::Go, 26, 1);
        assert!(t.enabled());
        run(&mut t, &mut al, &mut cia, Want::Shutdown, 27, 2);
        assert_eq!(al.state(), AlState::SafeOp);
        assert_eq!(cia.state(), Cia402State::SwitchOnDisabled);
    }

    /// A reply naming another instance id is a loss even though it answers, and whatever state
    /// it claims (here OP, operation enabled) the joint is walked from INIT again.
    #[test]
    fn another_instance_is_a_loss_and_is_walked_from_init() {
        use rtmaster_shared::bus::statusword as sw;
        let enabled = sw::QUICK_STOP_N
            | sw::READY_TO_SWITCH_ON
            | sw::SWITCHED_ON
            | sw::OPERATION_ENABLED
            | sw::VOLTAGE_ENABLED;
        let mut t = JointTrack::default();
        let r = |k: u64, id: u64, al: AlState, s: u16| JointReply {
            master_id: 1,
            instance_id: id,
            tx: TxPdo {
                cycle: k,
                statusword: s,
                al_state: al as u8,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(
            t.observe(Some(&r(0, 7, AlState::Op, enabled)), 1, Some(0), 3),
            Seen::Answered,
            "the first instance heard is the session's"
        );
        assert!(t.ready() && !t.replaced_now);
        assert_eq!(
            t.observe(Some(&r(1, 9, AlState::Op, enabled)), 2, Some(1), 3),
            Seen::Replaced { answered: true }
        );
        assert!(t.replaced_now && !t.lost);
        assert!(!t.ready(), "not the drive that was walked");
        assert_eq!(
            t.command(Want::Go, identity::OK, true),
            (cw::DISABLE_VOLTAGE, AlState::Init as u8 | AL_ACK_FLAG)
        );
        assert_eq!(
            t.observe(Some(&r(2, 9, AlState::Op, enabled)), 3, Some(2), 3),
            Seen::Answered,
            "one loss per change"
        );
        assert!(!t.replaced_now && !t.ready(), "still to be walked");
        t.observe(Some(&r(3, 9, AlState::Init, 0)), 4, Some(3), 3);
        assert_eq!(
            t.command(Want::Go, identity::OK, true).1,
            AlState::PreOp as u8,
            "the walk starts over"
        );
        t.observe(Some(&r(4, 9, AlState::Op, enabled)), 5, Some(4), 3);
        assert!(t.ready(), "OP again");
    }

    #[test]
    fn preop_waits_for_the_identity_check() {
        let mut t = JointTrack::default();
        let r = JointReply {
            tx: TxPdo {
                al_state: AlState::PreOp as u8,
                ..Default::default()
            },
            ..Default::default()
        };
        t.observe(Some(&r), 1, Some(0), 3);
        assert_eq!(
            t.command(Want::Ready, identity::REQUESTED, true).1,
            AlState::PreOp as u8
        );
        assert_eq!(
            t.command(Want::Ready, identity::MISMATCH, true).1,
            AlState::PreOp as u8
        );
        assert_eq!(
            t.command(Want::Ready, identity::OK, true).1,
            AlState::SafeOp as u8
        );
    }

    #[test]
    fn safeop_waits_until_op_is_allowed() {
        let mut t = JointTrack::default();
        let r = JointReply {
            tx: TxPdo {
                al_state: AlState::SafeOp as u8,
                ..Default::default()
            },
            ..Default::default()
        };
        t.observe(Some(&r), 1, Some(0), 3);
        assert_eq!(
            t.command(Want::Ready, identity::OK, false).1,
            AlState::SafeOp as u8
        );
        assert_eq!(
            t.command(Want::Ready, identity::OK, true).1,
            AlState::Op as u8
        );
    }

    #[test]
    fn only_replies_to_the_previous_frame_count_and_loss_needs_n_misses() {
        let mut t = JointTrack::default();
        let r = |c| JointReply {
            tx: TxPdo {
                cycle: c,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(t.observe(Some(&r(4)), 5, Some(4), 3), Seen::Answered);
        assert_eq!(
            t.observe(Some(&r(4)), 6, Some(5), 3),
            Seen::Missed,
            "an old reply is no answer"
        );
        assert_eq!(t.observe(None, 7, Some(6), 3), Seen::Missed);
        assert_eq!(t.observe(None, 8, Some(7), 3), Seen::BecameLost);
        assert!(t.lost);
        assert_eq!(t.observe(None, 9, Some(8), 3), Seen::Missed);
        assert_eq!(t.observe(Some(&r(9)), 10, Some(9), 3), Seen::Returned(2));
        assert!(!t.lost);
        assert_eq!(t.misses_total, 4);
    }
}
