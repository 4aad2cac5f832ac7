//! Helpers for the system tests.

pub mod bin_path;
