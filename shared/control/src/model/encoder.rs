//! The motor-side incremental encoder before the gear: what the controller sees of the joint.
//!
//! counts = ⌊q / Δ + offset⌋ with Δ = 2π / (2^bits · gear) link-side (7.67·10⁻⁶ rad for 13 bits × 100)
//! and a per-joint grid offset in [0, 1) counts, so q = 0 need not sit on a count boundary.

use crate::config::Config;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encoder {
    resolution_rad: f64,
    offset_counts: f64,
}

/// SplitMix64: a tiny deterministic generator, so grid offsets depend only on the seed and joint.
fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Encoder {
    pub fn new(resolution_rad: f64, offset_counts: f64) -> Self {
        Encoder {
            resolution_rad,
            offset_counts,
        }
    }

    /// The encoder of joint `joint_index` (bus order), its grid offset drawn from
    /// `drive.encoder_offset_seed` (seed 0: no offset).
    pub fn for_joint(cfg: &Config, joint_index: usize) -> Self {
        let seed = cfg.drive.encoder_offset_seed;
        let offset = if seed == 0 {
            0.0
        } else {
            (splitmix64(
                seed.wrapping_mul(1_000_003)
                    .wrapping_add(joint_index as u64),
            ) >> 11) as f64
                / (1u64 << 53) as f64
        };
        Encoder::new(cfg.encoder_resolution_rad(), offset)
    }

    /// Motor-side increments for link angle `q_rad` (multi-turn, saturating at the i32 range).
    pub fn counts(&self, q_rad: f64) -> i32 {
        (q_rad / self.resolution_rad + self.offset_counts).floor() as i32
    }

    /// The link angle the controller reads from a count.
    pub fn angle_rad(&self, counts: i32) -> f64 {
        counts as f64 * self.resolution_rad
    }

    pub fn resolution_rad(&self) -> f64 {
        self.resolution_rad
    }

    pub fn offset_counts(&self) -> f64 {
        self.offset_counts
    }
}
