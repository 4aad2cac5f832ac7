//! What a sweep key names and how a value is put into a configuration.
//!
//! A key is either a configuration key (the dotted path of `rtmaster config --print-default`,
//! applied generically through the TOML tree so the configuration's own validation judges the
//! result) or one of the few pseudo-keys below for quantities that no single key holds. Rules for
//! configuration keys, documented in docs/robustness.md:
//! - `a.b[i]` addresses one element of an array; `a.b` on an array of numbers sets every element;
//!   a path through an array of tables (`robot.drives.coulomb_friction_nm`) applies to every table;
//! - `KEY*` multiplies the base value(s) by VALUE instead of setting them.

use rtmaster_shared::config::Config;
use toml::Value;

/// A quantity no single configuration key holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pseudo {
    /// `rtmaster sim --torque-delay-us`: the bus's transport delay, µs, rounded to sub-steps.
    TorqueDelayUs,
    /// Effective gravity as a fraction of `robot.gravity_mps2` (replacing the scenario's scale).
    GravityScale,
    /// Every body's mass and own inertia and every drive's reflected rotor inertia: M(q), C and g(q)
    /// all scale by VALUE while the controller's gains stay (a model mismatch).
    InertiaScale,
    /// Every body's mass and own inertia only (a payload; the rotors stay).
    MassScale,
    /// Every drive's Coulomb and viscous friction (static friction follows through its ratio).
    FrictionScale,
}

/// Name, unit, meaning: the pseudo-keys as listed in errors and docs.
pub const PSEUDO_KEYS: [(&str, Pseudo, &str); 5] = [
    (
        "sim.torque_delay_us",
        Pseudo::TorqueDelayUs,
        "torque reaches the joints this long after t_k, µs (sim --torque-delay-us; rounded to model.substep_ns)",
    ),
    (
        "scenario.gravity_scale",
        Pseudo::GravityScale,
        "effective gravity = VALUE × robot.gravity_mps2 (replaces the scenario's scale; paper = 0.1, upright = 1)",
    ),
    (
        "robot.inertia_scale",
        Pseudo::InertiaScale,
        "multiplies every body's mass_kg and inertia_yy_kgm2 and every drive's reflected_rotor_inertia_kgm2 (M, C, g scale by VALUE)",
    ),
    (
        "robot.mass_scale",
        Pseudo::MassScale,
        "multiplies every body's mass_kg and inertia_yy_kgm2 (rotor inertias unchanged)",
    ),
    (
        "robot.friction_scale",
        Pseudo::FrictionScale,
        "multiplies every drive's coulomb_friction_nm and viscous_friction_nms_per_rad",
    ),
];

/// Configuration keys a sweep refuses: they do not change what `sim` computes (or the sweep sets
/// them itself, like the controller).
const NOT_SWEEPABLE: [&str; 10] = [
    "robot.name",
    "robot.bodies.name",
    "robot.bodies.link",
    "robot.drives.role",
    "legs",
    "controller.kind",
    "drive.watchdog_ms",
    "bus",
    "realtime",
    "log",
];

/// One step of a configuration path: a table key, optionally indexed.
#[derive(Debug, Clone, PartialEq)]
struct Segment {
    name: String,
    index: Option<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    Pseudo(Pseudo),
    Config(SegmentPath),
}

/// A parsed configuration path (kept opaque outside this module).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentPath(Vec<Segment>);

/// The type of the value(s) a key holds, which decides how VALUE is parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Float,
    Integer,
    Text,
    Bool,
}

/// A resolved sweep key.
#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    /// As written (without `*`), the column name in the outputs.
    pub name: String,
    pub scale: bool,
    pub target: Target,
    pub kind: Kind,
}

/// One value of an axis.
#[derive(Debug, Clone, PartialEq)]
pub enum AxisValue {
    Num(f64),
    Int(i64),
    Text(String),
    Bool(bool),
}

impl AxisValue {
    /// The value as a number for plotting and the CSV (text values have none).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            AxisValue::Num(v) => Some(*v),
            AxisValue::Int(v) => Some(*v as f64),
            AxisValue::Bool(b) => Some(f64::from(u8::from(*b))),
            AxisValue::Text(_) => None,
        }
    }

    pub fn to_json(&self) -> serde_json::Value {
        match self {
            AxisValue::Num(v) => serde_json::json!(v),
            AxisValue::Int(v) => serde_json::json!(v),
            AxisValue::Text(s) => serde_json::json!(s),
            AxisValue::Bool(b) => serde_json::json!(b),
        }
    }
}

