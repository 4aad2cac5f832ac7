//! `rtmaster status`, `stop` and the operator commands (`reset`, `state`, `gains --set`): one
//! request-response service served by the daemon's supervisor thread (never the RT thread).
//! Fixed-size, so it travels without serialisation. Every reply is a whole snapshot (states, PDOs,
//! identities, controller parameters); a command's reply also carries its verdict.

use crate::config::MAX_JOINTS;
use crate::mailbox::Identity;
use crate::pdo::{RxPdo, TxPdo};
use iceoryx2::prelude::ZeroCopySend;

/// Copy `s` into a NUL-padded fixed buffer (truncated at a char boundary).
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

pub fn read_fixed_str(b: &[u8]) -> &str {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    std::str::from_utf8(&b[..end]).unwrap_or("?")
}

/// `rt_page_faults_*` before the steady-state loop has begun (or when unreadable).
pub const NOT_IN_STEADY_STATE: u64 = u64::MAX;

/// `StatusRequest::joint` / `role`: every joint (every role).
pub const ALL: u8 = u8::MAX;

#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusCommand {
    Status = 1,
    Stop = 2,
    /// Acknowledge a drive fault or AL error, end an operator hold, back to OP (`joint`).
    Reset = 3,
    /// Hold `joint` in the AL state `arg` (INIT, PRE-OP, SAFE-OP), or end the hold (OP).
    State = 4,
    /// Set the parameter `arg` (a [`Tunable`]) of the joints of `role` to `value`.
    SetGain = 5,
}

impl StatusCommand {
    pub fn from_u8(v: u8) -> Option<StatusCommand> {
        Some(match v {
            1 => StatusCommand::Status,
            2 => StatusCommand::Stop,
            3 => StatusCommand::Reset,
            4 => StatusCommand::State,
            5 => StatusCommand::SetGain,
            _ => return None,
        })
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.StatusRequest.v2")]
pub struct StatusRequest {
    /// `StatusCommand`.
    pub command: u8,
    /// Bus index of the joint (`Reset`, `State`).
    pub joint: u8,
    /// `State`: the `AlState` code asked for. `SetGain`: the `Tunable` code.
    pub arg: u8,
    /// `SetGain`: the role (0 hip, 1 knee, 2 ankle: the index of the configuration's arrays) or
    /// [`ALL`].
    pub role: u8,
    pub _pad: [u8; 4],
    /// `SetGain`: the new value, in the unit of the key.
    pub value: f64,
}

impl StatusRequest {
    pub fn new(command: StatusCommand) -> StatusRequest {
        StatusRequest {
            command: command as u8,
            joint: ALL,
            role: ALL,
            ..Default::default()
        }
    }
}

/// A controller parameter `rtmaster gains --set` may change while the loop runs. The key is the
/// configuration's (one name everywhere); per-role keys take `[i]` (0 hip, 1 knee, 2 ankle) or,
/// without an index, set every role.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tunable {
    /// λ of eq. (12), both controllers.
    LambdaPerS = 1,
    /// TDC's constant M̄.
    TdcGainKgm2 = 2,
    /// ST-TDC's κ of eq. (18).
    Kappa = 3,
    /// ST-TDC's δ of eq. (18).
    Delta = 4,
    /// ST-TDC's per-joint ceiling on M̄ (docs/design.md item 2).
    GainCeilingKgm2 = 5,
}

impl Tunable {
    pub const EVERY: [Tunable; 5] = [
        Tunable::LambdaPerS,
        Tunable::TdcGainKgm2,
        Tunable::Kappa,
        Tunable::Delta,
        Tunable::GainCeilingKgm2,
    ];

    pub fn from_u8(v: u8) -> Option<Tunable> {
        Tunable::EVERY.into_iter().find(|t| *t as u8 == v)
    }

