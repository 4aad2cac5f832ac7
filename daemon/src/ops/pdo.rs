//! `rtmaster pdo [--joint NAME] [--watch] [--json]`: the raw process data of the latest cycle
//! (IgH's `ethercat data`): each joint's RxPDO slot of the last frame sent and its newest TxPDO,
//! with the controlword and statusword decoded.

use super::width::clear_screen;
use super::{Target, find_joint, name};
use crate::master::client::{self, STATUS_TIMEOUT};
use rtmaster_shared::bus::{
    AL_ACK_FLAG, AL_ERROR_FLAG, AlState, Cia402State, Command, JointStatus,
    MODE_CYCLIC_SYNC_TORQUE, StatusReply, increments_to_torque, statusword as sw,
};
use serde_json::json;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct PdoArgs {
    #[command(flatten)]
    pub target: Target,
    /// Only this joint (name as in the configuration).
    #[arg(long, value_name = "NAME")]
    pub joint: Option<String>,
    /// Refresh until the daemon ends (Ctrl-C to leave).
    #[arg(long)]
    pub watch: bool,
    /// Seconds between refreshes with --watch.
    #[arg(long, value_name = "S", default_value = "0.5", requires = "watch")]
    pub interval: f64,
    /// Print the process data as JSON (keys: docs/operating.md).
    #[arg(long)]
    pub json: bool,
}

/// The controlword's command, in CiA 402 words.
pub fn controlword_text(cw: u16) -> &'static str {
    match Command::decode(cw) {
        Some(Command::Shutdown) => "shutdown",
        Some(Command::SwitchOn) => "switch on",
        Some(Command::EnableOperation) => "enable operation",
        Some(Command::DisableVoltage) => "disable voltage",
        Some(Command::QuickStop) => "quick stop",
        Some(Command::FaultReset) => "fault reset",
        None => "unsupported bits",
    }
}

/// The statusword's set bits by name (bits 0–6, 9).
pub fn statusword_bits(w: u16) -> Vec<&'static str> {
    [
        (sw::READY_TO_SWITCH_ON, "ready to switch on"),
        (sw::SWITCHED_ON, "switched on"),
        (sw::OPERATION_ENABLED, "operation enabled"),
        (sw::FAULT, "fault"),
        (sw::VOLTAGE_ENABLED, "voltage enabled"),
        (sw::QUICK_STOP_N, "quick stop off"),
        (sw::SWITCH_ON_DISABLED, "switch on disabled"),
        (sw::REMOTE, "remote"),
    ]
    .into_iter()
    .filter(|(bit, _)| w & bit != 0)
    .map(|(_, n)| n)
    .collect()
}

fn al_request_text(v: u8) -> String {
    let s = AlState::from_u8(v).map_or("?", |a| a.as_str());
    if v & AL_ACK_FLAG != 0 {
        format!("{s}+ACK")
    } else {
        s.to_string()
    }
}

fn al_status_text(v: u8) -> String {
    let s = AlState::from_u8(v).map_or("?", |a| a.as_str());
    if v & AL_ERROR_FLAG != 0 {
        format!("{s}+ERR")
    } else {
        s.to_string()
    }
}

fn mode_text(m: i8) -> &'static str {
    if m == MODE_CYCLIC_SYNC_TORQUE {
        "cyclic sync torque"
    } else if m == 0 {
        "none"
    } else {
        "other"
    }
}

/// The torque increment of the device (its mailbox identity), else the reader's configuration.
fn resolution_nm(j: &JointStatus, fallback: f64) -> f64 {
    if j.identity.torque_resolution_nm > 0.0 {
        j.identity.torque_resolution_nm
    } else {
        fallback
    }
}

/// One joint's block, at most 80 columns.
fn render_joint(j: &JointStatus, res: f64) -> String {
    let (rx, tx) = (&j.rx, &j.tx);
    let mut s = format!(
        "{}: frame {} sent, newest reply answers frame {}\n",
        name(j),
        rx.cycle,
        if j.seen != 0 {
            tx.cycle.to_string()
        } else {
            "- (not seen)".into()
        }
    );
    s += &format!(
        "  RxPDO controlword 0x{:04X} ({}), mode {} ({})\n",
        rx.controlword,
        controlword_text(rx.controlword),
        rx.modes_of_operation,
        mode_text(rx.modes_of_operation)
    );
    s += &format!(
        "        AL request 0x{:02X} ({}), target torque {} inc = {:.4} N·m\n",
        rx.requested_al_state,
        al_request_text(rx.requested_al_state),
        rx.target_torque_inc,
        increments_to_torque(rx.target_torque_inc, res)
    );
    if j.seen == 0 {
        return s;
    }
    s += &format!(
        "  TxPDO statusword 0x{:04X} ({}), mode {}\n",
        tx.statusword,
        Cia402State::from_statusword(tx.statusword).as_str(),
        tx.mode_display
    );
    s += &super::width::wrap(
        "        bits: ",
        &statusword_bits(tx.statusword).join(", "),
        80,
        14,
    );
    s += &format!(
        "        AL 0x{:02X} ({}), AL code 0x{:04X}, error code 0x{:04X}\n",
        tx.al_state,
        al_status_text(tx.al_state),
        tx.al_status_code,
        tx.error_code
    );
    s += &format!(
        "        position {} inc, velocity {} inc/s\n",
        tx.position_actual_inc, tx.velocity_actual_inc_s
    );
    s += &format!(
        "        torque {} inc = {:.4} N·m\n",
        tx.torque_actual_inc,
        increments_to_torque(tx.torque_actual_inc, res)
    );
    s
}

