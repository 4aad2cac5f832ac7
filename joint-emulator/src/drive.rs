//! One joint's drive logic, free of any I/O: which frames it accepts, the AL and CiA 402 state
//! machines, the communication watchdog, and whether torque reaches the joint.

#[cfg(test)]
use rtmaster_shared::bus::Cia402State;
use rtmaster_shared::bus::{
    AlMachine, AlState, AlTransition, Cia402, Command, FrameHeader, MODE_CYCLIC_SYNC_TORQUE,
    RejectCounters, RxPdo, al_code, error_code, torque_to_increments,
};

/// Why a frame was refused (each counted in `RejectCounters`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Another master's session nonce while this joint serves one.
    ForeignMaster,
    /// A cycle number not newer than the last accepted one.
    StaleCycle,
    TorqueOutOfRange,
    UnknownControlword,
    UnsupportedMode,
    /// Nonce 0 or a slot whose cycle disagrees with the header.
    Malformed,
}

/// Outcome of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// Accepted; `reset` is true when the master requested INIT (a new session: the emulated leg
    /// starts again at rest at q = 0).
    Yes { reset: bool },
}

pub struct Drive {
    pub al: AlMachine,
    pub cia: Cia402,
    mode_display: i8,
    master_id: u64,
    last_cycle: Option<u64>,
    last_valid_ns: u64,
    watchdog_ns: u64,
    torque_limit_inc: i32,
    pub rejects: RejectCounters,
}

impl Drive {
    pub fn new(watchdog_ms: u32, torque_limit_nm: f64, torque_resolution_nm: f64) -> Drive {
        Drive {
            al: AlMachine::new(),
            cia: Cia402::new(),
            mode_display: 0,
            master_id: 0,
            last_cycle: None,
            last_valid_ns: 0,
            watchdog_ns: watchdog_ms as u64 * 1_000_000,
            torque_limit_inc: torque_to_increments(torque_limit_nm, torque_resolution_nm),
            rejects: RejectCounters::default(),
        }
    }

    pub fn mode_display(&self) -> i8 {
        self.mode_display
    }

    /// Torque reaches the joint only in OP without error, operation enabled, cyclic synchronous torque.
    pub fn torque_enabled(&self) -> bool {
        self.al.outputs_enabled()
            && self.cia.torque_enabled()
            && self.mode_display == MODE_CYCLIC_SYNC_TORQUE
    }

    /// Validate a frame's header and this joint's slot without changing any state.
    pub fn validate(&self, h: &FrameHeader, rx: &RxPdo) -> Result<(), Reject> {
        if h.master_id == 0 || rx.cycle != h.cycle {
            return Err(Reject::Malformed);
        }
        if self.master_id != 0 && h.master_id != self.master_id {
            return Err(Reject::ForeignMaster);
        }
        if h.master_id == self.master_id && self.last_cycle.is_some_and(|c| h.cycle <= c) {
            return Err(Reject::StaleCycle);
        }
        if Command::decode(rx.controlword).is_none() {
            return Err(Reject::UnknownControlword);
        }
        if rx.modes_of_operation != 0 && rx.modes_of_operation != MODE_CYCLIC_SYNC_TORQUE {
            return Err(Reject::UnsupportedMode);
        }
        if rx.target_torque_inc.unsigned_abs() > self.torque_limit_inc.unsigned_abs() {
            return Err(Reject::TorqueOutOfRange);
        }
        Ok(())
    }

    fn count(&mut self, r: Reject) {
        let c = &mut self.rejects;
        match r {
            Reject::ForeignMaster => c.foreign_master += 1,
            Reject::StaleCycle => c.stale_cycle += 1,
            Reject::TorqueOutOfRange => c.torque_out_of_range += 1,
            Reject::UnknownControlword => c.unknown_controlword += 1,
            Reject::UnsupportedMode => c.unsupported_mode += 1,
            Reject::Malformed => c.malformed += 1,
        }
    }

