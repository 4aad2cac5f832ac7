//! `rtmaster log-selftest` (hidden): feeds synthetic cycle records through the real logger, in
//! real time or as fast as possible, and prints the logger's cost. It is the crash-test target
//! (kill -9 it) and the benchmark driver of docs/logging.md.

use super::{LogProducer, RunInfo};
use rtmaster_shared::config::Config;
use rtmaster_shared::record::{
    CycleRecord, EventKind, EventLevel, EventRecord, JointCycle, NO_JOINT,
};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Cycles to log.
    #[arg(long, default_value_t = 10_000)]
    pub cycles: u64,
    /// Cycle rate in real time; 0 = as fast as the logger takes them (waiting pushes, no drops;
    /// record times still k × period). Push figures are meaningful in real time only.
    #[arg(long, default_value_t = 1000.0)]
    pub rate_hz: f64,
    /// Output folder (the session folder is created inside); default: the config's log.dir.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    #[arg(long, default_value = "selftest")]
    pub session: String,
    /// Configuration file (default: built-in). Sets joints, queue size, flush, rotation.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Push this many DeadlineMissed events at cycle 100 (exercises the rate limit).
    #[arg(long, default_value_t = 0)]
    pub miss_flood: u32,
    /// Run the producer SCHED_FIFO at this priority, pinned to --cpu, memory locked (0 = normal
    /// thread). Refusals are reported and recorded in the metadata.
    #[arg(long, default_value_t = 0)]
    pub rt_priority: i32,
    #[arg(long, default_value_t = 1)]
    pub cpu: usize,
    /// Print the figures as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Deterministic, realistically noisy record k: a 0.5 Hz swing per joint, encoder-quantised
/// measurement, small pseudo-random tracking error (so compression figures are honest).
pub fn synthetic_record(k: u64, period_ns: u64, joint_count: usize) -> CycleRecord {
    let t = k as f64 * period_ns as f64 * 1e-9;
    let mut rec = CycleRecord {
        cycle: k,
        scheduled_ns: k * period_ns,
        wake_latency_ns: (noise(k, 99) * 20_000.0) as i64,
        compute_ns: 8_000 + (noise(k, 98).abs() * 4_000.0) as u32,
        round_trip_ns: 60_000 + (noise(k, 97).abs() * 30_000.0) as u32,
        wkc_answered: joint_count as u16,
        wkc_expected: joint_count as u16,
        wkc_verdict: 2,
        controller: 1,
        joint_count: joint_count as u8,
        ..CycleRecord::default()
    };
    let resolution_rad = std::f64::consts::TAU / (8192.0 * 100.0);
    for (i, j) in rec.joints.iter_mut().take(joint_count).enumerate() {
        let w = std::f64::consts::PI * (1.0 + 0.1 * i as f64);
        let q_des = 0.35 * (w * t).sin();
        let err = 2e-4 * noise(k, i as u64) + 1e-4 * (3.0 * t).sin();
        let counts = ((q_des - err) / resolution_rad).round() as i32;
        *j = JointCycle {
            q_des_rad: q_des,
            qd_des_rad_s: 0.35 * w * (w * t).cos(),
            qdd_des_rad_s2: -0.35 * w * w * (w * t).sin(),
            q_meas_rad: counts as f64 * resolution_rad,
            qd_meas_rad_s: 0.35 * w * (w * t).cos() + 0.01 * noise(k, 10 + i as u64),
            qdd_meas_rad_s2: 5.0 * noise(k, 20 + i as u64),
            error_rad: q_des - counts as f64 * resolution_rad,
            error_rate_rad_s: 0.01 * noise(k, 30 + i as u64),
            torque_cmd_nm: 3.0 * (w * t).cos() + 0.05 * noise(k, 40 + i as u64),
            torque_actual_nm: 3.0 * (w * t).cos() + 0.05 * noise(k, 50 + i as u64),
            sliding: 0.5 * noise(k, 60 + i as u64),
            gain_kgm2: 0.015 + 1e-4 * (0.2 * t).sin(),
            tde_nm: 1.0 + 0.1 * noise(k, 70 + i as u64),
            position_counts: counts,
            statusword: 0x1237,
            al_status_code: 0,
            al_state: 8,
            reply_ok: 1,
            consecutive_misses: 0,
            error_code: 0,
            rejected_frames: 0,
        };
    }
    rec
}

