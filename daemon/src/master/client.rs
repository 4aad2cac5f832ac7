//! The client side of the daemon's status service: one request, one reply (a whole snapshot).
//! `rtmaster status`, `stop`, `slaves`, `pdo`, `reset`, `state` and `gains` all go through
//! [`request`]; their output lives in `crate::ops`.

use rtmaster_shared::bus::services;
use rtmaster_shared::bus::{ServiceNames, StatusCommand, StatusReply, StatusRequest};
use rtmaster_shared::config::Config;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long a command may take: the supervisor waits up to 1 s for the RT thread's verdict.
pub const COMMAND_TIMEOUT: Duration = Duration::from_secs(3);
/// How long a status request may take.
pub const STATUS_TIMEOUT: Duration = Duration::from_secs(2);

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// Configuration file (for `bus.service_prefix`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Service prefix of the daemon (overrides the configuration).
    #[arg(long)]
    pub prefix: Option<String>,
}

/// The error when no daemon serves `prefix` (one text for every command).
pub fn no_daemon(prefix: &str) -> String {
    format!("no rtmaster daemon is running on prefix {prefix:?}")
}

pub fn request(
    names: &ServiceNames,
    q: &StatusRequest,
    timeout: Duration,
) -> Result<StatusReply, String> {
    let node = services::node(&format!("{}-client-{}", names.prefix, std::process::id()))?;
    let svc = services::master_status(&node, &names.master_status(), false)
        .map_err(|_| no_daemon(&names.prefix))?;
    let client = svc
        .client_builder()
        .create()
        .map_err(|e| format!("status client: {e:?}"))?;
    let pending = client
        .send_copy(*q)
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

/// A plain status request.
pub fn status(names: &ServiceNames, timeout: Duration) -> Result<StatusReply, String> {
    request(names, &StatusRequest::new(StatusCommand::Status), timeout)
}

/// The service names of the daemon a command addresses: `--config`'s prefix, `--prefix` over it.
pub fn names_for(config: Option<&Path>, prefix: Option<&str>) -> Result<ServiceNames, String> {
    let mut cfg = Config::load_or_default(config).map_err(|e| e.to_string())?;
    if let Some(p) = prefix {
        cfg.override_service_prefix(p).map_err(|e| e.to_string())?;
    }
    Ok(ServiceNames::new(&cfg.bus.service_prefix))
}

pub fn stop_main(args: StatusArgs) -> Result<(), String> {
    let names = names_for(args.config.as_deref(), args.prefix.as_deref())?;
    let r = request(
        &names,
        &StatusRequest::new(StatusCommand::Stop),
        STATUS_TIMEOUT,
    )?;
    println!(
        "stop requested: rtmaster pid {} at cycle {}",
        r.pid, r.cycle
    );
    Ok(())
}
