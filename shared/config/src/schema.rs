//! The configuration schema: one struct per TOML table, units in every key name.
//!
//! Parsing (`serde`, unknown keys rejected) only checks shape and types; `validate.rs` checks ranges
//! and consistency, so every error can name the key, the value and the file.

use serde::{Deserialize, Serialize};

/// Number of pitch joints in one leg (hip, knee, ankle).
pub const JOINTS_PER_LEG: usize = 3;
/// Most legs a configuration may hold (fixed-size records and frames are sized from it).
pub const MAX_LEGS: usize = 4;
/// Most joints in the whole robot.
pub const MAX_JOINTS: usize = MAX_LEGS * JOINTS_PER_LEG;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub scenario: ScenarioName,
    pub cycle: CycleConfig,
    pub robot: RobotConfig,
    pub legs: Vec<LegConfig>,
    pub drive: DriveConfig,
    pub model: ModelConfig,
    pub trajectory: TrajectoryConfig,
    pub controller: ControllerConfig,
    pub bus: BusConfig,
    pub realtime: RealtimeConfig,
    pub log: LogConfig,
    /// Absent from older files: the live view is then off.
    #[serde(default)]
    pub live: LiveConfig,
}

/// A named set of overrides shipped with the binaries (see `scenario.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioName {
    /// Gravity scaled to 0.1 (a swing plane ~6 deg from horizontal): where the paper's ordering holds.
    Paper,
    /// Full gravity in the swing plane.
    Upright,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleConfig {
    pub period_ns: u64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    pub name: String,
    pub gravity_mps2: f64,
    pub link_lengths_m: [f64; 2],
    pub bodies: Vec<BodyConfig>,
    pub drives: Vec<DriveJointConfig>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    pub name: String,
    pub link: usize,
    pub mass_kg: f64,
    pub com_x_m: f64,
    pub com_z_m: f64,
    pub inertia_yy_kgm2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveJointConfig {
    pub role: String,
    pub reflected_rotor_inertia_kgm2: f64,
    pub coulomb_friction_nm: f64,
    pub static_friction_ratio: f64,
    pub stribeck_velocity_rad_s: f64,
    pub viscous_friction_nms_per_rad: f64,
    pub torque_limit_nm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegConfig {
    pub name: String,
    pub joints: [String; JOINTS_PER_LEG],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveConfig {
    pub gear_ratio: f64,
    pub encoder_bits: u32,
    pub encoder_offset_seed: u64,
    pub torque_resolution_nm: f64,
    pub watchdog_ms: u32,
    /// A period without a fresh setpoint (a frame missing at its sync instant): the drive holds
    /// the mean of its last this-many setpoints (1: the last one). See `joint-emulator/src/hold.rs`.
    #[serde(default = "default_hold_mean_of_setpoints")]
    pub hold_mean_of_setpoints: u32,
}

fn default_hold_mean_of_setpoints() -> u32 {
    8
}

/// The most setpoints a drive averages when it holds (`drive.hold_mean_of_setpoints`).
pub const MAX_HOLD_SETPOINTS: u32 = 16;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub substep_ns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrajectoryKind {
    QuinticRestToRest,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    pub kind: TrajectoryKind,
    pub amplitude_deg: f64,
    pub move_duration_s: f64,
}

/// The controllers rtmaster runs: the one list every command line, log code and report reads
/// (`ALL`, `as_str`, `title`, `code`). Adding a controller adds a variant here, its settings
/// table below, and its law in `shared/control/src/control/` (docs/design.md, "Controller seam").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Time-delay control, paper eq. (9)/(12), constant M̄.
    Tdc,
    /// Self-tuning TDC, paper eq. (12) with the gain law (18).
    StTdc,
    /// PD with gravity compensation from the nominal model (docs/design.md, eq. (G1)): the
    /// conventional baseline the two time-delay laws are compared with.
    PdGravity,
}

impl ControllerKind {
    /// Every controller, in the order reports list them.
    pub const ALL: [ControllerKind; 3] = [
        ControllerKind::Tdc,
        ControllerKind::StTdc,
        ControllerKind::PdGravity,
    ];

    /// The name on the command line, in the configuration and in the log.
    pub fn as_str(self) -> &'static str {
        match self {
            ControllerKind::Tdc => "tdc",
            ControllerKind::StTdc => "st-tdc",
            ControllerKind::PdGravity => "pd-gravity",
        }
    }

    /// The short name figures and tables use.
    pub fn label(self) -> &'static str {
        match self {
            ControllerKind::Tdc => "TDC",
            ControllerKind::StTdc => "ST-TDC",
            ControllerKind::PdGravity => "PD+G",
        }
    }

    /// The name with the equations it implements, for report headings.
    pub fn title(self) -> &'static str {
        match self {
            ControllerKind::Tdc => "TDC (eq. 9/12, constant M̄)",
            ControllerKind::StTdc => "ST-TDC (eq. 12 + gain law 18)",
            ControllerKind::PdGravity => "PD + gravity compensation (eq. G1)",
        }
    }

    /// The code a cycle record carries (`CycleRecord::controller`).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The controller of a record's code (None: a code this build does not know).
    pub fn from_code(code: u8) -> Option<ControllerKind> {
        ControllerKind::ALL.into_iter().find(|k| k.code() == code)
    }

    /// Every name, for command-line help and errors.
    pub fn names() -> [&'static str; 3] {
        ControllerKind::ALL.map(ControllerKind::as_str)
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "unknown controller {s:?} (known: {})",
                    ControllerKind::names().join(", ")
                )
            })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub kind: ControllerKind,
    pub lambda_per_s: f64,
    /// How long a joint that comes back into control (after a quick stop, a drive fault, a loss)
    /// takes to re-enter the trajectory from where it stands (0 = jump straight onto it).
    pub reentry_s: f64,
    pub tdc: TdcConfig,
    pub st_tdc: StTdcConfig,
    pub pd_gravity: PdGravityConfig,
}

