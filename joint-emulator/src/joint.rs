//! One frame's work, without I/O: drive logic, replica integration, the reply and physics state.

use crate::JointSpec;
use crate::drive::{Accepted, Drive};
use crate::replica::LegReplica;
use rtmaster_shared::bus::{
    AlState, ClockMode, Command, JointReply, LegFrame, MODE_CYCLIC_SYNC_TORQUE, PhysicsState,
    RxPdo, TxPdo, increments_to_torque, torque_to_increments,
};
use rtmaster_shared::config::{Config, JOINTS_PER_LEG};
use rtmaster_shared::model::JointPhys;

const N: usize = JOINTS_PER_LEG;

pub struct Joint {
    pub drive: Drive,
    replica: LegReplica,
    own: usize,
    bus_index: u8,
    instance_id: u64,
    resolution_nm: f64,
    limit_nm: [f64; N],
    /// The replica holds the leg at t_{state_cycle}.
    state_cycle: Option<u64>,
    /// Longest gap of missing frames integrated with held torques (beyond it the watchdog has fired).
    max_gap_periods: u64,
    /// Newest physics state of each leg-mate.
    mates: [Option<PhysicsState>; N],
    applied_torque_inc: i32,
}

/// What a slot's command does in a leg-mate's drive, as far as the replica can tell from the frame.
fn slot_torque_on(rx: &RxPdo) -> bool {
    rx.modes_of_operation == MODE_CYCLIC_SYNC_TORQUE
        && AlState::from_u8(rx.requested_al_state) == Some(AlState::Op)
        && Command::decode(rx.controlword) == Some(Command::EnableOperation)
}

impl Joint {
    pub fn new(cfg: &Config, spec: &JointSpec) -> Joint {
        Joint {
            drive: Drive::new(
                cfg.drive.watchdog_ms,
                cfg.robot.drives[spec.in_leg].torque_limit_nm,
                cfg.drive.torque_resolution_nm,
            ),
            replica: LegReplica::new(cfg, spec.in_leg, spec.bus_index),
            own: spec.in_leg,
            bus_index: spec.bus_index as u8,
            instance_id: spec.instance_id,
            resolution_nm: cfg.drive.torque_resolution_nm,
            limit_nm: std::array::from_fn(|j| cfg.robot.drives[j].torque_limit_nm),
            state_cycle: None,
            max_gap_periods: (cfg.drive.watchdog_ms as u64 * 1_000_000)
                .div_ceil(cfg.cycle.period_ns),
            mates: [None; N],
            applied_torque_inc: 0,
        }
    }

    /// Keep the newest state each leg-mate published.
    pub fn mate_state(&mut self, p: &PhysicsState) {
        let j = p.joint_in_leg as usize;
        if j < N
            && j != self.own
            && self.mates[j].is_none_or(|m| m.cycle <= p.cycle || m.master_id != p.master_id)
        {
            self.mates[j] = Some(*p);
        }
    }

    /// Process a frame that arrived at `now_ns`. `None`: refused (counted in the drive).
    pub fn on_frame(&mut self, f: &LegFrame, now_ns: u64) -> Option<(PhysicsState, JointReply)> {
        let h = f.header;
        let rx = f.joints[self.own];
        let Accepted::Yes { reset } = self.drive.on_frame(&h, &rx, now_ns).ok()?;
        if reset {
            self.replica.reset();
            self.state_cycle = None;
        }
        let k = h.cycle;
        let n = self.state_cycle.unwrap_or(k);
        if k > n {
            self.replica.hold((k - n).min(self.max_gap_periods) as u32);
        }
        for (j, m) in self.mates.iter().enumerate() {
            if let Some(p) = m
                && p.cycle == k
                && p.master_id == h.master_id
            {
                self.replica.set_mate(
                    j,
                    JointPhys {
                        q_rad: p.q_rad,
                        qd_rad_s: p.qd_rad_s,
                        stuck: p.stuck != 0,
                        release_dir: p.release_dir,
                    },
                );
            }
        }
        let mut torque_nm = [0.0; N];
        let mut braked = [true; N];
        for j in 0..N {
            let on = if j == self.own {
                self.drive.torque_enabled()
            } else {
                slot_torque_on(&f.joints[j])
            };
            if on {
                let t = increments_to_torque(f.joints[j].target_torque_inc, self.resolution_nm);
                torque_nm[j] = t.clamp(-self.limit_nm[j], self.limit_nm[j]);
                braked[j] = false;
            }
        }
        self.applied_torque_inc = if braked[self.own] {
            0
        } else {
            rx.target_torque_inc
        };
        let late_ns = match ClockMode::from_u8(h.clock) {
            ClockMode::Lockstep => 0,
            ClockMode::Realtime => now_ns.saturating_sub(h.sync_time_ns),
        };
        self.replica.step_period(&torque_nm, braked, late_ns);
        self.state_cycle = Some(k + 1);
        let own = self.replica.own();
        let phys = PhysicsState {
            master_id: h.master_id,
            cycle: k + 1,
            q_rad: own.q_rad,
            qd_rad_s: own.qd_rad_s,
            joint_in_leg: self.own as u8,
            stuck: own.stuck as u8,
            release_dir: own.release_dir,
            _pad: [0; 5],
        };
        let reply = JointReply {
            master_id: h.master_id,
            frame_rx_ns: now_ns,
            reply_tx_ns: 0,
            tx: self.tx_pdo(k, h.sync_time_ns + h.period_ns),
            rejects: self.drive.rejects,
            joint_index: self.bus_index,
            instance_id: self.instance_id,
            _pad: [0; 7],
        };
        Some((phys, reply))
    }