    /// Take in a frame at `now_ns`: validate, feed the watchdog, run both state machines.
    pub fn on_frame(
        &mut self,
        h: &FrameHeader,
        rx: &RxPdo,
        now_ns: u64,
    ) -> Result<Accepted, Reject> {
        if let Err(r) = self.validate(h, rx) {
            self.count(r);
            return Err(r);
        }
        self.master_id = h.master_id;
        self.last_cycle = Some(h.cycle);
        self.last_valid_ns = now_ns;
        let mut reset = false;
        if let AlTransition::Changed {
            to: AlState::Init, ..
        } = self.al.request(rx.requested_al_state)
        {
            // INIT restarts the application: fresh drive state, fresh leg.
            self.cia = Cia402::new();
            self.mode_display = 0;
            reset = true;
        }
        if self.al.process_data_active() {
            self.mode_display = rx.modes_of_operation;
            self.cia.apply(rx.controlword);
        }
        self.cia.tick();
        Ok(Accepted::Yes { reset })
    }

    /// Nanoseconds until the watchdog fires (None while no master is being served).
    pub fn watchdog_remaining_ns(&self, now_ns: u64) -> Option<u64> {
        (self.master_id != 0)
            .then(|| (self.last_valid_ns + self.watchdog_ns).saturating_sub(now_ns))
    }

    /// Check the watchdog. On expiry: torque off (SAFE-OP+ERR 0x001B, CiA 402 fault 0x8130) if
    /// process data was active, and the joint no longer belongs to that master. Returns true on expiry.
    pub fn check_watchdog(&mut self, now_ns: u64) -> bool {
        if self.watchdog_remaining_ns(now_ns) != Some(0) {
            return false;
        }
        if self.al.process_data_active() {
            self.al.fault(al_code::SM_WATCHDOG);
            self.cia.fault(error_code::COMMUNICATION_WATCHDOG);
            self.cia.tick();
            self.rejects.watchdog_trips += 1;
        }
        self.master_id = 0;
        self.last_cycle = None;
        true
    }

