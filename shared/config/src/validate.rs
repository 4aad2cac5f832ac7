//! Range and consistency checks. Each check names the dotted key path as it appears in the file.

use super::{BusTransport, Config, ConfigError, JOINTS_PER_LEG, MAX_HOLD_SETPOINTS, MAX_LEGS};

type Check = Result<(), ConfigError>;

/// Upper bound of one emulator's cost to integrate its whole leg (`joint-emulator/src/replica.rs`)
/// over one sub-step, ns: measured ≈ 0.1 µs (`rtmaster sim`, 2 controllers × 2 legs × 2000 cycles
/// at 1 000 sub-steps per period: 0.85 s of CPU), doubled for a loaded machine.
pub const LEG_SUBSTEP_COST_NS: u64 = 200;

/// Share of a period the emulators' physics may take together: they all run on
/// `realtime.emulator_cpu`, each integrating its leg every period, beside the OS and the master's
/// housekeeping on that core.
pub const PHYSICS_SHARE_OF_PERIOD: u64 = 4; // one quarter

/// The smallest `model.substep_ns` for `joints` emulators: their physics per period,
/// `joints × (period / substep) × LEG_SUBSTEP_COST_NS`, stays within a quarter of the period
/// whatever the period, i.e. `substep ≥ joints × LEG_SUBSTEP_COST_NS × 4`. For the default 6
/// joints: 4.8 µs (the default 50 µs costs ≈ 2.4 % of the period); for 12 joints 9.6 µs.
pub fn min_substep_ns(joints: usize) -> u64 {
    joints as u64 * LEG_SUBSTEP_COST_NS * PHYSICS_SHARE_OF_PERIOD
}

/// The rule for `bus.service_prefix`, shared with the command line's `--prefix` (`key` names
/// whichever gave it): it becomes part of shared-memory and socket file names.
pub fn check_service_prefix(file: &str, key: &str, prefix: &str) -> Check {
    if prefix.is_empty()
        || prefix.len() > 64
        || !prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(ConfigError::invalid(
            file,
            key,
            format!("{prefix:?}"),
            "must be 1..=64 characters of [A-Za-z0-9_-]",
        ));
    }
    Ok(())
}

/// Every array of the file has exactly the length the structure gives it. Fixed-size arrays
/// (`link_lengths_m`, a leg's `joints`, per-joint gains) are filled from the first entries by the
/// parser, which drops the rest without a word: a third link length or a fourth joint was ignored.
/// `raw` is the file as plain TOML, compared with the parsed configuration written back.
pub(super) fn exact_shape(file: &str, raw: &toml::Table, cfg: &Config) -> Check {
    let parsed = toml::Table::try_from(cfg).expect("config serialises");
    let raw = toml::Value::Table(raw.clone());
    compare_shape(file, "", &raw, &toml::Value::Table(parsed))
}

fn compare_shape(file: &str, key: &str, raw: &toml::Value, parsed: &toml::Value) -> Check {
    use toml::Value;
    match (raw, parsed) {
        (Value::Table(r), Value::Table(p)) => {
            for (k, rv) in r {
                if let Some(pv) = p.get(k) {
                    let sub = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    compare_shape(file, &sub, rv, pv)?;
                }
            }
        }
        (Value::Array(r), Value::Array(p)) => {
            if r.len() != p.len() {
                return Err(ConfigError::invalid(
                    file,
                    key,
                    format!("{} entries", r.len()),
                    &format!("must have exactly {} entries", p.len()),
                ));
            }
            for (i, (rv, pv)) in r.iter().zip(p).enumerate() {
                compare_shape(file, &format!("{key}[{i}]"), rv, pv)?;
            }
        }
        _ => {}
    }
    Ok(())
}

fn positive(file: &str, key: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            file,
            key,
            v,
            "must be a finite number > 0",
        ))
    }
}

fn non_negative(file: &str, key: &str, v: f64) -> Check {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            file,
            key,
            v,
            "must be a finite number >= 0",
        ))
    }
}