    fn tx_pdo(&self, cycle: u64, latch_time_ns: u64) -> TxPdo {
        let d = &self.drive;
        TxPdo {
            cycle,
            latch_time_ns,
            statusword: d.cia.statusword(),
            mode_display: d.mode_display(),
            al_state: d.al.register(),
            al_status_code: d.al.status_code(),
            error_code: d.cia.error_code(),
            position_actual_inc: self.replica.position_counts(),
            velocity_actual_inc_s: self.replica.velocity_counts_per_s(),
            torque_actual_inc: self.applied_torque_inc,
        }
    }

    /// For tests and diagnostics: the torque a value of N·m becomes on the bus.
    #[allow(dead_code)]
    pub fn increments(&self, nm: f64) -> i32 {
        torque_to_increments(nm, self.resolution_nm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::bus::{FrameHeader, controlword::*};

    fn spec(in_leg: usize) -> JointSpec {
        JointSpec {
            name: "x".into(),
            leg: 0,
            in_leg,
            bus_index: in_leg,
            instance_id: 0x5eed_0000 + in_leg as u64,
        }
    }

    fn leg_frame(k: u64, cw: u16, al: AlState, torque_inc: i32) -> LegFrame {
        let header = FrameHeader {
            master_id: 42,
            cycle: k,
            sync_time_ns: k * 1_000_000,
            period_ns: 1_000_000,
            clock: ClockMode::Lockstep as u8,
            ..Default::default()
        };
        let slot = RxPdo {
            cycle: k,
            sync_time_ns: header.sync_time_ns,
            controlword: cw,
            modes_of_operation: MODE_CYCLIC_SYNC_TORQUE,
            requested_al_state: al as u8,
            target_torque_inc: torque_inc,
        };
        let idle = RxPdo {
            target_torque_inc: 0,
            ..slot
        };
        LegFrame {
            header,
            joints: [slot, idle, idle],
        }
    }

    #[test]
    fn replies_echo_the_cycle_and_torque_only_acts_when_enabled() {
        let cfg = Config::default_config();
        let mut j = Joint::new(&cfg, &spec(0));
        let walk = [
            (DISABLE_VOLTAGE, AlState::Init),
            (DISABLE_VOLTAGE, AlState::PreOp),
            (DISABLE_VOLTAGE, AlState::SafeOp),
            (SHUTDOWN, AlState::Op),
            (SWITCH_ON_CMD, AlState::Op),
        ];
        for (k, (cw, al)) in walk.iter().enumerate() {
            let (p, r) = j
                .on_frame(&leg_frame(k as u64, *cw, *al, 500_000), 0)
                .unwrap();
            assert_eq!(r.tx.cycle, k as u64);
            assert_eq!(
                r.instance_id, 0x5eed_0000,
                "every reply names this process start"
            );
            assert_eq!(p.cycle, k as u64 + 1);
            assert_eq!(p.q_rad, 0.0, "held by the brake until enabled");
            assert_eq!(r.tx.torque_actual_inc, 0);
        }
        let (p, r) = j
            .on_frame(&leg_frame(5, ENABLE_OPERATION_CMD, AlState::Op, 500_000), 0)
            .unwrap();
        assert_eq!(r.tx.torque_actual_inc, 500_000);
        assert!(p.q_rad > 0.0, "5 N·m moves the hip");
        assert_eq!(r.tx.al_state, AlState::Op as u8);
        assert!(
            j.on_frame(&leg_frame(5, ENABLE_OPERATION_CMD, AlState::Op, 0), 0)
                .is_none(),
            "stale"
        );
    }
}
