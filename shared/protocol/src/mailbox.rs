//! The acyclic SDO-like mailbox: the master reads a joint's identity in PRE-OP and checks it against
//! its configuration before it lets the joint into SAFE-OP. Never on the cyclic path.

use super::status::{fixed_str, read_fixed_str};
use crate::config::{Config, JOINTS_PER_LEG};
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

/// What a joint says about itself: every setting of its configuration that decides which torque it
/// applies to which coordinate, so that a process configured differently from the master (another
/// slot layout, period, gear, encoder or torque limit) is refused before it gets a torque.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.Identity.v2")]
pub struct Identity {
    pub joint_name: [u8; 32],
    /// The joints of its leg in slot order, as its configuration lists them (the replica of the
    /// leg applies each mate's command to the coordinate of that slot).
    pub leg_joints: [[u8; 32]; JOINTS_PER_LEG],
    pub gear_ratio: f64,
    pub rated_torque_nm: f64,
    pub torque_resolution_nm: f64,
    pub period_ns: u64,
    /// [`settings_hash`] of its configuration: covers what the explicit fields do not (the other
    /// legs' layout, the leg-mates' torque limits).
    pub settings_hash: u64,
    /// Random per emulator process start (as in its replies): tells a restarted or a second process
    /// from the one that passed the check. Not compared by [`Identity::check`].
    pub instance_id: u64,
    pub encoder_bits: u32,
    pub watchdog_ms: u32,
    pub leg_index: u8,
    pub slot_in_leg: u8,
    pub bus_index: u8,
    pub _pad: [u8; 5],
}

impl Default for Identity {
    fn default() -> Self {
        Identity {
            joint_name: [0; 32],
            leg_joints: [[0; 32]; JOINTS_PER_LEG],
            gear_ratio: 0.0,
            rated_torque_nm: 0.0,
            torque_resolution_nm: 0.0,
            period_ns: 0,
            settings_hash: 0,
            instance_id: 0,
            encoder_bits: 0,
            watchdog_ms: 0,
            leg_index: 0,
            slot_in_leg: 0,
            bus_index: 0,
            _pad: [0; 5],
        }
    }
}

