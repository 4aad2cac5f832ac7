//! The joint's replica of its whole leg ("full replica", docs/control-notes.md).
//!
//! On frame k the leg-mates' copies are reset to the states their owners published for t_k, the
//! whole leg is integrated to t_{k+1} with every joint's command of the frame, and only the own
//! coordinate is kept (and published). Owners overwrite the copies every cycle, so the replica is
//! exactly the monolithic model whenever every mate's state arrives in time.

use crate::hold::SetpointHold;
use rtmaster_shared::config::{Config, JOINTS_PER_LEG};
use rtmaster_shared::model::{Encoder, JointPhys, LegIntegrator, LegState};

const N: usize = JOINTS_PER_LEG;

pub struct LegReplica {
    integrator: LegIntegrator,
    state: LegState,
    /// The joint this process owns (index in the leg).
    own: usize,
    encoder: Encoder,
    substep_ns: u64,
    /// What the drives apply while no fresh setpoint is in (a late or missing frame).
    hold: SetpointHold,
    /// Leg-mates (and self) held by their brakes: their coordinate does not move.
    braked: [bool; N],
}

impl LegReplica {
    /// `bus_index`: the joint's index in bus order (selects its encoder grid).
    pub fn new(cfg: &Config, own: usize, bus_index: usize) -> LegReplica {
        LegReplica {
            integrator: LegIntegrator::from_config(cfg),
            state: LegState::at_rest([0.0; N]),
            own,
            encoder: Encoder::for_joint(cfg, bus_index),
            substep_ns: cfg.model.substep_ns,
            hold: SetpointHold::new(cfg.drive.hold_mean_of_setpoints),
            braked: [true; N],
        }
    }

    /// Back to rest at q = 0 (a new session).
    pub fn reset(&mut self) {
        self.state = LegState::at_rest([0.0; N]);
        self.hold.reset();
        self.braked = [true; N];
    }

    pub fn own(&self) -> JointPhys {
        self.state.joints[self.own]
    }

    pub fn position_counts(&self) -> i32 {
        self.encoder.counts(self.state.joints[self.own].q_rad)
    }

    pub fn velocity_counts_per_s(&self) -> i32 {
        (self.state.joints[self.own].qd_rad_s / self.encoder.resolution_rad()).round() as i32
    }

    /// A mate's published state for the instant the replica is at.
    pub fn set_mate(&mut self, j: usize, phys: JointPhys) {
        if j != self.own {
            self.state.joints[j] = phys;
        }
    }

    /// Advance `periods` whole periods without a frame (a gap): every drive of the leg holds the
    /// mean of its recent setpoints (`hold.rs`).
    pub fn hold(&mut self, periods: u32) {
        let held = self.hold.held_nm();
        self.integrate(&held, periods * self.integrator.substeps_per_period());
    }

    /// Integrate one period: the held torques (`hold.rs`) for the first `late_ns` (the frame's
    /// arrival after the sync instant, 0 in lockstep), `torque_nm` after. `braked[j]`: joint j is
    /// held by its brake.
    pub fn step_period(&mut self, torque_nm: &[f64; N], braked: [bool; N], late_ns: u64) {
        let n = self.integrator.substeps_per_period();
        let before = (late_ns.div_ceil(self.substep_ns)).min(n as u64) as u32;
        if before > 0 {
            let held = self.hold.held_nm();
            self.integrate(&held, before);
        }
        self.braked = braked;
        self.integrate(torque_nm, n - before);
        self.hold.push(torque_nm);
    }

    fn integrate(&mut self, torque_nm: &[f64; N], substeps: u32) {
        if substeps == 0 {
            return;
        }
        let held = self.state;
        self.integrator.step(&mut self.state, torque_nm, substeps);
        for j in 0..N {
            if self.braked[j] {
                // A brake holds the joint; the approximation (the others moved as if it were free)
                // only matters while some joint of the leg is not enabled.
                self.state.joints[j] = JointPhys {
                    qd_rad_s: 0.0,
                    stuck: true,
                    ..held.joints[j]
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The replica of each joint, fed its mates' states every period, reproduces the monolithic leg
    /// bit for bit (what makes `launch --clock lockstep` equal `sim`).
    #[test]
    fn three_replicas_equal_the_monolithic_leg() {
        let cfg = Config::default_config();
        let integ = LegIntegrator::from_config(&cfg);
        let mut mono = LegState::at_rest([0.0; N]);
        let mut reps: Vec<LegReplica> = (0..N).map(|j| LegReplica::new(&cfg, j, j)).collect();
        for k in 0..300u32 {
            let t = k as f64 * 1e-3;
            let tau = [
                2.0 * (7.0 * t).sin(),
                -(5.0 * t).cos(),
                0.3 * (3.0 * t).sin(),
            ];
            integ.step(&mut mono, &tau, integ.substeps_per_period());
            let published: Vec<JointPhys> = reps.iter().map(|r| r.own()).collect();
            for r in reps.iter_mut() {
                for (j, p) in published.iter().enumerate() {
                    r.set_mate(j, *p);
                }
                r.step_period(&tau, [false; N], 0);
            }
            for (j, r) in reps.iter().enumerate() {
                assert_eq!(r.own(), mono.joints[j], "joint {j} at cycle {k}");
            }
        }
        assert!(mono.joints[0].q_rad.abs() > 1e-4, "the leg moved");
    }

    #[test]
    fn a_late_frame_acts_only_from_its_arrival_the_hold_until_then() {
        let cfg = Config::default_config();
        let mut on_time = LegReplica::new(&cfg, 0, 0);
        let mut late = LegReplica::new(&cfg, 0, 0);
        on_time.step_period(&[5.0, 0.0, 0.0], [false; N], 0);
        late.step_period(&[5.0, 0.0, 0.0], [false; N], 500_000);
        let (a, b) = (on_time.own().q_rad, late.own().q_rad);
        assert!(
            b > 0.0 && a > 2.0 * b,
            "half a period of 5 N·m moves less than a quarter as far: {a} vs {b}"
        );
    }

    #[test]
    fn a_braked_joint_does_not_move() {
        let cfg = Config::default_config();
        let mut r = LegReplica::new(&cfg, 1, 1);
        r.step_period(&[5.0, 5.0, 5.0], [false, true, false], 0);
        assert_eq!(r.own().q_rad, 0.0);
        assert_eq!(r.own().qd_rad_s, 0.0);
    }
}
