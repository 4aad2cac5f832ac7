//! Range and consistency checks. Each check names the dotted key path as it appears in the file.
//!
//! `Config::validate` runs one function a section (`check_cycle`, `check_robot`, ...); a check
//! that bounds a key by another section's keys (`bus.lost_after_silence_ms` by
//! `drive.watchdog_ms`) is a function of its own in the block "checks across sections", called
//! from the section of the key it names. Every check is one `require` (or a range helper over
//! it): a condition, the key, the value and the reason.

use std::fmt;

use super::{
    BodyConfig, BusTransport, Config, ConfigError, DriveJointConfig, GainLaw, JOINTS_PER_LEG,
    LegConfig, MAX_HOLD_SETPOINTS, MAX_LEGS, PdGravityConfig,
};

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
    let ok = (1..=64).contains(&prefix.len()) && word_chars_only(prefix, &['-']);
    let reason = "must be 1..=64 characters of [A-Za-z0-9_-]";
    require(ok, file, key, format!("{prefix:?}"), reason)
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
    require(
        v.is_finite() && v > 0.0,
        file,
        key,
        v,
        "must be a finite number > 0",
    )
}

fn non_negative(file: &str, key: &str, v: f64) -> Check {
    require(
        v.is_finite() && v >= 0.0,
        file,
        key,
        v,
        "must be a finite number >= 0",
    )
}

fn finite(file: &str, key: &str, v: f64) -> Check {
    require(v.is_finite(), file, key, v, "must be finite")
}

/// `lo <= v <= hi`, for integers and floats alike (NaN lies outside any range; the bounds are
/// finite).
fn in_range<T: PartialOrd + fmt::Display>(file: &str, key: &str, v: T, lo: T, hi: T) -> Check {
    let ok = lo <= v && v <= hi;
    require(ok, file, key, &v, &format!("must lie in [{lo}, {hi}]"))
}

/// The one shape of every check: `Ok` where `ok`, else the error naming `key` = `value` and why.
fn require(ok: bool, file: &str, key: &str, value: impl fmt::Display, reason: &str) -> Check {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, value, reason))
    }
}

/// Every character of `s` is ASCII alphanumeric, `_` or one of `extra`.
fn word_chars_only(s: &str, extra: &[char]) -> bool {
    s.chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '_' || extra.contains(&c))
}

impl Config {
    /// Check every range and cross-key constraint. `file` names the source in the error.
    ///
    /// The first failing check is the error, so the order of the checks decides which fault a
    /// file with several reports: keep it when adding one.
    pub fn validate(&self, file: &str) -> Check {
        self.check_cycle(file)?;
        self.check_robot(file)?;
        self.check_legs(file)?;
        self.check_drive(file)?;
        self.check_model(file)?;
        self.check_trajectory(file)?;
        self.check_controller(file)?;
        self.check_bus(file)?;
        self.check_realtime(file)?;
        self.check_log(file)?;
        self.check_live(file)
    }
}

/// One function a section: its own keys, and where a key is bounded by another section's, the
/// check across sections (next `impl` block) right after that key's own checks.
impl Config {
    fn check_cycle(&self, f: &str) -> Check {
        let c = &self.cycle;
        require(
            (50_000..=100_000_000).contains(&c.period_ns),
            f,
            "cycle.period_ns",
            c.period_ns,
            "must lie in [50000, 100000000] (20 kHz .. 10 Hz)",
        )?;
        positive(f, "cycle.duration_s", c.duration_s)?;
        let week_s = 7.0 * 24.0 * 3600.0;
        require(
            c.duration_s <= week_s,
            f,
            "cycle.duration_s",
            c.duration_s,
            "must be at most one week",
        )
    }

    fn check_robot(&self, f: &str) -> Check {
        let r = &self.robot;
        let named = !r.name.trim().is_empty();
        require(named, f, "robot.name", "\"\"", "must not be empty")?;
        non_negative(f, "robot.gravity_mps2", r.gravity_mps2)?;
        for (i, l) in r.link_lengths_m.iter().enumerate() {
            positive(f, &format!("robot.link_lengths_m[{i}]"), *l)?;
        }
        let reason = "at least one body is needed";
        require(!r.bodies.is_empty(), f, "robot.bodies", "[]", reason)?;
        for (i, b) in r.bodies.iter().enumerate() {
            check_body(f, i, b)?;
        }
        require(
            r.drives.len() == JOINTS_PER_LEG,
            f,
            "robot.drives",
            format!("{} entries", r.drives.len()),
            "exactly 3 drives are needed (hip, knee, ankle)",
        )?;
        for (i, d) in r.drives.iter().enumerate() {
            check_joint_drive(f, i, d)?;
        }
        Ok(())
    }

