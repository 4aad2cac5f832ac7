//! The CiA 402 drive state machine (IEC 61800-7-201): controlword 0x6040 in, statusword 0x6041 out.
//!
//! Only "operation enabled" lets the target torque through; every other state holds the joint with
//! its brake and applies no torque. Quick stop holds the joint as well (torque mode has no ramp to
//! follow), and can be left straight back to "operation enabled" (quick stop option code 5 style),
//! which is what lets a master resume the healthy joints after a lost one returns.

/// Controlword bits and the commands they encode.
pub mod controlword {
    pub const SWITCH_ON: u16 = 1 << 0;
    pub const ENABLE_VOLTAGE: u16 = 1 << 1;
    pub const QUICK_STOP_N: u16 = 1 << 2;
    pub const ENABLE_OPERATION: u16 = 1 << 3;
    pub const FAULT_RESET: u16 = 1 << 7;
    pub const HALT: u16 = 1 << 8;
    /// Bits this drive understands; any other bit set makes the controlword unknown.
    pub const SUPPORTED: u16 = 0x018F;

    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON_CMD: u16 = 0x0007;
    pub const ENABLE_OPERATION_CMD: u16 = 0x000F;
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP: u16 = 0x0002;
    pub const FAULT_RESET_CMD: u16 = 0x0080;
}

/// Statusword bits.
pub mod statusword {
    pub const READY_TO_SWITCH_ON: u16 = 1 << 0;
    pub const SWITCHED_ON: u16 = 1 << 1;
    pub const OPERATION_ENABLED: u16 = 1 << 2;
    pub const FAULT: u16 = 1 << 3;
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Active low: 0 = quick stop active.
    pub const QUICK_STOP_N: u16 = 1 << 5;
    pub const SWITCH_ON_DISABLED: u16 = 1 << 6;
    pub const REMOTE: u16 = 1 << 9;
}

/// Error codes (0x603F) reported in the TxPDO.
pub mod error_code {
    pub const NONE: u16 = 0x0000;
    /// Communication: life guard / heartbeat error (the process-data watchdog).
    pub const COMMUNICATION_WATCHDOG: u16 = 0x8130;
    /// Device-specific: the AL state left OP while the drive was enabled.
    pub const AL_LEFT_OP: u16 = 0x8700;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Cia402State {
    #[default]
    NotReadyToSwitchOn = 0,
    SwitchOnDisabled = 1,
    ReadyToSwitchOn = 2,
    SwitchedOn = 3,
    OperationEnabled = 4,
    QuickStopActive = 5,
    FaultReactionActive = 6,
    Fault = 7,
}

impl Cia402State {
    /// Decode a statusword as the master sees it.
    pub fn from_statusword(sw: u16) -> Cia402State {
        if sw & 0x4F == 0x00 {
            Cia402State::NotReadyToSwitchOn
        } else if sw & 0x4F == 0x40 {
            Cia402State::SwitchOnDisabled
        } else if sw & 0x6F == 0x21 {
            Cia402State::ReadyToSwitchOn
        } else if sw & 0x6F == 0x23 {
            Cia402State::SwitchedOn
        } else if sw & 0x6F == 0x27 {
            Cia402State::OperationEnabled
        } else if sw & 0x6F == 0x07 {
            Cia402State::QuickStopActive
        } else if sw & 0x4F == 0x0F {
            Cia402State::FaultReactionActive
        } else if sw & 0x4F == 0x08 {
            Cia402State::Fault
        } else {
            Cia402State::NotReadyToSwitchOn
        }
    }
    pub fn from_u8(v: u8) -> Cia402State {
        match v {
            1 => Cia402State::SwitchOnDisabled,
            2 => Cia402State::ReadyToSwitchOn,
            3 => Cia402State::SwitchedOn,
            4 => Cia402State::OperationEnabled,
            5 => Cia402State::QuickStopActive,
            6 => Cia402State::FaultReactionActive,
            7 => Cia402State::Fault,
            _ => Cia402State::NotReadyToSwitchOn,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Cia402State::NotReadyToSwitchOn => "not ready to switch on",
            Cia402State::SwitchOnDisabled => "switch on disabled",
            Cia402State::ReadyToSwitchOn => "ready to switch on",
            Cia402State::SwitchedOn => "switched on",
            Cia402State::OperationEnabled => "operation enabled",
            Cia402State::QuickStopActive => "quick stop active",
            Cia402State::FaultReactionActive => "fault reaction active",
            Cia402State::Fault => "fault",
        }
    }
}

/// A decoded controlword command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Shutdown,
    SwitchOn,
    EnableOperation,
    DisableVoltage,
    QuickStop,
    FaultReset,
}