fn in_range(file: &str, key: &str, v: f64, lo: f64, hi: f64) -> Check {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            file,
            key,
            v,
            &format!("must lie in [{lo}, {hi}]"),
        ))
    }
}

fn finite(file: &str, key: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, v, "must be finite"))
    }
}

impl Config {
    /// Check every range and cross-key constraint. `file` names the source in the error.
    pub fn validate(&self, file: &str) -> Check {
        let f = file;
        // [cycle]
        let p = self.cycle.period_ns;
        if !(50_000..=100_000_000).contains(&p) {
            return Err(ConfigError::invalid(
                f,
                "cycle.period_ns",
                p,
                "must lie in [50000, 100000000] (20 kHz .. 10 Hz)",
            ));
        }
        positive(f, "cycle.duration_s", self.cycle.duration_s)?;
        if self.cycle.duration_s > 7.0 * 24.0 * 3600.0 {
            return Err(ConfigError::invalid(
                f,
                "cycle.duration_s",
                self.cycle.duration_s,
                "must be at most one week",
            ));
        }
        // [robot]
        if self.robot.name.trim().is_empty() {
            return Err(ConfigError::invalid(
                f,
                "robot.name",
                "\"\"",
                "must not be empty",
            ));
        }
        non_negative(f, "robot.gravity_mps2", self.robot.gravity_mps2)?;
        for (i, l) in self.robot.link_lengths_m.iter().enumerate() {
            positive(f, &format!("robot.link_lengths_m[{i}]"), *l)?;
        }
        if self.robot.bodies.is_empty() {
            return Err(ConfigError::invalid(
                f,
                "robot.bodies",
                "[]",
                "at least one body is needed",
            ));
        }
        for (i, b) in self.robot.bodies.iter().enumerate() {
            let k = |s: &str| format!("robot.bodies[{i}].{s}");
            if b.link >= JOINTS_PER_LEG {
                return Err(ConfigError::invalid(
                    f,
                    &k("link"),
                    b.link,
                    "must be 0 (thigh), 1 (shank) or 2 (foot)",
                ));
            }
            positive(f, &k("mass_kg"), b.mass_kg)?;
            finite(f, &k("com_x_m"), b.com_x_m)?;
            finite(f, &k("com_z_m"), b.com_z_m)?;
            non_negative(f, &k("inertia_yy_kgm2"), b.inertia_yy_kgm2)?;
        }
        if self.robot.drives.len() != JOINTS_PER_LEG {
            return Err(ConfigError::invalid(
                f,
                "robot.drives",
                format!("{} entries", self.robot.drives.len()),
                "exactly 3 drives are needed (hip, knee, ankle)",
            ));
        }
        for (i, d) in self.robot.drives.iter().enumerate() {
            let k = |s: &str| format!("robot.drives[{i}].{s}");
            non_negative(
                f,
                &k("reflected_rotor_inertia_kgm2"),
                d.reflected_rotor_inertia_kgm2,
            )?;
            non_negative(f, &k("coulomb_friction_nm"), d.coulomb_friction_nm)?;
            in_range(
                f,
                &k("static_friction_ratio"),
                d.static_friction_ratio,
                1.0,
                10.0,
            )?;
            positive(f, &k("stribeck_velocity_rad_s"), d.stribeck_velocity_rad_s)?;
            non_negative(
                f,
                &k("viscous_friction_nms_per_rad"),
                d.viscous_friction_nms_per_rad,
            )?;
            positive(f, &k("torque_limit_nm"), d.torque_limit_nm)?;
        }
        // [[legs]]
        if self.legs.is_empty() || self.legs.len() > MAX_LEGS {
            return Err(ConfigError::invalid(
                f,
                "legs",
                format!("{} legs", self.legs.len()),
                &format!("must hold 1..={MAX_LEGS} legs"),
            ));
        }
        let mut seen: Vec<&str> = Vec::new();
        let mut leg_names: Vec<&str> = Vec::new();
        for (li, leg) in self.legs.iter().enumerate() {
            if leg_names.contains(&leg.name.as_str()) {
                return Err(ConfigError::invalid(
                    f,
                    &format!("legs[{li}].name"),
                    format!("{:?}", leg.name),
                    "leg names must be unique",
                ));
            }
            leg_names.push(&leg.name);
            if leg.name.is_empty()
                || !leg
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                return Err(ConfigError::invalid(
                    f,
                    &format!("legs[{li}].name"),
                    format!("{:?}", leg.name),
                    "must be non-empty [A-Za-z0-9_]",
                ));
            }
            for (ji, j) in leg.joints.iter().enumerate() {
                let key = format!("legs[{li}].joints[{ji}]");
                if j.is_empty()
                    || j.len() > 31
                    || !j.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                {
                    return Err(ConfigError::invalid(
                        f,
                        &key,
                        format!("{j:?}"),
                        "must be 1..=31 characters of [A-Za-z0-9_]",
                    ));
                }
                if seen.contains(&j.as_str()) {
                    return Err(ConfigError::invalid(
                        f,
                        &key,
                        format!("{j:?}"),
                        "joint names must be unique",
                    ));
                }
                seen.push(j);
            }
        }
        // [drive]
        positive(f, "drive.gear_ratio", self.drive.gear_ratio)?;
        if !(1..=24).contains(&self.drive.encoder_bits) {
            return Err(ConfigError::invalid(
                f,
                "drive.encoder_bits",
                self.drive.encoder_bits,
                "must lie in [1, 24]",
            ));
        }
        in_range(
            f,
            "drive.torque_resolution_nm",
            self.drive.torque_resolution_nm,
            1e-9,
            1.0,
        )?;
        let max_torque = self
            .robot
            .drives
            .iter()
            .map(|d| d.torque_limit_nm)
            .fold(0.0, f64::max);
        if max_torque / self.drive.torque_resolution_nm > i32::MAX as f64 {
            return Err(ConfigError::invalid(
                f,
                "drive.torque_resolution_nm",
                self.drive.torque_resolution_nm,
                "too fine: the largest torque limit does not fit the bus's 32-bit torque field",
            ));
        }
        if !(1..=60_000).contains(&self.drive.watchdog_ms) {
            return Err(ConfigError::invalid(
                f,
                "drive.watchdog_ms",
                self.drive.watchdog_ms,
                "must lie in [1, 60000]",
            ));
        }
        if u64::from(self.drive.watchdog_ms) * 1_000_000 < 2 * self.cycle.period_ns {
            return Err(ConfigError::invalid(
                f,
                "drive.watchdog_ms",
                self.drive.watchdog_ms,
                "must cover at least two periods (cycle.period_ns)",
            ));
        }
        if !(1..=MAX_HOLD_SETPOINTS).contains(&self.drive.hold_mean_of_setpoints) {
            return Err(ConfigError::invalid(
                f,
                "drive.hold_mean_of_setpoints",
                self.drive.hold_mean_of_setpoints,
                &format!("must lie in [1, {MAX_HOLD_SETPOINTS}] (1: hold the last setpoint)"),
            ));
        }
        // [model]
        let s = self.model.substep_ns;
        if s == 0 || s > self.cycle.period_ns || !self.cycle.period_ns.is_multiple_of(s) {
            return Err(ConfigError::invalid(
                f,
                "model.substep_ns",
                s,
                "must be > 0 and divide cycle.period_ns",
            ));
        }
        let min_s = min_substep_ns(self.joint_count());
        if s < min_s {
            return Err(ConfigError::invalid(
                f,
                "model.substep_ns",
                s,
                &format!(
                    "must be at least {min_s} ns for {} joints: each emulator integrates its leg \
                     every sub-step, and their physics must stay within a quarter of the period",
                    self.joint_count()
                ),
            ));
        }
        // [trajectory]
        in_range(
            f,
            "trajectory.amplitude_deg",
            self.trajectory.amplitude_deg,
            -180.0,
            180.0,
        )?;
        positive(
            f,
            "trajectory.move_duration_s",
            self.trajectory.move_duration_s,
        )?;
        // [controller]
        in_range(
            f,
            "controller.lambda_per_s",
            self.controller.lambda_per_s,
            1e-3,
            1e4,
        )?;
        in_range(
            f,
            "controller.reentry_s",
            self.controller.reentry_s,
            0.0,
            10.0,
        )?;
        for (i, g) in self.controller.tdc.gain_kgm2.iter().enumerate() {
            positive(f, &format!("controller.tdc.gain_kgm2[{i}]"), *g)?;
        }
        let st = &self.controller.st_tdc;
        for i in 0..JOINTS_PER_LEG {
            positive(f, &format!("controller.st_tdc.kappa[{i}]"), st.kappa[i])?;
            positive(f, &format!("controller.st_tdc.delta[{i}]"), st.delta[i])?;
        }
        positive(f, "controller.st_tdc.sigma_kgm2", st.sigma_kgm2)?;
        non_negative(
            f,
            "controller.st_tdc.initial_gain_kgm2",
            st.initial_gain_kgm2,
        )?;
        if st.law == super::GainLaw::Clamped && st.initial_gain_kgm2 < st.sigma_kgm2 {
            return Err(ConfigError::invalid(
                f,
                "controller.st_tdc.initial_gain_kgm2",
                st.initial_gain_kgm2,
                "must be >= controller.st_tdc.sigma_kgm2 with law = \"clamped\" (paper Fig. 2: m0 >= sigma)",
            ));
        }
        non_negative(
            f,
            "controller.st_tdc.adaptation_filter_hz",
            st.adaptation_filter_hz,
        )?;
        let nyquist = 0.5e9 / self.cycle.period_ns as f64;
        if st.adaptation_filter_hz >= nyquist {
            return Err(ConfigError::invalid(
                f,
                "controller.st_tdc.adaptation_filter_hz",
                st.adaptation_filter_hz,
                &format!("must be below the Nyquist rate {nyquist} Hz"),
            ));
        }
        for (i, c) in st.gain_ceiling_kgm2.iter().enumerate() {
            let key = format!("controller.st_tdc.gain_ceiling_kgm2[{i}]");
            non_negative(f, &key, *c)?;
            if *c > 0.0 && *c < st.sigma_kgm2 {
                return Err(ConfigError::invalid(
                    f,
                    &key,
                    c,
                    "must be 0 (none) or >= sigma_kgm2",
                ));
            }
        }
        let pd = &self.controller.pd_gravity;
        for i in 0..JOINTS_PER_LEG {
            positive(
                f,
                &format!("controller.pd_gravity.kp_nm_per_rad[{i}]"),
                pd.kp_nm_per_rad[i],
            )?;
            non_negative(
                f,
                &format!("controller.pd_gravity.kd_nms_per_rad[{i}]"),
                pd.kd_nms_per_rad[i],
            )?;
        }
        // [bus]
        check_service_prefix(f, "bus.service_prefix", &self.bus.service_prefix)?;
        let silence = self.bus.lost_after_silence_ms;
        let period_ms = self.cycle.period_ns as f64 / 1e6;
        if (silence as f64) < period_ms || silence > self.drive.watchdog_ms {
            return Err(ConfigError::invalid(
                f,
                "bus.lost_after_silence_ms",
                silence,
                &format!(
                    "must lie in [one period ({period_ms} ms), drive.watchdog_ms ({})]: a joint \
                     silent longer than its watchdog has already turned its torque off",
                    self.drive.watchdog_ms
                ),
            ));
        }
        if self.bus.lockstep_reply_timeout_ms == 0 {
            return Err(ConfigError::invalid(
                f,
                "bus.lockstep_reply_timeout_ms",
                0,
                "must be > 0",
            ));
        }
        if self.bus.transport == BusTransport::Ethercat && self.bus.interface.is_empty() {
            return Err(ConfigError::invalid(
                f,
                "bus.interface",
                "\"\"",
                "bus.transport = \"ethercat\" needs the network interface of the segment",
            ));
        }
        // [realtime]
        for (key, prio) in [
            ("realtime.master_priority", self.realtime.master_priority),
            (
                "realtime.emulator_priority",
                self.realtime.emulator_priority,
            ),
        ] {
            if !(1..=99).contains(&prio) {
                return Err(ConfigError::invalid(
                    f,
                    key,
                    prio,
                    "SCHED_FIFO priority must lie in [1, 99]",
                ));
            }
        }
        if self.realtime.emulator_priority >= self.realtime.master_priority {
            return Err(ConfigError::invalid(
                f,
                "realtime.emulator_priority",
                self.realtime.emulator_priority,
                "must be below realtime.master_priority",
            ));
        }
        for (key, cpu) in [
            ("realtime.master_cpu", self.realtime.master_cpu),
            ("realtime.emulator_cpu", self.realtime.emulator_cpu),
        ] {
            if cpu >= 1024 {
                return Err(ConfigError::invalid(
                    f,
                    key,
                    cpu,
                    "must be a CPU index < 1024",
                ));
            }
        }
        if self.realtime.cpu_latency_limit_us < -1
            || self.realtime.cpu_latency_limit_us > i64::from(i32::MAX)
        {
            return Err(ConfigError::invalid(
                f,
                "realtime.cpu_latency_limit_us",
                self.realtime.cpu_latency_limit_us,
                "must be -1 (no request) or a limit in [0, 2147483647] µs",
            ));
        }
        if self.realtime.wake_spin_ns() >= self.cycle.period_ns {
            return Err(ConfigError::invalid(
                f,
                "realtime.wake_spin_us",
                self.realtime.wake_spin_us,
                "must be shorter than the period (cycle.period_ns)",
            ));
        }
        // [log]
        if self.log.dir.is_empty() {
            return Err(ConfigError::invalid(
                f,
                "log.dir",
                "\"\"",
                "must not be empty",
            ));
        }
        let min_queue = (5_000_000_000 / self.cycle.period_ns) as usize;
        if self.log.queue_capacity_cycles < min_queue || self.log.queue_capacity_cycles > 10_000_000
        {
            return Err(ConfigError::invalid(
                f,
                "log.queue_capacity_cycles",
                self.log.queue_capacity_cycles,
                &format!("must hold at least 5 s of cycles ({min_queue}) and at most 10000000"),
            ));
        }
        // The flush period bounds what a crash can lose: at most 500 ms.
        if !(10..=500).contains(&self.log.flush_interval_ms) {
            return Err(ConfigError::invalid(
                f,
                "log.flush_interval_ms",
                self.log.flush_interval_ms,
                "must lie in [10, 500]",
            ));
        }
        if self.log.rotate_size_mb == 0 {
            return Err(ConfigError::invalid(
                f,
                "log.rotate_size_mb",
                0,
                "must be > 0",
            ));
        }
        if self.log.rotate_interval_s == 0 {
            return Err(ConfigError::invalid(
                f,
                "log.rotate_interval_s",
                0,
                "must be > 0",
            ));
        }
        // Negative levels are zstd's fast levels (`zstd --fast=N`); 0 would mean "default" (3).
        if !(-50..=19).contains(&self.log.zstd_level) || self.log.zstd_level == 0 {
            return Err(ConfigError::invalid(
                f,
                "log.zstd_level",
                self.log.zstd_level,
                "must lie in [-50, -1] (zstd's fast levels) or [1, 19]",
            ));
        }
        // [live]
        if self.live.listen.parse::<std::net::SocketAddr>().is_err() {
            return Err(ConfigError::invalid(
                f,
                "live.listen",
                format!("{:?}", self.live.listen),
                "must be an IP address and port, e.g. \"127.0.0.1:8765\" or \"[::1]:8765\"",
            ));
        }
        if !(16..=1_000_000).contains(&self.live.client_queue_messages) {
            return Err(ConfigError::invalid(
                f,
                "live.client_queue_messages",
                self.live.client_queue_messages,
                "must lie in [16, 1000000]",
            ));
        }
        if self.live.enabled && !self.log.enabled {
            return Err(ConfigError::invalid(
                f,
                "live.enabled",
                true,
                "needs log.enabled = true (the live view is fed by the logger)",
            ));
        }
        Ok(())
    }
}
