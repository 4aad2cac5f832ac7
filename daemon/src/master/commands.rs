//! Operator commands at the cycle boundary: `rtmaster reset`, `state`, `gains --set`
//! (docs/operating.md).
//!
//! The supervisor pushes each command into the board's preallocated inbox ([`CommandBus`]); the RT
//! thread takes them here, once per cycle, after the phase machine has said what every joint is
//! asked for and before the controller runs, so a command acts from one whole cycle on. Each one
//! is judged on the loop's own state (not on a snapshot a cycle old), applied or refused, logged
//! as an event, and answered through the verdict queue. Nothing here blocks, allocates or makes a
//! syscall: with no command waiting it is one failed pop, the holds and the PDO/parameter figures
//! for `status`, `pdo` and `gains` (a few relaxed stores per joint).
//!
//! A *hold* keeps a joint out of control, voltage off, in the AL state asked for, with any error
//! left unacknowledged: `rtmaster state JOINT init|preop|safeop` sets one, and so does a drive fault
//! with `bus.on_drive_fault = "hold"`. `reset` (or `state JOINT op`) ends it; the joint then walks
//! back to OP like a lost joint that returned (errors acknowledged, CiA 402 fault reset) and
//! re-enters control through `ControllerBank::reenter` (docs/design.md item 12): no jump.
//!
//! [`CommandBus`]: super::super::board::CommandBus

use super::super::board::{Command, Verdict, identity};
use super::super::joints::{JointTrack, Want};
use super::super::transport::Transport;
use super::{Master, Phase};
use rtmaster_shared::bus::{
    ALL, AlState, Refusal, StatusCommand, Tunable, controlword as cw, hold, operator_code,
};
use rtmaster_shared::config::{DriveFaultReaction, JOINTS_PER_LEG};
use rtmaster_shared::control::{Gain, JointLaw};
use rtmaster_shared::record::{EventKind, EventLevel, NO_JOINT};
use std::sync::atomic::Ordering::Relaxed;

/// (controlword, AL control) for a held joint: voltage off; the AL state walked towards `target`
/// (down in one request, which the AL machine allows; up one state at a time, PRE-OP → SAFE-OP
/// only with the identity confirmed); an error is kept, not acknowledged (the operator's reset
/// does that).
pub fn hold_command(t: &JointTrack, target: AlState, identity_state: u8) -> (u16, u8) {
    use rtmaster_shared::bus::Cia402State as S;
    let al = t.al().unwrap_or(AlState::Init);
    if t.al_error() {
        return (cw::DISABLE_VOLTAGE, al as u8);
    }
    // Voltage off first, while the drive still takes controlwords (SAFE-OP and up); the AL state
    // goes down in the next cycle, so no drive is left "enabled" in PRE-OP.
    let off = matches!(
        t.cia(),
        S::SwitchOnDisabled | S::NotReadyToSwitchOn | S::Fault
    );
    if target < al && al >= AlState::SafeOp && !off {
        return (cw::DISABLE_VOLTAGE, al as u8);
    }
    let next = match al {
        a if a >= target => target,
        AlState::Init => AlState::PreOp,
        AlState::PreOp if identity_state == identity::OK => AlState::SafeOp,
        a => a,
    };
    (cw::DISABLE_VOLTAGE, next as u8)
}

/// Set `t` of one joint's law (false: not a parameter of this law).
fn set_tunable(law: &mut JointLaw, t: Tunable, v: f64) -> bool {
    if t == Tunable::LambdaPerS {
        law.set_lambda_per_s(v);
        return true;
    }
    match (&mut law.gain, t) {
        (Gain::Constant(m), Tunable::TdcGainKgm2) => *m = v,
        (Gain::Adaptive(g), Tunable::Kappa) => g.params.kappa = v,
        (Gain::Adaptive(g), Tunable::Delta) => g.params.delta = v,
        (Gain::Adaptive(g), Tunable::GainCeilingKgm2) => g.params.ceiling = v,
        _ => return false,
    }
    true
}

/// The value of `t` in `law` (NaN: not one of its parameters).
fn tunable(law: &JointLaw, t: Tunable) -> f64 {
    match (&law.gain, t) {
        (_, Tunable::LambdaPerS) => law.lambda_per_s(),
        (Gain::Constant(m), Tunable::TdcGainKgm2) => *m,
        (Gain::Adaptive(g), Tunable::TdcGainKgm2) => g.gain(),
        (Gain::Adaptive(g), Tunable::Kappa) => g.params.kappa,
        (Gain::Adaptive(g), Tunable::Delta) => g.params.delta,
        (Gain::Adaptive(g), Tunable::GainCeilingKgm2) => g.params.ceiling,
        _ => f64::NAN,
    }
}