impl Command {
    /// `None` for a controlword with unsupported bits set.
    pub fn decode(cw: u16) -> Option<Command> {
        use controlword::*;
        if cw & !SUPPORTED != 0 {
            return None;
        }
        Some(if cw & FAULT_RESET != 0 {
            Command::FaultReset
        } else if cw & ENABLE_VOLTAGE == 0 {
            Command::DisableVoltage
        } else if cw & QUICK_STOP_N == 0 {
            Command::QuickStop
        } else if cw & SWITCH_ON == 0 {
            Command::Shutdown
        } else if cw & ENABLE_OPERATION == 0 {
            Command::SwitchOn
        } else {
            Command::EnableOperation
        })
    }
    pub fn controlword(self) -> u16 {
        use controlword::*;
        match self {
            Command::Shutdown => SHUTDOWN,
            Command::SwitchOn => SWITCH_ON_CMD,
            Command::EnableOperation => ENABLE_OPERATION_CMD,
            Command::DisableVoltage => DISABLE_VOLTAGE,
            Command::QuickStop => QUICK_STOP,
            Command::FaultReset => FAULT_RESET_CMD,
        }
    }
}

/// One drive's CiA 402 state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cia402 {
    state: Cia402State,
    last_controlword: u16,
    error_code: u16,
}

impl Cia402 {
    /// After power-on the drive initialises itself and lands in "switch on disabled" (T0/T1).
    pub fn new() -> Cia402 {
        Cia402 {
            state: Cia402State::SwitchOnDisabled,
            last_controlword: 0,
            error_code: 0,
        }
    }
    pub fn state(&self) -> Cia402State {
        self.state
    }
    pub fn error_code(&self) -> u16 {
        self.error_code
    }
    pub fn torque_enabled(&self) -> bool {
        self.state == Cia402State::OperationEnabled
    }

    pub fn statusword(&self) -> u16 {
        use statusword::*;
        let base = match self.state {
            Cia402State::NotReadyToSwitchOn => 0x0000,
            Cia402State::SwitchOnDisabled => SWITCH_ON_DISABLED,
            Cia402State::ReadyToSwitchOn => QUICK_STOP_N | READY_TO_SWITCH_ON,
            Cia402State::SwitchedOn => QUICK_STOP_N | READY_TO_SWITCH_ON | SWITCHED_ON,
            Cia402State::OperationEnabled => {
                QUICK_STOP_N | READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED
            }
            Cia402State::QuickStopActive => READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED,
            Cia402State::FaultReactionActive => {
                READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED | FAULT
            }
            Cia402State::Fault => FAULT,
        };
        let voltage = match self.state {
            Cia402State::NotReadyToSwitchOn
            | Cia402State::SwitchOnDisabled
            | Cia402State::Fault => 0,
            _ => VOLTAGE_ENABLED,
        };
        base | voltage | REMOTE
    }

    /// Apply a controlword (one per accepted frame). Returns false for an unknown controlword,
    /// which leaves the state untouched.
    pub fn apply(&mut self, cw: u16) -> bool {
        let Some(cmd) = Command::decode(cw) else {
            return false;
        };
        let rising_reset = cw & controlword::FAULT_RESET != 0
            && self.last_controlword & controlword::FAULT_RESET == 0;
        self.last_controlword = cw;
        use Cia402State as S;
        self.state = match (self.state, cmd) {
            (S::Fault, Command::FaultReset) if rising_reset => {
                self.error_code = error_code::NONE;
                S::SwitchOnDisabled
            }
            (S::Fault | S::FaultReactionActive | S::NotReadyToSwitchOn, _) => self.state,
            (S::SwitchOnDisabled, Command::Shutdown) => S::ReadyToSwitchOn,
            (S::ReadyToSwitchOn, Command::SwitchOn) => S::SwitchedOn,
            (S::ReadyToSwitchOn, Command::EnableOperation) => S::OperationEnabled,
            (S::SwitchedOn, Command::EnableOperation) => S::OperationEnabled,
            (S::OperationEnabled, Command::SwitchOn) => S::SwitchedOn,
            (S::SwitchedOn | S::OperationEnabled, Command::Shutdown) => S::ReadyToSwitchOn,
            (S::OperationEnabled, Command::QuickStop) => S::QuickStopActive,
            (S::QuickStopActive, Command::EnableOperation) => S::OperationEnabled,
            (S::QuickStopActive, Command::QuickStop) => S::QuickStopActive,
            (_, Command::DisableVoltage | Command::QuickStop) => S::SwitchOnDisabled,
            (s, _) => s,
        };
        true
    }

