//! The acyclic SDO-like mailbox: the master reads a joint's identity in PRE-OP and checks it against
//! its configuration before it lets the joint into SAFE-OP. Never on the cyclic path.

use super::status::{fixed_str, read_fixed_str};
use crate::config::Config;
use iceoryx2::prelude::ZeroCopySend;

/// SDO abort codes (CiA 301) used here.
pub mod mailbox_abort {
    pub const NONE: u32 = 0;
    /// Data cannot be transferred because of the present device state (mailbox not active in INIT).
    pub const DEVICE_STATE: u32 = 0x0800_0022;
    /// Object does not exist.
    pub const NO_OBJECT: u32 = 0x0602_0000;
}

pub const MAILBOX_READ_IDENTITY: u16 = 1;

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rtmaster.bus.MailboxRequest.v1")]
pub struct MailboxRequest {
    /// What to read (`MAILBOX_READ_IDENTITY`).
    pub object: u16,
    pub _pad: [u8; 6],
}

impl MailboxRequest {
    pub fn read_identity() -> MailboxRequest {
        MailboxRequest {
            object: MAILBOX_READ_IDENTITY,
            _pad: [0; 6],
        }
    }
}

/// What a joint says about itself.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.Identity.v1")]
pub struct Identity {
    pub joint_name: [u8; 32],
    pub gear_ratio: f64,
    pub rated_torque_nm: f64,
    pub torque_resolution_nm: f64,
    pub encoder_bits: u32,
    pub watchdog_ms: u32,
}

impl Default for Identity {
    fn default() -> Self {
        Identity {
            joint_name: [0; 32],
            gear_ratio: 0.0,
            rated_torque_nm: 0.0,
            torque_resolution_nm: 0.0,
            encoder_bits: 0,
            watchdog_ms: 0,
        }
    }
}

/// One field on which a joint and the master's configuration disagree.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentityMismatch {
    pub joint: String,
    pub field: &'static str,
    pub device: String,
    pub config: String,
}

impl std::fmt::Display for IdentityMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "joint {}: identity field {} is {} on the device but {} in the configuration",
            self.joint, self.field, self.device, self.config
        )
    }
}

impl Identity {
    /// What the joint `name` of `cfg` must report. `None` if the configuration has no such joint.
    pub fn expected(cfg: &Config, name: &str) -> Option<Identity> {
        let (_, in_leg) = cfg.find_joint(name)?;
        Some(Identity {
            joint_name: fixed_str(name),
            gear_ratio: cfg.drive.gear_ratio,
            rated_torque_nm: cfg.robot.drives[in_leg].torque_limit_nm,
            torque_resolution_nm: cfg.drive.torque_resolution_nm,
            encoder_bits: cfg.drive.encoder_bits,
            watchdog_ms: cfg.drive.watchdog_ms,
        })
    }

    pub fn name(&self) -> &str {
        read_fixed_str(&self.joint_name)
    }

    /// The first field that differs from `expected` (names the field, both values).
    pub fn check(&self, expected: &Identity) -> Result<(), IdentityMismatch> {
        let mismatch = |field, device: String, config: String| {
            Err(IdentityMismatch {
                joint: expected.name().to_string(),
                field,
                device,
                config,
            })
        };
        if self.joint_name != expected.joint_name {
            return mismatch("joint_name", self.name().into(), expected.name().into());
        }
        if self.gear_ratio != expected.gear_ratio {
            return mismatch(
                "gear_ratio",
                self.gear_ratio.to_string(),
                expected.gear_ratio.to_string(),
            );
        }
        if self.encoder_bits != expected.encoder_bits {
            return mismatch(
                "encoder_bits",
                self.encoder_bits.to_string(),
                expected.encoder_bits.to_string(),
            );
        }
        if self.rated_torque_nm != expected.rated_torque_nm {
            return mismatch(
                "rated_torque_nm",
                self.rated_torque_nm.to_string(),
                expected.rated_torque_nm.to_string(),
            );
        }
        if self.torque_resolution_nm != expected.torque_resolution_nm {
            return mismatch(
                "torque_resolution_nm",
                self.torque_resolution_nm.to_string(),
                expected.torque_resolution_nm.to_string(),
            );
        }
        if self.watchdog_ms != expected.watchdog_ms {
            return mismatch(
                "watchdog_ms",
                self.watchdog_ms.to_string(),
                expected.watchdog_ms.to_string(),
            );
        }
        Ok(())
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.MailboxResponse.v1")]
pub struct MailboxResponse {
    /// `mailbox_abort` code; 0 = the identity is valid.
    pub abort_code: u32,
    pub _pad: u32,
    pub identity: Identity,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mismatch_names_the_field() {
        let cfg = Config::default_config();
        let want = Identity::expected(&cfg, "r_knee_pitch").unwrap();
        assert_eq!(want.check(&want), Ok(()));
        let mut got = want;
        got.gear_ratio = 50.0;
        let e = got.check(&want).unwrap_err();
        assert_eq!(e.field, "gear_ratio");
        assert!(e.to_string().contains("r_knee_pitch") && e.to_string().contains("50"));
        let other = Identity::expected(&cfg, "l_knee_pitch").unwrap();
        assert_eq!(other.check(&want).unwrap_err().field, "joint_name");
        assert!(Identity::expected(&cfg, "nose").is_none());
    }
}
