//! `--vary KEY=FROM:TO:STEP | KEY=V1,V2,… | KEY=V`: the axes of a sweep and the cells they span.

use super::keys::{self, AxisValue, Key, Kind};
use rtmaster_shared::config::Config;

/// Most cells one sweep may hold (a typo like STEP = 0.0001 should not start a week of work).
pub const MAX_CELLS: usize = 100_000;

#[derive(Debug, Clone)]
pub struct Axis {
    pub key: Key,
    /// As written after `=`.
    pub spec: String,
    pub values: Vec<AxisValue>,
}

/// Digits after the decimal point as written ("0.05" → 2, "1e-3" → 3), so generated values print as
/// the user would write them (0.3, not 0.30000000000000004).
fn decimals(text: &str) -> usize {
    let t = text.trim();
    let (mantissa, exp) = match t.find(['e', 'E']) {
        Some(p) => (&t[..p], t[p + 1..].parse::<i64>().unwrap_or(0)),
        None => (t, 0),
    };
    let frac = mantissa.split_once('.').map_or(0, |(_, f)| f.len()) as i64;
    (frac - exp).clamp(0, 15) as usize
}

fn number(key: &str, what: &str, text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!(
            "--vary {key}: {what} `{text}` is not a finite number"
        )),
    }
}

fn typed(key: &Key, text: &str) -> Result<AxisValue, String> {
    let t = text.trim();
    match key.kind {
        Kind::Float => number(&key.name, "value", t).map(AxisValue::Num),
        Kind::Integer => t.parse::<i64>().map(AxisValue::Int).map_err(|_| {
            format!(
                "--vary {}: value `{t}` is not an integer (the key holds integers)",
                key.name
            )
        }),
        Kind::Bool => t
            .parse::<bool>()
            .map(AxisValue::Bool)
            .map_err(|_| format!("--vary {}: value `{t}` is not true or false", key.name)),
        Kind::Text => {
            if t.is_empty() {
                Err(format!("--vary {}: empty value", key.name))
            } else {
                Ok(AxisValue::Text(t.to_string()))
            }
        }
    }
}

/// FROM:TO:STEP inclusive of TO (within a millionth of a step), values FROM + i·STEP rounded to the
/// decimals written.
fn range(key: &Key, spec: &str) -> Result<Vec<AxisValue>, String> {
    let parts: Vec<&str> = spec.split(':').collect();
    let [from_t, to_t, step_t] = parts[..] else {
        return Err(format!(
            "--vary {}={spec}: a range is FROM:TO:STEP (three numbers), got {} part(s)",
            key.name,
            parts.len()
        ));
    };
    if matches!(key.kind, Kind::Text | Kind::Bool) {
        return Err(format!(
            "--vary {}={spec}: the key holds text or a flag; list its values (A,B,…) instead of a range",
            key.name
        ));
    }
    let from = number(&key.name, "FROM", from_t)?;
    let to = number(&key.name, "TO", to_t)?;
    let step = number(&key.name, "STEP", step_t)?;
    if step <= 0.0 {
        return Err(format!(
            "--vary {}={spec}: STEP must be > 0 (got {step})",
            key.name
        ));
    }
    if to < from {
        return Err(format!(
            "--vary {}={spec}: TO ({to}) is below FROM ({from})",
            key.name
        ));
    }
    let n = ((to - from) / step + 1e-6).floor() + 1.0;
    if n > MAX_CELLS as f64 {
        return Err(format!(
            "--vary {}={spec}: {n} values, more than the {MAX_CELLS} a sweep may hold",
            key.name
        ));
    }
    let digits = decimals(from_t).max(decimals(step_t));
    let integer = key.kind == Kind::Integer;
    if integer && (from.fract() != 0.0 || step.fract() != 0.0) {
        return Err(format!(
            "--vary {}={spec}: the key holds integers, so FROM and STEP must be integers",
            key.name
        ));
    }
    Ok((0..n as usize)
        .map(|i| {
            let v = from + i as f64 * step;
            if integer {
                AxisValue::Int(v.round() as i64)
            } else {
                let rounded: f64 = format!("{v:.digits$}").parse().unwrap_or(v);
                AxisValue::Num(rounded)
            }
        })
        .collect())
}

/// Parse one `--vary` argument.
pub fn parse_axis(arg: &str, base: &Config) -> Result<Axis, String> {
    let Some((key_text, spec)) = arg.split_once('=') else {
        return Err(format!(
            "--vary `{arg}`: expected KEY=FROM:TO:STEP or KEY=V1,V2,… (e.g. sim.torque_delay_us=0:250:50)"
        ));
    };
    let key = keys::resolve(key_text, base)?;
    let spec = spec.trim();
    if spec.is_empty() {
        return Err(format!("--vary {}: no values after `=`", key.name));
    }
    let values = if spec.contains(':') {
        range(&key, spec)?
    } else {
        let key = &key;
        spec.split(',')
            .map(|t| typed(key, t))
            .collect::<Result<Vec<_>, _>>()?
    };
    if key.scale {
        for v in &values {
            if v.as_f64().is_some_and(|f| f < 0.0) {
                return Err(format!(
                    "--vary {}*={spec}: a scale factor must be >= 0 (got {v})",
                    key.name
                ));
            }
        }
    }
    Ok(Axis {
        key,
        spec: spec.to_string(),
        values,
    })
}

/// Parse every `--vary`, refusing a key given twice and grids past [`MAX_CELLS`].
pub fn parse_axes(args: &[String], base: &Config) -> Result<Vec<Axis>, String> {
    if args.is_empty() {
        return Err(
            "nothing to sweep: give at least one --vary KEY=FROM:TO:STEP (or --study)".into(),
        );
    }
    let mut axes: Vec<Axis> = Vec::new();
    for a in args {
        let axis = parse_axis(a, base)?;
        if axes.iter().any(|x| x.key.name == axis.key.name) {
            return Err(format!("--vary {}: the key is given twice", axis.key.name));
        }
        axes.push(axis);
    }
    let cells = axes
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.values.len()));
    match cells {
        Some(n) if n <= MAX_CELLS => Ok(axes),
        _ => Err(format!(
            "the grid spans more than {MAX_CELLS} cells ({}); use coarser steps",
            axes.iter()
                .map(|a| format!("{} × ", a.values.len()))
                .collect::<String>()
                .trim_end_matches(" × ")
        )),
    }
}

/// Cell `index`'s value index on each axis (the first axis varies slowest).
pub fn coordinates(axes: &[Axis], mut index: usize) -> Vec<usize> {
    let mut out = vec![0; axes.len()];
    for (i, a) in axes.iter().enumerate().rev() {
        out[i] = index % a.values.len();
        index /= a.values.len();
    }
    out
}

pub fn cell_count(axes: &[Axis]) -> usize {
    axes.iter().map(|a| a.values.len()).product()
}
