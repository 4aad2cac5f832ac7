//! `rtmaster slaves [--json]`: who is on the bus (IgH's `ethercat slaves`, SOEM's `slaveinfo`):
//! bus index, name, leg, the identity each joint reported over the mailbox, and its AL and CiA 402
//! states. With `--config` and no daemon on that prefix: the configuration's joints and the
//! identity each must report, states unknown.

use super::width::columns;
use super::{Target, al_text, cia_text, name, note, row};
use crate::master::client::{self, STATUS_TIMEOUT};
use rtmaster_shared::bus::{Identity, JointStatus, StatusReply, fixed_str, read_fixed_str};
use rtmaster_shared::config::{Config, JOINTS_PER_LEG};
use serde_json::json;

#[derive(Debug, clap::Args)]
pub struct SlavesArgs {
    #[command(flatten)]
    pub target: Target,
    /// Print the list as JSON (keys: docs/operating.md).
    #[arg(long)]
    pub json: bool,
}

/// One joint as listed: from the daemon (states known, identity as the device reported it) or from
/// the configuration (identity as it must be).
struct Slave {
    bus_index: usize,
    name: String,
    leg: String,
    slot: usize,
    identity: Identity,
    from_device: bool,
    status: Option<JointStatus>,
}

fn from_daemon(r: &StatusReply) -> Vec<Slave> {
    r.joints()
        .iter()
        .enumerate()
        .map(|(i, j)| Slave {
            bus_index: i,
            name: name(j).to_string(),
            leg: read_fixed_str(&j.leg_name).to_string(),
            slot: i % JOINTS_PER_LEG,
            identity: j.identity,
            from_device: !read_fixed_str(&j.identity.joint_name).is_empty(),
            status: Some(*j),
        })
        .collect()
}

fn from_config(cfg: &Config) -> Vec<Slave> {
    cfg.joint_names()
        .enumerate()
        .map(|(i, n)| Slave {
            bus_index: i,
            name: n.to_string(),
            leg: cfg.legs[i / JOINTS_PER_LEG].name.clone(),
            slot: i % JOINTS_PER_LEG,
            identity: Identity::expected(cfg, n).unwrap_or(Identity {
                joint_name: fixed_str(n),
                ..Default::default()
            }),
            from_device: false,
            status: None,
        })
        .collect()
}

fn render(slaves: &[Slave], header: &str) -> String {
    let nw = slaves
        .iter()
        .map(|s| s.name.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let lw = slaves.iter().map(|s| s.leg.len()).max().unwrap_or(3).max(3);
    let mut out = super::width::wrap("", header, columns(), 2);
    out += &row(&[
        ("#", 2, true),
        ("joint", nw, false),
        ("leg", lw, false),
        ("gear", 4, true),
        ("enc", 3, true),
        ("rated", 5, true),
        ("AL", 11, false),
        ("CiA 402", 0, false),
    ]);
    for s in slaves {
        let id = &s.identity;
        let known = s.from_device || s.status.is_none();
        let num = |v: String| if known { v } else { "?".into() };
        let (al, cia, extra) = match &s.status {
            Some(j) if j.hold != 0 && j.seen != 0 && j.lost == 0 => {
                (al_text(j), cia_text(j).to_string(), "held".to_string())
            }
            Some(j) => (al_text(j), cia_text(j).to_string(), note(j)),
            None => ("?".into(), "?".into(), String::new()),
        };
        let cia = if extra.is_empty() {
            cia
        } else {
            format!("{cia} ({extra})")
        };
        out += &row(&[
            (&s.bus_index.to_string(), 2, true),
            (&s.name, nw, false),
            (&s.leg, lw, false),
            (&num(format!("{}", id.gear_ratio)), 4, true),
            (&num(id.encoder_bits.to_string()), 3, true),
            (&num(format!("{:.1}", id.rated_torque_nm)), 5, true),
            (&al, 11, false),
            (&cia, 0, false),
        ]);
    }
    out += "gear: gear ratio; enc: encoder bits; rated: rated torque, N·m";
    out += if slaves.iter().any(|s| s.status.is_some() && !s.from_device) {
        "; ?: identity not read yet\n"
    } else {
        "\n"
    };
    out
}

fn to_json(slaves: &[Slave], source: &str, prefix: &str) -> serde_json::Value {
    let list: Vec<serde_json::Value> = slaves
        .iter()
        .map(|s| {
            let id = &s.identity;
            let identity = if s.from_device || s.status.is_none() {
                json!({
                    "joint_name": read_fixed_str(&id.joint_name),
                    "gear_ratio": id.gear_ratio,
                    "encoder_bits": id.encoder_bits,
                    "rated_torque_nm": id.rated_torque_nm,
                    "torque_resolution_nm": id.torque_resolution_nm,
                    "watchdog_ms": id.watchdog_ms,
                })
            } else {
                serde_json::Value::Null
            };
            let (al, cia, seen, lost, check) = match &s.status {
                Some(j) => (
                    if j.seen != 0 {
                        al_text(j).into()
                    } else {
                        serde_json::Value::Null
                    },
                    if j.seen != 0 {
                        cia_text(j).into()
                    } else {
                        serde_json::Value::Null
                    },
                    json!(j.seen != 0),
                    json!(j.lost != 0),
                    json!(super::status::identity_check(j.identity_state)),
                ),
                None => (
                    serde_json::Value::Null,
                    serde_json::Value::Null,
                    serde_json::Value::Null,
                    serde_json::Value::Null,
                    serde_json::Value::Null,
                ),
            };
            json!({
                "bus_index": s.bus_index,
                "name": s.name,
                "leg": s.leg,
                "slot_in_leg": s.slot,
                "identity": identity,
                "identity_check": check,
                "al_state": al,
                "cia402_state": cia,
                "seen": seen,
                "lost": lost,
            })
        })
        .collect();
    json!({"source": source, "prefix": prefix, "slaves": list})
}

pub fn slaves_main(args: SlavesArgs) -> Result<(), String> {
    let names = args.target.names()?;
    let (slaves, source, header) = match client::status(&names, STATUS_TIMEOUT) {
        Ok(r) => (
            from_daemon(&r),
            "daemon",
            format!(
                "{} joints on prefix {:?}, daemon pid {}, {}; identities as each device \
                 reported them",
                r.joint_count,
                names.prefix,
                r.pid,
                r.phase_str()
            ),
        ),
        Err(e) if args.target.config.is_some() => {
            let path = args.target.config_path();
            let cfg = Config::load_or_default(path).map_err(|e| e.to_string())?;
            let file = path.map_or("<built-in>".into(), |p| p.display().to_string());
            let slaves = from_config(&cfg);
            let header = format!(
                "{} joints of {file} ({e}); identities as the configuration requires them, \
                 states unknown",
                slaves.len()
            );
            (slaves, "configuration", header)
        }
        Err(e) => {
            return Err(format!(
                "{e}; `rtmaster slaves --config FILE` lists a configuration's joints without one"
            ));
        }
    };
    if args.json {
        println!("{}", to_json(&slaves, source, &names.prefix));
    } else {
        print!("{}", render(&slaves, &header));
    }
    Ok(())
}