    /// The configuration key.
    pub fn key(self) -> &'static str {
        match self {
            Tunable::LambdaPerS => "controller.lambda_per_s",
            Tunable::TdcGainKgm2 => "controller.tdc.gain_kgm2",
            Tunable::Kappa => "controller.st_tdc.kappa",
            Tunable::Delta => "controller.st_tdc.delta",
            Tunable::GainCeilingKgm2 => "controller.st_tdc.gain_ceiling_kgm2",
        }
    }

    /// Short column name for tables.
    pub fn column(self) -> &'static str {
        match self {
            Tunable::LambdaPerS => "lambda",
            Tunable::TdcGainKgm2 => "gain",
            Tunable::Kappa => "kappa",
            Tunable::Delta => "delta",
            Tunable::GainCeilingKgm2 => "ceiling",
        }
    }

    /// Per role (an array of the configuration) or one value for every joint.
    pub fn per_role(self) -> bool {
        self != Tunable::LambdaPerS
    }

    /// The controller it belongs to: 0 TDC, 1 ST-TDC (as `StatusReply::controller`); None: both
    /// time-delay laws (PD + gravity has none of these).
    pub fn controller(self) -> Option<u8> {
        match self {
            Tunable::LambdaPerS => None,
            Tunable::TdcGainKgm2 => Some(0),
            _ => Some(1),
        }
    }

    /// `KEY` or `KEY[i]` → the parameter and the role (None: every role).
    pub fn parse_key(key: &str) -> Result<(Tunable, Option<usize>), String> {
        let (name, role) = match key.split_once('[') {
            Some((n, rest)) => {
                let i = rest
                    .strip_suffix(']')
                    .and_then(|i| i.parse::<usize>().ok())
                    .filter(|&i| i < crate::config::JOINTS_PER_LEG)
                    .ok_or_else(|| {
                        format!("{key:?}: the index must be 0 (hip), 1 (knee) or 2 (ankle)")
                    })?;
                (n, Some(i))
            }
            None => (key, None),
        };
        let keys: Vec<&str> = Tunable::EVERY.iter().map(|t| t.key()).collect();
        let t = Tunable::EVERY
            .into_iter()
            .find(|t| t.key() == name)
            .ok_or_else(|| {
                format!(
                    "{name:?} cannot be set at runtime; these can: {}",
                    keys.join(", ")
                )
            })?;
        if role.is_some() && !t.per_role() {
            return Err(format!(
                "{key:?}: {name} is one value for every joint (no index)"
            ));
        }
        Ok((t, role))
    }
}

/// Why the daemon refused an operator command (`StatusReply::refusal`, and value2 of the
/// `OperatorRefused` event).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    ShuttingDown = 1,
    StartingUp = 2,
    JointLost = 3,
    NothingToReset = 4,
    AlreadyThere = 5,
    HasError = 6,
    OtherController = 7,
    OutOfRange = 8,
    AboveStabilityBound = 9,
    RemovesCeiling = 10,
    NotTaken = 11,
    NotSeen = 12,
    BadRequest = 13,
}

impl Refusal {
    pub fn from_u8(v: u8) -> Option<Refusal> {
        use Refusal::*;
        [
            ShuttingDown,
            StartingUp,
            JointLost,
            NothingToReset,
            AlreadyThere,
            HasError,
            OtherController,
            OutOfRange,
            AboveStabilityBound,
            RemovesCeiling,
            NotTaken,
            NotSeen,
            BadRequest,
        ]
        .into_iter()
        .find(|r| *r as u8 == v)
    }

    /// The reason in a few words (the reply's message says more).
    pub fn text(self) -> &'static str {
        match self {
            Refusal::ShuttingDown => "the daemon is shutting down",
            Refusal::StartingUp => "start-up has not finished (it walks every joint to OP)",
            Refusal::JointLost => "the joint is lost (a command needs its replies)",
            Refusal::NothingToReset => "no fault, no error and no hold: nothing to reset",
            Refusal::AlreadyThere => "the joint is already in that state",
            Refusal::HasError => "the joint has an error: acknowledge it with `rtmaster reset`",
            Refusal::OtherController => "not a parameter of the running controller",
            Refusal::OutOfRange => "outside the configuration's range",
            Refusal::AboveStabilityBound => "above the stability bound 2 J_eff",
            Refusal::RemovesCeiling => "removing the gain ceiling at runtime is unsafe",
            Refusal::NotTaken => "the RT loop did not take the command in time",
            Refusal::NotSeen => "the joint has not answered in this session",
            Refusal::BadRequest => "malformed request",
        }
    }
}

