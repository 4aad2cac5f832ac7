//! Finding (or building) the `rtmaster` binary from a test in another crate, where
//! `CARGO_BIN_EXE_rtmaster` is not set.

use std::path::PathBuf;
use std::process::Command;

/// `target/<profile>/rtmaster` for the profile this test was built with; built with cargo if
/// missing (CI builds it first with `cargo build --release --workspace --bins`).
pub fn rtmaster_bin() -> PathBuf {
    // The test executable lives in target/<profile>/deps/.
    let exe = std::env::current_exe().expect("current exe");
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps")
        .to_path_buf();
    let bin = profile_dir.join("rtmaster");
    if !bin.exists() {
        let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        cmd.current_dir(&workspace)
            .args(["build", "-p", "rtmaster", "--bin", "rtmaster"]);
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "cargo build -p rtmaster failed");
    }
    assert!(bin.exists(), "{} not found", bin.display());
    bin
}

/// A fresh empty directory under the system temp dir, unique per call.
pub fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let dir = std::env::temp_dir().join(format!(
        "rtmaster-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}