/// Uniform in [-1, 1), a pure function of (k, stream).
fn noise(k: u64, stream: u64) -> f64 {
    let mut x = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

fn event(k: u64, period_ns: u64, level: EventLevel, kind: EventKind, value: f64) -> EventRecord {
    EventRecord {
        cycle: k,
        scheduled_ns: k * period_ns,
        level,
        kind,
        joint: NO_JOINT,
        value,
        value2: 0.0,
    }
}

fn sleep_until_mono_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: an absolute monotonic sleep on a timespec we own; EINTR just ends it early.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// Percentile of sorted values (nearest rank).
pub fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn feed(
    producer: &LogProducer,
    args: &Args,
    info: &RunInfo,
    joints: usize,
    push_ns: &mut Vec<u64>,
) {
    let period_ns = info.period_ns;
    let real_time = args.rate_hz > 0.0;
    let wall_period_ns = if real_time {
        (1e9 / args.rate_hz) as u64
    } else {
        0
    };
    producer.push_event(&event(
        0,
        period_ns,
        EventLevel::Info,
        EventKind::RunStarted,
        period_ns as f64,
    ));
    for k in 0..args.cycles {
        if real_time {
            sleep_until_mono_ns(info.start_mono_ns + k * wall_period_ns);
        }
        let mut rec = synthetic_record(k, period_ns, joints);
        rec.log_drops_total = producer.cycle_drops_total();
        if k == 100 {
            for _ in 0..args.miss_flood {
                let mut ev = event(
                    k,
                    period_ns,
                    EventLevel::Warn,
                    EventKind::DeadlineMissed,
                    1.0,
                );
                ev.value2 = 1.2e6;
                producer.push_event(&ev);
            }
        }
        let t0 = Instant::now();
        if real_time {
            producer.push_cycle(&rec);
        } else {
            producer.push_cycle_waiting(&rec);
        }
        push_ns.push(t0.elapsed().as_nanos() as u64);
    }
    let end = event(
        args.cycles,
        period_ns,
        EventLevel::Info,
        EventKind::RunFinished,
        args.cycles as f64,
    );
    producer.push_event(&end);
}

/// Applies the RT settings to the calling thread; returns what is in force, for the metadata.
fn make_real_time(priority: i32, cpu: usize) -> String {
    if priority <= 0 {
        return "producer: normal priority, not pinned".into();
    }
    let mut in_force = Vec::new();
    // SAFETY: plain libc calls on the calling thread with values we own.
    unsafe {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 {
            in_force.push(format!("SCHED_FIFO {priority}"));
        } else {
            eprintln!(
                "log-selftest: SCHED_FIFO {priority} refused: {}",
                std::io::Error::last_os_error()
            );
            in_force.push("SCHED_FIFO refused".into());
        }
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            in_force.push(format!("CPU {cpu}"));
        } else {
            eprintln!("log-selftest: pinning to CPU {cpu} refused");
            in_force.push("not pinned".into());
        }
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 {
            in_force.push("mlockall".into());
        } else {
            in_force.push("mlockall refused".into());
        }
    }
    format!("producer: {}", in_force.join(", "))
}

pub fn main(args: Args) -> Result<(), String> {
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(d) = &args.dir {
        cfg.log.dir = d.display().to_string();
    }
    let clock = if args.rate_hz > 0.0 {
        "realtime"
    } else {
        "as-fast-as-possible"
    };
    // The logger thread started below inherits these settings and drops them itself
    // (SCHED_OTHER, CPU 0): the same situation as a daemon starting it from its RT thread.
    let rt = make_real_time(args.rt_priority, args.cpu);
    let info = RunInfo::from_config(&cfg, &args.session, clock, &rt);
    let joints = info.joint_names.len();
    let dir = PathBuf::from(&cfg.log.dir);
    let (producer, handle) =
        super::start(&cfg, &dir, info.clone()).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut push_ns = Vec::with_capacity(args.cycles as usize);
    let wall = Instant::now();
    feed(&producer, &args, &info, joints, &mut push_ns);
    let summary = handle.finish()?;
    let wall_s = wall.elapsed().as_secs_f64();
    push_ns.sort_unstable();
    let cycles = summary.cycles_written.max(1) as f64;
    let cpu_us_per_cycle = summary.logger_cpu_ns as f64 / 1e3 / cycles;
    let rate_hz = 1e9 / info.period_ns as f64;
    let bytes_per_cycle = summary.bytes_written as f64 / cycles;
    let figures = serde_json::json!({
        "cycles_pushed": args.cycles,
        "cycles_written": summary.cycles_written,
        "events_written": summary.events_written,
        "log_drops": summary.cycle_drops,
        "joints": joints,
        "wall_s": wall_s,
        "logger_cpu_s": summary.logger_cpu_ns as f64 * 1e-9,
        "logger_cpu_us_per_cycle": cpu_us_per_cycle,
        "logger_core_percent_at_rate": cpu_us_per_cycle * rate_hz / 1e4,
        "bytes_written": summary.bytes_written,
        "bytes_per_cycle": bytes_per_cycle,
        "gb_per_hour_at_rate": bytes_per_cycle * rate_hz * 3600.0 / 1e9,
        "push_ns_p50": percentile(&push_ns, 50.0),
        "push_ns_p99": percentile(&push_ns, 99.0),
        "push_ns_p99_9": percentile(&push_ns, 99.9),
        "push_ns_max": push_ns.last().copied().unwrap_or(0),
        "pushes_over_10us": push_ns.iter().filter(|&&n| n > 10_000).count(),
        "queue_high_water": summary.queue_high_water,
        "flush_max_ms": summary.flush_max_ns as f64 * 1e-6,
        "files": summary.files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
    });
    if args.json {
        println!("{figures}");
    } else {
        for (k, v) in figures.as_object().expect("object") {
            println!("{k:<30} {v}");
        }
    }
    Ok(())
}
