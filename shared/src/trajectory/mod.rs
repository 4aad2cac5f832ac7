//! Reference trajectories.
