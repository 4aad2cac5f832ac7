//! `rtmaster sweep` against `rtmaster sim`, through the binaries: a cell is the `sim` run with the
//! same settings bit for bit, a swept delay finds the divergence where `sim` does, bad `--vary`
//! input is refused clearly, and `sweep.csv` reads with Python's csv module.

use rtmaster_system_tests::{config_with, rtmaster_bin, run_ok, temp_dir};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn sweep(dir: &Path, args: &[&str]) -> Value {
    let out = dir.join("out");
    run_ok(
        Command::new(rtmaster_bin())
            .arg("sweep")
            .args(args)
            .arg("--out")
            .arg(&out),
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap()
}

fn sim(args: &[&str]) -> Value {
    let out = run_ok(
        Command::new(rtmaster_bin())
            .args(["sim", "--json", "--no-log"])
            .args(args),
    );
    serde_json::from_str(&out).unwrap()
}

fn row<'a>(sweep: &'a Value, cell: u64, controller: &str) -> &'a Value {
    sweep["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["cell"] == cell && r["controller"] == controller)
        .unwrap_or_else(|| panic!("no row for cell {cell} {controller}"))
}

#[test]
fn a_cell_equals_sim_with_the_same_settings_bit_for_bit() {
    let dir = temp_dir("sweep-cell");
    let s = sweep(
        &dir,
        &[
            "--vary",
            "controller.lambda_per_s=30",
            "--vary",
            "sim.torque_delay_us=0,100",
            "--duration",
            "3",
        ],
    );
    // The same settings the way a user gives them to sim: the key edited in a file, the delay as a flag.
    let cfg = config_with(
        &dir,
        "lambda30.toml",
        &[("lambda_per_s = 24.0", "lambda_per_s = 30.0")],
    );
    let cfg = cfg.to_str().unwrap();
    let direct = sim(&[
        "--config",
        cfg,
        "--duration",
        "3",
        "--torque-delay-us",
        "100",
    ]);
    for controller in ["tdc", "st-tdc"] {
        let r = row(&s, 1, controller);
        assert_eq!(r["settings"]["sim.torque_delay_us"], 100.0);
        assert_eq!(r["torque_delay_substeps"], 2);
        let d = &direct["controllers"][controller];
        assert!(d["table"].is_object(), "{d}");
        // serde_json prints every f64 in its shortest exact form: equal text is equal bits.
        assert_eq!(r["table"], d["table"], "{controller}");
        assert_eq!(r["diverged"], d["diverged"], "{controller}");
        assert_eq!(r["cycles_run"], d["cycles_run"], "{controller}");
    }
    // And the delay matters, so the comparison could have failed.
    assert_ne!(row(&s, 0, "st-tdc")["table"], row(&s, 1, "st-tdc")["table"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_delay_sweep_finds_the_divergence_where_sim_does() {
    // docs/reproduction.md: ST-TDC without the gain ceiling diverges at 9.6 s with 0.25 ms of torque
    // delay (17.6 s with 0.1 ms) and holds until 30.1 s without delay.
    let dir = temp_dir("sweep-div");
    let s = sweep(
        &dir,
        &[
            "--vary",
            "sim.torque_delay_us=0,250",
            "--vary",
            "controller.st_tdc.gain_ceiling_kgm2=0",
            "--controllers",
            "st-tdc",
            "--duration",
            "12",
        ],
    );
    let free = config_with(
        &dir,
        "free.toml",
        &[(
            "gain_ceiling_kgm2 = [0.05, 0.05, 0.035]",
            "gain_ceiling_kgm2 = [0.0, 0.0, 0.0]",
        )],
    );
    let free = free.to_str().unwrap();
    assert!(row(&s, 0, "st-tdc")["diverged"].is_null());
    let r = &row(&s, 1, "st-tdc")["diverged"];
    let d = &sim(&[
        "--config",
        free,
        "--duration",
        "12",
        "--controller",
        "st-tdc",
        "--torque-delay-us",
        "250",
    ])["controllers"]["st-tdc"]["diverged"];
    assert!(r.is_object(), "delay 250 µs: no divergence");
    assert_eq!(r, d);
    let t = r["time_s"].as_f64().unwrap();
    assert!((t - 9.6).abs() < 0.05, "delay 250 µs: diverged at {t}");
    let csv = std::fs::read_to_string(dir.join("out/sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn refused(args: &[&str]) -> String {
    let dir = temp_dir("sweep-bad");
    let out = Command::new(rtmaster_bin())
        .arg("sweep")
        .args(args)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!out.status.success(), "{args:?} was accepted");
    assert!(
        !dir.join("out").exists(),
        "{args:?} wrote output before failing"
    );
    let _ = std::fs::remove_dir_all(&dir);
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_vary_input_is_refused_with_a_clear_error() {
    let e = refused(&["--vary", "controller.lamda_per_s=10:40:10"]);
    assert!(
        e.contains("unknown sweep key `controller.lamda_per_s`"),
        "{e}"
    );
    assert!(
        e.contains("valid keys:") && e.contains("controller.lambda_per_s"),
        "{e}"
    );
    let e = refused(&["--vary", "controller.lambda_per_s=40:10:10"]);
    assert!(e.contains("TO (10) is below FROM (40)"), "{e}");
    let e = refused(&["--vary", "controller.lambda_per_s=-5:10:5"]);
    assert!(
        e.contains("key `controller.lambda_per_s` = -5: must lie in"),
        "{e}"
    );
    let e = refused(&["--vary", "drive.encoder_bits=12.5"]);
    assert!(e.contains("not an integer"), "{e}");
    let e = refused(&[]);
    assert!(e.contains("nothing to sweep"), "{e}");
}

/// The columns docs/robustness.md documents, in order, for a one-axis sweep.
const DOCUMENTED: [&str; 9] = [
    "cell",
    "controller",
    "sim.torque_delay_us",
    "torque_delay_substeps",
    "cycles_run",
    "diverged",
    "divergence_time_s",
    "divergence_joint",
    "divergence_reason",
];

#[test]
fn the_csv_reads_with_pythons_csv_module_with_the_documented_columns() {
    let dir = temp_dir("sweep-csv");
    let s = sweep(
        &dir,
        &["--vary", "sim.torque_delay_us=0:100:50", "--duration", "1"],
    );
    let script = format!(
        r#"
import csv, json, sys
rows = list(csv.DictReader(open(sys.argv[1], newline="")))
head = list(rows[0].keys())
assert head[:9] == {documented:?}, head
joints = ["r_hip_pitch", "r_knee_pitch", "r_ankle_pitch", "l_hip_pitch", "l_knee_pitch", "l_ankle_pitch"]
per_joint = ["rms_mdeg", "transient_rms_mdeg", "peak_mdeg", "gain_0_5_s_kgm2", "gain_end_kgm2"]
assert head[9:] == [j + "_" + c for j in joints for c in per_joint], head[9:]
assert len(rows) == 6, len(rows)
out = []
for r in rows:
    assert r["controller"] in ("tdc", "st-tdc"), r
    assert r["diverged"] == "0" and r["divergence_time_s"] == "", r
    out.append([int(r["cell"]), r["controller"], float(r["sim.torque_delay_us"]),
                float(r["r_hip_pitch_rms_mdeg"]), float(r["l_ankle_pitch_gain_end_kgm2"])])
print(json.dumps(out))
"#,
        documented = DOCUMENTED
    );
    let out = run_ok(
        Command::new("python3")
            .arg("-c")
            .arg(&script)
            .arg(dir.join("out/sweep.csv")),
    );
    let parsed: Vec<Value> = serde_json::from_str(&out).unwrap();
    // What Python read is what the JSON holds, to the bit.
    for p in parsed {
        let r = row(&s, p[0].as_u64().unwrap(), p[1].as_str().unwrap());
        assert_eq!(p[2], r["settings"]["sim.torque_delay_us"]);
        assert_eq!(p[3], r["table"]["joints"][0]["rms_error_mdeg"]);
        assert_eq!(p[4], r["gain_end_kgm2"][5]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_study_writes_its_page_and_every_figure_it_links() {
    let dir = temp_dir("sweep-study");
    run_ok(
        Command::new(rtmaster_bin())
            .args([
                "sweep",
                "--study",
                "--study-points",
                "2",
                "--duration",
                "1",
                "--out",
            ])
            .arg(&dir),
    );
    let md = std::fs::read_to_string(dir.join("robustness.md")).unwrap();
    for heading in [
        "## Torque delay × gravity",
        "## Gain ceiling × duration",
        "## Inertia mismatch × λ",
        "## Friction × encoder resolution",
        "## Speed",
    ] {
        assert!(md.contains(heading), "{heading} missing");
    }
    // Every figure the page links exists, and there is one of each kind per map.
    let links: Vec<&str> = md
        .split("](")
        .skip(1)
        .filter_map(|s| s.split(')').next())
        .filter(|l| l.ends_with(".png"))
        .collect();
    assert_eq!(
        links.iter().filter(|l| l.ends_with("/ratio.png")).count(),
        4,
        "{links:?}"
    );
    for l in &links {
        assert!(dir.join(l).is_file(), "{l} linked but not written");
    }
    // The generated key reference lists the pseudo-keys and a configuration key.
    assert!(md.contains("| `sim.torque_delay_us` |") && md.contains("`controller.lambda_per_s`"));
    let _ = std::fs::remove_dir_all(&dir);
}
