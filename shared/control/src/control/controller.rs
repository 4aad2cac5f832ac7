//! The controller seam, ros2_control's `ControllerInterface` in spirit: a controller sees each
//! joint's measurement as latched and the setpoint the trajectory gives for that instant, and
//! returns a torque per joint with its own diagnostics. It owns what was applied (τ(t−L) for the
//! time-delay laws): the bank tells it after saturation and quantisation, and when the master
//! switches a joint off.
//!
//! What a controller does not do: sample the trajectory (the bank does, with the re-entry blend),
//! convert encoder counts, saturate or quantise, judge faults, or fill the log record — all of that
//! is in [`super::ControllerBank`], once for every controller. Adding one is a variant in
//! `ControllerKind` (shared/config/src/schema.rs), its settings table, a file here implementing
//! [`Controller`], and one arm in [`super::build`] (docs/design.md, "Controller seam").

use super::{JointLaw, LawOutput};
use crate::trajectory::Setpoint;

/// One joint's input for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointInput {
    /// The desired state at the instant the sample was latched (error and its rate compare like
    /// with like).
    pub setpoint: Setpoint,
    /// Desired acceleration over the interval in which the torque will act, rad/s².
    pub qdd_ff_rad_s2: f64,
    /// Measured link angle, rad (from the encoder counts).
    pub q_rad: f64,
    /// Periods since this joint's previous fresh sample (≥ 1; more after a stall or a lost reply).
    pub gap: u32,
}

/// A torque controller for every joint of the robot, in bus order (joint j is slot j % 3 of leg
/// j / 3). Every method runs on the RT thread: no allocation, no I/O.
pub trait Controller: Send {
    /// One cycle: for every joint with an input, its raw torque (before the drive's saturation and
    /// the bus's quantisation) and diagnostics in `out[j]`. A joint without an input (no fresh
    /// sample) holds; its `out[j]` is left as it was.
    fn update(&mut self, inputs: &[Option<JointInput>], out: &mut [LawOutput]);
    /// The torque joint j holds while it has no fresh sample, N·m.
    fn held_nm(&self, j: usize) -> f64;
    /// What the drive actually applied to joint j over the last period, N·m.
    fn set_applied(&mut self, j: usize, torque_nm: f64);
    /// Joint j comes back into control standing at `q_rad`: forget its history (τ_{k−1} = 0).
    fn reset(&mut self, j: usize, q_rad: f64);
    /// The inertia estimate M̄ the law uses for joint j, kg·m² (0 for a law without one).
    fn gain_kgm2(&self, j: usize) -> f64;
    /// Joint j's time-delay law, whose λ and gain parameters `rtmaster gains` reads and changes
    /// between two updates; None for a controller without one.
    fn law(&self, _j: usize) -> Option<&JointLaw> {
        None
    }
    fn law_mut(&mut self, _j: usize) -> Option<&mut JointLaw> {
        None
    }
}