/// The code of an operator command in its events (value of `OperatorCommand` and
/// `OperatorRefused`): the `StatusCommand`, or 64 + the `Tunable` for `gains --set`.
pub fn operator_code(command: StatusCommand, tunable: Option<Tunable>) -> u8 {
    match (command, tunable) {
        (StatusCommand::SetGain, Some(t)) => 64 + t as u8,
        (c, _) => c as u8,
    }
}

/// What an operator command did, in words, from its event: `code` as [`operator_code`], `arg` the
/// AL state code (`state`) or the new value (`gains --set`).
pub fn describe_operator(code: u8, arg: f64) -> String {
    if code > 64
        && let Some(t) = Tunable::from_u8(code - 64)
    {
        return format!("operator set {} = {arg}", t.key());
    }
    match StatusCommand::from_u8(code) {
        Some(StatusCommand::Reset) => "operator reset: error acknowledged, back to OP".into(),
        Some(StatusCommand::State) => match crate::al::AlState::from_u8(arg as u8) {
            Some(crate::al::AlState::Op) => "operator state OP: hold ended, back to OP".into(),
            Some(s) => format!("operator state {}: held there, torque off", s.as_str()),
            None => format!("operator state 0x{:02X}", arg as u8),
        },
        _ => format!("operator command {code}"),
    }
}

/// The name of an operator command, for refusals (`reset`, `state`, `gains --set KEY`).
pub fn operator_name(code: u8) -> String {
    if code > 64
        && let Some(t) = Tunable::from_u8(code - 64)
    {
        return format!("gains --set {}", t.key());
    }
    match StatusCommand::from_u8(code) {
        Some(StatusCommand::Reset) => "reset".into(),
        Some(StatusCommand::State) => "state".into(),
        _ => format!("command {code}"),
    }
}

/// `JointStatus::hold`.
pub mod hold {
    pub const NONE: u8 = 0;
    /// `rtmaster state JOINT init|preop|safeop`.
    pub const OPERATOR: u8 = 1;
    /// A drive fault kept for `rtmaster reset` (`bus.on_drive_fault = "hold"`).
    pub const FAULT: u8 = 2;
}