/// PD + gravity compensation, docs/design.md eq. (G1): τ = K_p e + K_d ė + ĝ(q).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGravityConfig {
    /// K_p per joint (hip, knee, ankle), N·m/rad.
    pub kp_nm_per_rad: [f64; JOINTS_PER_LEG],
    /// K_d per joint, N·m·s/rad.
    pub kd_nms_per_rad: [f64; JOINTS_PER_LEG],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TdcConfig {
    pub gain_kgm2: [f64; JOINTS_PER_LEG],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SlidingUnit {
    Rad,
    Deg,
}

impl SlidingUnit {
    /// c_u of docs/control-notes.md: s = c_u (e_dot + lambda e).
    pub fn factor(self) -> f64 {
        match self {
            SlidingUnit::Rad => 1.0,
            SlidingUnit::Deg => 180.0 / std::f64::consts::PI,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            SlidingUnit::Rad => "rad",
            SlidingUnit::Deg => "deg",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GainLaw {
    /// m_k = max(sigma, m_{k-1} + L kappa |s| sgn(|s| - delta)).
    Clamped,
    /// Eq. (18) as printed: while m <= sigma the gain grows at rate sigma.
    Literal,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StTdcConfig {
    pub kappa: [f64; JOINTS_PER_LEG],
    pub delta: [f64; JOINTS_PER_LEG],
    pub sigma_kgm2: f64,
    pub initial_gain_kgm2: f64,
    pub sliding_unit: SlidingUnit,
    pub adaptation_filter_hz: f64,
    pub law: GainLaw,
    /// Per joint (hip, knee, ankle); 0 = none.
    pub gain_ceiling_kgm2: [f64; JOINTS_PER_LEG],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LostJointReaction {
    QuickStopOthers,
    Continue,
}

/// What the master does with a drive that reports a fault (AL error or CiA 402 fault).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveFaultReaction {
    /// Acknowledge it at once and bring the joint back (logged first as `DriveFault`).
    #[default]
    Acknowledge,
    /// Keep the fault, torque off, until an operator's `rtmaster reset JOINT` (docs/operating.md).
    Hold,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    pub service_prefix: String,
    /// A joint silent this long (no reply newer than the last one) is lost; shorter silences are
    /// ridden through with its torque held, as its drive holds it (docs/design.md).
    pub lost_after_silence_ms: u32,
    pub on_joint_lost: LostJointReaction,
    #[serde(default)]
    pub on_drive_fault: DriveFaultReaction,
    pub lockstep_reply_timeout_ms: u32,
    /// `iceoryx2` (shared memory to the joint emulators) or `ethercat` (frames on `interface`,
    /// docs/ethercat.md).
    #[serde(default)]
    pub transport: BusTransport,
    /// Network interface of the EtherCAT segment (`bus.transport = "ethercat"`).
    #[serde(default)]
    pub interface: String,
    /// EtherCAT: the RxPDOs (0x1C12) and TxPDOs (0x1C13) the master assigns over CoE in PRE-OP,
    /// the same for every drive (empty: keep each drive's own assignment; docs/ethercat.md).
    #[serde(default)]
    pub rx_pdos: Vec<u16>,
    #[serde(default)]
    pub tx_pdos: Vec<u16>,
    /// EtherCAT: the identity each drive must report, one per joint in bus order (empty: the
    /// software drives', derived from the drive parameters; docs/ethercat.md).
    #[serde(default)]
    pub drive_identity: Vec<DriveIdentity>,
}

/// A real drive's identity as its SII and CoE object 0x1018 give it (ETG.1000.6 Table 68).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveIdentity {
    pub vendor_id: u32,
    pub product_code: u32,
    /// Checked only if given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<u32>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BusTransport {
    #[default]
    Iceoryx2,
    Ethercat,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    pub master_priority: u8,
    pub master_cpu: usize,
    pub emulator_priority: u8,
    pub emulator_cpu: usize,
    pub lock_memory: bool,
    /// CPU wake-up latency limit the daemon holds on `/dev/cpu_dma_latency` while it runs (PM QoS,
    /// system-wide), in µs; -1 makes no request. 0 keeps idle CPUs out of halt, which on a VM is
    /// most of a timer wake-up's latency (`rtmaster_rt::pm_qos`). Optional so that configuration
    /// files written before it keep working.
    #[serde(default = "default_cpu_latency_limit_us")]
    pub cpu_latency_limit_us: i64,
    /// The master's RT thread wakes this long before each deadline and reads the clock until it
    /// comes (`rtmaster_iceoryx2::wait::sleep_until_then_spin`), µs; 0 sleeps to the deadline
    /// itself. Costs this much CPU per cycle on `master_cpu`. Optional like the key above.
    #[serde(default = "default_wake_spin_us")]
    pub wake_spin_us: u64,
    /// On a kernel that cannot honour `cpu_latency_limit_us` (no cpuidle driver: idle CPUs always
    /// halt), keep `master_cpu` and `emulator_cpu` awake with SCHED_IDLE pollers while the
    /// realtime loop runs (`rtmaster_rt::idle_poll`). Off by default: on the 2-CPU VMs it made the
    /// typical wake-up 4× faster but the host stalled busy vCPUs more often (docs/performance.md,
    /// "A kernel without a cpuidle driver"). Optional like the keys above.
    #[serde(default)]
    pub idle_poll: bool,
}

fn default_wake_spin_us() -> u64 {
    0
}

impl RealtimeConfig {
    /// `wake_spin_us` in ns, saturating so that an absurd value is refused by validation, not
    /// wrapped.
    pub fn wake_spin_ns(&self) -> u64 {
        self.wake_spin_us.saturating_mul(1000)
    }
}

fn default_cpu_latency_limit_us() -> i64 {
    0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    pub dir: String,
    pub enabled: bool,
    pub queue_capacity_cycles: usize,
    pub flush_interval_ms: u32,
    pub rotate_size_mb: u64,
    pub rotate_interval_s: u64,
    pub zstd_level: i32,
    /// At start, finish every footer-less file no live writer holds (a crashed run's) in place,
    /// keeping the original as `<name>.mcap.crashed`.
    pub recover_crashed: bool,
}

/// The live view: the log's topics over the Foxglove WebSocket protocol (docs/live.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveConfig {
    pub enabled: bool,
    /// `HOST:PORT` to listen on (port 0: any free port, printed at start).
    pub listen: String,
    /// Messages queued per client before its oldest are dropped (and counted as lost).
    pub client_queue_messages: usize,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            enabled: false,
            listen: "127.0.0.1:8765".into(),
            client_queue_messages: 4096,
        }
    }
}