impl<T: Transport> Master<'_, T> {
    /// Once per cycle, at the end of `supervise`: faults to hold, commands in, holds applied,
    /// figures out.
    pub(super) fn apply_commands(&mut self) {
        self.hold_new_faults();
        while let Some(c) = self.board.commands.inbox.pop() {
            let refused = c.refused.or_else(|| self.judge_command(&c));
            match refused {
                None => self.execute(&c),
                Some(r) => self.refuse(&c, r),
            }
            let _ = self.board.commands.verdicts.push(Verdict {
                seq: c.seq,
                refused,
                cycle: self.k,
            });
        }
        if !self.stopping() {
            for j in 0..self.n {
                let b = &self.board.joints[j];
                if b.hold.load(Relaxed) != hold::NONE {
                    let target =
                        AlState::from_u8(b.hold_al_state.load(Relaxed)).unwrap_or(AlState::SafeOp);
                    self.joints.wants[j] = Want::Hold(target);
                }
            }
        }
        self.publish_ops();
    }

    /// `bus.on_drive_fault = "hold"`: a drive that faulted in the control phase keeps its fault
    /// (torque off) until `rtmaster reset`. Its `DriveFault` event and the others' quick stop were
    /// emitted by `judge_faults` this cycle; start-up and shutdown acknowledge as always.
    fn hold_new_faults(&mut self) {
        if self.p.cfg.bus.on_drive_fault != DriveFaultReaction::Hold
            || self.control_start.is_none()
            || self.stopping()
        {
            return;
        }
        for j in 0..self.n {
            let b = &self.board.joints[j];
            // Once per fault: after a reset the drive reports it until it has taken the acknowledge.
            let new = self.joints.faulted[j] && !b.fault_latched.load(Relaxed);
            b.fault_latched.store(self.joints.faulted[j], Relaxed);
            if new && b.hold.load(Relaxed) == hold::NONE {
                let at = self.joints.tracks[j]
                    .al()
                    .unwrap_or(AlState::SafeOp)
                    .min(AlState::SafeOp);
                b.hold_al_state.store(at as u8, Relaxed);
                b.hold.store(hold::FAULT, Relaxed);
            }
        }
    }

    /// Why `c` must not act now (None: it may).
    fn judge_command(&self, c: &Command) -> Option<Refusal> {
        if self.stopping() {
            return Some(Refusal::ShuttingDown);
        }
        if self.control_start.is_none() {
            return Some(Refusal::StartingUp);
        }
        let Some(command) = StatusCommand::from_u8(c.command) else {
            return Some(Refusal::BadRequest);
        };
        if command == StatusCommand::SetGain {
            let Some(t) = Tunable::from_u8(c.arg) else {
                return Some(Refusal::BadRequest);
            };
            let kind = self.bank.kind().code();
            let other = self.bank.law(0).is_none() || t.controller().is_some_and(|k| k != kind);
            return other.then_some(Refusal::OtherController);
        }
        let j = c.joint as usize;
        if j >= self.n {
            return Some(Refusal::BadRequest);
        }
        let t = &self.joints.tracks[j];
        if !self.joints.ever[j] {
            return Some(Refusal::NotSeen);
        }
        if t.lost {
            return Some(Refusal::JointLost);
        }
        let held = self.board.joints[j].hold.load(Relaxed);
        let held_at = self.board.joints[j].hold_al_state.load(Relaxed);
        match command {
            StatusCommand::Reset if held == hold::NONE && !t.faulted() => {
                Some(Refusal::NothingToReset)
            }
            StatusCommand::Reset => None,
            StatusCommand::State => match AlState::from_u8(c.arg) {
                None => Some(Refusal::BadRequest),
                Some(AlState::Op) if held == hold::NONE => Some(Refusal::AlreadyThere),
                Some(AlState::Op) if t.faulted() => Some(Refusal::HasError),
                Some(AlState::Op) => None,
                Some(s) if held == hold::OPERATOR && held_at == s as u8 => {
                    Some(Refusal::AlreadyThere)
                }
                Some(_) => None,
            },
            _ => Some(Refusal::BadRequest),
        }
    }

    fn execute(&mut self, c: &Command) {
        let code = |t| operator_code(StatusCommand::SetGain, Some(t));
        match StatusCommand::from_u8(c.command) {
            Some(StatusCommand::SetGain) => {
                let Some(t) = Tunable::from_u8(c.arg) else {
                    return;
                };
                for j in 0..self.n {
                    if c.role != ALL && j % JOINTS_PER_LEG != c.role as usize {
                        continue;
                    }
                    if self
                        .bank
                        .law_mut(j)
                        .is_some_and(|l| set_tunable(l, t, c.value))
                    {
                        self.emit(
                            EventLevel::Info,
                            EventKind::OperatorCommand,
                            j as u8,
                            f64::from(code(t)),
                            c.value,
                        );
                    }
                }
            }
            Some(command @ (StatusCommand::Reset | StatusCommand::State)) => {
                let j = c.joint as usize;
                let b = &self.board.joints[j];
                let target = AlState::from_u8(c.arg).unwrap_or(AlState::Op);
                if command == StatusCommand::Reset || target == AlState::Op {
                    b.hold.store(hold::NONE, Relaxed);
                    b.hold_al_state.store(0, Relaxed);
                } else {
                    b.hold_al_state.store(target as u8, Relaxed);
                    b.hold.store(hold::OPERATOR, Relaxed);
                    if target <= AlState::PreOp {
                        // INIT restarts the drive's application: its identity is read again at
                        // PRE-OP on the way back, as for a joint that was lost.
                        b.identity.store(identity::UNKNOWN, Relaxed);
                    }
                }
                self.emit(
                    EventLevel::Warn,
                    EventKind::OperatorCommand,
                    j as u8,
                    f64::from(operator_code(command, None)),
                    f64::from(c.arg),
                );
                if target != AlState::Op && command == StatusCommand::State {
                    // Out of control like a lost joint: the configured reaction for the others.
                    if self.phase == Phase::Control {
                        self.quick_stop_others(j, 2.0);
                    }
                }
            }
            _ => {}
        }
    }

    fn refuse(&mut self, c: &Command, r: Refusal) {
        let tunable = Tunable::from_u8(c.arg);
        let command = StatusCommand::from_u8(c.command).unwrap_or(StatusCommand::Status);
        let joint = if command == StatusCommand::SetGain || c.joint as usize >= self.n {
            NO_JOINT
        } else {
            c.joint
        };
        self.emit(
            EventLevel::Warn,
            EventKind::OperatorRefused,
            joint,
            f64::from(operator_code(command, tunable)),
            f64::from(r as u8),
        );
    }

    /// The figures `status`, `pdo` and `gains` read: each joint's slot of the last frame sent and
    /// its newest reply (one seqlock write), and the controller parameters in force.
    fn publish_ops(&mut self) {
        for j in 0..self.n {
            let b = &self.board.joints[j];
            let rx = &self.frames[j / JOINTS_PER_LEG].joints[j % JOINTS_PER_LEG];
            b.pdo
                .store(rx, &self.joints.tracks[j].last.unwrap_or_default());
            let law = self.bank.law(j);
            for t in Tunable::EVERY {
                b.store_param(t, law.map_or(f64::NAN, |l| tunable(l, t)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::bus::{AL_ERROR_FLAG, JointReply, TxPdo};

    fn track(al: u8) -> JointTrack {
        let mut t = JointTrack::default();
        let r = JointReply {
            tx: TxPdo {
                al_state: al,
                ..Default::default()
            },
            ..Default::default()
        };
        t.observe(Some(&r), 1, Some(0), 3);
        t
    }

    #[test]
    fn a_hold_walks_down_at_once_up_one_state_and_never_acknowledges() {
        let op = track(AlState::Op as u8);
        assert_eq!(
            hold_command(&op, AlState::PreOp, identity::OK),
            (cw::DISABLE_VOLTAGE, AlState::PreOp as u8)
        );
        let init = track(AlState::Init as u8);
        assert_eq!(
            hold_command(&init, AlState::SafeOp, identity::OK).1,
            AlState::PreOp as u8
        );
        let preop = track(AlState::PreOp as u8);
        assert_eq!(
            hold_command(&preop, AlState::SafeOp, identity::REQUESTED).1,
            AlState::PreOp as u8,
            "SAFE-OP only with the identity confirmed"
        );
        assert_eq!(
            hold_command(&preop, AlState::SafeOp, identity::OK).1,
            AlState::SafeOp as u8
        );
        let faulted = track(AlState::SafeOp as u8 | AL_ERROR_FLAG);
        let (c, al) = hold_command(&faulted, AlState::SafeOp, identity::OK);
        assert_eq!(c, cw::DISABLE_VOLTAGE);
        assert_eq!(al, AlState::SafeOp as u8, "no acknowledge flag");
    }

    #[test]
    fn tunables_reach_the_law_they_belong_to() {
        let cfg = rtmaster_shared::config::Config::default_config();
        let mut st = rtmaster_shared::control::ControllerBank::new(
            &cfg,
            rtmaster_shared::config::ControllerKind::StTdc,
        );
        let law = st.law_mut(1).expect("a time-delay law");
        assert!(set_tunable(law, Tunable::Kappa, 0.75));
        assert!(!set_tunable(law, Tunable::TdcGainKgm2, 0.01));
        assert!(set_tunable(law, Tunable::LambdaPerS, 30.0));
        assert_eq!(tunable(st.law(1).unwrap(), Tunable::Kappa), 0.75);
        assert_eq!(tunable(st.law(1).unwrap(), Tunable::LambdaPerS), 30.0);
        let mut tdc = rtmaster_shared::control::ControllerBank::new(
            &cfg,
            rtmaster_shared::config::ControllerKind::Tdc,
        );
        assert!(set_tunable(
            tdc.law_mut(0).unwrap(),
            Tunable::TdcGainKgm2,
            0.02
        ));
        assert_eq!(tdc.gain_kgm2(0), 0.02);
        assert!(!set_tunable(tdc.law_mut(0).unwrap(), Tunable::Delta, 0.1));
        assert!(tunable(tdc.law(0).unwrap(), Tunable::Delta).is_nan());
        let pd = rtmaster_shared::control::ControllerBank::new(
            &cfg,
            rtmaster_shared::config::ControllerKind::PdGravity,
        );
        assert!(
            pd.law(0).is_none(),
            "PD + gravity has no time-delay law to tune"
        );
    }
}