    #[cfg(test)]
    pub fn cia_state(&self) -> Cia402State {
        self.cia.state()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::bus::controlword::*;

    const RES: f64 = 1e-5;

    fn frame(
        master: u64,
        cycle: u64,
        cw: u16,
        al: AlState,
        torque_inc: i32,
    ) -> (FrameHeader, RxPdo) {
        let h = FrameHeader {
            master_id: master,
            cycle,
            sync_time_ns: cycle * 1_000_000,
            period_ns: 1_000_000,
            ..Default::default()
        };
        let rx = RxPdo {
            cycle,
            sync_time_ns: h.sync_time_ns,
            controlword: cw,
            modes_of_operation: MODE_CYCLIC_SYNC_TORQUE,
            requested_al_state: al as u8,
            target_torque_inc: torque_inc,
        };
        (h, rx)
    }

    /// Walk a drive to OP + operation enabled with master 7; returns the next cycle number.
    fn enabled_drive() -> (Drive, u64) {
        let mut d = Drive::new(100, 40.0, RES);
        let steps = [
            (DISABLE_VOLTAGE, AlState::PreOp),
            (DISABLE_VOLTAGE, AlState::SafeOp),
            (DISABLE_VOLTAGE, AlState::Op),
            (SHUTDOWN, AlState::Op),
            (SWITCH_ON_CMD, AlState::Op),
            (ENABLE_OPERATION_CMD, AlState::Op),
        ];
        for (k, (cw, al)) in steps.iter().enumerate() {
            let (h, rx) = frame(7, k as u64, *cw, *al, 0);
            d.on_frame(&h, &rx, k as u64 * 1_000_000).unwrap();
        }
        assert!(d.torque_enabled());
        (d, steps.len() as u64)
    }

    #[test]
    fn walks_to_torque_enabled() {
        let (d, _) = enabled_drive();
        assert_eq!(d.al.state(), AlState::Op);
        assert_eq!(d.cia_state(), Cia402State::OperationEnabled);
    }

    #[test]
    fn rejects_foreign_master_and_counts() {
        let (mut d, k) = enabled_drive();
        let (h, rx) = frame(8, k, ENABLE_OPERATION_CMD, AlState::Op, 0);
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::ForeignMaster));
        assert_eq!(d.rejects.foreign_master, 1);
        assert!(d.torque_enabled(), "a foreign frame changes nothing");
    }

    #[test]
    fn rejects_stale_and_repeated_cycles() {
        let (mut d, k) = enabled_drive();
        let (h, rx) = frame(7, k - 1, ENABLE_OPERATION_CMD, AlState::Op, 0);
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::StaleCycle));
        let (h, rx) = frame(7, k, ENABLE_OPERATION_CMD, AlState::Op, 0);
        assert!(d.on_frame(&h, &rx, 0).is_ok());
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::StaleCycle));
        assert_eq!(d.rejects.stale_cycle, 2);
    }

    #[test]
    fn rejects_out_of_range_torque_unknown_controlword_and_mode() {
        let (mut d, k) = enabled_drive();
        let (h, rx) = frame(7, k, ENABLE_OPERATION_CMD, AlState::Op, 4_000_001);
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::TorqueOutOfRange));
        let (h, rx) = frame(7, k, ENABLE_OPERATION_CMD, AlState::Op, -4_000_000);
        assert!(
            d.on_frame(&h, &rx, 0).is_ok(),
            "the limit itself is allowed"
        );
        let (h, rx) = frame(7, k + 1, 0x4000 | ENABLE_OPERATION_CMD, AlState::Op, 0);
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::UnknownControlword));
        let (h, mut rx) = frame(7, k + 1, ENABLE_OPERATION_CMD, AlState::Op, 0);
        rx.modes_of_operation = 8;
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::UnsupportedMode));
        let (h, mut rx) = frame(7, k + 1, ENABLE_OPERATION_CMD, AlState::Op, 0);
        rx.cycle += 1;
        assert_eq!(d.on_frame(&h, &rx, 0), Err(Reject::Malformed));
        let r = d.rejects;
        assert_eq!(
            (
                r.torque_out_of_range,
                r.unknown_controlword,
                r.unsupported_mode,
                r.malformed
            ),
            (1, 1, 1, 1)
        );
        assert_eq!(r.total(), 4);
    }

    #[test]
    fn watchdog_turns_torque_off_and_frees_the_joint_for_a_new_master() {
        let (mut d, k) = enabled_drive();
        let last = (k - 1) * 1_000_000;
        assert!(!d.check_watchdog(last + 99_000_000));
        assert!(d.torque_enabled());
        assert!(d.check_watchdog(last + 100_000_000));
        assert!(!d.torque_enabled());
        assert_eq!(d.al.state(), AlState::SafeOp);
        assert!(d.al.error());
        assert_eq!(d.al.status_code(), 0x001B);
        assert_eq!(d.cia_state(), Cia402State::Fault);
        assert_eq!(d.cia.error_code(), 0x8130);
        assert_eq!(d.rejects.watchdog_trips, 1);
        // A new master may take over, starting from INIT with acknowledge.
        let (h, rx) = frame(9, 0, DISABLE_VOLTAGE, AlState::Init, 0);
        let mut rx = rx;
        rx.requested_al_state |= rtmaster_shared::bus::AL_ACK_FLAG;
        assert_eq!(
            d.on_frame(&h, &rx, 200_000_000),
            Ok(Accepted::Yes { reset: true })
        );
        assert_eq!(d.al.state(), AlState::Init);
        assert!(!d.al.error());
        assert_eq!(d.cia_state(), Cia402State::SwitchOnDisabled);
    }

    #[test]
    fn al_below_op_keeps_torque_off_even_if_enabled() {
        let (mut d, k) = enabled_drive();
        let (h, rx) = frame(7, k, ENABLE_OPERATION_CMD, AlState::SafeOp, 0);
        d.on_frame(&h, &rx, 0).unwrap();
        assert!(!d.torque_enabled());
    }
}
