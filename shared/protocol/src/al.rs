//! The EtherCAT application-layer (AL) state machine of one device (ETG.1000.6, simplified).
//!
//! The master writes a requested state (plus the acknowledge flag) into every frame's RxPDO; the
//! device answers with its state, the error flag and an AL status code. Pure code, so the emulator
//! and the master's expectations are tested without a bus.

/// AL state codes as in the AL status register (0x0130).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum AlState {
    #[default]
    Init = 1,
    PreOp = 2,
    SafeOp = 4,
    Op = 8,
}

impl AlState {
    pub fn from_u8(v: u8) -> Option<AlState> {
        match v & 0x0F {
            1 => Some(AlState::Init),
            2 => Some(AlState::PreOp),
            4 => Some(AlState::SafeOp),
            8 => Some(AlState::Op),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            AlState::Init => "INIT",
            AlState::PreOp => "PRE-OP",
            AlState::SafeOp => "SAFE-OP",
            AlState::Op => "OP",
        }
    }
}

/// Bit of the AL status register (device → master): the device is in error.
pub const AL_ERROR_FLAG: u8 = 0x10;
/// Bit of the AL control register (master → device): acknowledge the error.
pub const AL_ACK_FLAG: u8 = 0x10;

/// AL status codes (0x0134) used here.
pub mod al_code {
    pub const NO_ERROR: u16 = 0x0000;
    /// Requested state change not allowed from the current state (e.g. INIT → OP).
    pub const INVALID_STATE_CHANGE: u16 = 0x0011;
    /// Requested state unknown.
    pub const UNKNOWN_STATE: u16 = 0x0012;
    /// Sync-manager watchdog: no valid process data for longer than the watchdog time.
    pub const SM_WATCHDOG: u16 = 0x001B;

    pub fn describe(code: u16) -> &'static str {
        match code {
            NO_ERROR => "no error",
            INVALID_STATE_CHANGE => "invalid requested state change",
            UNKNOWN_STATE => "unknown requested state",
            SM_WATCHDOG => "sync manager watchdog",
            _ => "unknown AL status code",
        }
    }
}

/// What a request did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlTransition {
    /// Nothing changed (already there, or ignored while in error without acknowledge).
    None,
    Changed {
        from: AlState,
        to: AlState,
    },
    /// The request was refused: the error flag is now set with this code.
    Refused(u16),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AlMachine {
    state: AlState,
    error: bool,
    status_code: u16,
}

impl AlMachine {
    pub fn new() -> AlMachine {
        AlMachine::default()
    }
    pub fn state(&self) -> AlState {
        self.state
    }
    pub fn error(&self) -> bool {
        self.error
    }
    pub fn status_code(&self) -> u16 {
        self.status_code
    }
    /// The AL status register: state code | error flag.
    pub fn register(&self) -> u8 {
        self.state as u8 | if self.error { AL_ERROR_FLAG } else { 0 }
    }
    /// Outputs (torque) may only act in OP without error.
    pub fn outputs_enabled(&self) -> bool {
        self.state == AlState::Op && !self.error
    }
    /// Cyclic process data is exchanged from SAFE-OP upwards.
    pub fn process_data_active(&self) -> bool {
        self.state >= AlState::SafeOp
    }
    /// Mailbox (parameter access) is available from PRE-OP upwards.
    pub fn mailbox_active(&self) -> bool {
        self.state >= AlState::PreOp
    }

