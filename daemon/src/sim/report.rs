//! What `sim` prints (text and `--json`) and the reproduction study behind `--report DIR`.

use super::{DivergenceCheck, SimOutcome, reading, simulate};
use rtmaster_shared::config::{Config, ControllerKind, ScenarioName, SlidingUnit};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Paper Table 1: RMS tracking error, 10⁻³ deg, t = 0.5–24 s and (0–0.5 s), joints 1–3.
pub const PAPER_ST_TDC: [(f64, f64); 3] = [(0.414, 2.522), (0.522, 2.182), (0.379, 2.426)];
pub const PAPER_TDC: [(f64, f64); 3] = [(1.157, 2.082), (0.715, 1.670), (0.967, 1.915)];

fn title(kind: ControllerKind) -> &'static str {
    kind.title()
}

pub fn header(cfg: &Config) -> String {
    format!(
        "scenario {} (gravity {:.3} m/s²), {} s at {} Hz, {} joints; ST-TDC reading: {}\n",
        cfg.scenario().as_str(),
        cfg.effective_gravity_mps2(),
        cfg.cycle.duration_s,
        1e9 / cfg.cycle.period_ns as f64,
        cfg.joint_count(),
        reading(cfg)
    )
}

pub fn text(cfg: &Config, outcomes: &[&SimOutcome], wall_s: f64) -> String {
    let mut s = header(cfg);
    for o in outcomes {
        s.push('\n');
        match &o.divergence {
            Some(d) => {
                let _ = writeln!(s, "{}: {d}", title(o.kind));
                let _ = writeln!(
                    s,
                    "  (no table: the run diverged; statistics up to that point are not results)"
                );
            }
            None => s.push_str(&o.table.render(title(o.kind))),
        }
    }
    s.push_str("\npaper Table 1 (cCub, 10⁻³ deg, ≥0.5 s (0–0.5 s)), joints 1/2/3:\n");
    for (name, rows) in [("ST-TDC", PAPER_ST_TDC), ("TDC", PAPER_TDC)] {
        let _ = write!(s, "  {name:<7}");
        for (a, b) in rows {
            let _ = write!(s, " {a:.3} ({b:.3})");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "\nsimulated {} s × {} controller(s) × {} joints in {:.3} s wall-clock",
        cfg.cycle.duration_s,
        outcomes.len(),
        cfg.joint_count(),
        wall_s
    );
    s
}

/// `--json`: keys documented in README ("rtmaster sim --json").
pub fn json(cfg: &Config, outcomes: &[&SimOutcome], wall_s: f64) -> Value {
    let mut controllers = serde_json::Map::new();
    for o in outcomes {
        controllers.insert(
            o.kind.as_str().to_string(),
            json!({
                "diverged": o.divergence,
                "cycles_run": o.cycles_run,
                "table": if o.divergence.is_none() { serde_json::to_value(&o.table).expect("table") } else { Value::Null },
            }),
        );
    }
    json!({
        "scenario": cfg.scenario().as_str(),
        "gravity_mps2": cfg.effective_gravity_mps2(),
        "duration_s": cfg.cycle.duration_s,
        "period_ns": cfg.cycle.period_ns,
        "reading": {
            "sliding_unit": cfg.controller.st_tdc.sliding_unit.as_str(),
            "adaptation_filter_hz": cfg.controller.st_tdc.adaptation_filter_hz,
            "law": format!("{:?}", cfg.controller.st_tdc.law).to_lowercase(),
            "initial_gain_kgm2": cfg.controller.st_tdc.initial_gain_kgm2,
        },
        "controllers": controllers,
        "wall_s": wall_s,
    })
}

/// The readings of s the study compares: (label, unit, adaptation filter Hz, gain ceiling or None for
/// the configuration's).
type Reading = (&'static str, SlidingUnit, f64, Option<[f64; 3]>);
fn readings() -> [Reading; 4] {
    [
        ("rad/s", SlidingUnit::Rad, 0.0, Some([0.0; 3])),
        ("deg/s raw", SlidingUnit::Deg, 0.0, Some([0.0; 3])),
        (
            "deg/s, 5 Hz adaptation filter, no ceiling",
            SlidingUnit::Deg,
            5.0,
            Some([0.0; 3]),
        ),
        (
            "deg/s, 5 Hz filter, default gain ceiling",
            SlidingUnit::Deg,
            5.0,
            None,
        ),
    ]
}

/// The line after which `reproduction.md` is written by hand: regeneration keeps it and
/// everything after it (e.g. measurements on the real clock, which `sim` cannot make).
pub const HAND_WRITTEN_MARKER: &str = "<!-- hand-written: kept by sim --report -->";

/// The new generated text, followed by the hand-written tail of `existing` (from the marker line
/// on), if it has one.
pub fn keep_hand_written(generated: &str, existing: Option<&str>) -> String {
    let mut out = generated.to_string();
    let Some(existing) = existing else {
        return out;
    };
    let mut offset = 0;
    for line in existing.split_inclusive('\n') {
        if line.trim_end() == HAND_WRITTEN_MARKER {
            if !out.ends_with('\n') {
                out.push('\n');
            }
            out.push('\n');
            out.push_str(&existing[offset..]);
            break;
        }
        offset += line.len();
    }
    out
}

/// Progress of the study on stderr: in place on a terminal, one line per part when piped, so a
/// log file gets a few lines rather than a screenful of carriage returns.
struct Progress {
    done: usize,
    total: usize,
    part: String,
    terminal: bool,
    out: Box<dyn std::io::Write>,
}

impl Progress {
    fn new(total: usize) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        Progress::to(Box::new(std::io::stderr()), terminal, total)
    }

    fn to(out: Box<dyn std::io::Write>, terminal: bool, total: usize) -> Progress {
        Progress {
            done: 0,
            total,
            part: String::new(),
            terminal,
            out,
        }
    }

    /// Announce the run about to start: `part` (e.g. "scenario paper, 24 s"), `run` within it.
    fn step(&mut self, part: &str, run: &str) {
        self.done += 1;
        // Progress is a courtesy: a closed stderr must not stop the study.
        if self.terminal {
            let line = format!("sim --report [{}/{}] {part}: {run}", self.done, self.total);
            // Cut to the width of an 80-column terminal: a wrapped line would not update in place.
            let line: String = line.chars().take(79).collect();
            let _ = write!(self.out, "\r\x1b[K{line}");
            let _ = self.out.flush();
        } else if part != self.part {
            let _ = writeln!(
                self.out,
                "sim --report [{}/{}] {part}",
                self.done, self.total
            );
        }
        self.part = part.to_string();
    }

    fn finish(&mut self) {
        if self.terminal {
            let _ = writeln!(self.out);
        }
    }
}

const SCENARIOS: [ScenarioName; 2] = [ScenarioName::Paper, ScenarioName::Upright];
const DURATIONS_S: [f64; 2] = [24.0, 90.0];
const DELAYS_US: [u32; 3] = [0, 100, 250];

/// `sim --report DIR`: the study, then every file it wrote, one per line on stdout.
pub fn write_report(base: &Config, dir: &Path) -> Result<(), String> {
    for path in report_files(base, dir)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Runs the study, writes `reproduction.md` (keeping its hand-written part) and the figures into
/// `dir`, and returns every file written.
pub fn report_files(base: &Config, dir: &Path) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    // TDC, PD + gravity compensation, then ST-TDC in each reading.
    let runs_per_table = 2 + readings().len();
    let mut progress = Progress::new(
        SCENARIOS.len() * DURATIONS_S.len() * runs_per_table
            + DURATIONS_S.len() * DELAYS_US.len() * 3
            + 1,
    );
    let check = DivergenceCheck::default();
    let mut md = String::new();
    md.push_str(include_str!("report_intro.md"));
    for scenario in SCENARIOS {
        for duration in DURATIONS_S {
            let mut cfg = base.clone().with_scenario(scenario);
            cfg.cycle.duration_s = duration;
            let part = format!("scenario {}, {duration} s", cfg.scenario().as_str());
            let _ = writeln!(
                md,
                "\n## Scenario `{}`, {duration} s\n",
                cfg.scenario().as_str()
            );
            let _ = writeln!(md, "{}.\n", cfg.scenario().description);
            progress.step(&part, "TDC");
            let tdc = simulate(&cfg, ControllerKind::Tdc, &check, &mut |_| {});
            let mut rows = vec![("TDC".to_string(), tdc)];
            progress.step(&part, ControllerKind::PdGravity.label());
            rows.push((
                ControllerKind::PdGravity.title().to_string(),
                simulate(&cfg, ControllerKind::PdGravity, &check, &mut |_| {}),
            ));
            for (label, unit, filter, ceiling) in readings() {
                let mut c = cfg.clone();
                c.controller.st_tdc.sliding_unit = unit;
                c.controller.st_tdc.adaptation_filter_hz = filter;
                if let Some(ceiling) = ceiling {
                    c.controller.st_tdc.gain_ceiling_kgm2 = ceiling;
                }
                let name = format!("ST-TDC, s in {label}");
                progress.step(&part, &name);
                rows.push((
                    name,
                    simulate(&c, ControllerKind::StTdc, &check, &mut |_| {}),
                ));
            }
            md.push_str(&markdown_table(&cfg, &rows));
        }
    }
    md.push_str(&delay_study(base, &check, &mut progress));
    md.push_str(include_str!("report_conclusions.md"));
    progress.step("figures", "scenario paper, 24 s, both controllers");
    md.push_str(&super::report_figures::figures(base, dir)?);
    progress.finish();
    let path = dir.join("reproduction.md");
    let existing = match std::fs::read_to_string(&path) {
        Ok(text) => Some(text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => {
            return Err(format!(
                "reading {} (to keep its hand-written part): {e}",
                path.display()
            ));
        }
    };
    let md = keep_hand_written(&md, existing.as_deref());
    std::fs::write(&path, md).map_err(|e| format!("writing {}: {e}", path.display()))?;
    let mut written = vec![path];
    written.extend(super::report_figures::FILES.iter().map(|f| dir.join(f)));
    Ok(written)
}

/// What a bus does to the result: the new torque reaches the joint some µs after t_k.
fn delay_study(base: &Config, check: &DivergenceCheck, progress: &mut Progress) -> String {
    let mut s = String::from(
        "\n## Transport delay (scenario `paper`)\n\nThe torque computed at t_k reaches the joint d µs later \
         (the previous one acts until then), as on a real bus; `rtmaster sim --torque-delay-us d`. \
         The realtime daemon measures a reply round trip of ≈ 0.1 ms (p50) on this machine.\n\n\
         | duration | delay µs | TDC r_hip / r_knee / r_ankle | ST-TDC, no ceiling | ST-TDC, default ceiling |\n|---|---|---|---|---|\n",
    );
    for duration in DURATIONS_S {
        for delay_us in DELAYS_US {
            let mut cfg = base.clone().with_scenario(ScenarioName::Paper);
            cfg.cycle.duration_s = duration;
            let sub = (f64::from(delay_us) * 1e3 / cfg.model.substep_ns as f64).round() as u32;
            let mut free = cfg.clone();
            free.controller.st_tdc.gain_ceiling_kgm2 = [0.0; 3];
            let cell = |o: &SimOutcome| match &o.divergence {
                Some(d) => format!("diverged at {:.1} s ({}, {})", d.time_s, d.joint, d.reason),
                None => o
                    .table
                    .joints
                    .iter()
                    .take(3)
                    .map(|j| format!("{:.3}", j.rms_error_mdeg))
                    .collect::<Vec<_>>()
                    .join(" / "),
            };
            let part = format!("transport delay, {duration} s");
            progress.step(&part, &format!("{delay_us} µs, TDC"));
            let tdc =
                super::simulate_with_delay(&cfg, ControllerKind::Tdc, check, sub, &mut |_| {});
            progress.step(&part, &format!("{delay_us} µs, ST-TDC, no ceiling"));
            let st_free =
                super::simulate_with_delay(&free, ControllerKind::StTdc, check, sub, &mut |_| {});
            progress.step(&part, &format!("{delay_us} µs, ST-TDC"));
            let st =
                super::simulate_with_delay(&cfg, ControllerKind::StTdc, check, sub, &mut |_| {});
            let _ = writeln!(
                s,
                "| {duration} s | {delay_us} | {} | {} | {} |",
                cell(&tdc),
                cell(&st_free),
                cell(&st)
            );
        }
    }
    s
}

fn fmt_or_div(
    o: &SimOutcome,
    f: impl Fn(&rtmaster_shared::metrics::JointTracking) -> String,
    legs: usize,
) -> Vec<String> {
    match &o.divergence {
        Some(_) => vec!["diverged".to_string(); 3 * legs],
        None => o.table.joints.iter().map(f).collect(),
    }
}

fn markdown_table(cfg: &Config, rows: &[(String, SimOutcome)]) -> String {
    let names: Vec<&str> = cfg.joint_names().collect();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "RMS tracking error, 10⁻³ deg, t ≥ 0.5 s (in brackets t < 0.5 s), encoder-measured:\n"
    );
    let _ = write!(s, "| controller |");
    for n in &names {
        let _ = write!(s, " {n} |");
    }
    let _ = writeln!(s, " M̄ at 0.5 s (r_hip / r_knee / r_ankle) | diverged |");
    let _ = writeln!(s, "|---|{}---|---|", "---|".repeat(names.len()));
    for (label, pairs) in [("paper ST-TDC", PAPER_ST_TDC), ("paper TDC", PAPER_TDC)] {
        let _ = write!(s, "| {label} (cCub; right leg, repeated for the left) |");
        for i in 0..names.len() {
            let (a, b) = pairs[i % 3];
            let _ = write!(s, " {a:.3} ({b:.3}) |");
        }
        let _ = writeln!(s, " — | — |");
    }
    let legs = cfg.legs.len();
    for (label, o) in rows {
        let cells = fmt_or_div(
            o,
            |j| {
                format!(
                    "{:.3} ({:.3})",
                    j.rms_error_mdeg, j.rms_error_transient_mdeg
                )
            },
            legs,
        );
        let _ = write!(s, "| {label} |");
        for c in cells {
            let _ = write!(s, " {c} |");
        }
        // A law without an inertia estimate (PD + gravity compensation) has no M̄ to show.
        let gains = if o.divergence.is_none() && o.kind != ControllerKind::PdGravity {
            o.table
                .joints
                .iter()
                .take(3)
                .map(|j| format!("{:.4}", j.gain_at_0_5_s_kgm2))
                .collect::<Vec<_>>()
                .join(" / ")
        } else {
            "—".into()
        };
        let div = o
            .divergence
            .as_ref()
            .map_or("no".to_string(), |d| format!("{d}"));
        let _ = writeln!(s, " {gains} | {div} |");
    }
    // The verdict on the paper's claims, computed, not written by hand.
    if let (Some((_, tdc)), Some((_, st))) = (rows.first(), rows.last())
        && tdc.divergence.is_none()
        && st.divergence.is_none()
    {
        {
            let better = tdc
                .table
                .joints
                .iter()
                .zip(&st.table.joints)
                .filter(|(t, s)| s.rms_error_mdeg < t.rms_error_mdeg)
                .count();
            let worse_early = tdc
                .table
                .joints
                .iter()
                .zip(&st.table.joints)
                .filter(|(t, s)| s.rms_error_transient_mdeg > t.rms_error_transient_mdeg)
                .count();
            let ratio: Vec<String> = tdc
                .table
                .joints
                .iter()
                .zip(&st.table.joints)
                .take(3)
                .map(|(t, s)| format!("{:.2}", t.rms_error_mdeg / s.rms_error_mdeg))
                .collect();
            let _ = writeln!(
                s,
                "\nWith the filtered reading: ST-TDC beats TDC after 0.5 s on {better} of {n} joints (TDC/ST-TDC ratio, right leg: {}; paper: 2.79 / 1.37 / 2.55) and is worse during 0–0.5 s on {worse_early} of {n} (paper: worse on all).",
                ratio.join(" / "),
                n = names.len()
            );
        }
    }
    s
}

#[cfg(test)]
mod tests;
