//! The leg model: planar 3-link chain dynamics, friction with stick-slip, encoder, integrator.