    /// A device fault: torque off now (fault reaction), "fault" at the next `tick`.
    pub fn fault(&mut self, code: u16) {
        if !matches!(
            self.state,
            Cia402State::Fault | Cia402State::FaultReactionActive
        ) {
            self.state = Cia402State::FaultReactionActive;
        }
        self.error_code = code;
    }

    /// Once per cycle: completes the fault reaction.
    pub fn tick(&mut self) {
        if self.state == Cia402State::FaultReactionActive {
            self.state = Cia402State::Fault;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controlword::*;

    fn enabled() -> Cia402 {
        let mut d = Cia402::new();
        assert!(d.apply(SHUTDOWN));
        assert_eq!(d.state(), Cia402State::ReadyToSwitchOn);
        assert!(d.apply(SWITCH_ON_CMD));
        assert_eq!(d.state(), Cia402State::SwitchedOn);
        assert!(!d.torque_enabled());
        assert!(d.apply(ENABLE_OPERATION_CMD));
        assert_eq!(d.state(), Cia402State::OperationEnabled);
        d
    }

    #[test]
    fn statusword_round_trips_through_the_master_decoder() {
        use Cia402State as S;
        let mut d = Cia402::new();
        assert_eq!(
            Cia402State::from_statusword(d.statusword()),
            S::SwitchOnDisabled
        );
        d.apply(SHUTDOWN);
        assert_eq!(
            Cia402State::from_statusword(d.statusword()),
            S::ReadyToSwitchOn
        );
        d.apply(SWITCH_ON_CMD);
        assert_eq!(Cia402State::from_statusword(d.statusword()), S::SwitchedOn);
        d.apply(ENABLE_OPERATION_CMD);
        assert_eq!(
            Cia402State::from_statusword(d.statusword()),
            S::OperationEnabled
        );
        assert_eq!(d.statusword() & 0x6F, 0x27);
        d.apply(QUICK_STOP);
        assert_eq!(
            Cia402State::from_statusword(d.statusword()),
            S::QuickStopActive
        );
        d.fault(error_code::COMMUNICATION_WATCHDOG);
        assert_eq!(
            Cia402State::from_statusword(d.statusword()),
            S::FaultReactionActive
        );
        d.tick();
        assert_eq!(Cia402State::from_statusword(d.statusword()), S::Fault);
    }

    #[test]
    fn enable_needs_the_whole_walk() {
        let mut d = Cia402::new();
        d.apply(ENABLE_OPERATION_CMD);
        assert_eq!(
            d.state(),
            Cia402State::SwitchOnDisabled,
            "cannot jump from switch on disabled"
        );
        let d = enabled();
        assert!(d.torque_enabled());
    }

    #[test]
    fn quick_stop_holds_and_resumes() {
        let mut d = enabled();
        d.apply(QUICK_STOP);
        assert_eq!(d.state(), Cia402State::QuickStopActive);
        assert!(!d.torque_enabled());
        d.apply(ENABLE_OPERATION_CMD);
        assert!(d.torque_enabled());
        d.apply(QUICK_STOP);
        d.apply(DISABLE_VOLTAGE);
        assert_eq!(d.state(), Cia402State::SwitchOnDisabled);
    }

    #[test]
    fn fault_needs_a_rising_reset_edge() {
        let mut d = enabled();
        d.fault(error_code::COMMUNICATION_WATCHDOG);
        assert!(!d.torque_enabled());
        assert_eq!(d.error_code(), 0x8130);
        d.apply(ENABLE_OPERATION_CMD);
        d.tick();
        assert_eq!(
            d.state(),
            Cia402State::Fault,
            "commands are ignored in fault"
        );
        d.apply(FAULT_RESET_CMD);
        assert_eq!(d.state(), Cia402State::SwitchOnDisabled);
        assert_eq!(d.error_code(), 0);
        // A held reset bit is no new edge.
        d.fault(error_code::COMMUNICATION_WATCHDOG);
        d.tick();
        d.apply(FAULT_RESET_CMD);
        assert_eq!(d.state(), Cia402State::Fault);
        d.apply(DISABLE_VOLTAGE);
        d.apply(FAULT_RESET_CMD);
        assert_eq!(d.state(), Cia402State::SwitchOnDisabled);
    }

    #[test]
    fn unknown_controlword_is_refused_and_changes_nothing() {
        let mut d = enabled();
        assert!(!d.apply(0x0010 | ENABLE_OPERATION_CMD));
        assert!(!d.apply(0x8000));
        assert_eq!(d.state(), Cia402State::OperationEnabled);
        assert_eq!(Command::decode(0x000B), Some(Command::QuickStop));
        assert_eq!(Command::decode(0x000E), Some(Command::Shutdown));
    }
}