impl std::fmt::Display for AxisValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AxisValue::Num(v) => write!(f, "{v}"),
            AxisValue::Int(v) => write!(f, "{v}"),
            AxisValue::Text(s) => write!(f, "{s}"),
            AxisValue::Bool(b) => write!(f, "{b}"),
        }
    }
}

fn parse_path(key: &str) -> Result<Vec<Segment>, String> {
    key.split('.')
        .map(|part| {
            let (name, index) = match part.split_once('[') {
                Some((name, rest)) => {
                    let idx = rest
                        .strip_suffix(']')
                        .and_then(|i| i.parse::<usize>().ok())
                        .ok_or_else(|| format!("`{part}` in key `{key}`: expected NAME[INDEX]"))?;
                    (name, Some(idx))
                }
                None => (part, None),
            };
            if name.is_empty() {
                return Err(format!("key `{key}` has an empty segment"));
            }
            Ok(Segment {
                name: name.to_string(),
                index,
            })
        })
        .collect()
}

/// Every leaf path of `v` as written in a key (`robot.drives.coulomb_friction_nm`, arrays of tables
/// without an index), in file order, without duplicates.
fn leaf_paths(v: &Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        Value::Table(t) => {
            for (k, child) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaf_paths(child, &p, out);
            }
        }
        Value::Array(items) if items.iter().all(Value::is_table) && !items.is_empty() => {
            for item in items {
                leaf_paths(item, prefix, out);
            }
        }
        _ => {
            if !out.iter().any(|p| p == prefix) {
                out.push(prefix.to_string());
            }
        }
    }
}

fn excluded(path: &str) -> bool {
    NOT_SWEEPABLE
        .iter()
        .any(|x| path == *x || path.starts_with(&format!("{x}.")))
}

/// Every key a sweep accepts: the pseudo-keys, then the configuration's own (for error messages
/// and docs).
pub fn valid_keys(base: &Config) -> Vec<String> {
    let mut all = Vec::new();
    leaf_paths(&config_value(base), "", &mut all);
    PSEUDO_KEYS
        .iter()
        .map(|(n, _, _)| n.to_string())
        .chain(all.into_iter().filter(|p| !excluded(p)))
        .collect()
}

pub fn config_value(cfg: &Config) -> Value {
    Value::try_from(cfg).expect("config serialises to TOML")
}

/// The leaves a path reaches in `v` (arrays of tables fan out; arrays of numbers fan out unless
/// indexed).
fn leaves<'a>(v: &'a mut Value, path: &[Segment], out: &mut Vec<&'a mut Value>) -> Result<(), ()> {
    let Some((first, rest)) = path.split_first() else {
        match v {
            Value::Array(items) => out.extend(items.iter_mut()),
            leaf => out.push(leaf),
        }
        return Ok(());
    };
    match v {
        Value::Table(t) => {
            let child = t.get_mut(&first.name).ok_or(())?;
            match (first.index, child) {
                (Some(i), Value::Array(items)) => {
                    let item = items.get_mut(i).ok_or(())?;
                    leaves(item, rest, out)
                }
                (Some(_), _) => Err(()),
                (None, child) => leaves(child, rest, out),
            }
        }
        Value::Array(items) if items.iter().all(Value::is_table) => {
            for item in items.iter_mut() {
                leaves(item, path, out)?;
            }
            Ok(())
        }
        _ => Err(()),
    }
}

fn kind_of(v: &Value) -> Option<Kind> {
    match v {
        Value::Float(_) => Some(Kind::Float),
        Value::Integer(_) => Some(Kind::Integer),
        Value::String(_) => Some(Kind::Text),
        Value::Boolean(_) => Some(Kind::Bool),
        _ => None,
    }
}

