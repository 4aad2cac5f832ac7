//! Decoders of every logged message into owned structs, mirroring [`super::encode`].

use super::reader::{CdrError, CdrReader};
use std::fmt::Display;

/// One decoded message of any logged topic (what [`crate::topics::Topic::decode`] returns).
#[derive(Debug, Clone)]
pub enum Msg {
    JointState(JointStateMsg),
    /// Boxed: five times the size of the others.
    ControllerState(Box<ControllerStateMsg>),
    CycleTiming(CycleTimingMsg),
    Rosout(LogMsg),
    Diagnostics(DiagnosticArrayMsg),
}

/// Where [`Msg::columns`] puts a message's fields: one named cell at a time.
pub trait Columns {
    fn cell(&mut self, name: &str, value: &dyn Display);
    /// Element `i` of array field `name` (a CSV column `name[i]`).
    fn element(&mut self, name: &str, i: usize, value: &dyn Display);
}

fn array<T: Display>(c: &mut impl Columns, name: &str, values: &[T]) {
    for (i, v) in values.iter().enumerate() {
        c.element(name, i, v);
    }
}

impl Msg {
    /// The header stamp (the `Log` message's own stamp), ns since the epoch.
    pub fn stamp_ns(&self) -> u64 {
        match self {
            Msg::JointState(m) => m.stamp_ns,
            Msg::ControllerState(m) => m.stamp_ns,
            Msg::CycleTiming(m) => m.stamp_ns,
            Msg::Rosout(m) => m.stamp_ns,
            Msg::Diagnostics(m) => m.stamp_ns,
        }
    }

