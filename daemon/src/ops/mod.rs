//! Operating a running daemon, as fieldbus tools do (IgH's `ethercat slaves|data|states`,
//! ros2_control's CLI): `status`, `slaves`, `pdo`, `reset`, `state`, `gains`. Every one is one
//! request to the daemon's status service (`crate::master::client`), answered by its supervisor
//! thread; the commands reach the RT thread lock-free at a cycle boundary
//! (`master/commands.rs`). Keys of every `--json` output: docs/operating.md.

mod command;
mod pdo;
mod slaves;
mod status;

pub use rtmaster::width;

pub use command::{GainsArgs, ResetArgs, StateArgs, gains_main, reset_main, state_main};
pub use pdo::{PdoArgs, pdo_main};
pub use slaves::{SlavesArgs, slaves_main};
pub use status::{StatusArgs, status_main};

use rtmaster_shared::bus::{
    AL_ERROR_FLAG, AlState, Cia402State, JointStatus, StatusReply, hold, read_fixed_str,
};
use std::path::PathBuf;

/// What a bare `--config` stands for: the configuration built into the binary.
const BUILT_IN: &str = "<built-in>";

/// Where the daemon is: the flags every command shares.
#[derive(Debug, Clone, clap::Args)]
pub struct Target {
    /// Configuration file (for `bus.service_prefix`); `--config` alone: the built-in one.
    #[arg(long, value_name = "FILE", num_args = 0..=1, default_missing_value = BUILT_IN)]
    pub config: Option<PathBuf>,
    /// Service prefix of the daemon (overrides the configuration).
    #[arg(long)]
    pub prefix: Option<String>,
}

impl Target {
    /// The file given (None: the built-in configuration, also for a bare `--config`).
    pub fn config_path(&self) -> Option<&std::path::Path> {
        self.config.as_deref().filter(|p| p.as_os_str() != BUILT_IN)
    }
    pub fn names(&self) -> Result<rtmaster_shared::bus::ServiceNames, String> {
        crate::master::client::names_for(self.config_path(), self.prefix.as_deref())
    }
}

/// The AL state as the status register says it (`OP`, `SAFE-OP+ERR`); "-" before any reply.
pub fn al_text(j: &JointStatus) -> String {
    if j.seen == 0 {
        return "-".into();
    }
    let s = AlState::from_u8(j.al_state).map_or("?", |a| a.as_str());
    if j.al_state & AL_ERROR_FLAG != 0 {
        format!("{s}+ERR")
    } else {
        s.into()
    }
}

/// The CiA 402 state decoded from the statusword; "-" before any reply.
pub fn cia_text(j: &JointStatus) -> &'static str {
    if j.seen == 0 {
        "-"
    } else {
        Cia402State::from_u8(j.cia402_state).as_str()
    }
}

/// One word or two for what stands out about a joint: "not seen", "LOST", a hold.
pub fn note(j: &JointStatus) -> String {
    if j.seen == 0 {
        return "not seen".into();
    }
    if j.lost != 0 {
        return "LOST".into();
    }
    match j.hold {
        hold::OPERATOR => format!(
            "held {}",
            AlState::from_u8(j.hold_al_state).map_or("?", |a| a.as_str())
        ),
        hold::FAULT => "fault, held".into(),
        _ => String::new(),
    }
}

/// JSON value of the hold: null, "operator" or "fault".
pub fn hold_json(j: &JointStatus) -> serde_json::Value {
    match j.hold {
        hold::OPERATOR => "operator".into(),
        hold::FAULT => "fault".into(),
        _ => serde_json::Value::Null,
    }
}

pub fn name(j: &JointStatus) -> &str {
    read_fixed_str(&j.name)
}

/// The joint named `name` in the reply, or an error listing the daemon's joints.
pub fn find_joint(r: &StatusReply, joint: &str) -> Result<usize, String> {
    r.joints()
        .iter()
        .position(|j| name(j) == joint)
        .ok_or_else(|| {
            let known: Vec<&str> = r.joints().iter().map(name).collect();
            format!(
                "no joint {joint:?} on this daemon (its joints: {})",
                known.join(", ")
            )
        })
}

/// Left-aligned columns of the given widths, the last one unpadded; one row, trailing spaces cut.
pub fn row(cells: &[(&str, usize, bool)]) -> String {
    let mut s = String::new();
    for (i, (text, w, right)) in cells.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        let pad = w.saturating_sub(width::width_of(text));
        if *right {
            s += &" ".repeat(pad);
            s += text;
        } else {
            s += text;
            s += &" ".repeat(pad);
        }
    }
    s.truncate(s.trim_end().len());
    s.push('\n');
    s
}