/// Resolve `KEY` or `KEY*` against the base configuration; unknown keys are refused with the valid
/// ones listed.
pub fn resolve(written: &str, base: &Config) -> Result<Key, String> {
    let (name, scale) = match written.strip_suffix('*') {
        Some(n) => (n.trim(), true),
        None => (written.trim(), false),
    };
    let unknown = |why: &str| {
        format!(
            "unknown sweep key `{name}`{why}; valid keys: {}",
            valid_keys(base).join(", ")
        )
    };
    if let Some((_, p, _)) = PSEUDO_KEYS.iter().find(|(n, _, _)| *n == name) {
        if scale {
            return Err(format!(
                "`{name}*`: `*` scales a configuration key; `{name}` takes its value directly"
            ));
        }
        return Ok(Key {
            name: name.to_string(),
            scale,
            target: Target::Pseudo(*p),
            kind: Kind::Float,
        });
    }
    let segments = parse_path(name)?;
    let plain: Vec<&str> = segments.iter().map(|s| s.name.as_str()).collect();
    if excluded(&plain.join(".")) {
        return Err(unknown(
            " (it does not change what `sim` computes, or the sweep sets it)",
        ));
    }
    let mut v = config_value(base);
    let mut found = Vec::new();
    leaves(&mut v, &segments, &mut found).map_err(|()| unknown(""))?;
    let kinds: Vec<Option<Kind>> = found.iter().map(|l| kind_of(l)).collect();
    let kind = match kinds.first() {
        Some(Some(k)) if kinds.iter().all(|x| *x == Some(*k)) => *k,
        _ => {
            return Err(unknown(
                " (it names a table, not a value: add the value's key)",
            ));
        }
    };
    if scale && !matches!(kind, Kind::Float | Kind::Integer) {
        return Err(format!(
            "`{name}*`: only numbers can be scaled; `{name}` holds text or a flag"
        ));
    }
    Ok(Key {
        name: name.to_string(),
        scale,
        target: Target::Config(SegmentPath(segments)),
        kind: if scale { Kind::Float } else { kind },
    })
}

/// Set every leaf a path reaches.
fn set_path(
    root: &mut Value,
    path: &SegmentPath,
    scale: bool,
    value: &AxisValue,
) -> Result<(), String> {
    let mut found = Vec::new();
    leaves(root, &path.0, &mut found).map_err(|()| "path vanished".to_string())?;
    for leaf in found {
        *leaf = match (scale, &*leaf, value) {
            (true, Value::Float(x), AxisValue::Num(f)) => Value::Float(x * f),
            (true, Value::Integer(x), AxisValue::Num(f)) => {
                let scaled = (*x as f64 * f).round();
                if !scaled.is_finite() || scaled.abs() > 9.0e15 {
                    return Err(format!("{x} × {f} is out of range"));
                }
                Value::Integer(scaled as i64)
            }
            (false, Value::Float(_), AxisValue::Num(f)) => Value::Float(*f),
            (false, Value::Integer(_), AxisValue::Int(i)) => Value::Integer(*i),
            (false, Value::String(_), AxisValue::Text(s)) => Value::String(s.clone()),
            (false, Value::Boolean(_), AxisValue::Bool(b)) => Value::Boolean(*b),
            _ => return Err("value of the wrong type".to_string()),
        };
    }
    Ok(())
}

fn num(value: &AxisValue) -> f64 {
    value.as_f64().unwrap_or(f64::NAN)
}

/// Put `value` of `key` into `cfg` (and the delay, which is not a configuration key, into
/// `torque_delay_us`). The caller validates the result.
pub fn apply(
    cfg: &mut Config,
    torque_delay_us: &mut f64,
    key: &Key,
    value: &AxisValue,
) -> Result<(), String> {
    match &key.target {
        Target::Pseudo(p) => {
            let v = num(value);
            match p {
                Pseudo::TorqueDelayUs => *torque_delay_us = v,
                Pseudo::GravityScale => {
                    let base = cfg.robot.gravity_mps2;
                    // effective = robot.gravity_mps2 × scenario scale; keep the scenario (its name is
                    // reported) and fold the requested scale into the magnitude.
                    cfg.robot.gravity_mps2 = base * v / cfg.scenario().gravity_scale;
                }
                Pseudo::InertiaScale | Pseudo::MassScale => {
                    for b in &mut cfg.robot.bodies {
                        b.mass_kg *= v;
                        b.inertia_yy_kgm2 *= v;
                    }
                    if *p == Pseudo::InertiaScale {
                        for d in &mut cfg.robot.drives {
                            d.reflected_rotor_inertia_kgm2 *= v;
                        }
                    }
                }
                Pseudo::FrictionScale => {
                    for d in &mut cfg.robot.drives {
                        d.coulomb_friction_nm *= v;
                        d.viscous_friction_nms_per_rad *= v;
                    }
                }
            }
            Ok(())
        }
        Target::Config(path) => {
            let mut root = config_value(cfg);
            set_path(&mut root, path, key.scale, value)
                .map_err(|e| format!("`{}` = {value}: {e}", key.name))?;
            *cfg = root.try_into().map_err(|e: toml::de::Error| {
                format!("`{}` = {value}: {}", key.name, e.message().trim())
            })?;
            Ok(())
        }
    }
}
