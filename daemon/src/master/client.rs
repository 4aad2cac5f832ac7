//! `rtmaster status` and `rtmaster stop`: ask the running daemon over its status service.

use rtmaster_shared::bus::services;
use rtmaster_shared::bus::{
    AL_ERROR_FLAG, AlState, Cia402State, ClockMode, NOT_IN_STEADY_STATE, ServiceNames,
    StatusCommand, StatusReply, StatusRequest, read_fixed_str,
};
use rtmaster_shared::config::Config;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// Configuration file (for `bus.service_prefix`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Service prefix of the daemon (overrides the configuration).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print JSON-ish key=value lines for scripts instead of the table.
    #[arg(long)]
    pub raw: bool,
}

pub fn request(
    names: &ServiceNames,
    cmd: StatusCommand,
    timeout: Duration,
) -> Result<StatusReply, String> {
    let node = services::node(&format!("{}-client-{}", names.prefix, std::process::id()))?;
    let svc = services::master_status(&node, &names.master_status(), false)
        .map_err(|_| format!("no rtmaster daemon is running on prefix {:?}", names.prefix))?;
    let client = svc
        .client_builder()
        .create()
        .map_err(|e| format!("status client: {e:?}"))?;
    let pending = client
        .send_copy(StatusRequest {
            command: cmd as u8,
            _pad: [0; 7],
        })
        .map_err(|e| format!("status request: {e:?}"))?;
    let start = Instant::now();
    loop {
        if let Ok(Some(r)) = pending.receive() {
            return Ok(*r.payload());
        }
        if start.elapsed() > timeout {
            return Err(format!(
                "the daemon on prefix {:?} did not answer within {timeout:?}",
                names.prefix
            ));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn names_of(args: &StatusArgs) -> Result<ServiceNames, String> {
    let mut cfg = Config::load_or_default(args.config.as_deref()).map_err(|e| e.to_string())?;
    if let Some(p) = &args.prefix {
        cfg.override_service_prefix(p).map_err(|e| e.to_string())?;
    }
    Ok(ServiceNames::new(&cfg.bus.service_prefix))
}

pub fn render(r: &StatusReply) -> String {
    let us = |ns: u64| ns as f64 / 1000.0;
    let mut s = format!(
        "rtmaster pid {} session {:016x}: {} ({} clock, {}), cycle {} (control cycle {}), period {} µs\n",
        r.pid,
        r.master_id,
        r.phase_str(),
        ClockMode::from_u8(r.clock).as_str(),
        crate::logger::controller_name(r.controller),
        r.cycle,
        r.control_cycle,
        r.period_ns / 1000
    );
    s += &format!(
        "WKC complete {} incomplete {} zero {}; missed deadlines {}; log drops {}\n",
        r.wkc_complete, r.wkc_incomplete, r.wkc_zero, r.missed_deadlines, r.log_drops
    );
    s += &format!(
        "wake latency p50 {:.0} / p99 {:.0} / max {:.0} µs; round trip p50 {:.0} / p99 {:.0} / max {:.0} µs\n",
        us(r.latency_p50_ns),
        us(r.latency_p99_ns),
        us(r.latency_max_ns),
        us(r.round_trip_p50_ns),
        us(r.round_trip_p99_ns),
        us(r.round_trip_max_ns)
    );
    s += &format!("log: {}\n", read_fixed_str(&r.log_path));
    s += &format!("rt: {}\n", read_fixed_str(&r.rt_settings));
    s += &if r.rt_page_faults_minor == NOT_IN_STEADY_STATE {
        "RT thread page faults in the steady-state loop: not in the steady state yet\n".to_string()
    } else {
        format!(
            "RT thread page faults in the steady-state loop: {} minor, {} major\n",
            r.rt_page_faults_minor, r.rt_page_faults_major
        )
    };
    s += &format!(
        "{:<16} {:<12} {:<24} {:>6} {:>6} {:>6} {:>8} {:>6} {:>6} {:>8}\n",
        "joint", "AL", "CiA 402", "ALcode", "error", "miss", "missTot", "lost", "recov", "rejected"
    );
    for j in &r.joints[..r.joint_count as usize] {
        let al = AlState::from_u8(j.al_state).map_or("?", |a| a.as_str());
        let al = format!(
            "{al}{}",
            if j.al_state & AL_ERROR_FLAG != 0 {
                "+ERR"
            } else {
                ""
            }
        );
        s += &format!(
            "{:<16} {:<12} {:<24} 0x{:04X} 0x{:04X} {:>6} {:>8} {:>6} {:>6} {:>8}{}\n",
            read_fixed_str(&j.name),
            al,
            Cia402State::from_u8(j.cia402_state).as_str(),
            j.al_status_code,
            j.error_code,
            j.consecutive_misses,
            j.misses_total,
            j.lost_events,
            j.recoveries,
            j.rejected_frames,
            if j.lost != 0 { "  LOST" } else { "" }
        );
    }
    for j in &r.joints[..r.joint_count as usize] {
        let rt = read_fixed_str(&j.rt_settings);
        if !rt.is_empty() {
            s += &format!("rt {}: {rt}\n", read_fixed_str(&j.name));
        }
    }
    s
}

pub fn status_main(args: StatusArgs) -> Result<(), String> {
    let r = request(
        &names_of(&args)?,
        StatusCommand::Status,
        Duration::from_secs(2),
    )?;
    // `na` before the steady state: a script must not read "0 faults" into it.
    let faults = |v: u64| {
        if v == NOT_IN_STEADY_STATE {
            "na".to_string()
        } else {
            v.to_string()
        }
    };
    if args.raw {
        println!(
            "pid={} phase={} cycle={} wkc_complete={} wkc_incomplete={} wkc_zero={} missed={} page_faults_minor={} page_faults_major={}",
            r.pid,
            r.phase_str(),
            r.cycle,
            r.wkc_complete,
            r.wkc_incomplete,
            r.wkc_zero,
            r.missed_deadlines,
            faults(r.rt_page_faults_minor),
            faults(r.rt_page_faults_major)
        );
        println!("rt={}", read_fixed_str(&r.rt_settings));
        for j in &r.joints[..r.joint_count as usize] {
            println!(
                "joint={} al=0x{:02X} cia={} lost={} lost_events={} recoveries={} misses={}",
                read_fixed_str(&j.name),
                j.al_state,
                j.cia402_state,
                j.lost,
                j.lost_events,
                j.recoveries,
                j.misses_total
            );
        }
        for j in &r.joints[..r.joint_count as usize] {
            println!(
                "joint_rt={} {}",
                read_fixed_str(&j.name),
                read_fixed_str(&j.rt_settings)
            );
        }
    } else {
        print!("{}", render(&r));
    }
    Ok(())
}

pub fn stop_main(args: StatusArgs) -> Result<(), String> {
    let r = request(
        &names_of(&args)?,
        StatusCommand::Stop,
        Duration::from_secs(2),
    )?;
    println!(
        "stop requested: rtmaster pid {} at cycle {}",
        r.pid, r.cycle
    );
    Ok(())
}
