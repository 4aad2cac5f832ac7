//! `--csv`: the per-cycle trace, one row per cycle and controller, written by the one trace writer
//! (`inspect::csv::TraceCsv`, also used by `run`/`launch --csv` and `inspect --topic trace`).

use super::SimOutcome;
use crate::inspect::csv::{TraceCsv, trace_values};
use rtmaster_shared::config::{Config, MAX_JOINTS};
use rtmaster_shared::record::CycleRecord;
use std::path::Path;

/// One cycle's trace values per joint (kept in memory while the runs go on in parallel).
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
            *dst = trace_values(j);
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
    let names: Vec<&str> = cfg.joint_names().collect();
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut w = TraceCsv::new(file, &names)?;
    let period_s = cfg.period_s();
    for (outcome, rows) in results {
        for row in rows {
            w.row(
                outcome.kind.as_str(),
                row.cycle,
                row.cycle as f64 * period_s,
                row.joints[..row.n as usize].iter().copied(),
            )?;
        }
    }
    w.finish().map(|_| ())
}