    fn check_legs(&self, f: &str) -> Check {
        let n = self.legs.len();
        require(
            (1..=MAX_LEGS).contains(&n),
            f,
            "legs",
            format!("{n} legs"),
            &format!("must hold 1..={MAX_LEGS} legs"),
        )?;
        let mut joints_before: Vec<&str> = Vec::new();
        for (li, leg) in self.legs.iter().enumerate() {
            check_leg_name(f, li, &leg.name, &self.legs[..li])?;
            for (ji, j) in leg.joints.iter().enumerate() {
                check_joint_name(f, &format!("legs[{li}].joints[{ji}]"), j, &joints_before)?;
                joints_before.push(j);
            }
        }
        Ok(())
    }

    fn check_drive(&self, f: &str) -> Check {
        let d = &self.drive;
        positive(f, "drive.gear_ratio", d.gear_ratio)?;
        in_range(f, "drive.encoder_bits", d.encoder_bits, 1, 24)?;
        let resolution = d.torque_resolution_nm;
        in_range(f, "drive.torque_resolution_nm", resolution, 1e-9, 1.0)?;
        self.torque_field_holds_every_torque_limit(f)?;
        in_range(f, "drive.watchdog_ms", d.watchdog_ms, 1, 60_000)?;
        self.watchdog_covers_two_periods(f)?;
        require(
            (1..=MAX_HOLD_SETPOINTS).contains(&d.hold_mean_of_setpoints),
            f,
            "drive.hold_mean_of_setpoints",
            d.hold_mean_of_setpoints,
            &format!("must lie in [1, {MAX_HOLD_SETPOINTS}] (1: hold the last setpoint)"),
        )
    }

    /// `model.substep_ns` is bounded by other sections only.
    fn check_model(&self, f: &str) -> Check {
        self.substep_divides_the_period(f)?;
        self.emulator_physics_fit_a_quarter_period(f)
    }

    fn check_trajectory(&self, f: &str) -> Check {
        let t = &self.trajectory;
        in_range(
            f,
            "trajectory.amplitude_deg",
            t.amplitude_deg,
            -180.0,
            180.0,
        )?;
        positive(f, "trajectory.move_duration_s", t.move_duration_s)
    }

    fn check_controller(&self, f: &str) -> Check {
        let c = &self.controller;
        in_range(f, "controller.lambda_per_s", c.lambda_per_s, 1e-3, 1e4)?;
        in_range(f, "controller.reentry_s", c.reentry_s, 0.0, 10.0)?;
        for (i, g) in c.tdc.gain_kgm2.iter().enumerate() {
            positive(f, &format!("controller.tdc.gain_kgm2[{i}]"), *g)?;
        }
        self.check_st_tdc(f)?;
        check_pd_gravity(f, &c.pd_gravity)
    }

    /// `[controller.st_tdc]`, part of `check_controller`.
    fn check_st_tdc(&self, f: &str) -> Check {
        let st = &self.controller.st_tdc;
        for i in 0..JOINTS_PER_LEG {
            positive(f, &format!("controller.st_tdc.kappa[{i}]"), st.kappa[i])?;
            positive(f, &format!("controller.st_tdc.delta[{i}]"), st.delta[i])?;
        }
        positive(f, "controller.st_tdc.sigma_kgm2", st.sigma_kgm2)?;
        let m0_key = "controller.st_tdc.initial_gain_kgm2";
        non_negative(f, m0_key, st.initial_gain_kgm2)?;
        require(
            st.law != GainLaw::Clamped || st.initial_gain_kgm2 >= st.sigma_kgm2,
            f,
            m0_key,
            st.initial_gain_kgm2,
            "must be >= controller.st_tdc.sigma_kgm2 with law = \"clamped\" (paper Fig. 2: m0 >= sigma)",
        )?;
        let filter_key = "controller.st_tdc.adaptation_filter_hz";
        non_negative(f, filter_key, st.adaptation_filter_hz)?;
        self.adaptation_filter_below_nyquist(f)?;
        for (i, c) in st.gain_ceiling_kgm2.iter().enumerate() {
            let key = format!("controller.st_tdc.gain_ceiling_kgm2[{i}]");
            non_negative(f, &key, *c)?;
            let reason = "must be 0 (none) or >= sigma_kgm2";
            require(*c <= 0.0 || *c >= st.sigma_kgm2, f, &key, c, reason)?;
        }
        Ok(())
    }

