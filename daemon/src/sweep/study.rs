//! `rtmaster sweep --study`: the documented maps, run and written up as DIR/robustness.md with the
//! figures and data in DIR/robustness/<map>/. Facts in the text are computed from the runs; the
//! interpretation paragraphs live in study_*.md next to this file.

use super::runner::describe;
use super::{Sweep, keys, summary, sweep, write_outputs};
use rtmaster_shared::config::{Config, ControllerKind, JOINTS_PER_LEG};
use std::fmt::Write as _;
use std::path::Path;

/// Values per axis of the committed study (20 × 20 is also the speed benchmark's grid).
pub const DEFAULT_POINTS: usize = 20;

/// `n` values from `lo` to `hi` inclusive, rounded to multiples of `quantum`, without repeats.
fn lin(lo: f64, hi: f64, n: usize, quantum: f64) -> String {
    let n = n.max(2);
    let mut out: Vec<String> = Vec::new();
    for i in 0..n {
        let v = lo + (hi - lo) * i as f64 / (n - 1) as f64;
        let q = (v / quantum).round() * quantum;
        let digits = (-quantum.log10()).ceil().max(0.0) as usize;
        let s = format!("{q:.digits$}");
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out.join(",")
}

struct Map {
    slug: &'static str,
    heading: &'static str,
    vary: Vec<String>,
    text: &'static str,
}

fn maps(base: &Config, n: usize) -> Vec<Map> {
    let d = base.cycle.duration_s;
    vec![
        Map {
            slug: "delay_gravity",
            heading: "Torque delay × gravity",
            vary: vec![
                format!("sim.torque_delay_us={}", lin(0.0, 950.0, n, 50.0)),
                format!("scenario.gravity_scale={}", lin(0.05, 1.0, n, 0.01)),
            ],
            text: include_str!("study_delay_gravity.md"),
        },
        Map {
            slug: "ceiling_duration",
            heading: "Gain ceiling × duration",
            vary: vec![
                format!(
                    "controller.st_tdc.gain_ceiling_kgm2*={}",
                    lin(0.0, 1.9, n, 0.01)
                ),
                format!("cycle.duration_s={},{}", d, d * 3.75),
            ],
            text: include_str!("study_ceiling_duration.md"),
        },
        Map {
            slug: "inertia_lambda",
            heading: "Inertia mismatch × λ",
            vary: vec![
                format!("robot.inertia_scale={}", lin(0.5, 2.4, n, 0.01)),
                format!("controller.lambda_per_s={}", lin(5.0, 100.0, n, 1.0)),
            ],
            text: include_str!("study_inertia_lambda.md"),
        },
        Map {
            slug: "friction_encoder",
            heading: "Friction × encoder resolution",
            vary: vec![
                format!("robot.friction_scale={}", lin(0.0, 3.8, n, 0.01)),
                format!("drive.encoder_bits={}", lin(8.0, 20.0, n.min(13), 1.0)),
            ],
            text: include_str!("study_friction_encoder.md"),
        },
    ]
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// What the runs of one map say, in numbers: divergence counts and where it first happens, and
/// who tracks better where both held.
fn facts(s: &Sweep) -> String {
    let mut md = String::new();
    let cells = s.cells.len();
    for &k in &s.kinds {
        let diverged: Vec<_> = (0..cells)
            .filter_map(|c| {
                let d = s.run(c, k)?.outcome.divergence.as_ref()?;
                Some((c, d))
            })
            .collect();
        let _ = write!(
            md,
            "- {}: diverged in {} of {cells} cells",
            k.as_str(),
            diverged.len()
        );
        if let Some((c, d)) = diverged
            .iter()
            .min_by(|a, b| a.1.time_s.total_cmp(&b.1.time_s))
        {
            let _ = write!(
                md,
                "; earliest at t = {:.3} s ({}, {}) with {}",
                d.time_s,
                d.joint,
                d.reason,
                describe(&s.axes, &s.cells[*c].coords)
            );
        }
        md.push_str(".\n");
    }
    if s.kinds.contains(&ControllerKind::Tdc) && s.kinds.contains(&ControllerKind::StTdc) {
        let (mut both, mut st_all, mut tdc_all) = (0, 0, 0);
        for c in 0..cells {
            let (Some(t), Some(st)) = (
                s.run(c, ControllerKind::Tdc),
                s.run(c, ControllerKind::StTdc),
            ) else {
                continue;
            };
            if t.outcome.divergence.is_some() || st.outcome.divergence.is_some() {
                continue;
            }
            both += 1;
            let pairs: Vec<(f64, f64)> = t
                .outcome
                .table
                .joints
                .iter()
                .zip(&st.outcome.table.joints)
                .take(JOINTS_PER_LEG)
                .map(|(a, b)| (a.rms_error_mdeg, b.rms_error_mdeg))
                .collect();
            if pairs.iter().all(|(a, b)| b < a) {
                st_all += 1;
            }
            if pairs.iter().all(|(a, b)| a < b) {
                tdc_all += 1;
            }
        }
        let _ = writeln!(
            md,
            "- Of the {both} cells where both ran to the end, ST-TDC has the lower RMS after 0.5 s on all three \
             right-leg joints in {st_all}, TDC in {tdc_all} (the rest are split by joint)."
        );
    }
    md
}

pub fn run(base: &Config, dir: &Path, threads: usize, points: usize) -> Result<(), String> {
    let fig_dir = dir.join("robustness");
    std::fs::create_dir_all(&fig_dir)
        .map_err(|e| format!("creating {}: {e}", fig_dir.display()))?;
    let kinds = [ControllerKind::Tdc, ControllerKind::StTdc];
    let mut md = String::from(include_str!("study_intro.md"));
    md.push_str(&keys_section(base));
    let mut sections = String::new();
    let mut speed = String::new();
    for map in maps(base, points) {
        let load = load_average();
        eprintln!("study: {} ({})", map.heading, map.vary.join(" "));
        let s = sweep(base, &map.vary, &kinds, threads)?;
        let out = fig_dir.join(map.slug);
        let command = format!(
            "rtmaster sweep --duration {} {}",
            base.cycle.duration_s,
            map.vary
                .iter()
                .map(|v| format!("--vary '{v}'"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        let figures = write_outputs(base, &s, &out, &command)?;
        // The data (≈ 0.4 MB of CSV per map, ten times that as JSON) is not kept in the
        // repository: the command above regenerates it exactly.
        for f in ["sweep.json", "sweep.csv"] {
            let _ = std::fs::remove_file(out.join(f));
        }
        eprint!("{}", summary(&s));
        let _ = writeln!(
            speed,
            "| {} | {} × {} | {} | {} | {:.1} | {:.3} | {load} |",
            map.heading,
            s.axes[0].values.len(),
            s.axes[1].values.len(),
            s.cost.runs,
            s.cost.threads,
            s.cost.wall_s,
            s.cost.cpu_s / s.cost.runs.max(1) as f64
        );
        let _ = writeln!(sections, "\n## {}\n\n`{command}`\n", map.heading);
        sections.push_str(&facts(&s));
        sections.push('\n');
        for f in &figures {
            let rel = f.strip_prefix(dir).unwrap_or(f);
            let _ = writeln!(sections, "![{}]({})\n", map.heading, rel.display());
        }
        sections.push_str(
            "The numbers behind the figures: run the command above with `--out DIR` (`sweep.csv`, `sweep.json`).\n\n",
        );
        sections.push_str(map.text);
    }
    md.push_str(
        "\n## Speed\n\nEach map as the study ran it (`rtmaster sweep --study`, release build), all cells × both \
         controllers, every run a full `sim`. CPU per run is the worker thread's own CPU time \
         (CLOCK_THREAD_CPUTIME_ID), which depends far less on other load than the wall-clock time (it still rises a little when the cores are shared). \
         Load average (`/proc/loadavg`, 1/5/15 min) at the start of each map:\n\n\
         | map | grid | runs | threads | wall s | CPU s per run | load average |\n|---|---|---|---|---|---|---|\n",
    );
    md.push_str(&speed);
    md.push_str(include_str!("study_speed.md"));
    md.push_str(&sections);
    let path = dir.join("robustness.md");
    std::fs::write(&path, md).map_err(|e| format!("writing {}: {e}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

/// The key reference, generated from the code so it cannot drift.
fn keys_section(base: &Config) -> String {
    let mut s = String::from(
        "\nPseudo-keys, for quantities no single configuration key holds:\n\n| key | meaning |\n|---|---|\n",
    );
    for (name, _, meaning) in keys::PSEUDO_KEYS {
        let _ = writeln!(s, "| `{name}` | {meaning} |");
    }
    s.push_str("\nConfiguration keys a sweep accepts (of the default configuration):\n\n");
    let list: Vec<String> = keys::valid_keys(base)
        .into_iter()
        .skip(keys::PSEUDO_KEYS.len())
        .map(|k| format!("`{k}`"))
        .collect();
    s.push_str(&list.join(", "));
    s.push_str("\n\n");
    s
}
