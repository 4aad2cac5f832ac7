//! Runs tests/python/test_mcap_python.py (pytest, `mcap` + `mcap-ros2-support`) on a freshly
//! written log and rtmaster's own CSV export of it. Needs `python3 -m pip install mcap
//! mcap-ros2-support pytest` (.ci/run installs them); missing modules fail the test.

use rtmaster_system_tests::{python_reader_check, rtmaster_bin, run_ok as run, temp_dir};
use std::process::Command;

const CYCLES: u32 = 3_000;
const MISS_FLOOD: u32 = 30;

#[test]
fn python_readers_decode_every_message_and_agree_with_inspect_csv() {
    let dir = temp_dir("python");
    run(Command::new(rtmaster_bin())
        .args(["log-selftest", "--rate-hz", "0", "--session", "py"])
        .args([
            "--cycles",
            &CYCLES.to_string(),
            "--miss-flood",
            &MISS_FLOOD.to_string(),
        ])
        .arg("--dir")
        .arg(&dir));
    let file = dir.join("py").join("py_0.mcap");
    python_reader_check(&file, &dir.join("csv"), CYCLES, MISS_FLOOD);
    std::fs::remove_dir_all(&dir).ok();
}