/// FNV-1a (64 bit) over every setting that decides which torque a joint process applies where:
/// the legs' names and joint lists in bus order, the period, gear ratio, encoder bits, torque
/// resolution, watchdog, the setpoint hold and every drive's torque limit. Stable across builds and processes (no
/// `std` hasher, whose seed and algorithm may change).
pub fn settings_hash(cfg: &Config) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for leg in &cfg.legs {
        eat(leg.name.as_bytes());
        eat(&[0]);
        for j in &leg.joints {
            eat(j.as_bytes());
            eat(&[0]);
        }
    }
    eat(&cfg.cycle.period_ns.to_le_bytes());
    eat(&cfg.drive.gear_ratio.to_bits().to_le_bytes());
    eat(&cfg.drive.encoder_bits.to_le_bytes());
    eat(&cfg.drive.torque_resolution_nm.to_bits().to_le_bytes());
    eat(&cfg.drive.watchdog_ms.to_le_bytes());
    eat(&cfg.drive.hold_mean_of_setpoints.to_le_bytes());
    for d in &cfg.robot.drives {
        eat(&d.torque_limit_nm.to_bits().to_le_bytes());
    }
    h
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
    /// What the joint `name` of `cfg` must report (`instance_id` 0: the process fills its own).
    /// `None` if the configuration has no such joint.
    pub fn expected(cfg: &Config, name: &str) -> Option<Identity> {
        let (leg, in_leg) = cfg.find_joint(name)?;
        let mut leg_joints = [[0; 32]; JOINTS_PER_LEG];
        for (slot, j) in leg_joints.iter_mut().zip(&cfg.legs[leg].joints) {
            *slot = fixed_str(j);
        }
        Some(Identity {
            joint_name: fixed_str(name),
            leg_joints,
            gear_ratio: cfg.drive.gear_ratio,
            rated_torque_nm: cfg.robot.drives[in_leg].torque_limit_nm,
            torque_resolution_nm: cfg.drive.torque_resolution_nm,
            period_ns: cfg.cycle.period_ns,
            settings_hash: settings_hash(cfg),
            instance_id: 0,
            encoder_bits: cfg.drive.encoder_bits,
            watchdog_ms: cfg.drive.watchdog_ms,
            leg_index: leg as u8,
            slot_in_leg: in_leg as u8,
            bus_index: (leg * JOINTS_PER_LEG + in_leg) as u8,
            _pad: [0; 5],
        })
    }

    pub fn name(&self) -> &str {
        read_fixed_str(&self.joint_name)
    }

    /// The leg's joints as listed, e.g. `l_hip_pitch, l_knee_pitch, l_ankle_pitch`.
    pub fn leg_layout(&self) -> String {
        let names: Vec<&str> = self.leg_joints.iter().map(|j| read_fixed_str(j)).collect();
        names.join(", ")
    }

    /// The first field that differs from `expected` (names the field, both values). The slot
    /// fields come first: they say most plainly which coordinate the process would drive.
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
        let ints: [(&'static str, u64, u64); 6] = [
            (
                "leg_index",
                self.leg_index.into(),
                expected.leg_index.into(),
            ),
            (
                "slot_in_leg",
                self.slot_in_leg.into(),
                expected.slot_in_leg.into(),
            ),
            (
                "bus_index",
                self.bus_index.into(),
                expected.bus_index.into(),
            ),
            ("period_ns", self.period_ns, expected.period_ns),
            (
                "encoder_bits",
                self.encoder_bits.into(),
                expected.encoder_bits.into(),
            ),
            (
                "watchdog_ms",
                self.watchdog_ms.into(),
                expected.watchdog_ms.into(),
            ),
        ];
        if let Some((field, d, c)) = ints.into_iter().find(|(_, d, c)| d != c) {
            return mismatch(field, d.to_string(), c.to_string());
        }
        if self.leg_joints != expected.leg_joints {
            return mismatch(
                "leg_joints",
                format!("[{}]", self.leg_layout()),
                format!("[{}]", expected.leg_layout()),
            );
        }
        let reals: [(&'static str, f64, f64); 3] = [
            ("gear_ratio", self.gear_ratio, expected.gear_ratio),
            (
                "rated_torque_nm",
                self.rated_torque_nm,
                expected.rated_torque_nm,
            ),
            (
                "torque_resolution_nm",
                self.torque_resolution_nm,
                expected.torque_resolution_nm,
            ),
        ];
        if let Some((field, d, c)) = reals
            .into_iter()
            .find(|(_, d, c)| d.to_bits() != c.to_bits())
        {
            return mismatch(field, d.to_string(), c.to_string());
        }
        if self.settings_hash != expected.settings_hash {
            return mismatch(
                "settings_hash (legs' joint lists, drives' torque limits)",
                format!("{:016x}", self.settings_hash),
                format!("{:016x}", expected.settings_hash),
            );
        }
        Ok(())
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rtmaster.bus.MailboxResponse.v2")]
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

    /// Issue 13: l_hip_pitch's process configured with its leg listed as l_knee, l_hip, l_ankle
    /// would drive slot 1 (l_knee's coordinate with l_knee's command): refused, naming the slot.
    #[test]
    fn another_slot_layout_is_refused_naming_the_slot() {
        let cfg = Config::default_config();
        let want = Identity::expected(&cfg, "l_hip_pitch").unwrap();
        let mut other = cfg.clone();
        other.legs[1].joints.swap(0, 1);
        let got = Identity::expected(&other, "l_hip_pitch").unwrap();
        let e = got.check(&want).unwrap_err();
        assert_eq!(e.field, "slot_in_leg");
        assert_eq!((e.device.as_str(), e.config.as_str()), ("1", "0"));
        // Same slot, other mates: the layout itself.
        let mut mates = cfg.clone();
        mates.legs[1].joints.swap(1, 2);
        let got = Identity::expected(&mates, "l_hip_pitch").unwrap();
        let e = got.check(&want).unwrap_err();
        assert_eq!(e.field, "leg_joints");
        assert!(e.to_string().contains("l_ankle_pitch, l_knee_pitch"), "{e}");
    }

    #[test]
    fn period_and_other_joints_settings_are_part_of_the_identity() {
        let cfg = Config::default_config();
        let want = Identity::expected(&cfg, "r_hip_pitch").unwrap();
        let mut fast = cfg.clone();
        fast.cycle.period_ns = 500_000;
        let e = Identity::expected(&fast, "r_hip_pitch")
            .unwrap()
            .check(&want)
            .unwrap_err();
        assert_eq!(e.field, "period_ns");
        assert!(
            e.to_string().contains("500000") && e.to_string().contains("1000000"),
            "{e}"
        );
        // The ankle's torque limit is not an explicit field of the hip's identity: the hash has it.
        let mut ankle = cfg.clone();
        ankle.robot.drives[2].torque_limit_nm = 30.0;
        let e = Identity::expected(&ankle, "r_hip_pitch")
            .unwrap()
            .check(&want)
            .unwrap_err();
        assert!(e.field.starts_with("settings_hash"), "{e}");
        // The other leg's layout too.
        let mut left = cfg.clone();
        left.legs[1].joints.swap(0, 2);
        let e = Identity::expected(&left, "r_hip_pitch")
            .unwrap()
            .check(&want)
            .unwrap_err();
        assert!(e.field.starts_with("settings_hash"), "{e}");
        // What does not decide the torque (the session's duration) leaves it alone, and so does
        // the instance id.
        let mut longer = cfg.clone();
        longer.cycle.duration_s = 60.0;
        let mut same = Identity::expected(&longer, "r_hip_pitch").unwrap();
        same.instance_id = 0x1234;
        assert_eq!(same.check(&want), Ok(()));
    }
}
