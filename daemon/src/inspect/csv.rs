//! `--csv FILE --topic T`: one row per message, decoded fields, arrays expanded as `field[i]`
//! (i = joint index in bus order, the order of `/joint_states` names). Floats are printed in
//! Rust's shortest round-trip form, so a reader parses back the exact logged f64.

use super::load::Log;
use rtmaster_shared::cdr::schema::topic;
use std::fmt::Display;
use std::io::Write;

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn new() -> Table {
        Table {
            header: Vec::new(),
            rows: Vec::new(),
        }
    }
}

/// Adds `name[i]` columns on the first row only; every row appends its values.
struct Row<'a> {
    first: bool,
    header: &'a mut Vec<String>,
    cells: Vec<String>,
}

impl Row<'_> {
    fn cell(&mut self, name: &str, v: impl Display) {
        if self.first {
            self.header.push(name.to_string());
        }
        self.cells.push(quote(&v.to_string()));
    }
    fn array<T: Display>(&mut self, name: &str, v: &[T]) {
        for (i, x) in v.iter().enumerate() {
            if self.first {
                self.header.push(format!("{name}[{i}]"));
            }
            self.cells.push(quote(&x.to_string()));
        }
    }
}

fn build<M>(messages: &[M], mut fill: impl FnMut(&mut Row<'_>, &M)) -> Table {
    let mut t = Table::new();
    for (i, m) in messages.iter().enumerate() {
        let mut row = Row {
            first: i == 0,
            header: &mut t.header,
            cells: Vec::new(),
        };
        fill(&mut row, m);
        t.rows.push(row.cells);
    }
    t
}

pub fn topics() -> [&'static str; 5] {
    [
        topic::JOINT_STATES,
        topic::CONTROLLER_STATE,
        topic::CYCLE_TIMING,
        topic::DIAGNOSTICS,
        topic::ROSOUT,
    ]
}

fn table(log: &Log, t: &str) -> Result<Table, String> {
    Ok(match t {
        topic::JOINT_STATES => build(&log.joint_states, |r, m| {
            r.cell("stamp_ns", m.stamp_ns);
            r.array("name", &m.name);
            r.array("position", &m.position);
            r.array("velocity", &m.velocity);
            r.array("effort", &m.effort);
        }),
        topic::CONTROLLER_STATE => build(&log.controller, |r, m| {
            r.cell("stamp_ns", m.stamp_ns);
            r.cell("cycle", m.cycle);
            r.cell("time_s", m.time_s);
            r.cell("controller", &m.controller);
            for (name, v) in m.float_fields() {
                r.array(name, v);
            }
            r.array("position_counts", &m.position_counts);
            r.array("statusword", &m.statusword);
            r.array("al_status_code", &m.al_status_code);
            r.array("al_state", &m.al_state);
            r.array("reply_ok", &m.reply_ok);
            r.array("consecutive_misses", &m.consecutive_misses);
        }),
        topic::CYCLE_TIMING => build(&log.timing, |r, m| {
            r.cell("stamp_ns", m.stamp_ns);
            r.cell("cycle", m.cycle);
            r.cell("time_s", m.time_s);
            r.cell("wake_latency_us", m.wake_latency_us);
            r.cell("compute_us", m.compute_us);
            r.cell("round_trip_us", m.round_trip_us);
            r.cell("wkc_answered", m.wkc_answered);
            r.cell("wkc_expected", m.wkc_expected);
            r.cell("wkc_verdict", m.wkc_verdict);
            r.cell("missed_deadlines_total", m.missed_deadlines_total);
            r.cell("log_drops_total", m.log_drops_total);
        }),
        topic::ROSOUT => build(&log.rosout, |r, m| {
            r.cell("stamp_ns", m.stamp_ns);
            r.cell("level", m.level);
            r.cell("name", &m.name);
            r.cell("msg", &m.msg);
            r.cell("file", &m.file);
            r.cell("function", &m.function);
            r.cell("line", m.line);
        }),
        topic::DIAGNOSTICS => build(&log.diagnostics, |r, m| {
            r.cell("stamp_ns", m.stamp_ns);
            for (i, s) in m.status.iter().enumerate() {
                r.cell(&format!("status[{i}].level"), s.level);
                r.cell(&format!("status[{i}].name"), &s.name);
                r.cell(&format!("status[{i}].message"), &s.message);
                for (k, v) in &s.values {
                    r.cell(&format!("status[{i}].{k}"), v);
                }
            }
        }),
        other => {
            return Err(format!(
                "unknown topic {other}; one of {}",
                topics().join(", ")
            ));
        }
    })
}

pub fn write(log: &Log, t: &str, out: &std::path::Path) -> Result<usize, String> {
    let table = table(log, t)?;
    let e = |e: std::io::Error| format!("{}: {e}", out.display());
    let mut w = std::io::BufWriter::new(std::fs::File::create(out).map_err(e)?);
    writeln!(w, "{}", table.header.join(",")).map_err(e)?;
    for row in &table.rows {
        writeln!(w, "{}", row.join(",")).map_err(e)?;
    }
    w.flush().map_err(e)?;
    Ok(table.rows.len())
}
