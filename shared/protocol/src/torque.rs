//! Torque on the bus is an integer number of `drive.torque_resolution_nm` increments, as a drive's
//! 0x6071 target torque is. The conversion itself lives in `units` (the controller bank quantises with
//! it); re-exported here so bus users find it next to the payloads, plus the master's checked encoder.

pub use rtmaster_config::units::{increments_to_torque, torque_to_increments};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TorqueError {
    NotFinite(f64),
    OutOfRange { torque_nm: f64, limit_nm: f64 },
}

impl std::fmt::Display for TorqueError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TorqueError::NotFinite(v) => write!(f, "torque {v} N·m is not finite"),
            TorqueError::OutOfRange {
                torque_nm,
                limit_nm,
            } => {
                write!(
                    f,
                    "torque {torque_nm} N·m exceeds the limit ±{limit_nm} N·m"
                )
            }
        }
    }
}

/// The master's encoder: refuses what a drive would refuse instead of letting the cast saturate.
pub fn checked_torque_to_increments(
    nm: f64,
    resolution_nm: f64,
    limit_nm: f64,
) -> Result<i32, TorqueError> {
    if !nm.is_finite() {
        return Err(TorqueError::NotFinite(nm));
    }
    if nm.abs() > limit_nm {
        return Err(TorqueError::OutOfRange {
            torque_nm: nm,
            limit_nm,
        });
    }
    Ok(torque_to_increments(nm, resolution_nm))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_within_half_an_increment() {
        let res = 1e-5;
        for &t in &[0.0, 1.234567891, -19.99999, 39.999994, 1e-6, -4e-6, 6e-6] {
            let i = torque_to_increments(t, res);
            assert!(
                (increments_to_torque(i, res) - t).abs() <= 0.5 * res + 1e-15,
                "{t} -> {i}"
            );
        }
        assert_eq!(torque_to_increments(5e-6 * (1.0 + 1e-12), res), 1);
        assert_eq!(torque_to_increments(-1.0, res), -100_000);
    }

    #[test]
    fn checked_refuses_nan_and_out_of_range() {
        assert!(matches!(
            checked_torque_to_increments(f64::NAN, 1e-5, 40.0),
            Err(TorqueError::NotFinite(_))
        ));
        assert!(matches!(
            checked_torque_to_increments(40.5, 1e-5, 40.0),
            Err(TorqueError::OutOfRange { .. })
        ));
        assert_eq!(
            checked_torque_to_increments(-40.0, 1e-5, 40.0),
            Ok(-4_000_000)
        );
    }
}