/// `StatusReply::outcome`.
pub mod outcome {
    /// A status or stop request (no command).
    pub const NONE: u8 = 0;
    pub const ACCEPTED: u8 = 1;
    pub const REFUSED: u8 = 2;
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.JointStatus.v3")]
pub struct JointStatus {
    pub name: [u8; 32],
    pub leg_name: [u8; 32],
    /// AL status register as last reported (state | error flag).
    pub al_state: u8,
    /// `Cia402State` decoded from the last statusword.
    pub cia402_state: u8,
    /// 1 while the master counts the joint as lost.
    pub lost: u8,
    /// 1 once a reply of this session has been seen: a joint never seen is "not seen", not lost.
    pub seen: u8,
    pub statusword: u16,
    pub al_status_code: u16,
    pub error_code: u16,
    pub consecutive_misses: u16,
    /// The supervisor's mailbox identity check: 0 not done, 1 requested, 2 ok, 3 mismatch.
    pub identity_state: u8,
    /// [`hold`] code.
    pub hold: u8,
    /// The AL state an operator hold keeps (`AlState` code; 0 without a hold).
    pub hold_al_state: u8,
    pub leg_index: u8,
    pub _pad: [u8; 4],
    pub misses_total: u64,
    pub lost_events: u32,
    pub recoveries: u32,
    pub rejected_frames: u64,
    pub position_actual_inc: i32,
    pub _pad2: u32,
    /// The joint's slot of the last frame sent (controlword, mode, AL request, target torque).
    pub rx: RxPdo,
    /// The newest reply of this session (all zero before the first).
    pub tx: TxPdo,
    /// Controller parameters in force; NaN where the running controller has none.
    pub lambda_per_s: f64,
    /// M̄ now (TDC: constant; ST-TDC: the adapted gain).
    pub gain_kgm2: f64,
    pub kappa: f64,
    pub delta: f64,
    /// 0 = none.
    pub gain_ceiling_kgm2: f64,
    /// What the device reported over the mailbox (all zero until read).
    pub identity: Identity,
    /// The emulator's real-time settings as it read them back (compact `RtReport` line, collected
    /// by `launch` from the emulator's start-up output; empty when the joint was started elsewhere).
    pub rt_settings: [u8; 128],
}

impl Default for JointStatus {
    fn default() -> Self {
        JointStatus {
            name: [0; 32],
            leg_name: [0; 32],
            al_state: 0,
            cia402_state: 0,
            lost: 0,
            seen: 0,
            statusword: 0,
            al_status_code: 0,
            error_code: 0,
            consecutive_misses: 0,
            identity_state: 0,
            hold: hold::NONE,
            hold_al_state: 0,
            leg_index: 0,
            _pad: [0; 4],
            misses_total: 0,
            lost_events: 0,
            recoveries: 0,
            rejected_frames: 0,
            position_actual_inc: 0,
            _pad2: 0,
            rx: RxPdo::default(),
            tx: TxPdo::default(),
            lambda_per_s: f64::NAN,
            gain_kgm2: f64::NAN,
            kappa: f64::NAN,
            delta: f64::NAN,
            gain_ceiling_kgm2: f64::NAN,
            identity: Identity::default(),
            rt_settings: [0; 128],
        }
    }
}

impl JointStatus {
    /// The value of `t` in force for this joint (NaN: not the running controller's).
    pub fn param(&self, t: Tunable) -> f64 {
        match t {
            Tunable::LambdaPerS => self.lambda_per_s,
            Tunable::TdcGainKgm2 => self.gain_kgm2,
            Tunable::Kappa => self.kappa,
            Tunable::Delta => self.delta,
            Tunable::GainCeilingKgm2 => self.gain_ceiling_kgm2,
        }
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.StatusReply.v3")]
pub struct StatusReply {
    pub pid: u32,
    pub joint_count: u8,
    /// `ClockMode`.
    pub clock: u8,
    /// `ControllerKind::code()` (0 tdc, 1 st-tdc, 2 pd-gravity).
    pub controller: u8,
    /// 0 starting, 1 running the trajectory, 2 stopping, 3 finished.
    pub phase: u8,
    /// [`outcome`] of the command this replies to.
    pub outcome: u8,
    /// `Refusal` code when refused (0 otherwise).
    pub refusal: u8,
    /// `bus.on_drive_fault`: 0 acknowledge, 1 hold.
    pub on_drive_fault: u8,
    pub _pad: [u8; 5],
    pub master_id: u64,
    pub cycle: u64,
    pub control_cycle: u64,
    /// Control cycles of the whole trajectory.
    pub control_cycles_planned: u64,
    pub period_ns: u64,
    pub wkc_complete: u64,
    pub wkc_incomplete: u64,
    pub wkc_zero: u64,
    pub missed_deadlines: u64,
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_max_ns: u64,
    pub round_trip_p50_ns: u64,
    pub round_trip_p99_ns: u64,
    pub round_trip_max_ns: u64,
    pub log_drops: u64,
    pub log_path: [u8; 256],
    /// The RT thread's `RtReport` line (what the kernel reports in force).
    pub rt_settings: [u8; 256],
    /// The answer to an operator command, one line: what was done, or why not.
    pub message: [u8; 256],
    /// Page faults of the RT thread in the steady-state loop so far (from the arming cycle on);
    /// [`NOT_IN_STEADY_STATE`] before it.
    pub rt_page_faults_minor: u64,
    pub rt_page_faults_major: u64,
    pub joints: [JointStatus; MAX_JOINTS],
}

impl Default for StatusReply {
    fn default() -> Self {
        StatusReply {
            pid: 0,
            joint_count: 0,
            clock: 0,
            controller: 0,
            phase: 0,
            outcome: outcome::NONE,
            refusal: 0,
            on_drive_fault: 0,
            _pad: [0; 5],
            master_id: 0,
            cycle: 0,
            control_cycle: 0,
            control_cycles_planned: 0,
            period_ns: 0,
            wkc_complete: 0,
            wkc_incomplete: 0,
            wkc_zero: 0,
            missed_deadlines: 0,
            latency_p50_ns: 0,
            latency_p99_ns: 0,
            latency_max_ns: 0,
            round_trip_p50_ns: 0,
            round_trip_p99_ns: 0,
            round_trip_max_ns: 0,
            log_drops: 0,
            log_path: [0; 256],
            rt_settings: [0; 256],
            message: [0; 256],
            rt_page_faults_minor: 0,
            rt_page_faults_major: 0,
            joints: [JointStatus::default(); MAX_JOINTS],
        }
    }
}

impl StatusReply {
    pub fn phase_str(&self) -> &'static str {
        match self.phase {
            0 => "starting",
            1 => "running",
            2 => "stopping",
            _ => "finished",
        }
    }

    pub fn controller_str(&self) -> &'static str {
        crate::config::ControllerKind::from_code(self.controller).map_or("unknown", |k| k.as_str())
    }