    fn check_bus(&self, f: &str) -> Check {
        let b = &self.bus;
        check_service_prefix(f, "bus.service_prefix", &b.service_prefix)?;
        self.silence_lies_between_a_period_and_the_watchdog(f)?;
        let timeout_ms = b.lockstep_reply_timeout_ms;
        let key = "bus.lockstep_reply_timeout_ms";
        require(timeout_ms > 0, f, key, timeout_ms, "must be > 0")?;
        require(
            b.transport != BusTransport::Ethercat || !b.interface.is_empty(),
            f,
            "bus.interface",
            "\"\"",
            "bus.transport = \"ethercat\" needs the network interface of the segment",
        )?;
        self.check_ethercat_keys(f)
    }

    /// `bus.rx_pdos`, `bus.tx_pdos` (at most 4 each, in the RxPDO / TxPDO ranges of ETG.1000.6
    /// Table 67) and `bus.drive_identity` (empty or one per joint).
    fn check_ethercat_keys(&self, f: &str) -> Check {
        let b = &self.bus;
        for (key, pdos, range, what) in [
            (
                "bus.rx_pdos",
                &b.rx_pdos,
                0x1600..=0x17FF,
                "an RxPDO, 0x1600-0x17FF",
            ),
            (
                "bus.tx_pdos",
                &b.tx_pdos,
                0x1A00..=0x1BFF,
                "a TxPDO, 0x1A00-0x1BFF",
            ),
        ] {
            let n = format!("{} PDOs", pdos.len());
            require(pdos.len() <= 4, f, key, n, "must name at most 4")?;
            for (i, p) in pdos.iter().enumerate() {
                let (k, v) = (format!("{key}[{i}]"), format!("0x{p:04X}"));
                require(range.contains(p), f, &k, v, &format!("must be {what}"))?;
            }
        }
        let (ids, n) = (b.drive_identity.len(), self.joint_count());
        let why = format!("must be empty or one per joint ({n}), in bus order");
        let v = format!("{ids} entries");
        require(ids == 0 || ids == n, f, "bus.drive_identity", v, &why)
    }

    fn check_realtime(&self, f: &str) -> Check {
        let r = &self.realtime;
        for (key, prio) in [
            ("realtime.master_priority", r.master_priority),
            ("realtime.emulator_priority", r.emulator_priority),
        ] {
            let reason = "SCHED_FIFO priority must lie in [1, 99]";
            require((1..=99).contains(&prio), f, key, prio, reason)?;
        }
        require(
            r.emulator_priority < r.master_priority,
            f,
            "realtime.emulator_priority",
            r.emulator_priority,
            "must be below realtime.master_priority",
        )?;
        for (key, cpu) in [
            ("realtime.master_cpu", r.master_cpu),
            ("realtime.emulator_cpu", r.emulator_cpu),
        ] {
            require(cpu < 1024, f, key, cpu, "must be a CPU index < 1024")?;
        }
        require(
            (-1..=i64::from(i32::MAX)).contains(&r.cpu_latency_limit_us),
            f,
            "realtime.cpu_latency_limit_us",
            r.cpu_latency_limit_us,
            "must be -1 (no request) or a limit in [0, 2147483647] µs",
        )?;
        self.wake_spin_shorter_than_the_period(f)
    }

    fn check_log(&self, f: &str) -> Check {
        let l = &self.log;
        require(!l.dir.is_empty(), f, "log.dir", "\"\"", "must not be empty")?;
        self.log_queue_holds_five_seconds(f)?;
        // The flush period bounds what a crash can lose: at most 500 ms.
        in_range(f, "log.flush_interval_ms", l.flush_interval_ms, 10, 500)?;
        let size_mb = l.rotate_size_mb;
        require(size_mb > 0, f, "log.rotate_size_mb", size_mb, "must be > 0")?;
        let interval_s = l.rotate_interval_s;
        require(
            interval_s > 0,
            f,
            "log.rotate_interval_s",
            interval_s,
            "must be > 0",
        )?;
        // Negative levels are zstd's fast levels (`zstd --fast=N`); 0 would mean "default" (3).
        require(
            (-50..=19).contains(&l.zstd_level) && l.zstd_level != 0,
            f,
            "log.zstd_level",
            l.zstd_level,
            "must lie in [-50, -1] (zstd's fast levels) or [1, 19]",
        )
    }

