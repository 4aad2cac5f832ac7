//! Operator commands to a running daemon: `rtmaster reset JOINT`, `rtmaster state JOINT
//! init|preop|safeop|op`, `rtmaster gains [--set KEY=VALUE]...`. Each is one request; the daemon
//! applies it at a cycle boundary or refuses it with a reason, and logs it as an event either way.
//! A refusal is exit status 1 with the reason on stderr.

use super::width::columns;
use super::{Target, find_joint, name, row};
use crate::master::client::{self, COMMAND_TIMEOUT, STATUS_TIMEOUT};
use rtmaster_shared::bus::{
    ALL, AlState, Refusal, ServiceNames, StatusCommand, StatusReply, StatusRequest, Tunable,
    outcome, read_fixed_str,
};
use serde_json::json;

#[derive(Debug, clap::Args)]
pub struct ResetArgs {
    /// The joint (name as in the configuration).
    pub joint: String,
    #[command(flatten)]
    pub target: Target,
    /// Print the verdict as JSON (keys: docs/operating.md).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StateArg {
    Init,
    Preop,
    Safeop,
    Op,
}

impl From<StateArg> for AlState {
    fn from(s: StateArg) -> AlState {
        match s {
            StateArg::Init => AlState::Init,
            StateArg::Preop => AlState::PreOp,
            StateArg::Safeop => AlState::SafeOp,
            StateArg::Op => AlState::Op,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct StateArgs {
    /// The joint (name as in the configuration).
    pub joint: String,
    /// init, preop, safeop: hold the joint there, torque off (the others quick-stop); op: end
    /// the hold.
    #[arg(value_enum)]
    pub state: StateArg,
    #[command(flatten)]
    pub target: Target,
    /// Print the verdict as JSON (keys: docs/operating.md).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct GainsArgs {
    /// KEY=VALUE: set a controller parameter while the loop runs (repeatable, applied in order).
    /// KEY: controller.lambda_per_s, controller.tdc.gain_kgm2[i], controller.st_tdc.kappa[i],
    /// controller.st_tdc.delta[i], controller.st_tdc.gain_ceiling_kgm2[i]; i = 0 hip, 1 knee,
    /// 2 ankle; without [i], every joint.
    #[arg(long, value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub target: Target,
    /// Print the parameters (and verdicts) as JSON (keys: docs/operating.md).
    #[arg(long)]
    pub json: bool,
}

/// The verdict in JSON: `outcome`, `refusal` (null or a kebab-case reason), `message`.
fn verdict_json(r: &StatusReply) -> serde_json::Value {
    let refusal = Refusal::from_u8(r.refusal).map(refusal_key);
    json!({
        "outcome": if r.outcome == outcome::ACCEPTED { "accepted" } else { "refused" },
        "refusal": refusal,
        "message": read_fixed_str(&r.message),
        "cycle": r.cycle,
    })
}

/// Stable JSON name of a refusal.
pub fn refusal_key(r: Refusal) -> &'static str {
    match r {
        Refusal::ShuttingDown => "shutting-down",
        Refusal::StartingUp => "starting-up",
        Refusal::JointLost => "joint-lost",
        Refusal::NothingToReset => "nothing-to-reset",
        Refusal::AlreadyThere => "already-there",
        Refusal::HasError => "has-error",
        Refusal::OtherController => "other-controller",
        Refusal::OutOfRange => "out-of-range",
        Refusal::AboveStabilityBound => "above-stability-bound",
        Refusal::RemovesCeiling => "removes-ceiling",
        Refusal::NotTaken => "not-taken",
        Refusal::NotSeen => "not-seen",
        Refusal::BadRequest => "bad-request",
    }
}

fn send(names: &ServiceNames, q: &StatusRequest) -> Result<StatusReply, String> {
    client::request(names, q, COMMAND_TIMEOUT)
}

/// Print the verdict; a refusal is an error (exit status 1) with the daemon's reason.
fn report(r: &StatusReply, as_json: bool) -> Result<(), String> {
    let msg = read_fixed_str(&r.message).to_string();
    if as_json {
        println!("{}", verdict_json(r));
    }
    if r.outcome == outcome::ACCEPTED {
        if !as_json {
            print!("{}", super::width::wrap("", &msg, columns(), 2));
        }
        Ok(())
    } else {
        Err(msg)
    }
}

fn joint_command(
    target: &Target,
    joint: &str,
    command: StatusCommand,
    arg: u8,
    as_json: bool,
) -> Result<(), String> {
    let names = target.names()?;
    let r = client::status(&names, STATUS_TIMEOUT)?;
    let j = find_joint(&r, joint)?;
    let mut q = StatusRequest::new(command);
    q.joint = j as u8;
    q.arg = arg;
    report(&send(&names, &q)?, as_json)
}

pub fn reset_main(args: ResetArgs) -> Result<(), String> {
    joint_command(
        &args.target,
        &args.joint,
        StatusCommand::Reset,
        0,
        args.json,
    )
}

pub fn state_main(args: StateArgs) -> Result<(), String> {
    let al: AlState = args.state.into();
    joint_command(
        &args.target,
        &args.joint,
        StatusCommand::State,
        al as u8,
        args.json,
    )
}

/// `KEY=VALUE` → the request (the daemon judges the value).
fn parse_set(s: &str) -> Result<StatusRequest, String> {
    let (key, value) = s
        .split_once('=')
        .ok_or_else(|| format!("--set {s:?}: expected KEY=VALUE"))?;
    let (t, role) = Tunable::parse_key(key.trim()).map_err(|e| format!("--set {e}"))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|_| format!("--set {s:?}: VALUE {value:?} is not a number"))?;
    let mut q = StatusRequest::new(StatusCommand::SetGain);
    q.arg = t as u8;
    q.role = role.map_or(ALL, |r| r as u8);
    q.value = value;
    Ok(q)
}

fn fmt_param(v: f64) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{v:.5}")
    }
}

