//! The cells of a grid, each a validated configuration, run on every core with `sim`'s own loop.

use super::grid::{self, Axis};
use super::keys;
use crate::sim::{DivergenceCheck, SimOutcome, simulate_with_delay};
use rtmaster_shared::config::{Config, ControllerKind};
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// One point of the grid: the configuration `sim --config` would be given, and the delay
/// `sim --torque-delay-us` would be.
#[derive(Debug, Clone)]
pub struct Cell {
    pub index: usize,
    /// Value index on each axis.
    pub coords: Vec<usize>,
    pub cfg: Config,
    pub torque_delay_us: f64,
    pub delay_substeps: u32,
}

/// The sub-steps `rtmaster sim --torque-delay-us` turns a delay into (same expression, so a cell and
/// a `sim` run agree).
pub fn delay_substeps(cfg: &Config, torque_delay_us: f64) -> u32 {
    (torque_delay_us * 1e3 / cfg.model.substep_ns as f64)
        .round()
        .max(0.0) as u32
}

/// `key=value, …` of one cell, for errors and titles.
pub fn describe(axes: &[Axis], coords: &[usize]) -> String {
    axes.iter()
        .zip(coords)
        .map(|(a, &i)| format!("{}={}", a.key.name, a.values[i]))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Build and validate every cell before running any, so a bad value fails at once and names the key.
pub fn cells(base: &Config, base_delay_us: f64, axes: &[Axis]) -> Result<Vec<Cell>, String> {
    (0..grid::cell_count(axes))
        .map(|index| {
            let coords = grid::coordinates(axes, index);
            let mut cfg = base.clone();
            let mut delay_us = base_delay_us;
            for (axis, &i) in axes.iter().zip(&coords) {
                keys::apply(&mut cfg, &mut delay_us, &axis.key, &axis.values[i])?;
            }
            let source = format!("sweep cell {index} ({})", describe(axes, &coords));
            cfg.validate(&source).map_err(|e| e.to_string())?;
            let period_us = cfg.cycle.period_ns as f64 * 1e-3;
            if !(0.0..=period_us).contains(&delay_us) {
                return Err(format!(
                    "{source}: sim.torque_delay_us = {delay_us}: must lie in [0, {period_us}] (one period, cycle.period_ns)"
                ));
            }
            Ok(Cell {
                index,
                coords,
                delay_substeps: delay_substeps(&cfg, delay_us),
                torque_delay_us: delay_us,
                cfg,
            })
        })
        .collect()
}

/// One controller's run of one cell.
#[derive(Debug, Clone)]
pub struct Run {
    pub cell: usize,
    pub outcome: SimOutcome,
    /// CPU time of the thread that ran it, s.
    pub cpu_s: f64,
}

fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_THREAD_CPUTIME_ID always exists on
    // Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// What the whole sweep cost.
#[derive(Debug, Clone, Copy)]
pub struct Cost {
    pub threads: usize,
    pub runs: usize,
    pub wall_s: f64,
    pub cpu_s: f64,
}

fn progress_line(done: usize, total: usize, elapsed: Duration) -> String {
    let width = 30;
    let filled = done * width / total.max(1);
    let eta = if done == 0 {
        "--:--".to_string()
    } else {
        let s = elapsed.as_secs_f64() / done as f64 * (total - done) as f64;
        format!("{}:{:02}", s as u64 / 60, s as u64 % 60)
    };
    format!(
        "\r[{}{}] {done}/{total} runs, {:.0} s, ETA {eta} ",
        "#".repeat(filled),
        ".".repeat(width - filled),
        elapsed.as_secs_f64()
    )
}

/// Run every (cell, controller) pair on `threads` workers; results in cell order, then controller
/// order. A progress bar goes to stderr when it is a terminal.
pub fn run_all(cells: &[Cell], kinds: &[ControllerKind], threads: usize) -> (Vec<Run>, Cost) {
    let mut jobs: Vec<(usize, usize)> = (0..cells.len())
        .flat_map(|c| (0..kinds.len()).map(move |k| (c, k)))
        .collect();
    // Longest runs first: a 90-s cell started last would leave the other cores idle.
    jobs.sort_by(|a, b| {
        cells[b.0]
            .cfg
            .cycle_count()
            .cmp(&cells[a.0].cfg.cycle_count())
    });
    let total = jobs.len();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let check = DivergenceCheck::default();
    let started = Instant::now();
    let show = std::io::stderr().is_terminal();
    let threads = threads.clamp(1, total.max(1));
    let mut results: Vec<Option<Run>> = vec![None; total];
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let j = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&(c, k)) = jobs.get(j) else { break };
                        let cell = &cells[c];
                        let t0 = thread_cpu_s();
                        let outcome = simulate_with_delay(
                            &cell.cfg,
                            kinds[k],
                            &check,
                            cell.delay_substeps,
                            &mut |_| {},
                        );
                        let cpu_s = thread_cpu_s() - t0;
                        mine.push((
                            c * kinds.len() + k,
                            Run {
                                cell: c,
                                outcome,
                                cpu_s,
                            },
                        ));
                        done.fetch_add(1, Ordering::Relaxed);
                    }
                    mine
                })
            })
            .collect();
        if show {
            let mut err = std::io::stderr();
            while done.load(Ordering::Relaxed) < total {
                let _ = write!(
                    err,
                    "{}",
                    progress_line(done.load(Ordering::Relaxed), total, started.elapsed())
                );
                let _ = err.flush();
                std::thread::sleep(Duration::from_millis(250));
            }
            let _ = writeln!(err, "{}", progress_line(total, total, started.elapsed()));
        }
        for w in workers {
            for (slot, run) in w.join().expect("sweep worker") {
                results[slot] = Some(run);
            }
        }
    });
    let runs: Vec<Run> = results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect();
    let cost = Cost {
        threads,
        runs: runs.len(),
        wall_s: started.elapsed().as_secs_f64(),
        cpu_s: runs.iter().map(|r| r.cpu_s).sum(),
    };
    (runs, cost)
}
