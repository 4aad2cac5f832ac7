//! The in-process bus: the legs' physics and drives stepped in this process, behind the same
//! [`Transport`] seam as the iceoryx2 bus, so `sim` runs the master's own loop (`Master`, with its
//! WKC judgement, lifecycle and loss handling) on the emulators' arithmetic.
//!
//! Each leg is one [`LegPlant`]: its three drives (the emulator's own `Drive`: AL and CiA 402
//! state machines, frame validation) and one monolithic integration of the leg per period. The
//! emulators each integrate a full replica of their leg and keep their own coordinate; fed their
//! mates' states every period that is the monolithic leg bit for bit
//! (joint-emulator/src/replica.rs, `three_replicas_equal_the_monolithic_leg`), so one integration
//! per leg here gives what lockstep's three give, at a third of the cost. What happens per frame
//! follows `Joint::on_frame` (joint-emulator/src/joint.rs): INIT resets the leg, a gap of missing
//! frames is integrated with the torques the drives hold (`joint_emulator::hold`), the new torque
//! acts from the frame's instant (plus the configured transport delay, the previous setpoint
//! acting until then), a joint whose drive is not enabled is held by its brake.
//!
//! A frame is taken in when the master sends it and answered at the master's next `receive`, so
//! between the two the legs stand at t_k, the instant the record of cycle k describes (what the
//! divergence check reads).

#![allow(clippy::needless_range_loop)] // a leg's slots live in parallel fixed-size arrays

use crate::master::Transport;
use joint_emulator::drive::{Accepted, Drive};
use joint_emulator::hold::SetpointHold;
use rtmaster_shared::bus::{JointReply, LegFrame, TxPdo, increments_to_torque};
use rtmaster_shared::config::{Config, JOINTS_PER_LEG, MAX_JOINTS, MAX_LEGS};
use rtmaster_shared::model::{Encoder, JointPhys, LegIntegrator, LegState};

const N: usize = JOINTS_PER_LEG;

/// One leg: three drives, one state.
pub struct LegPlant {
    drives: [Drive; N],
    state: LegState,
    encoders: [Encoder; N],
    /// What the drives apply while no fresh setpoint is in (the emulators' rule, `hold.rs`).
    hold: SetpointHold,
    braked: [bool; N],
    applied_inc: [i32; N],
    /// The leg stands at t_{state_cycle} (None: no frame since INIT).
    state_cycle: Option<u64>,
    /// Longest gap of missing frames integrated with held torques (beyond it the watchdog fired).
    max_gap_periods: u64,
    limit_nm: [f64; N],
    resolution_nm: f64,
    /// The frame taken in and not yet answered.
    pending: Option<LegFrame>,
}

/// The whole robot's in-process bus.
pub struct InProcessBus {
    integrator: LegIntegrator,
    legs: Vec<LegPlant>,
    /// New torques reach the joints this many sub-steps after t_k (`sim --torque-delay-us`).
    delay_substeps: u32,
    replies: [Option<JointReply>; MAX_JOINTS],
}

impl LegPlant {
    fn new(cfg: &Config, leg: usize) -> LegPlant {
        LegPlant {
            drives: std::array::from_fn(|s| {
                Drive::new(
                    cfg.drive.watchdog_ms,
                    cfg.robot.drives[s].torque_limit_nm,
                    cfg.drive.torque_resolution_nm,
                )
            }),
            state: LegState::at_rest([0.0; N]),
            encoders: std::array::from_fn(|s| Encoder::for_joint(cfg, leg * N + s)),
            hold: SetpointHold::new(cfg.drive.hold_mean_of_setpoints),
            braked: [true; N],
            applied_inc: [0; N],
            state_cycle: None,
            max_gap_periods: (u64::from(cfg.drive.watchdog_ms) * 1_000_000)
                .div_ceil(cfg.cycle.period_ns),
            limit_nm: std::array::from_fn(|s| cfg.robot.drives[s].torque_limit_nm),
            resolution_nm: cfg.drive.torque_resolution_nm,
            pending: None,
        }
    }

    /// The leg's joints now.
    pub fn state(&self) -> &LegState {
        &self.state
    }

    fn integrate(&mut self, integ: &LegIntegrator, torque_nm: &[f64; N], substeps: u32) {
        if substeps == 0 {
            return;
        }
        let held = self.state;
        integ.step(&mut self.state, torque_nm, substeps);
        for s in 0..N {
            if self.braked[s] {
                self.state.joints[s] = JointPhys {
                    qd_rad_s: 0.0,
                    stuck: true,
                    ..held.joints[s]
                };
            }
        }
    }