/// The parameters in force, one row per joint (the running controller's columns only; M̄ now
/// for both).
fn render_gains(r: &StatusReply) -> String {
    let params: Vec<Tunable> = Tunable::EVERY
        .into_iter()
        .filter(|t| *t == Tunable::TdcGainKgm2 || t.controller().is_none_or(|k| k == r.controller))
        .collect();
    let nw = r
        .joints()
        .iter()
        .map(|j| name(j).len())
        .max()
        .unwrap_or(5)
        .max(5);
    let mut s = format!(
        "{} at cycle {} ({})\n",
        r.controller_str(),
        r.cycle,
        r.phase_str()
    );
    let mut head = vec![("joint", nw, false)];
    for t in &params {
        head.push((t.column(), 10, true));
    }
    s += &row(&head);
    for j in r.joints() {
        let cells: Vec<String> = params.iter().map(|&t| fmt_param(j.param(t))).collect();
        let mut line = vec![(name(j), nw, false)];
        for c in &cells {
            line.push((c.as_str(), 10, true));
        }
        s += &row(&line);
    }
    s += if r.controller == 1 {
        "lambda: λ, 1/s; gain: M̄ now (adapted), kg m²; ceiling: kg m², 0 = none\n"
    } else {
        "lambda: λ, 1/s; gain: M̄, kg m²\n"
    };
    s
}

fn gains_json(r: &StatusReply) -> serde_json::Value {
    let joints: Vec<_> = r
        .joints()
        .iter()
        .map(|j| {
            let num = |v: f64| {
                if v.is_nan() {
                    serde_json::Value::Null
                } else {
                    json!(v)
                }
            };
            json!({
                "name": name(j),
                "lambda_per_s": num(j.lambda_per_s),
                "gain_kgm2": num(j.gain_kgm2),
                "kappa": num(j.kappa),
                "delta": num(j.delta),
                "gain_ceiling_kgm2": num(j.gain_ceiling_kgm2),
            })
        })
        .collect();
    json!({"controller": r.controller_str(), "cycle": r.cycle, "joints": joints})
}

pub fn gains_main(args: GainsArgs) -> Result<(), String> {
    let requests: Vec<StatusRequest> = args
        .set
        .iter()
        .map(|s| parse_set(s))
        .collect::<Result<_, _>>()?;
    let names = args.target.names()?;
    let mut verdicts = Vec::new();
    let mut refused = 0;
    for q in &requests {
        let r = send(&names, q)?;
        let msg = read_fixed_str(&r.message).to_string();
        refused += usize::from(r.outcome != outcome::ACCEPTED);
        if !args.json {
            if r.outcome == outcome::ACCEPTED {
                print!("{}", super::width::wrap("", &msg, columns(), 2));
            } else {
                eprint!("{}", super::width::err_wrap("rtmaster: ", &msg));
            }
        }
        verdicts.push(verdict_json(&r));
    }
    let r = client::status(&names, STATUS_TIMEOUT)?;
    if args.json {
        let mut v = gains_json(&r);
        v["verdicts"] = json!(verdicts);
        println!("{v}");
    } else {
        print!("{}", render_gains(&r));
    }
    if refused > 0 {
        return Err(format!("{refused} of {} --set refused", requests.len()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_parses_key_role_and_value() {
        let q = parse_set("controller.st_tdc.kappa[1]=0.5").unwrap();
        assert_eq!(
            (q.command, q.arg, q.role, q.value),
            (StatusCommand::SetGain as u8, Tunable::Kappa as u8, 1, 0.5)
        );
        let q = parse_set("controller.lambda_per_s = 30").unwrap();
        assert_eq!((q.role, q.value), (ALL, 30.0));
        assert!(
            parse_set("controller.lambda_per_s")
                .unwrap_err()
                .contains("KEY=VALUE")
        );
        assert!(
            parse_set("controller.lambda_per_s=fast")
                .unwrap_err()
                .contains("not a number")
        );
        assert!(
            parse_set("drive.gear_ratio=50")
                .unwrap_err()
                .contains("cannot be set")
        );
    }
}