    /// The joints of this session, in bus order.
    pub fn joints(&self) -> &[JointStatus] {
        &self.joints[..(self.joint_count as usize).min(MAX_JOINTS)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_strings_round_trip_and_truncate() {
        let b: [u8; 8] = fixed_str("r_hip");
        assert_eq!(read_fixed_str(&b), "r_hip");
        let b: [u8; 4] = fixed_str("abcdef");
        assert_eq!(read_fixed_str(&b), "abcd");
        let b: [u8; 3] = fixed_str("aé");
        assert_eq!(read_fixed_str(&b), "aé");
        let b: [u8; 2] = fixed_str("aé");
        assert_eq!(read_fixed_str(&b), "a");
    }

    #[test]
    fn tunable_keys_parse_with_and_without_a_role() {
        assert_eq!(
            Tunable::parse_key("controller.lambda_per_s"),
            Ok((Tunable::LambdaPerS, None))
        );
        assert_eq!(
            Tunable::parse_key("controller.st_tdc.kappa[2]"),
            Ok((Tunable::Kappa, Some(2)))
        );
        assert_eq!(
            Tunable::parse_key("controller.tdc.gain_kgm2"),
            Ok((Tunable::TdcGainKgm2, None))
        );
        let e = Tunable::parse_key("controller.st_tdc.kappa[3]").unwrap_err();
        assert!(e.contains("0 (hip)"), "{e}");
        let e = Tunable::parse_key("controller.lambda_per_s[1]").unwrap_err();
        assert!(e.contains("no index"), "{e}");
        let e = Tunable::parse_key("drive.gear_ratio").unwrap_err();
        assert!(
            e.contains("cannot be set at runtime") && e.contains("controller.st_tdc.delta"),
            "{e}"
        );
        for t in Tunable::EVERY {
            assert_eq!(Tunable::from_u8(t as u8), Some(t));
            let code = operator_code(StatusCommand::SetGain, Some(t));
            assert!(describe_operator(code, 0.5).contains(t.key()));
        }
    }

    #[test]
    fn refusals_round_trip() {
        for v in 1..=13 {
            let r = Refusal::from_u8(v).expect("code");
            assert_eq!(r as u8, v);
            assert!(!r.text().is_empty());
        }
        assert_eq!(Refusal::from_u8(0), None);
    }
}
