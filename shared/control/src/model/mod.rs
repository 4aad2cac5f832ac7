//! The leg model: planar 3-link chain dynamics, friction with stick–slip, encoder, integrator.
//!
//! One implementation serves `rtmaster sim` (the whole robot in one process) and every joint
//! emulator (its leg's "full replica", docs/control-notes.md), so the two give the same numbers.

mod dynamics;
mod encoder;
mod friction;
mod integrator;
mod lu3;

pub use dynamics::{LegDynamics, LinkLump};
pub use encoder::Encoder;
pub use friction::JointFriction;
pub use integrator::{JointPhys, LegIntegrator, LegModel, LegState};

#[cfg(test)]
mod tests;