    fn check_live(&self, f: &str) -> Check {
        let l = &self.live;
        require(
            l.listen.parse::<std::net::SocketAddr>().is_ok(),
            f,
            "live.listen",
            format!("{:?}", l.listen),
            "must be an IP address and port, e.g. \"127.0.0.1:8765\" or \"[::1]:8765\"",
        )?;
        let queue = l.client_queue_messages;
        in_range(f, "live.client_queue_messages", queue, 16, 1_000_000)?;
        self.live_view_has_its_logger(f)
    }
}

/// The checks across sections: each bounds one key (the one it names) by keys of other sections,
/// and runs from that key's section after the key's own checks, which it relies on.
impl Config {
    /// `drive.torque_resolution_nm` × `robot.drives[].torque_limit_nm`: the largest limit, in
    /// resolution steps, fits the bus's 32-bit torque field.
    fn torque_field_holds_every_torque_limit(&self, f: &str) -> Check {
        let resolution = self.drive.torque_resolution_nm;
        let max_torque = self
            .robot
            .drives
            .iter()
            .map(|d| d.torque_limit_nm)
            .fold(0.0, f64::max);
        require(
            max_torque / resolution <= i32::MAX as f64,
            f,
            "drive.torque_resolution_nm",
            resolution,
            "too fine: the largest torque limit does not fit the bus's 32-bit torque field",
        )
    }

    /// `drive.watchdog_ms` × `cycle.period_ns`.
    fn watchdog_covers_two_periods(&self, f: &str) -> Check {
        let watchdog_ms = self.drive.watchdog_ms;
        require(
            u64::from(watchdog_ms) * 1_000_000 >= 2 * self.cycle.period_ns,
            f,
            "drive.watchdog_ms",
            watchdog_ms,
            "must cover at least two periods (cycle.period_ns)",
        )
    }

    /// `model.substep_ns` × `cycle.period_ns`.
    fn substep_divides_the_period(&self, f: &str) -> Check {
        let (s, period_ns) = (self.model.substep_ns, self.cycle.period_ns);
        require(
            s > 0 && s <= period_ns && period_ns.is_multiple_of(s),
            f,
            "model.substep_ns",
            s,
            "must be > 0 and divide cycle.period_ns",
        )
    }

    /// `model.substep_ns` × `[[legs]]`: `min_substep_ns`.
    fn emulator_physics_fit_a_quarter_period(&self, f: &str) -> Check {
        let s = self.model.substep_ns;
        let min_s = min_substep_ns(self.joint_count());
        require(
            s >= min_s,
            f,
            "model.substep_ns",
            s,
            &format!(
                "must be at least {min_s} ns for {} joints: each emulator integrates its leg \
                 every sub-step, and their physics must stay within a quarter of the period",
                self.joint_count()
            ),
        )
    }

    /// `controller.st_tdc.adaptation_filter_hz` × `cycle.period_ns`.
    fn adaptation_filter_below_nyquist(&self, f: &str) -> Check {
        let filter_hz = self.controller.st_tdc.adaptation_filter_hz;
        let nyquist = 0.5e9 / self.cycle.period_ns as f64;
        require(
            filter_hz < nyquist,
            f,
            "controller.st_tdc.adaptation_filter_hz",
            filter_hz,
            &format!("must be below the Nyquist rate {nyquist} Hz"),
        )
    }

    /// `bus.lost_after_silence_ms` × `cycle.period_ns` and `drive.watchdog_ms`.
    fn silence_lies_between_a_period_and_the_watchdog(&self, f: &str) -> Check {
        let silence = self.bus.lost_after_silence_ms;
        let watchdog_ms = self.drive.watchdog_ms;
        let period_ms = self.cycle.period_ns as f64 / 1e6;
        require(
            silence as f64 >= period_ms && silence <= watchdog_ms,
            f,
            "bus.lost_after_silence_ms",
            silence,
            &format!(
                "must lie in [one period ({period_ms} ms), drive.watchdog_ms ({watchdog_ms})]: a \
                 joint silent longer than its watchdog has already turned its torque off"
            ),
        )
    }