fn joint_json(i: usize, j: &JointStatus, res: f64) -> serde_json::Value {
    let (rx, tx) = (&j.rx, &j.tx);
    let txv = if j.seen != 0 {
        json!({
            "cycle": tx.cycle,
            "latch_time_ns": tx.latch_time_ns,
            "statusword": tx.statusword,
            "statusword_state": Cia402State::from_statusword(tx.statusword).as_str(),
            "statusword_bits": statusword_bits(tx.statusword),
            "mode_display": tx.mode_display,
            "al_state": AlState::from_u8(tx.al_state).map(|a| a.as_str()),
            "al_error": tx.al_state & AL_ERROR_FLAG != 0,
            "al_status_code": tx.al_status_code,
            "error_code": tx.error_code,
            "position_actual_inc": tx.position_actual_inc,
            "velocity_actual_inc_s": tx.velocity_actual_inc_s,
            "torque_actual_inc": tx.torque_actual_inc,
            "torque_actual_nm": increments_to_torque(tx.torque_actual_inc, res),
        })
    } else {
        serde_json::Value::Null
    };
    json!({
        "name": name(j),
        "bus_index": i,
        "rx": {
            "cycle": rx.cycle,
            "sync_time_ns": rx.sync_time_ns,
            "controlword": rx.controlword,
            "controlword_command": controlword_text(rx.controlword),
            "modes_of_operation": rx.modes_of_operation,
            "requested_al_state": AlState::from_u8(rx.requested_al_state).map(|a| a.as_str()),
            "al_acknowledge": rx.requested_al_state & AL_ACK_FLAG != 0,
            "target_torque_inc": rx.target_torque_inc,
            "target_torque_nm": increments_to_torque(rx.target_torque_inc, res),
        },
        "tx": txv,
    })
}

fn selected(r: &StatusReply, joint: Option<&str>) -> Result<Vec<usize>, String> {
    match joint {
        Some(n) => Ok(vec![find_joint(r, n)?]),
        None => Ok((0..r.joints().len()).collect()),
    }
}

fn show(args: &PdoArgs, r: &StatusReply, fallback_res: f64) -> Result<(), String> {
    let which = selected(r, args.joint.as_deref())?;
    if args.json {
        let joints: Vec<_> = which
            .iter()
            .map(|&i| joint_json(i, &r.joints[i], resolution_nm(&r.joints[i], fallback_res)))
            .collect();
        println!("{}", json!({"cycle": r.cycle, "joints": joints}));
    } else {
        let mut s = format!("cycle {} ({}):\n", r.cycle, r.phase_str());
        for &i in &which {
            let j = &r.joints[i];
            s += &render_joint(j, resolution_nm(j, fallback_res));
        }
        print!("{s}");
    }
    Ok(())
}

pub fn pdo_main(args: PdoArgs) -> Result<(), String> {
    let names = args.target.names()?;
    let cfg = rtmaster_shared::config::Config::load_or_default(args.target.config_path())
        .map_err(|e| e.to_string())?;
    let res = cfg.drive.torque_resolution_nm;
    if !args.watch {
        let r = client::status(&names, STATUS_TIMEOUT)?;
        return show(&args, &r, res);
    }
    if !(args.interval > 0.0 && args.interval.is_finite()) {
        return Err(format!(
            "--interval {}: must be a positive number of seconds",
            args.interval
        ));
    }
    // A joint the daemon does not have is an error once, not at every refresh.
    selected(
        &client::status(&names, STATUS_TIMEOUT)?,
        args.joint.as_deref(),
    )?;
    super::status::watch(&names, Duration::from_secs_f64(args.interval), |r| {
        if !args.json {
            print!("{}", clear_screen());
        }
        let _ = show(&args, r, res);
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::bus::controlword as cw;

    #[test]
    fn words_decode_as_cia_402_names_them() {
        assert_eq!(
            controlword_text(cw::ENABLE_OPERATION_CMD),
            "enable operation"
        );
        assert_eq!(controlword_text(cw::FAULT_RESET_CMD), "fault reset");
        assert_eq!(controlword_text(cw::DISABLE_VOLTAGE), "disable voltage");
        assert_eq!(controlword_text(0x4000), "unsupported bits");
        // 0x0237: ready, switched on, enabled, quick stop off (bit 5), remote.
        assert_eq!(
            statusword_bits(0x0237),
            [
                "ready to switch on",
                "switched on",
                "operation enabled",
                "voltage enabled",
                "quick stop off",
                "remote"
            ]
        );
        assert_eq!(al_request_text(0x18), "OP+ACK");
        assert_eq!(al_status_text(0x14), "SAFE-OP+ERR");
    }
}
