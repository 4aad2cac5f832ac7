//! Service names, derived from `bus.service_prefix` (tests run side by side with their own prefix).

use crate::config::Config;

/// Every service name of one bus. `prefix` comes from `bus.service_prefix` or `--prefix`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    pub prefix: String,
}

impl ServiceNames {
    pub fn new(prefix: &str) -> ServiceNames {
        ServiceNames {
            prefix: prefix.to_string(),
        }
    }
    pub fn from_config(cfg: &Config) -> ServiceNames {
        ServiceNames::new(&cfg.bus.service_prefix)
    }
    /// The master's cyclic frame for one leg (all its joints' RxPDOs).
    pub fn leg_frame(&self, leg: &str) -> String {
        format!("{}/leg/{leg}/frame", self.prefix)
    }
    /// Joint-to-joint physics exchange of one leg (the master never reads it).
    pub fn leg_physics(&self, leg: &str) -> String {
        format!("{}/leg/{leg}/physics", self.prefix)
    }
    /// One joint's cyclic reply (TxPDO).
    pub fn joint_reply(&self, joint: &str) -> String {
        format!("{}/joint/{joint}/reply", self.prefix)
    }
    /// Joints wake the master with it; only used by the lockstep clock.
    pub fn reply_event(&self) -> String {
        format!("{}/master/reply_event", self.prefix)
    }
    /// Acyclic SDO-like parameter access of one joint.
    pub fn joint_mailbox(&self, joint: &str) -> String {
        format!("{}/joint/{joint}/mailbox", self.prefix)
    }
    /// `rtmaster status` / `rtmaster stop`; created exclusively, so it doubles as the daemon's lock.
    pub fn master_status(&self) -> String {
        format!("{}/master/status", self.prefix)
    }
    /// iceoryx2 node names (visible in `iox2 node list`).
    pub fn master_node(&self) -> String {
        format!("{}-master", self.prefix)
    }
    pub fn joint_node(&self, joint: &str) -> String {
        format!("{}-joint-{joint}", self.prefix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_prefix_and_differ() {
        let n = ServiceNames::new("t1");
        let all = [
            n.leg_frame("right"),
            n.leg_physics("right"),
            n.joint_reply("r_hip_pitch"),
            n.reply_event(),
            n.joint_mailbox("r_hip_pitch"),
            n.master_status(),
        ];
        for (i, a) in all.iter().enumerate() {
            assert!(a.starts_with("t1/"));
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }
}
