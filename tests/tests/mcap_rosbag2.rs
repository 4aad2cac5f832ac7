//! A finished session folder opens as a rosbag2 bag (its `metadata.yaml`) in Python `rosbags`,
//! and `msg/` is a well-formed ROS 2 interface package: runs tests/python/test_rosbag2.py on a
//! fresh `sim` session rotated into several files. Needs `python3 -m pip install rosbags mcap
//! pytest` (.ci/run installs them); missing modules fail the test.

use rtmaster_system_tests::{joint_names, rtmaster_bin, run_ok, temp_dir};
use std::path::PathBuf;
use std::process::Command;

#[test]
fn rosbags_any_reader_opens_a_rotated_session_folder_and_decodes_it_all() {
    let dir = temp_dir("rosbag2");
    let config = dir.join("rotate.toml");
    let text = rtmaster_shared::config::DEFAULT_TOML
        .replace("rotate_interval_s = 3600", "rotate_interval_s = 1");
    assert_ne!(text, rtmaster_shared::config::DEFAULT_TOML);
    std::fs::write(&config, text).unwrap();
    let logs = dir.join("logs");
    run_ok(
        Command::new(rtmaster_bin())
            .args(["sim", "--controller", "tdc", "--duration", "2.5"])
            .arg("--config")
            .arg(&config)
            .arg("--log")
            .arg(&logs),
    );
    let session = std::fs::read_dir(&logs)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .expect("a session folder");
    assert!(session.join("metadata.yaml").is_file(), "no metadata.yaml");
    let csv = dir.join("state.csv");
    run_ok(
        Command::new(rtmaster_bin())
            .arg("inspect")
            .arg(&session)
            .arg("--csv")
            .arg(&csv)
            .args(["--topic", "/rtmaster/controller_state"]),
    );
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/test_rosbag2.py");
    let msg_pkg = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../msg");
    run_ok(
        Command::new("python3")
            .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
            .arg(&script)
            .env("RTMASTER_BAG", &session)
            .env("RTMASTER_CSV", &csv)
            .env("RTMASTER_MSG_PKG", &msg_pkg)
            .env("RTMASTER_JOINTS", joint_names().join(",")),
    );
    std::fs::remove_dir_all(&dir).ok();
}
