//! Unit conversions used across the crate (one place, so no file rolls its own).

pub const DEG_PER_RAD: f64 = 180.0 / std::f64::consts::PI;
pub const RAD_PER_DEG: f64 = std::f64::consts::PI / 180.0;
pub const NS_PER_S: u64 = 1_000_000_000;

pub fn rad_to_deg(x: f64) -> f64 {
    x * DEG_PER_RAD
}
pub fn deg_to_rad(x: f64) -> f64 {
    x * RAD_PER_DEG
}