    /// `realtime.wake_spin_us` × `cycle.period_ns`.
    fn wake_spin_shorter_than_the_period(&self, f: &str) -> Check {
        require(
            self.realtime.wake_spin_ns() < self.cycle.period_ns,
            f,
            "realtime.wake_spin_us",
            self.realtime.wake_spin_us,
            "must be shorter than the period (cycle.period_ns)",
        )
    }

    /// `log.queue_capacity_cycles` × `cycle.period_ns`.
    fn log_queue_holds_five_seconds(&self, f: &str) -> Check {
        let capacity = self.log.queue_capacity_cycles;
        let min_queue = (5_000_000_000 / self.cycle.period_ns) as usize;
        require(
            (min_queue..=10_000_000).contains(&capacity),
            f,
            "log.queue_capacity_cycles",
            capacity,
            &format!("must hold at least 5 s of cycles ({min_queue}) and at most 10000000"),
        )
    }

    /// `live.enabled` × `log.enabled`.
    fn live_view_has_its_logger(&self, f: &str) -> Check {
        require(
            !self.live.enabled || self.log.enabled,
            f,
            "live.enabled",
            true,
            "needs log.enabled = true (the live view is fed by the logger)",
        )
    }
}

fn check_body(f: &str, i: usize, b: &BodyConfig) -> Check {
    let k = |s: &str| format!("robot.bodies[{i}].{s}");
    require(
        b.link < JOINTS_PER_LEG,
        f,
        &k("link"),
        b.link,
        "must be 0 (thigh), 1 (shank) or 2 (foot)",
    )?;
    positive(f, &k("mass_kg"), b.mass_kg)?;
    finite(f, &k("com_x_m"), b.com_x_m)?;
    finite(f, &k("com_z_m"), b.com_z_m)?;
    non_negative(f, &k("inertia_yy_kgm2"), b.inertia_yy_kgm2)
}

fn check_joint_drive(f: &str, i: usize, d: &DriveJointConfig) -> Check {
    let k = |s: &str| format!("robot.drives[{i}].{s}");
    let rotor = d.reflected_rotor_inertia_kgm2;
    non_negative(f, &k("reflected_rotor_inertia_kgm2"), rotor)?;
    non_negative(f, &k("coulomb_friction_nm"), d.coulomb_friction_nm)?;
    let ratio = d.static_friction_ratio;
    in_range(f, &k("static_friction_ratio"), ratio, 1.0, 10.0)?;
    positive(f, &k("stribeck_velocity_rad_s"), d.stribeck_velocity_rad_s)?;
    let viscous = d.viscous_friction_nms_per_rad;
    non_negative(f, &k("viscous_friction_nms_per_rad"), viscous)?;
    positive(f, &k("torque_limit_nm"), d.torque_limit_nm)
}

/// `legs[li].name`: unique among the legs before it, then of word characters.
fn check_leg_name(f: &str, li: usize, name: &str, legs_before: &[LegConfig]) -> Check {
    let key = format!("legs[{li}].name");
    let unique = legs_before.iter().all(|l| l.name != name);
    require(
        unique,
        f,
        &key,
        format!("{name:?}"),
        "leg names must be unique",
    )?;
    let ok = !name.is_empty() && word_chars_only(name, &[]);
    require(
        ok,
        f,
        &key,
        format!("{name:?}"),
        "must be non-empty [A-Za-z0-9_]",
    )
}

/// A joint's name: of word characters, then unique among all the joints before it.
fn check_joint_name(f: &str, key: &str, name: &str, joints_before: &[&str]) -> Check {
    let ok = (1..=31).contains(&name.len()) && word_chars_only(name, &[]);
    let reason = "must be 1..=31 characters of [A-Za-z0-9_]";
    require(ok, f, key, format!("{name:?}"), reason)?;
    let unique = !joints_before.contains(&name);
    require(
        unique,
        f,
        key,
        format!("{name:?}"),
        "joint names must be unique",
    )
}

fn check_pd_gravity(f: &str, pd: &PdGravityConfig) -> Check {
    for i in 0..JOINTS_PER_LEG {
        let kp_key = format!("controller.pd_gravity.kp_nm_per_rad[{i}]");
        positive(f, &kp_key, pd.kp_nm_per_rad[i])?;
        let kd_key = format!("controller.pd_gravity.kd_nms_per_rad[{i}]");
        non_negative(f, &kd_key, pd.kd_nms_per_rad[i])?;
    }
    Ok(())
}