    /// Frame k as each drive takes it in, the leg integrated to t_{k+1}, every accepting joint's
    /// reply (written into `out` by slot).
    fn answer(
        &mut self,
        integ: &LegIntegrator,
        delay_substeps: u32,
        f: &LegFrame,
        out: &mut [Option<JointReply>],
    ) {
        let h = f.header;
        let mut accepted = [false; N];
        let mut reset = false;
        for s in 0..N {
            if let Ok(Accepted::Yes { reset: r }) =
                self.drives[s].on_frame(&h, &f.joints[s], h.sync_time_ns)
            {
                accepted[s] = true;
                reset |= r;
            }
        }
        if !accepted.iter().any(|&a| a) {
            return;
        }
        if reset {
            self.state = LegState::at_rest([0.0; N]);
            self.hold.reset();
            self.braked = [true; N];
            self.state_cycle = None;
        }
        let k = h.cycle;
        let n = self.state_cycle.unwrap_or(k);
        let per_period = integ.substeps_per_period();
        if k > n {
            let held = self.hold.held_nm();
            let periods = (k - n).min(self.max_gap_periods) as u32;
            self.integrate(integ, &held, periods * per_period);
        }
        let mut torque_nm = [0.0; N];
        let mut braked = [true; N];
        for s in 0..N {
            if self.drives[s].torque_enabled() {
                let t = increments_to_torque(f.joints[s].target_torque_inc, self.resolution_nm);
                torque_nm[s] = t.clamp(-self.limit_nm[s], self.limit_nm[s]);
                braked[s] = false;
            }
            self.applied_inc[s] = if braked[s] {
                0
            } else {
                f.joints[s].target_torque_inc
            };
        }
        let before = delay_substeps.min(per_period);
        if before > 0 {
            // The modelled transport delay: the previous setpoint acts until this one arrives.
            let last = self.hold.last_nm();
            self.integrate(integ, &last, before);
        }
        self.braked = braked;
        self.integrate(integ, &torque_nm, per_period - before);
        self.hold.push(&torque_nm);
        self.state_cycle = Some(k + 1);
        for s in 0..N {
            if !accepted[s] {
                continue;
            }
            let d = &self.drives[s];
            let own = self.state.joints[s];
            out[s] = Some(JointReply {
                master_id: h.master_id,
                // One process for the whole simulated bus, never restarted.
                instance_id: 1,
                frame_rx_ns: h.sync_time_ns,
                reply_tx_ns: h.sync_time_ns,
                tx: TxPdo {
                    cycle: k,
                    latch_time_ns: h.sync_time_ns + h.period_ns,
                    statusword: d.cia.statusword(),
                    mode_display: d.mode_display(),
                    al_state: d.al.register(),
                    al_status_code: d.al.status_code(),
                    error_code: d.cia.error_code(),
                    position_actual_inc: self.encoders[s].counts(own.q_rad),
                    velocity_actual_inc_s: (own.qd_rad_s / self.encoders[s].resolution_rad())
                        .round() as i32,
                    torque_actual_inc: self.applied_inc[s],
                },
                rejects: d.rejects,
                // Set by the bus, which knows the leg's place in bus order.
                joint_index: 0,
                _pad: [0; 7],
            });
        }
    }
}

impl InProcessBus {
    pub fn new(cfg: &Config, delay_substeps: u32) -> InProcessBus {
        InProcessBus {
            integrator: LegIntegrator::from_config(cfg),
            legs: (0..cfg.legs.len().min(MAX_LEGS))
                .map(|l| LegPlant::new(cfg, l))
                .collect(),
            delay_substeps,
            replies: [None; MAX_JOINTS],
        }
    }

    pub fn legs(&self) -> &[LegPlant] {
        &self.legs
    }

    pub fn integrator(&self) -> &LegIntegrator {
        &self.integrator
    }

    /// Answer every frame taken in since the last call.
    fn answer_pending(&mut self) {
        for (l, leg) in self.legs.iter_mut().enumerate() {
            if let Some(f) = leg.pending.take() {
                let out = &mut self.replies[l * N..(l + 1) * N];
                leg.answer(&self.integrator, self.delay_substeps, &f, out);
                for (s, r) in out.iter_mut().enumerate() {
                    if let Some(r) = r {
                        r.joint_index = (l * N + s) as u8;
                    }
                }
            }
        }
    }
}

impl Transport for InProcessBus {
    fn receive(&mut self, master_id: u64, newest: &mut [Option<JointReply>]) {
        self.answer_pending();
        for (slot, r) in newest.iter_mut().zip(self.replies.iter_mut()) {
            if let Some(r) = r.take()
                && r.master_id == master_id
            {
                *slot = Some(r);
            }
        }
    }

    /// Every reply is in by the time `receive` returns: nothing to wait for.
    fn wait_for_replies(&mut self, _timeout_ns: u64) {}

    fn send(&mut self, leg: usize, frame: &LegFrame) -> bool {
        match self.legs.get_mut(leg) {
            Some(l) => {
                l.pending = Some(*frame);
                true
            }
            None => false,
        }
    }

    fn update_connections(&mut self) {}
}