    /// Every field in schema order, arrays element by element, the header as `stamp_ns` (the
    /// rows of `inspect --csv --topic T`). Diagnostics: `status[i].level`, `.name`, `.message`
    /// and each key/value as `status[i].<key>`.
    pub fn columns(&self, c: &mut impl Columns) {
        c.cell("stamp_ns", &self.stamp_ns());
        match self {
            Msg::JointState(m) => {
                array(c, "name", &m.name);
                array(c, "position", &m.position);
                array(c, "velocity", &m.velocity);
                array(c, "effort", &m.effort);
            }
            Msg::ControllerState(m) => {
                c.cell("cycle", &m.cycle);
                c.cell("time_s", &m.time_s);
                c.cell("controller", &m.controller);
                for (name, v) in m.float_fields() {
                    array(c, name, v);
                }
                array(c, "position_counts", &m.position_counts);
                array(c, "statusword", &m.statusword);
                array(c, "al_status_code", &m.al_status_code);
                array(c, "al_state", &m.al_state);
                array(c, "reply_ok", &m.reply_ok);
                array(c, "consecutive_misses", &m.consecutive_misses);
            }
            Msg::CycleTiming(m) => {
                c.cell("cycle", &m.cycle);
                c.cell("time_s", &m.time_s);
                c.cell("wake_latency_us", &m.wake_latency_us);
                c.cell("compute_us", &m.compute_us);
                c.cell("round_trip_us", &m.round_trip_us);
                c.cell("wkc_answered", &m.wkc_answered);
                c.cell("wkc_expected", &m.wkc_expected);
                c.cell("wkc_verdict", &m.wkc_verdict);
                c.cell("missed_deadlines_total", &m.missed_deadlines_total);
                c.cell("log_drops_total", &m.log_drops_total);
            }
            Msg::Rosout(m) => {
                c.cell("level", &m.level);
                c.cell("name", &m.name);
                c.cell("msg", &m.msg);
                c.cell("file", &m.file);
                c.cell("function", &m.function);
                c.cell("line", &m.line);
            }
            Msg::Diagnostics(m) => {
                for (i, s) in m.status.iter().enumerate() {
                    c.cell(&format!("status[{i}].level"), &s.level);
                    c.cell(&format!("status[{i}].name"), &s.name);
                    c.cell(&format!("status[{i}].message"), &s.message);
                    for (k, v) in &s.values {
                        c.cell(&format!("status[{i}].{k}"), v);
                    }
                }
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointStateMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControllerStateMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub cycle: u64,
    pub time_s: f64,
    pub controller: String,
    pub q_des_rad: Vec<f64>,
    pub qd_des_rad_s: Vec<f64>,
    pub qdd_des_rad_s2: Vec<f64>,
    pub qd_meas_rad_s: Vec<f64>,
    pub qdd_meas_rad_s2: Vec<f64>,
    pub error_rad: Vec<f64>,
    pub error_rate_rad_s: Vec<f64>,
    pub torque_cmd_nm: Vec<f64>,
    pub torque_actual_nm: Vec<f64>,
    pub sliding: Vec<f64>,
    pub gain_kgm2: Vec<f64>,
    pub tde_nm: Vec<f64>,
    pub position_counts: Vec<i32>,
    pub statusword: Vec<u16>,
    pub al_status_code: Vec<u16>,
    pub al_state: Vec<u8>,
    pub reply_ok: Vec<u8>,
    pub consecutive_misses: Vec<u16>,
}

impl ControllerStateMsg {
    /// The float arrays by schema name, in schema order (CSV export, plots), each value widened
    /// to f64 exactly as logged.
    pub fn float_fields(&self) -> [(&'static str, &[f64]); 12] {
        [
            ("q_des_rad", &self.q_des_rad),
            ("qd_des_rad_s", &self.qd_des_rad_s),
            ("qdd_des_rad_s2", &self.qdd_des_rad_s2),
            ("qd_meas_rad_s", &self.qd_meas_rad_s),
            ("qdd_meas_rad_s2", &self.qdd_meas_rad_s2),
            ("error_rad", &self.error_rad),
            ("error_rate_rad_s", &self.error_rate_rad_s),
            ("torque_cmd_nm", &self.torque_cmd_nm),
            ("torque_actual_nm", &self.torque_actual_nm),
            ("sliding", &self.sliding),
            ("gain_kgm2", &self.gain_kgm2),
            ("tde_nm", &self.tde_nm),
        ]
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct CycleTimingMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub cycle: u64,
    pub time_s: f64,
    pub wake_latency_us: f64,
    pub compute_us: f64,
    pub round_trip_us: f64,
    pub wkc_answered: u16,
    pub wkc_expected: u16,
    pub wkc_verdict: u8,
    pub missed_deadlines_total: u32,
    pub log_drops_total: u32,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogMsg {
    pub stamp_ns: u64,
    pub level: u8,
    pub name: String,
    pub msg: String,
    pub file: String,
    pub function: String,
    pub line: u32,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct DiagnosticStatusMsg {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<(String, String)>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct DiagnosticArrayMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub status: Vec<DiagnosticStatusMsg>,
}

fn header(r: &mut CdrReader<'_>) -> Result<(u64, String), CdrError> {
    Ok((r.time()?, r.string()?))
}

fn f64s(r: &mut CdrReader<'_>) -> Result<Vec<f64>, CdrError> {
    r.seq(|r| r.f64())
}

/// A `float32[]`, each value widened to f64 (exact).
fn f32s(r: &mut CdrReader<'_>) -> Result<Vec<f64>, CdrError> {
    r.seq(|r| r.f32().map(f64::from))
}

pub fn joint_state(data: &[u8]) -> Result<JointStateMsg, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = header(&mut r)?;
    Ok(JointStateMsg {
        stamp_ns,
        frame_id,
        name: r.seq(|r| r.string())?,
        position: f64s(&mut r)?,
        velocity: f64s(&mut r)?,
        effort: f64s(&mut r)?,
    })
}

pub fn controller_state(data: &[u8]) -> Result<ControllerStateMsg, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = header(&mut r)?;
    Ok(ControllerStateMsg {
        stamp_ns,
        frame_id,
        cycle: r.u64()?,
        time_s: r.f64()?,
        controller: r.string()?,
        q_des_rad: f32s(&mut r)?,
        qd_des_rad_s: f32s(&mut r)?,
        qdd_des_rad_s2: f32s(&mut r)?,
        qd_meas_rad_s: f32s(&mut r)?,
        qdd_meas_rad_s2: f32s(&mut r)?,
        error_rad: f32s(&mut r)?,
        error_rate_rad_s: f32s(&mut r)?,
        torque_cmd_nm: f32s(&mut r)?,
        torque_actual_nm: f32s(&mut r)?,
        sliding: f32s(&mut r)?,
        gain_kgm2: f32s(&mut r)?,
        tde_nm: f32s(&mut r)?,
        position_counts: r.seq(|r| r.i32())?,
        statusword: r.seq(|r| r.u16())?,
        al_status_code: r.seq(|r| r.u16())?,
        al_state: r.seq(|r| r.u8())?,
        reply_ok: r.seq(|r| r.u8())?,
        consecutive_misses: r.seq(|r| r.u16())?,
    })
}

pub fn cycle_timing(data: &[u8]) -> Result<CycleTimingMsg, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = header(&mut r)?;
    Ok(CycleTimingMsg {
        stamp_ns,
        frame_id,
        cycle: r.u64()?,
        time_s: r.f64()?,
        wake_latency_us: r.f32()?.into(),
        compute_us: r.f32()?.into(),
        round_trip_us: r.f32()?.into(),
        wkc_answered: r.u16()?,
        wkc_expected: r.u16()?,
        wkc_verdict: r.u8()?,
        missed_deadlines_total: r.u32()?,
        log_drops_total: r.u32()?,
    })
}

pub fn log(data: &[u8]) -> Result<LogMsg, CdrError> {
    let mut r = CdrReader::new(data)?;
    Ok(LogMsg {
        stamp_ns: r.time()?,
        level: r.u8()?,
        name: r.string()?,
        msg: r.string()?,
        file: r.string()?,
        function: r.string()?,
        line: r.u32()?,
    })
}

pub fn diagnostic_array(data: &[u8]) -> Result<DiagnosticArrayMsg, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = header(&mut r)?;
    let status = r.seq(|r| {
        Ok(DiagnosticStatusMsg {
            level: r.u8()?,
            name: r.string()?,
            message: r.string()?,
            hardware_id: r.string()?,
            values: r.seq(|r| Ok((r.string()?, r.string()?)))?,
        })
    })?;
    Ok(DiagnosticArrayMsg {
        stamp_ns,
        frame_id,
        status,
    })
}