    /// Apply an AL control value (requested state | optional acknowledge flag).
    ///
    /// While the error flag is set, requests without acknowledge are ignored (the master must first
    /// see and acknowledge the error); with acknowledge the error is cleared and the request is then
    /// evaluated like any other.
    pub fn request(&mut self, control: u8) -> AlTransition {
        if self.error {
            if control & AL_ACK_FLAG == 0 {
                return AlTransition::None;
            }
            self.error = false;
            self.status_code = al_code::NO_ERROR;
        }
        let Some(target) = AlState::from_u8(control & 0x0F) else {
            return self.refuse(al_code::UNKNOWN_STATE);
        };
        let from = self.state;
        if target == from {
            return AlTransition::None;
        }
        let allowed = matches!(
            (from, target),
            (_, AlState::Init)
                | (AlState::Init, AlState::PreOp)
                | (AlState::PreOp, AlState::SafeOp)
                | (AlState::SafeOp, AlState::Op)
                | (AlState::Op, AlState::SafeOp)
                | (AlState::Op, AlState::PreOp)
                | (AlState::SafeOp, AlState::PreOp)
        );
        if !allowed {
            return self.refuse(al_code::INVALID_STATE_CHANGE);
        }
        self.state = target;
        AlTransition::Changed { from, to: target }
    }

    /// A local error (e.g. the watchdog): fall back to SAFE-OP (if above) with the error flag.
    pub fn fault(&mut self, code: u16) -> AlTransition {
        let from = self.state;
        if self.state > AlState::SafeOp {
            self.state = AlState::SafeOp;
        }
        self.error = true;
        self.status_code = code;
        if from != self.state {
            AlTransition::Changed {
                from,
                to: self.state,
            }
        } else {
            AlTransition::Refused(code)
        }
    }

    fn refuse(&mut self, code: u16) -> AlTransition {
        self.error = true;
        self.status_code = code;
        AlTransition::Refused(code)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk_to_op() -> AlMachine {
        let mut m = AlMachine::new();
        for s in [AlState::PreOp, AlState::SafeOp, AlState::Op] {
            assert!(matches!(m.request(s as u8), AlTransition::Changed { to, .. } if to == s));
        }
        m
    }

    #[test]
    fn walks_init_preop_safeop_op() {
        let m = walk_to_op();
        assert_eq!(m.state(), AlState::Op);
        assert!(m.outputs_enabled());
        assert_eq!(m.register(), 8);
    }

    #[test]
    fn skipping_a_state_is_refused_with_0x0011() {
        let mut m = AlMachine::new();
        assert_eq!(
            m.request(AlState::Op as u8),
            AlTransition::Refused(al_code::INVALID_STATE_CHANGE)
        );
        assert_eq!(m.state(), AlState::Init);
        assert!(m.error());
        assert_eq!(m.register(), 1 | AL_ERROR_FLAG);
        // Without acknowledge nothing moves.
        assert_eq!(m.request(AlState::PreOp as u8), AlTransition::None);
        assert_eq!(m.state(), AlState::Init);
        // Acknowledge clears the error and performs the valid request.
        assert!(matches!(
            m.request(AlState::PreOp as u8 | AL_ACK_FLAG),
            AlTransition::Changed { .. }
        ));
        assert_eq!(m.state(), AlState::PreOp);
        assert!(!m.error());
        assert_eq!(m.status_code(), 0);
    }

    #[test]
    fn unknown_state_is_0x0012() {
        let mut m = AlMachine::new();
        assert_eq!(m.request(3), AlTransition::Refused(al_code::UNKNOWN_STATE));
        assert_eq!(m.status_code(), 0x0012);
    }

    #[test]
    fn watchdog_drops_op_to_safeop_with_error_and_ack_recovers() {
        let mut m = walk_to_op();
        m.fault(al_code::SM_WATCHDOG);
        assert_eq!(m.state(), AlState::SafeOp);
        assert!(m.error());
        assert!(!m.outputs_enabled());
        assert_eq!(m.status_code(), 0x001B);
        assert_eq!(
            m.request(AlState::Op as u8),
            AlTransition::None,
            "no ack, no move"
        );
        m.request(AlState::SafeOp as u8 | AL_ACK_FLAG);
        assert!(!m.error());
        m.request(AlState::Op as u8);
        assert!(m.outputs_enabled());
    }

    #[test]
    fn any_state_may_go_back_to_init() {
        let mut m = walk_to_op();
        assert!(matches!(
            m.request(AlState::Init as u8),
            AlTransition::Changed {
                to: AlState::Init,
                ..
            }
        ));
        assert!(!m.mailbox_active());
    }
}
