//! `--csv FILE --topic T`: one row per message, decoded fields, arrays expanded as `field[i]`
//! (i = joint index in bus order, the order of `/joint_states` names). Floats are printed in
//! Rust's shortest round-trip form, so a reader parses back the exact logged f64.
//!
//! `--topic trace` writes the per-cycle trace instead, in the one layout [`TraceCsv`] that
//! `rtmaster sim --csv` and `run`/`launch --csv` write too.

use super::load::{Window, load, scan};
use rtmaster_shared::cdr::decode::Columns;
use rtmaster_shared::record::JointCycle;
use rtmaster_shared::topics;
use std::fmt::Display;
use std::io::Write;
use std::path::Path;

/// The pseudo-topic of `inspect --csv`: the trace layout of [`TraceCsv`] from the controller state.
pub const TRACE: &str = "trace";

/// The trace's columns per joint (`NAME.COLUMN`): q_d, q, e (rad), τ commanded (N·m), M̄ (kg·m²),
/// s (the configured unit).
pub const TRACE_COLUMNS: [&str; 6] = ["q_des_rad", "q_rad", "e_rad", "torque_nm", "gain_kgm2", "s"];

/// One joint's trace values, in [`TRACE_COLUMNS`] order.
pub fn trace_values(j: &JointCycle) -> [f64; 6] {
    [
        j.q_des_rad,
        j.q_meas_rad,
        j.error_rad,
        j.torque_cmd_nm,
        j.gain_kgm2,
        j.sliding,
    ]
}

/// The per-cycle trace, one writer for every command that writes it: `controller,cycle,t_s`, then
/// [`TRACE_COLUMNS`] per joint; floats in Rust's shortest round-trip exponent form.
pub struct TraceCsv<W: Write> {
    w: W,
}

impl<W: Write> TraceCsv<W> {
    /// The header for `joint_names` (bus order).
    pub fn new<S: AsRef<str>>(mut w: W, joint_names: &[S]) -> std::io::Result<Self> {
        write!(w, "controller,cycle,t_s")?;
        for name in joint_names {
            for col in TRACE_COLUMNS {
                write!(w, ",{}.{col}", name.as_ref())?;
            }
        }
        writeln!(w)?;
        Ok(TraceCsv { w })
    }

    /// One cycle: `joints` yields each joint's [`TRACE_COLUMNS`] values.
    pub fn row(
        &mut self,
        controller: &str,
        cycle: u64,
        t_s: f64,
        joints: impl IntoIterator<Item = [f64; 6]>,
    ) -> std::io::Result<()> {
        write!(self.w, "{controller},{cycle},{t_s:.6}")?;
        for j in joints {
            for v in j {
                write!(self.w, ",{v:e}")?;
            }
        }
        writeln!(self.w)
    }

    /// Flush and hand the writer back.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.w.flush()?;
        Ok(self.w)
    }
}

/// `--topic trace`: the controller state of the log at `path` as the trace, with q from
/// `/joint_states` (the same cycle's stamp); returns the row count.
/// `cycle` and `t_s` are the log's (a `sim` log counts control cycles; a daemon's, bus cycles).
fn write_trace(path: &Path, window: Window, out: &Path) -> Result<usize, String> {
    let log = load(path, window)?;
    let e = |e: std::io::Error| format!("{}: {e}", out.display());
    let file = std::io::BufWriter::new(std::fs::File::create(out).map_err(e)?);
    let mut w = TraceCsv::new(file, &log.joint_names).map_err(e)?;
    let positions = log.positions_of(&log.controller);
    for (m, q) in log.controller.iter().zip(positions) {
        let joints = (0..m.q_des_rad.len()).map(|i| {
            let at = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
            [
                at(&m.q_des_rad),
                at(q.unwrap_or_default()),
                at(&m.error_rad),
                at(&m.torque_cmd_nm),
                at(&m.gain_kgm2),
                at(&m.sliding),
            ]
        });
        w.row(&m.controller, m.cycle, m.time_s, joints).map_err(e)?;
    }
    w.finish().map_err(e)?;
    Ok(log.controller.len())
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Adds the column names while the header is being built (first message); every row appends
/// its values.
struct Row<'a> {
    header: Option<&'a mut Vec<String>>,
    cells: Vec<String>,
}

impl Columns for Row<'_> {
    fn cell(&mut self, name: &str, v: &dyn Display) {
        if let Some(h) = self.header.as_mut() {
            h.push(name.to_string());
        }
        self.cells.push(quote(&v.to_string()));
    }
    fn element(&mut self, name: &str, i: usize, v: &dyn Display) {
        if let Some(h) = self.header.as_mut() {
            h.push(format!("{name}[{i}]"));
        }
        self.cells.push(quote(&v.to_string()));
    }
}

/// Streams the topic's messages of the log at `path` into `out`; returns the row count.
pub fn write(path: &Path, window: Window, t: &str, out: &Path) -> Result<usize, String> {
    if t == TRACE {
        return write_trace(path, window, out);
    }
    if topics::find(t).is_none() {
        return Err(format!(
            "unknown topic {t}; one of {} or {TRACE} (the layout of sim --csv)",
            topics::names().collect::<Vec<_>>().join(", ")
        ));
    }
    let e = |e: std::io::Error| format!("{}: {e}", out.display());
    let mut w = std::io::BufWriter::new(std::fs::File::create(out).map_err(e)?);
    let mut rows = 0usize;
    let mut io_error = None;
    scan(path, window, Some(&[t]), |_, msg| {
        if io_error.is_some() {
            return;
        }
        let mut header = Vec::new();
        let mut row = Row {
            header: (rows == 0).then_some(&mut header),
            cells: Vec::new(),
        };
        msg.columns(&mut row);
        let cells = row.cells;
        let mut line = || -> std::io::Result<()> {
            if rows == 0 {
                writeln!(w, "{}", header.join(","))?;
            }
            writeln!(w, "{}", cells.join(","))
        };
        match line() {
            Ok(()) => rows += 1,
            Err(x) => io_error = Some(x),
        }
    })?;
    if let Some(x) = io_error {
        return Err(e(x));
    }
    if rows == 0 {
        writeln!(w).map_err(e)?;
    }
    w.flush().map_err(e)?;
    Ok(rows)
}
