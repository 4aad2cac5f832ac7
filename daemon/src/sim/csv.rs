//! `--csv`: the per-cycle trace, one row per cycle and controller.

use super::SimOutcome;
use rtmaster_shared::config::{Config, MAX_JOINTS};
use rtmaster_shared::record::CycleRecord;
use std::io::Write;
use std::path::Path;

/// The columns kept per joint: q_d, q, e (rad), τ (N·m), m (kg·m²), s (configured unit).
#[derive(Debug, Clone, Copy)]
pub struct TraceRow {
    pub cycle: u64,
    pub joints: [[f64; 6]; MAX_JOINTS],
    pub n: u8,
}

impl TraceRow {
    pub fn from_record(r: &CycleRecord) -> TraceRow {
        let mut joints = [[0.0; 6]; MAX_JOINTS];
        for (dst, j) in joints.iter_mut().zip(r.joints()) {
            *dst = [
                j.q_des_rad,
                j.q_meas_rad,
                j.error_rad,
                j.torque_cmd_nm,
                j.gain_kgm2,
                j.sliding,
            ];
        }
        TraceRow {
            cycle: r.cycle,
            joints,
            n: r.joint_count,
        }
    }
}

pub fn write(
    path: &Path,
    cfg: &Config,
    results: &[(SimOutcome, Vec<TraceRow>)],
) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(w, "controller,cycle,t_s")?;
    for name in cfg.joint_names() {
        for col in ["q_des_rad", "q_rad", "e_rad", "torque_nm", "gain_kgm2", "s"] {
            write!(w, ",{name}.{col}")?;
        }
    }
    writeln!(w)?;
    let period_s = cfg.period_s();
    for (outcome, rows) in results {
        for row in rows {
            write!(
                w,
                "{},{},{:.6}",
                outcome.kind.as_str(),
                row.cycle,
                row.cycle as f64 * period_s
            )?;
            for j in &row.joints[..row.n as usize] {
                for v in j {
                    write!(w, ",{v:e}")?;
                }
            }
            writeln!(w)?;
        }
    }
    w.flush()
}
