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

/// Torque on the bus travels as integer increments of `resolution_nm` (a drive's "0.1 % of rated"
/// made configurable). Both sides use these two functions, so the master's applied torque and the
/// drive's are the same f64.
pub fn torque_to_increments(torque_nm: f64, resolution_nm: f64) -> i32 {
    let x = (torque_nm / resolution_nm).round();
    x.clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

pub fn increments_to_torque(increments: i32, resolution_nm: f64) -> f64 {
    increments as f64 * resolution_nm
}

/// What the drive applies for a commanded torque: quantised to the bus resolution.
pub fn quantize_torque_nm(torque_nm: f64, resolution_nm: f64) -> f64 {
    increments_to_torque(
        torque_to_increments(torque_nm, resolution_nm),
        resolution_nm,
    )
}
